"""Sound source localization from a microphone array: MUSIC, NormMUSIC and SRP-PHAT.

For any array geometry (microphone positions in metres, in the array's frame: x forward,
y left, z up), on STFT frames grouped in blocks:

* the spatial covariance per frequency bin, averaged over the block's frames:
      R(f) = 1/B sum_b X_b(f) X_b(f)^H                                            (S1)
* MUSIC (Schmidt 1986): the noise subspace E_n(f) is spanned by the M - K eigenvectors
  of R(f) with the smallest eigenvalues; for a far-field steering vector
      a_f(theta)_m = exp(-j 2 pi f tau_m(theta)),  tau_m = -(p_m . u(theta)) / c    (S2)
  the narrowband pseudo-spectrum is P_f(theta) = 1 / ||E_n(f)^H a_f(theta)||^2 and the
  broadband one their sum over the band (incoherent)                               (S3)
* NormMUSIC: each P_f is divided by its maximum over the grid before the sum, so that
  no frequency dominates                                                           (S4)
* SRP-PHAT: the steered response power of the PHAT-weighted cross-spectra,
      P(theta) = sum_f sum_{i<j} Re(C_ij(f) conj(a_f(theta)_i) a_f(theta)_j),
      C_ij(f) = 1/B sum_b X_i X_j^* / |X_i X_j^*|                                    (S5)

Steering vectors are precomputed for the grid; a block is a few batched numpy calls
(no Python loop over frequencies or grid points). ``peaks`` returns up to K local maxima.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MicArray", "PRESETS", "Localizer", "SourceTracker", "stft_block", "peaks",
           "read_wav_blocks", "locate_wav", "SPEED_OF_SOUND", "METHODS", "DEFAULT_THRESHOLD_DB"]

SPEED_OF_SOUND = 343.0
METHODS = ("music", "normmusic", "srp")


@dataclass(frozen=True)
class MicArray:
    """Microphone positions (M x 3, metres) in the array's frame."""
    name: str
    positions: tuple[tuple[float, float, float], ...]

    @property
    def xyz(self) -> np.ndarray:
        return np.asarray(self.positions, dtype=float)

    @property
    def planar(self) -> bool:
        """All microphones in one horizontal plane: elevation is poorly resolved."""
        z = self.xyz[:, 2]
        return bool(np.ptp(z) < 1e-6)

    @classmethod
    def load(cls, path: str | Path) -> MicArray:
        """An array from a JSON or YAML file: {"name": ..., "mics": [[x, y, z], ...]} (metres)."""
        text = Path(path).read_text(encoding="utf-8")
        try:
            if str(path).endswith((".yaml", ".yml")):
                import yaml
                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
            mics = data["mics"]
            pos = tuple((float(m[0]), float(m[1]), float(m[2]) if len(m) > 2 else 0.0) for m in mics)
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise ValueError(f"{path}: an array file is {{\"name\": ..., \"mics\": [[x, y, z], ...]}} "
                             f"in metres ({exc})") from None
        if len(pos) < 2 or not all(math.isfinite(v) for p in pos for v in p):
            raise ValueError(f"{path}: at least two microphones with finite coordinates are needed")
        return cls(str(data.get("name", Path(path).stem)), pos)


def _circle(n: int, r: float, *, centre: bool = False, start_deg: float = 0.0
            ) -> tuple[tuple[float, float, float], ...]:
    ring = tuple((r * math.cos(math.radians(start_deg + k * 360 / n)),
                  r * math.sin(math.radians(start_deg + k * 360 / n)), 0.0) for k in range(n))
    return (((0.0, 0.0, 0.0),) if centre else ()) + ring


PRESETS = {
    # Azure Kinect: centre plus six on a 40 mm circle, 60 deg apart (published coordinates)
    "kinect7": MicArray("kinect7", ((0.0, 0.0, 0.0), (0.0, 0.04, 0.0), (0.0346, 0.02, 0.0),
                                    (0.0346, -0.02, 0.0), (0.0, -0.04, 0.0), (-0.0346, -0.02, 0.0),
                                    (-0.0346, 0.02, 0.0))),
    # ReSpeaker-style circular arrays (radius 32 mm with 4 mics, 46.3 mm with 6)
    "respeaker4": MicArray("respeaker4", _circle(4, 0.032, start_deg=45.0)),
    "respeaker6": MicArray("respeaker6", _circle(6, 0.0463)),
}


