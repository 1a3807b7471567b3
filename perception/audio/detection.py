"""Adaptive source detection: a per-direction noise floor and sources with existence
probabilities, kept across blocks (issue 13; in the spirit of HARK's and ODAS's trackers).

Per block, the localizer's pseudo-spectrum ``P(g)`` over the azimuth grid (best elevation)
is compared with a noise floor ``N(g)`` tracked per direction over time:

    N(g) <- a_down N(g) + (1 - a_down) P(g)   when P(g) < N(g)   (follows a falling level fast)
    N(g) <- a_up   N(g) + (1 - a_up)   P(g)   otherwise           (rises with time constant tau_up)

and a direction's evidence is its level above both the block's median (it stands out in
space) and what that direction usually shows (it stands out in time):

    e(g) = min(10 log10(P(g) / median P), 10 log10(P(g) / N(g)))  dB

(a reverberant room flattens ``P``; a fan or a radio that plays on raises its own direction's
floor; plain noise after a loud source is flat in space, though the floor of every other
direction learnt the source's shadow). The up to ``candidates`` strongest peaks of ``P`` are
candidates. Each source is a two-state hidden Markov model (exists or not) per block:

    predicted   p' = p_stay p + p_birth (1 - p)
    odds        O  = p' / (1 - p') * L,   L = exp(slope (e - e0))  for its candidate
                                          L = miss                 with no candidate near it
    p <- O / (1 + O)

A candidate within ``min_interval_deg`` of a source updates it (its bearing follows); an
unmatched one starts a source from ``p_birth``. A source with no candidate near it either
takes ``miss``, or, with ``follow_db`` set, reads its own direction (strongest sources first;
one within ``min_interval_deg`` of a source already placed in the block, by a candidate or by
its own direction, is that source's lobe and takes ``miss``): the best evidence e_s within
``follow_deg`` of its bearing (a talker whose peak a stronger source's lobe swallows
in this block may still stand out there), with

    L = min(1, max(miss, exp(slope (e_s - e0 - follow_db))))

(never above 1: without a peak of its own a source's odds are never raised by the block, only
lowered less while its direction still stands out; the prediction alone moves it toward its
fixed point p_birth / (1 - p_stay + p_birth), 0.4, under ``report``), and its bearing moves to
that best direction. A source is reported while ``p >= report`` (with or without a candidate),
and forgotten once ``p < forget``. The defaults were chosen on the training rooms of the room
family (seeds 101-120, ``bench/tune_ssl_detector.py``), never on the rooms reported, with
the localizer's signal subspace of ``SUBSPACE`` dimensions (MUSIC's K, eq. S2) and its
frequency smoothing (``localizer.SMOOTHING``, eq. S6, chosen with them by
``bench/choose_frequency_smoothing.py``); the reasons are in docs/ssl.md. Same output as
:class:`~.tracker.SourceTracker`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SettingError
from .localizer import Localizer, peaks

__all__ = ["SourceDetector", "DetectorParams", "SUBSPACE", "default_subspace"]

# The localizer's K (``Localizer(sources=...)``) the constants below were chosen with: three,
# not two, since a block often holds two or three talkers and a radio or TV, and a subspace
# smaller than the sources present loses the weaker ones (docs/ssl.md).
SUBSPACE = 3


def default_subspace(mics: int, block_frames: int | None = None, *, k: int = SUBSPACE,
                     spare: int = 2) -> int:
    """K for an array of ``mics`` microphones: ``k`` (this detector's ``SUBSPACE``), but at
    most ``mics - spare`` (a noise subspace of one dimension gives phantom peaks: a
    4-microphone array at K = 3 reported four sources in every block of one) and at most the
    block's STFT frames (the covariance's rank); at least 1."""
    k = min(k, mics - spare)
    if block_frames is not None:
        k = min(k, block_frames)
    return max(1, k)


@dataclass(frozen=True)
class DetectorParams:
    """The detector's constants (see the module's text for the equations)."""
    e0_db: float = 0.0            # evidence at which a candidate's likelihood ratio is 1
    slope: float = 2.0            # per dB (a steep ramp at e0: 2 dB above it counts 55 to 1)
    miss: float = 0.1             # likelihood ratio of a source with no candidate near it
    p_stay: float = 0.85          # a source goes on to the next block (turns of ~1.7 s at 0.256 s)
    p_birth: float = 0.1          # a new source appears at a direction
    report: float = 0.5
    forget: float = 0.02
    tau_up_s: float = 8.0         # the floor's rise time constant
    a_down: float = 0.5
    candidates: int = 4
    min_interval_deg: float = 20.0
    follow_db: float | None = 3.0  # a source with no candidate reads its own direction (None: miss)
    follow_deg: float = 3.0       # within this of its bearing

    def __post_init__(self) -> None:
        for name in ("follow_db", "follow_deg"):
            v = getattr(self, name)
            if v is None and name == "follow_db":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 <= v < math.inf):
                off = " or None (off)" if name == "follow_db" else ""
                raise SettingError(f"{name} must be a finite number >= 0{off}, got {v!r}")


@dataclass
class _Track:
    id: int
    azimuth: float
    elevation: float
    p: float
    reported: bool = False


@dataclass
class SourceDetector:
    """Sources over blocks from pseudo-spectra (one instance per stream; ids count from 1)."""
    params: DetectorParams = field(default_factory=DetectorParams)
    floor: np.ndarray | None = None
    t: float | None = None
    _tracks: list[_Track] = field(default_factory=list)
    _next: int = 1
    ended: list[int] = field(default_factory=list)
    _mics: tuple[int, ...] | None = None   # the localizer's microphones in use at the last block
    _floors: dict[tuple[int, ...], np.ndarray] = field(default_factory=dict)   # each set's floor

    @property
    def min_interval(self) -> float:
        return self.params.min_interval_deg

    def observe(self, t: float, spectrum: np.ndarray, localizer: Localizer) -> list[dict[str, Any]]:
        """Sources in the block at ``t`` whose pseudo-spectrum is ``spectrum`` (elevations x
        azimuths): dicts with source_id, azimuth_deg, elevation_deg, power (the evidence in dB)
        and onset (True on the first block a source is reported)."""
        q = self.params
        best = spectrum.argmax(axis=0)
        prof = np.maximum(spectrum[best, np.arange(spectrum.shape[1])], 1e-300)
        dt = 0.0 if self.t is None else max(t - self.t, 0.0)
        self.t = t
        mics = getattr(localizer, "channels_in_use", None)
        if mics != self._mics:       # other microphones (eq. C1 left one out): other spectra, whose
            if self._mics is not None:   # floor is learnt anew, or taken up where that set left it
                if self.floor is not None:   # (a microphone that drops out and comes back)
                    self._floors[self._mics] = self.floor
                self.floor = self._floors.get(mics) if mics is not None else None
            self._mics = mics
        if self.floor is None:
            self.floor = np.full_like(prof, float(np.median(prof)))
        # the evidence must stand out in space (over the block's median) and in time (over the
        # direction's floor): a block of plain noise after a loud source is flat in space even
        # where the floor learnt the source's shadow, and a radio that plays on is flat in time
        evidence = np.minimum(10.0 * np.log10(prof / float(np.median(prof))),
                              10.0 * np.log10(prof / self.floor))
        found = peaks(spectrum, localizer.azimuths, q.candidates,
                      elevations=localizer.elevations, min_separation_deg=q.min_interval_deg)
        a_up = math.exp(-dt / q.tau_up_s) if dt > 0 else 1.0
        down = prof < self.floor
        self.floor = np.where(down, q.a_down * self.floor + (1 - q.a_down) * prof,
                              a_up * self.floor + (1 - a_up) * prof)
        for tr in self._tracks:                                  # predict
            tr.p = q.p_stay * tr.p + q.p_birth * (1 - tr.p)
        matched: set[int] = set()
        out: list[dict[str, Any]] = []
        for az, el, _value in found:
            e = float(evidence[np.searchsorted(localizer.azimuths, az)])   # az is a grid value
            lr = math.exp(min(q.slope * (e - q.e0_db), 700.0))
            near = [tr for tr in self._tracks
                    if tr.id not in matched and _angle(az, tr.azimuth) < q.min_interval_deg]
            if near:
                tr = min(near, key=lambda s: _angle(az, s.azimuth))
            else:
                tr = _Track(self._next, az, el, q.p_birth)
                self._next += 1
                self._tracks.append(tr)
            tr.p = _posterior(tr.p, lr)
            tr.azimuth, tr.elevation = az, el
            matched.add(tr.id)
            if tr.p >= q.report:
                out.append({"source_id": tr.id, "azimuth_deg": az, "elevation_deg": el,
                            "power": round(e, 2), "onset": not tr.reported})
                tr.reported = True
        if q.follow_db is None:
            for tr in self._tracks:
                if tr.id not in matched:
                    tr.p = _posterior(tr.p, q.miss)
        else:
            step = localizer.azimuth_step_deg
            n, w = len(evidence), int(q.follow_deg / step + 1e-9)
            # the directions taken in this block: a source within min_interval_deg of one is the
            # same source (its lobe), not one of its own, and takes the miss
            taken = [tr.azimuth for tr in self._tracks if tr.id in matched]
            for tr in sorted((tr for tr in self._tracks if tr.id not in matched), key=lambda s: (-s.p, s.id)):
                i = int(round(tr.azimuth / step))
                window = [(i + d) % n for d in range(-w, w + 1)]
                j = max(window, key=lambda k: float(evidence[k]))     # the first of equal ones
                az = float(localizer.azimuths[j])
                if any(_angle(a, b) < q.min_interval_deg for a in taken for b in (az, tr.azimuth)):
                    tr.p = _posterior(tr.p, q.miss)
                    continue
                e = float(evidence[j])
                lr = min(1.0, max(q.miss, math.exp(min(q.slope * (e - q.e0_db - q.follow_db), 700.0))))
                tr.p = _posterior(tr.p, lr)
                tr.azimuth, tr.elevation = az, float(localizer.elevations[best[j]])
                taken.append(az)
                if tr.p >= q.report:
                    out.append({"source_id": tr.id, "azimuth_deg": tr.azimuth, "elevation_deg": tr.elevation,
                                "power": round(e, 2), "onset": not tr.reported})
                    tr.reported = True
        self.ended = [tr.id for tr in self._tracks if tr.p < q.forget and tr.reported]
        self._tracks = [tr for tr in self._tracks if tr.p >= q.forget]
        for tr in self._tracks:
            if tr.p < q.report:
                tr.reported = False
        return out


def _posterior(p: float, lr: float) -> float:
    odds = p / max(1.0 - p, 1e-12) * lr
    return odds / (1.0 + odds)


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)
