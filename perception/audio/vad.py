"""Is a localized source speech? A voice-activity probability per tracked source (issue 13).

The signal of a source is the array steered at it: delay-and-sum in the frequency domain,

    y(f) = 1/M sum_m x_m(f) exp(+j 2 pi f tau_m),   tau_m = -(r_m . u) / c

(``u`` the unit vector of its direction, ``r_m`` microphone m's position), which favours that
direction by up to 10 log10 M dB (8.5 dB for 7 microphones). Two judges of it:

* :class:`SileroVad`: the pretrained silero-vad network (its ONNX model, shipped in the
  ``silero-vad`` wheel, run with onnxruntime on the CPU; nothing is downloaded). Each source
  has its own stream (the network's state), fed the block's new samples in 32 ms chunks; the
  block's probability is the mean of its chunks'. The sources of one block go through the
  network together (``probs``: one call per chunk for all of them, a batch; the same
  numbers as one at a time, in a third less time for two). Install: ``pip install onnxruntime`` and
  ``pip install --no-deps silero-vad`` (its declared torch is not needed for the ONNX model).
* :class:`SpectralVad`: a cheap fallback with no model: speech has most of its energy in
  300-3400 Hz and a spectrum that is neither flat (noise, a fan) nor made of steady lines
  (music); ``p = sigmoid(8 (band share - 0.6)) * sigmoid(10 (flatness - 0.1)) * (1 - sigmoid(
  10 (flatness - 0.5)))`` on the block's power spectrum (Wiener entropy in the band as the
  flatness). Its constants are round values read off the definitions, not fitted. It cannot
  tell a fan's low rumble from speech (docs/ssl.md gives its figures).
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import AudioError
from .arrays import SPEED_OF_SOUND, MicArray

__all__ = ["steer", "VoiceActivity", "SileroVad", "SpectralVad", "make_vad", "silero_available", "VADS"]

VADS = ("silero", "spectral", "none")


def steer(x: np.ndarray, array: MicArray, azimuth_deg: float, elevation_deg: float | None, fs: int,
          *, spectrum: np.ndarray | None = None) -> np.ndarray:
    """The block ``x`` (channels x samples) steered at a direction: delay-and-sum (module text).
    ``spectrum``: ``np.fft.rfft(x, axis=1)`` when the caller already has it (several sources
    of one block share it)."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg or 0.0)
    u = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    tau = -(array.xyz @ u) / SPEED_OF_SOUND                          # (M,) seconds
    n = x.shape[1]
    f = np.fft.rfftfreq(n, 1.0 / fs)
    spec = np.fft.rfft(x, axis=1) if spectrum is None else spectrum
    shifted = spec * np.exp(2j * np.pi * f[None, :] * tau[:, None])
    y: np.ndarray = np.fft.irfft(shifted.mean(axis=0), n=n)
    return y


class VoiceActivity(Protocol):
    def stream(self) -> Any:
        """A new per-source stream: ``stream.prob(samples) -> float`` in [0, 1]."""

    def probs(self, streams: list[Any], signals: list[np.ndarray]) -> list[float]:
        """``stream.prob(signal)`` for each pair, all at once (a block's sources)."""
        ...


