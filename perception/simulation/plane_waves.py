"""Far-field broadband sources on a microphone array: the simplest scene a localizer must get
right, used by the tests and by ``bench/plane_wave_bias.py``."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

__all__ = ["plane_waves"]

SPEED_OF_SOUND = 343.0     # m/s, as perception.audio.arrays' (which simulation does not import)


class _Array(Protocol):
    """A microphone array (``perception.audio.arrays.MicArray``, not imported: simulation sits
    below audio): its microphones' positions as an (M, 3) array in metres."""
    @property
    def xyz(self) -> np.ndarray: ...


def plane_waves(array: _Array | np.ndarray, sources: list[tuple[float, float]], n: int, *,
                fs: int = 16000, snr_db: float = 20.0, seed: int = 0, elevation: float = 0.0) -> np.ndarray:
    """White-noise plane waves, one per ``(azimuth_deg, amplitude)`` of ``sources``, arriving
    from ``elevation`` (deg), delayed per microphone in the frequency domain (tau_m = -p_m . u /
    c), plus uncorrelated sensor noise ``snr_db`` below the mixture: (channels, n) samples.
    ``array``: a MicArray, or its positions as an (M, 3) array in metres."""
    xyz = np.asarray(getattr(array, "xyz", array), dtype=float)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) < 1 or not np.isfinite(xyz).all():
        raise ValueError(f"array: microphone positions as (M, 3) finite metres, got shape {xyz.shape}")
    if not (isinstance(n, int | np.integer) and n >= 1):
        raise ValueError(f"n must be a whole number of samples >= 1, got {n!r}")
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a sample rate > 0 (Hz), got {fs!r}")
    values = [v for src in sources for v in src] + [snr_db, elevation]
    if any(len(src) != 2 for src in sources) or not all(math.isfinite(float(v)) for v in values):
        raise ValueError("sources are (azimuth_deg, amplitude) pairs, and they, snr_db and elevation "
                         "finite numbers")
    rng = np.random.default_rng(seed)
    out = np.zeros((len(xyz), n))
    f = np.fft.rfftfreq(n + 256, 1 / fs)
    for az, amp in sources:
        s = np.fft.rfft(rng.standard_normal(n + 256))
        e, a = math.radians(elevation), math.radians(az)
        u = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        tau = -(xyz @ u) / SPEED_OF_SOUND
        x = np.fft.irfft(s[None, :] * np.exp(-2j * np.pi * f[None, :] * tau[:, None]), n=n + 256)
        out += amp * x[:, 128:128 + n]
    noise: np.ndarray = rng.standard_normal(out.shape) * out.std() * 10 ** (-snr_db / 20)
    mixed: np.ndarray = out + noise
    return mixed