def stft_block(x: np.ndarray, nfft: int) -> np.ndarray:
    """STFT of a block of samples (channels x samples), hop nfft / 2, Hann window:
    (frames, channels, bins)."""
    hop = nfft // 2
    n_frames = 1 + (x.shape[1] - nfft) // hop
    if n_frames < 1:
        raise ValueError(f"a block needs at least {nfft} samples, got {x.shape[1]}")
    idx = np.arange(nfft)[None, :] + hop * np.arange(n_frames)[:, None]
    frames = x[:, idx] * np.hanning(nfft)[None, None, :]          # (channels, frames, nfft)
    out: np.ndarray = np.fft.rfft(frames, axis=2).transpose(1, 0, 2)  # (frames, channels, bins)
    return out


@dataclass
class Localizer:
    """One array, one grid, one band: the precomputed steering vectors, and a block -> spectrum."""
    array: MicArray
    fs: int = 16000
    nfft: int = 512
    band: tuple[float, float] = (300.0, 3500.0)
    azimuth_step_deg: float = 1.0
    elevations_deg: Sequence[float] = (0.0,)
    method: str = "music"
    sources: int = 1             # K, the signal subspace's dimension (MUSIC)
    c: float = SPEED_OF_SOUND
    _a: np.ndarray = field(init=False, repr=False)
    _a_conj: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        m = len(self.array.positions)
        if not 1 <= self.sources < m:
            raise ValueError(f"sources must be between 1 and {m - 1} for {m} microphones")
        freqs = np.fft.rfftfreq(self.nfft, 1.0 / self.fs)
        self.bins = np.flatnonzero((freqs >= self.band[0]) & (freqs <= self.band[1]))
        if self.bins.size == 0:
            raise ValueError(f"no STFT bin in the band {self.band} Hz at fs={self.fs}, nfft={self.nfft}")
        f = freqs[self.bins]
        self.azimuths = np.arange(0.0, 360.0, self.azimuth_step_deg)
        az = np.radians(self.azimuths)
        el = np.radians(np.asarray(self.elevations_deg, dtype=float))
        az_g, el_g = np.meshgrid(az, el)                                  # (E, A)
        u = np.stack([np.cos(el_g) * np.cos(az_g), np.cos(el_g) * np.sin(az_g), np.sin(el_g)], -1)
        self.grid = u.reshape(-1, 3)                                      # (G, 3)
        tau = -(self.grid @ self.array.xyz.T) / self.c                   # (G, M), eq. S2
        self._a = np.exp(-2j * np.pi * f[:, None, None] * tau[None, :, :])  # (F, G, M)
        self._a_conj = np.ascontiguousarray(self._a.conj())
        self._shape = (len(el), len(az))

    def spectrum(self, x: np.ndarray) -> np.ndarray:
        """The pseudo-spectrum of one block of samples (channels x samples): (elevations, azimuths)."""
        if x.ndim != 2 or x.shape[0] != len(self.array.positions):
            raise ValueError(f"expected {len(self.array.positions)} channels, got {x.shape[0]}")
        spec = stft_block(np.asarray(x, dtype=float), self.nfft)[:, :, self.bins]  # (B, M, F)
        out: np.ndarray = self.spectrum_stft(spec)
        return out

    def spectrum_stft(self, spec: np.ndarray) -> np.ndarray:
        """The pseudo-spectrum from STFT frames (frames, channels, bins of the band)."""
        a_conj = self._a_conj
        x = spec.transpose(2, 1, 0)                                      # (F, M, B)
        if self.method == "srp":
            w = x / np.maximum(np.abs(x), 1e-12)                         # PHAT weighting
            c = (w @ w.conj().transpose(0, 2, 1)) / x.shape[2]           # eq. S5, (F, M, M)
            # sum over all pairs i, j of C_ij conj(a_i) a_j: conj(a) C a per grid point (the
            # diagonal adds a constant, and the i > j half mirrors the i < j half)
            ca = a_conj @ c                                              # (F, G, M)
            p = np.einsum("fgm,fgm->g", ca, self._a).real
        else:
            r = (x @ x.conj().transpose(0, 2, 1)) / x.shape[2]           # eq. S1, (F, M, M)
            _w, v = np.linalg.eigh(r)                                    # ascending eigenvalues
            es = v[:, :, r.shape[1] - self.sources:]                     # signal subspace (F, M, K)
            # ||E_n^H a||^2 = ||a||^2 - ||E_s^H a||^2, and ||a||^2 = M: K columns, not M - K
            proj = a_conj @ es                                           # (F, G, K)
            denom = r.shape[1] - (proj.real ** 2 + proj.imag ** 2).sum(axis=2)
            pf = 1.0 / np.maximum(denom, 1e-9)                           # eq. S3, per bin
            if self.method == "normmusic":
                pf = pf / pf.max(axis=1, keepdims=True)                  # eq. S4
            p = pf.sum(axis=0)
        out: np.ndarray = p.reshape(self._shape)
        return out


