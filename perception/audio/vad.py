"""Is a localized source speech? A voice-activity probability per tracked source (issue 13).

The signal of a source is the array steered at it: delay-and-sum in the frequency domain,

    y(f) = 1/M sum_m x_m(f) exp(+j 2 pi f tau_m),   tau_m = -(r_m . u) / c

(``u`` the unit vector of its direction, ``r_m`` microphone m's position), which favours that
direction by up to 10 log10 M dB (8.5 dB for 7 microphones). Two judges of it:

* :class:`SileroVad`: the pretrained silero-vad network (its ONNX model, shipped in the
  ``silero-vad`` wheel, run with onnxruntime on the CPU; nothing is downloaded). Each source
  has its own stream (the network's state), fed the block's new samples in 32 ms chunks; the
  block's probability is the mean of its chunks'. A block's chunks of one source go through
  the network in one call (the wheel's sequence model, ``silero_vad_16k_sequence.onnx``: the
  streaming model's numbers within float32 rounding, 2e-6, without a call per 32 ms chunk; onnxruntime's
  cost per call, about 0.2 ms, was most of the judge's time). Install: ``pip install
  onnxruntime`` and ``pip install --no-deps 'silero-vad>=6.3,<7'`` (6.3 ships the sequence
  model; its declared torch is not needed for the ONNX model).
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
from collections import OrderedDict
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import AudioError
from .arrays import SPEED_OF_SOUND, MicArray

__all__ = ["steer", "factors", "Phases", "VoiceActivity", "SileroVad", "SpectralVad", "make_vad", "auto_vad",
           "silero_available", "VADS"]

VADS = ("silero", "spectral", "none")
INSTALL = "'silero-vad>=6.3,<7'"    # the wheels whose sequence model this judge runs


def steer(x: np.ndarray, array: MicArray, azimuth_deg: float, elevation_deg: float | None, fs: int,
          *, spectrum: np.ndarray | None = None, phases: Phases | None = None) -> np.ndarray:
    """The block ``x`` (channels x samples) steered at a direction: delay-and-sum (module text).
    ``spectrum``: ``np.fft.rfft(x, axis=1)`` when the caller already has it (several sources
    of one block share it); ``phases``: a :class:`Phases` that keeps the factors of recent
    directions (the same numbers, computed once)."""
    n = x.shape[1]
    spec = np.fft.rfft(x, axis=1) if spectrum is None else spectrum
    shift = (phases or Phases(array, size=0)).get(azimuth_deg, elevation_deg, n, fs)
    y: np.ndarray = np.fft.irfft((spec * shift).mean(axis=0), n=n)
    return y


class Phases:
    """delay-and-sum's factors exp(+j 2 pi f tau_m) for a direction (channels x bins), the last
    ``size`` directions kept (within ``MAX_BYTES``): a tracked source is judged block after
    block from the same grid direction (the exponentials were two thirds of :func:`steer`'s
    time before :func:`factors` made them 6x cheaper; a kept direction needs none)."""

    MAX_BYTES = 64 << 20     # and at most this much (long blocks make large factors)

    def __init__(self, array: MicArray, *, size: int = 64) -> None:
        self.array, self.size = array, size
        self._kept: OrderedDict[tuple[float, float, int, int], np.ndarray] = OrderedDict()
        self._bytes = 0

    def get(self, azimuth_deg: float, elevation_deg: float | None, n: int, fs: int) -> np.ndarray:
        key = (float(azimuth_deg), float(elevation_deg or 0.0), n, fs)
        got = self._kept.get(key)
        if got is not None:
            self._kept.move_to_end(key)
            return got
        az, el = math.radians(key[0]), math.radians(key[1])
        u = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        tau = -(self.array.xyz @ u) / SPEED_OF_SOUND                    # (M,) seconds
        new = factors(tau, n, fs)
        if self.size > 0 and new.nbytes <= self.MAX_BYTES:
            self._kept[key] = new
            self._bytes += new.nbytes
            while len(self._kept) > self.size or self._bytes > self.MAX_BYTES:
                self._bytes -= self._kept.popitem(last=False)[1].nbytes
        return new


def factors(tau: np.ndarray, n: int, fs: int, *, split: int = 64) -> np.ndarray:
    """exp(+j 2 pi f_k tau_m) for the bins f_k = k fs / n of an n-point rfft (channels x bins):
    with k = split a + b, the product of exp(+j 2 pi split a df tau) and exp(+j 2 pi b df tau),
    two small tables of exponentials instead of one per bin (the same numbers to a few units
    of float64 rounding; a test compares them with the direct formula)."""
    bins = n // 2 + 1
    step = 2.0 * np.pi * (fs / n) * np.asarray(tau, dtype=float)[:, None]     # (M, 1) rad per bin
    coarse = np.exp(1j * step * (split * np.arange(-(-bins // split))))     # (M, A)
    fine = np.exp(1j * step * np.arange(split))                            # (M, split)
    out: np.ndarray = (coarse[:, :, None] * fine[:, None, :]).reshape(len(step), -1)[:, :bins]
    return out


class VoiceActivity(Protocol):
    def stream(self) -> Any:
        """A new per-source stream: ``stream.prob(samples)``, a float in [0, 1] (None: not judged yet)."""

    def probs(self, streams: list[Any], signals: list[np.ndarray]) -> list[float | None]:
        """``stream.prob(signal)`` for each pair, all at once (a block's sources); None: no
        judgement yet (a stream's first block too short to judge)."""
        ...


class SileroVad:
    """silero-vad's ONNX model (module text)."""

    CHUNK, CONTEXT = 512, 64     # at 16 kHz: the model's input, and the context it is given
    MODEL = "silero_vad_16k_sequence.onnx"

    def __init__(self, fs: int = 16000) -> None:
        if fs != 16000:
            raise AudioError(f"the silero voice-activity model takes 16 kHz audio, not {fs} Hz "
                             "(--vad spectral takes any rate)")
        spec = importlib.util.find_spec("silero_vad")   # finds the package without importing it
        try:
            import onnxruntime
        except Exception as exc:    # ImportError, or a library it loads failing (OSError, ...)
            if importlib.util.find_spec("onnxruntime") is not None:
                raise AudioError(f"onnxruntime is installed but does not import ({_first_line(exc)}); "
                                 "--vad spectral needs nothing") from None
            onnxruntime = None
        where = spec.submodule_search_locations if spec is not None else None
        missing = [what for what, absent in (("pip install onnxruntime", onnxruntime is None),
                                             (f"pip install --no-deps {INSTALL}", not where)) if absent]
        if missing or not where:
            raise AudioError(f"the silero voice-activity model needs onnxruntime and silero-vad "
                             f"({'; '.join(missing)}); --vad spectral needs nothing")
        path = Path(next(iter(where))) / "data" / self.MODEL
        if not path.is_file():
            raise AudioError(f"{path}: this silero-vad has no sequence model (silero-vad 6.3 "
                             f"ships it: pip install --no-deps {INSTALL})")
        opts = onnxruntime.SessionOptions()
        opts.inter_op_num_threads = opts.intra_op_num_threads = 1
        try:
            self.session = onnxruntime.InferenceSession(str(path), sess_options=opts,
                                                        providers=["CPUExecutionProvider"])
        except Exception as exc:   # onnxruntime's own errors (a damaged file, an unknown operator)
            raise AudioError(f"{path}: onnxruntime cannot load it ({_first_line(exc)}); reinstall with "
                             f"pip install --no-deps --force-reinstall {INSTALL}") from None
        names = ([i.name for i in self.session.get_inputs()], [o.name for o in self.session.get_outputs()])
        foreign = (f"{path}: not the sequence model this judge runs (inputs input, h, c; three outputs, "
                   f"the first one probability per chunk): pip install --no-deps {INSTALL}")
        if names[0] != ["input", "h", "c"] or len(names[1]) != 3:
            raise AudioError(foreign + f" (it has inputs {', '.join(names[0])} and {len(names[1])} outputs)")
        try:   # one silent chunk: shapes, types and a probability, before any audio is judged
            st = _SileroStream(self)
            p, h, c = self.session.run(None, {"input": np.zeros((2, self.CONTEXT + self.CHUNK), np.float32),
                                              "h": st.h, "c": st.c})
            ok = (np.shape(p) == (2,) and np.shape(h) == st.h.shape and np.shape(c) == st.c.shape
                  and bool(np.all((np.asarray(p) >= 0) & (np.asarray(p) <= 1))))
        except Exception as exc:
            raise AudioError(foreign + f" ({_first_line(exc)})") from None
        if not ok:
            raise AudioError(foreign + " (a silent chunk gave outputs of other shapes, or not a probability)")

    def stream(self) -> _SileroStream:
        return _SileroStream(self)

    def probs(self, streams: list[_SileroStream], signals: list[np.ndarray]) -> list[float | None]:
        """Each stream's probability for its new samples: its whole chunks through the network
        in one call (the sequence model: the streaming model's numbers, chunk after chunk,
        without a call per chunk). A block without a whole chunk (blocks shorter than 32 ms)
        keeps the stream's last probability; a stream's first such block is judged with
        silence before it."""
        n, ctx = self.CHUNK, self.CONTEXT
        out: list[float | None] = []
        for st, y in zip(streams, signals):
            x = st.take(y)
            if len(x) < n and st.last is None and len(x):   # a stream's first block, short of a chunk:
                x = np.concatenate([np.zeros(n - len(x), np.float32), x])   # silence before it
            k = len(x) // n
            st.pending = x[k * n:]
            if k == 0:
                out.append(st.last)
                continue
            frames = x[:k * n].reshape(k, n)
            before = np.concatenate([st.context[None, :], frames[:-1, -ctx:]])    # (k, ctx)
            p, st.h, st.c = self.session.run(None, {"input": np.concatenate([before, frames], axis=1),
                                                    "h": st.h, "c": st.c})
            st.context = frames[-1, -ctx:].copy()
            st.last = float(np.mean(p))
            out.append(st.last)
        return out


class _SileroStream:
    def __init__(self, vad: SileroVad) -> None:
        self.vad = vad
        self.h = np.zeros((1, 1, 128), dtype=np.float32)     # the network's LSTM state
        self.c = np.zeros((1, 1, 128), dtype=np.float32)
        self.context = np.zeros(SileroVad.CONTEXT, dtype=np.float32)
        self.pending = np.zeros(0, dtype=np.float32)
        self.last: float | None = None                       # the last block's probability

    def take(self, samples: np.ndarray) -> np.ndarray:
        """The samples to judge: the block's, peak-normalized, after what was left over."""
        peak = float(np.abs(samples).max()) if samples.size else 0.0
        return np.concatenate([self.pending, (samples / peak if peak > 0 else samples).astype(np.float32)])

    def prob(self, samples: np.ndarray) -> float | None:
        return self.vad.probs([self], [samples])[0]


class SpectralVad:
    """The cheap fallback (module text)."""

    def __init__(self, fs: int = 16000) -> None:
        self.fs = fs

    def stream(self) -> SpectralVad:
        return self     # no state: each block is judged alone

    def probs(self, streams: list[SpectralVad], signals: list[np.ndarray]) -> list[float | None]:
        return [self.prob(y) for y in signals]

    def prob(self, samples: np.ndarray) -> float:
        p = np.abs(np.fft.rfft(samples * np.hanning(len(samples)))) ** 2
        f = np.fft.rfftfreq(len(samples), 1.0 / self.fs)
        total = float(p[f >= 60].sum())
        band = p[(f >= 300) & (f <= 3400)]
        if total <= 0 or band.size == 0:
            return 0.0
        share = float(band.sum()) / total
        eps = float(band.max()) * 1e-30 + np.finfo(float).tiny   # log(0) guarded at any level
        flat = float(np.exp(np.mean(np.log(band + eps))) / (band.mean() + eps))
        return float(_sig(8 * (share - 0.6)) * _sig(10 * (flat - 0.1)) * (1 - _sig(10 * (flat - 0.5))))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _sig(z: float) -> float:
    return 1.0 / (1.0 + math.exp(-z))


def silero_available() -> bool:
    """Whether :class:`SileroVad` can load (onnxruntime, and a silero-vad with its sequence
    model)."""
    spec = importlib.util.find_spec("silero_vad")
    if importlib.util.find_spec("onnxruntime") is None or spec is None or not spec.submodule_search_locations:
        return False
    return (Path(next(iter(spec.submodule_search_locations))) / "data" / SileroVad.MODEL).is_file()


def auto_vad(fs: int) -> tuple[str, VoiceActivity | None, str | None]:
    """``--vad auto``: silero where it is installed and the rate is 16 kHz, else the spectral
    judge. Returns (name, judge, note): the note says why silero, installed, was not used."""
    if fs == 16000 and (importlib.util.find_spec("silero_vad") is not None
                        or importlib.util.find_spec("onnxruntime") is not None):
        try:
            return "silero", SileroVad(fs), None
        except AudioError as exc:
            if importlib.util.find_spec("silero_vad") is not None:
                return "spectral", SpectralVad(fs), f"--vad auto: the spectral judge, since {exc}"
    return "spectral", SpectralVad(fs), None


def make_vad(name: str, fs: int) -> VoiceActivity | None:
    """The judge ``--vad`` names (``none``: no speech probability)."""
    if name == "silero":
        return SileroVad(fs)
    if name == "spectral":
        return SpectralVad(fs)
    return None
