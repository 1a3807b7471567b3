"""Sound sources kept across blocks: onset, continuation, offset."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .localizer import peaks

__all__ = ["SourceTracker", "DEFAULT_THRESHOLD_DB"]

DEFAULT_THRESHOLD_DB = {"music": 3.0, "normmusic": 3.0, "srp": 1.0}  # prominence over the median, per method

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

    def observe(self, t: float, spectrum: Any, localizer: Any) -> list[dict[str, Any]]:
        """:meth:`update` with the peaks and the median of one block's pseudo-spectrum."""
        found = peaks(spectrum, localizer.azimuths, localizer.sources,
                      elevations=localizer.elevations, min_separation_deg=self.min_interval)
        return self.update(t, found, float(np.median(spectrum)))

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