def peaks(spectrum: np.ndarray, azimuths: np.ndarray, k: int, *, elevations: Sequence[float] = (0.0,),
          min_separation_deg: float = 20.0) -> list[tuple[float, float, float]]:
    """Up to k local maxima (azimuth_deg, elevation_deg, value), strongest first, at least
    ``min_separation_deg`` apart in azimuth (the circular azimuth grid wraps around)."""
    best_el = spectrum.argmax(axis=0)                        # per azimuth, the best elevation
    prof = spectrum[best_el, np.arange(spectrum.shape[1])]
    left, right = np.roll(prof, 1), np.roll(prof, -1)
    cand = np.flatnonzero((prof >= left) & (prof > right))
    cand = cand[np.argsort(prof[cand])[::-1]]
    out: list[tuple[float, float, float]] = []
    for i in cand:
        az = float(azimuths[i])
        if all(abs((az - o[0] + 180.0) % 360.0 - 180.0) >= min_separation_deg for o in out):
            out.append((az, float(elevations[best_el[i]]), float(prof[i])))
            if len(out) == k:
                break
    return out


# --------------------------------------------------------------------------- tracking

DEFAULT_THRESHOLD_DB = {"music": 3.0, "normmusic": 3.0, "srp": 1.0}


@dataclass
class _Source:
    id: int
    azimuth: float
    last_t: float


class SourceTracker:
    """Voice activity and persistent source ids over blocks, in the spirit of HARK's SourceTracker.

    A peak counts when its prominence, 10 log10(peak / median of the spectrum) in dB, is above
    ``threshold_db`` (set just above what silence gives; uncorrelated noise gives about 0.2 dB).
    Peaks closer than ``min_interval_deg`` (20 deg, HARK's MIN_SRC_INTERVAL) are one source. A
    peak within ``min_interval_deg`` of a source seen in the last ``pause_s`` seconds continues
    it (same id, its bearing followed); otherwise it is the onset of a new source; a source not
    seen for ``pause_s`` has ended. Ids count from 1 per tracker (no global counter).
    """

    def __init__(self, *, threshold_db: float = 3.0, min_interval_deg: float = 20.0,
                 pause_s: float = 0.5) -> None:
        self.threshold_db = threshold_db
        self.min_interval = min_interval_deg
        self.pause = pause_s
        self._active: list[_Source] = []
        self._next = 1
        self.ended: list[int] = []  # ids whose offset the last update found

    def update(self, t: float, found: Sequence[tuple[float, float, float]], median: float
               ) -> list[dict[str, Any]]:
        """Sources in this block: dicts with source_id, azimuth_deg, elevation_deg, power (dB),
        onset (True on a source's first block); the ids that ended are in ``self.ended``."""
        self.ended = [s.id for s in self._active if t - s.last_t > self.pause]
        self._active = [s for s in self._active if t - s.last_t <= self.pause]
        out: list[dict[str, Any]] = []
        for az, el, value in found:
            prominence = 10.0 * math.log10(max(value, 1e-300) / max(median, 1e-300))
            if prominence < self.threshold_db:
                continue
            near = [s for s in self._active if _angle(az, s.azimuth) < self.min_interval]
            if near:
                src = min(near, key=lambda s: _angle(az, s.azimuth))
                onset = False
            else:
                src = _Source(self._next, az, t)
                self._next += 1
                self._active.append(src)
                onset = True
            if any(o["source_id"] == src.id for o in out):
                continue  # two peaks of one source: the stronger (first) stands
            src.azimuth, src.last_t = az, t
            out.append({"source_id": src.id, "azimuth_deg": az, "elevation_deg": el,
                        "power": round(prominence, 2), "onset": onset})
        return out


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