class SileroVad:
    """silero-vad's ONNX model (module text)."""

    CHUNK, CONTEXT = 512, 64     # at 16 kHz: the model's input, and the context it is given

    def __init__(self, fs: int = 16000) -> None:
        if fs != 16000:
            raise AudioError(f"the silero voice-activity model takes 16 kHz audio, not {fs} Hz "
                             "(--vad spectral takes any rate)")
        spec = importlib.util.find_spec("silero_vad")   # finds the package without importing it
        try:
            import onnxruntime
        except ImportError:
            onnxruntime = None
        if spec is None or not spec.submodule_search_locations or onnxruntime is None:
            raise AudioError("the silero voice-activity model needs onnxruntime and silero-vad "
                             "(pip install onnxruntime; pip install --no-deps silero-vad); "
                             "--vad spectral needs nothing")
        path = Path(next(iter(spec.submodule_search_locations))) / "data" / "silero_vad.onnx"
        if not path.is_file():
            raise AudioError(f"{path}: the silero-vad package has no ONNX model")
        opts = onnxruntime.SessionOptions()
        opts.inter_op_num_threads = opts.intra_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(str(path), sess_options=opts,
                                                    providers=["CPUExecutionProvider"])

    def stream(self) -> _SileroStream:
        return _SileroStream(self)

    def probs(self, streams: list[_SileroStream], signals: list[np.ndarray]) -> list[float]:
        """Each stream's probability for its new samples: the chunks of all of them, chunk by
        chunk, through the network as one batch."""
        n = self.CHUNK
        xs = [st.take(y) for st, y in zip(streams, signals)]
        counts = [len(x) // n for x in xs]
        out_p: list[list[float]] = [[] for _ in streams]
        sr = np.array(16000, dtype=np.int64)
        for i in range(max(counts, default=0)):
            idx = [k for k, c in enumerate(counts) if c > i]
            chunk = np.concatenate([np.concatenate([streams[k].context, xs[k][None, i * n:(i + 1) * n]],
                                                   axis=1) for k in idx])
            state = np.concatenate([streams[k].state for k in idx], axis=1)
            out, state = self.session.run(None, {"input": chunk, "state": state, "sr": sr})
            for j, k in enumerate(idx):
                streams[k].state = state[:, j:j + 1]
                streams[k].context = chunk[j:j + 1, -self.CONTEXT:]
                out_p[k].append(float(out[j, 0]))
        for st, x, c in zip(streams, xs, counts):
            st.pending = x[c * n:]
        return [float(np.mean(p)) if p else 0.0 for p in out_p]


class _SileroStream:
    def __init__(self, vad: SileroVad) -> None:
        self.vad = vad
        self.state = np.zeros((2, 1, 128), dtype=np.float32)
        self.context = np.zeros((1, SileroVad.CONTEXT), dtype=np.float32)
        self.pending = np.zeros(0, dtype=np.float32)

    def take(self, samples: np.ndarray) -> np.ndarray:
        """The samples to judge: the block's, peak-normalized, after what was left over."""
        peak = float(np.abs(samples).max()) if samples.size else 0.0
        return np.concatenate([self.pending, (samples / peak if peak > 0 else samples).astype(np.float32)])

    def prob(self, samples: np.ndarray) -> float:
        return self.vad.probs([self], [samples])[0]


class SpectralVad:
    """The cheap fallback (module text)."""

    def __init__(self, fs: int = 16000) -> None:
        self.fs = fs

    def stream(self) -> SpectralVad:
        return self     # no state: each block is judged alone

    def probs(self, streams: list[SpectralVad], signals: list[np.ndarray]) -> list[float]:
        return [self.prob(y) for y in signals]

    def prob(self, samples: np.ndarray) -> float:
        p = np.abs(np.fft.rfft(samples * np.hanning(len(samples)))) ** 2
        f = np.fft.rfftfreq(len(samples), 1.0 / self.fs)
        total = float(p[f >= 60].sum())
        band = p[(f >= 300) & (f <= 3400)]
        if total <= 0 or band.size == 0:
            return 0.0
        share = float(band.sum()) / total
        flat = float(np.exp(np.mean(np.log(band + 1e-30))) / (band.mean() + 1e-30))
        return float(_sig(8 * (share - 0.6)) * _sig(10 * (flat - 0.1)) * (1 - _sig(10 * (flat - 0.5))))


def _sig(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z))


def silero_available() -> bool:
    """Whether :class:`SileroVad` can load (onnxruntime and the silero-vad package present)."""
    find = importlib.util.find_spec
    return find("onnxruntime") is not None and find("silero_vad") is not None


def make_vad(name: str, fs: int) -> VoiceActivity | None:
    """The judge ``--vad`` names (``none``: no speech probability)."""
    if name == "silero":
        return SileroVad(fs)
    if name == "spectral":
        return SpectralVad(fs)
    return None