# --------------------------------------------------------------------------- WAV files

def _open_wav(path: str | Path) -> Any:
    """The open ``wave`` reader of a 16- or 32-bit PCM WAV file; a ValueError names the file."""
    import wave
    try:
        wf = wave.open(str(path), "rb")  # noqa: SIM115 - the caller closes it
    except (OSError, EOFError, wave.Error) as exc:
        why = str(exc) or "it ends before its header does"
        raise ValueError(f"{path}: not a readable WAV file ({why})") from None
    width = wf.getsampwidth()
    if width not in (2, 4):
        wf.close()
        raise ValueError(f"{path}: {8 * width}-bit samples; 16- and 32-bit PCM are supported")
    return wf


def _check_wav(path: str | Path, localizer: Localizer) -> tuple[int, int]:
    """(sample rate, channels) of a WAV file that ``localizer`` can read, or a ValueError that
    names the file and the mismatch."""
    with _open_wav(path) as wf:
        rate, ch = wf.getframerate(), wf.getnchannels()
    if rate != localizer.fs:
        raise ValueError(f"{path}: sample rate {rate} Hz, the localizer expects {localizer.fs} Hz")
    if ch != len(localizer.array.positions):
        raise ValueError(f"{path}: {ch} channels, array {localizer.array.name} has "
                         f"{len(localizer.array.positions)} microphones")
    return rate, ch


def read_wav_blocks(path: str | Path, *, block_samples: int, hop_samples: int
                    ) -> Any:
    """(start sample, channels x samples float array, rate, channels) for consecutive blocks of a
    PCM WAV file, read incrementally (memory bounded by one block)."""
    with _open_wav(path) as wf:
        ch, width, rate = wf.getnchannels(), wf.getsampwidth(), wf.getframerate()
        dtype = "<i2" if width == 2 else "<i4"
        scale = float(2 ** (8 * width - 1))
        buf = np.zeros((ch, 0))
        start = 0
        while True:
            need = block_samples - buf.shape[1]
            raw = wf.readframes(max(need, 0))
            if raw:
                data = np.frombuffer(raw, dtype=dtype).reshape(-1, ch).T / scale
                buf = np.concatenate([buf, data], axis=1)
            if buf.shape[1] < block_samples:
                return
            yield start, buf[:, :block_samples], rate, ch
            buf = buf[:, hop_samples:]
            start += hop_samples


def locate_wav(path: str | Path, localizer: Localizer, tracker: SourceTracker, *,
               block_frames: int = 16, yaw_deg: float = 0.0) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    """(t, sounds) per block: t is the block's centre time in the file, sounds in the robot frame
    (the array's azimuths turned by its mounting ``yaw_deg``), as ``ioi-trace`` sound dicts.

    The file is checked when this is called, not when the first block is read: a file the
    localizer cannot read (not a WAV, another rate, another channel count) is a ValueError
    before the caller has written anything."""
    _check_wav(path, localizer)
    return _locate_blocks(path, localizer, tracker, block_frames, yaw_deg)


def _locate_blocks(path: str | Path, localizer: Localizer, tracker: SourceTracker, block_frames: int,
                   yaw_deg: float) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    hop = localizer.nfft // 2
    block = localizer.nfft + (block_frames - 1) * hop
    for start, x, rate, _ch in read_wav_blocks(path, block_samples=block, hop_samples=block_frames * hop):
        spec = localizer.spectrum(x)
        found = peaks(spec, localizer.azimuths, localizer.sources,
                      elevations=list(localizer.elevations_deg), min_separation_deg=tracker.min_interval)
        t = (start + block / 2) / rate
        sounds = []
        for src in tracker.update(t, found, float(np.median(spec))):
            az = (src["azimuth_deg"] + yaw_deg + 180.0) % 360.0 - 180.0
            sound = {"azimuth_deg": round(az, 2), "power": src["power"], "source_id": src["source_id"],
                     "onset": src["onset"]}
            if not localizer.array.planar:
                sound["elevation_deg"] = src["elevation_deg"]
            sounds.append(sound)
        yield round(t, 6), sounds
