"""From per-frame detections to the cues s, f, h: speaker localization (eq. 1), the
frontal-face decision, and debouncing. Pure functions and one small filter class; no I/O.

Defaults, and why (all are fields of :class:`PerceptionConfig`):

* ``delta_l_deg``: unset by default, so the detector takes the spec's ``delta_l`` (15 deg
  in the shipped specs, the paper's typical value for eq. (1)); 15 when the spec has none.
* ``metric = "dot"``: eq. (1) exactly as written, argmax of the unnormalised dot product
  <X_i, S>. It favours people further away (the product grows with distance), so a far
  person slightly off the sound's bearing can win over a near person right on it;
  ``"cosine"`` takes the argmax of the cosine instead (the smallest angle).
* ``yaw_max_deg = 20``, ``pitch_max_deg = 25``: a face counts as frontal when the head is
  turned at most this far from the line of sight to the robot. People looking at a
  target turn the head only part of the way (the eyes do the rest), head-pose estimators
  such as MediaPipe face mesh with solvePnP are off by several degrees, and the robot is
  an extended target, so an exact 0 would miss most real gazes; 20 deg keeps faces
  turned toward a person beside the robot (typically 30 deg or more away) out. Pitch is
  looser because its estimate carries a model-dependent bias and seated or standing
  people look up or down at the robot. A detector's own ``frontal`` verdict, when given,
  is used as is.
* debouncing (seconds; a cue switches on after its raw detection has held ``*_on`` and off
  after it has been absent ``*_off``): ``h_off = 0.5`` bridges track dropouts of up to half a
  second (trackers lose a person for a few frames in occlusions); ``f_off = 0.3`` bridges a
  missed face or a blink without resetting the gaze timers; ``s_on = 0.15`` drops a
  one-frame spurious sound detection at 10 Hz, and ``s_off = 0.5`` bridges the pauses
  between words. ``h_on = f_on = 0``: seeing a person or a face is acted on at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

from .trace import Person, Sound

__all__ = ["PerceptionConfig", "Debounce", "debounce", "sound_vector", "localize", "is_frontal",
           "Association"]


@dataclass(frozen=True)
class PerceptionConfig:
    delta_l_deg: float | None = None  # None: the spec's delta_l (else 15)
    metric: str = "dot"            # "dot" (eq. 1 as written) or "cosine"
    yaw_max_deg: float = 20.0
    pitch_max_deg: float = 25.0
    h_on: float = 0.0
    h_off: float = 0.5
    f_on: float = 0.0
    f_off: float = 0.3
    s_on: float = 0.15
    s_off: float = 0.5

    def __post_init__(self) -> None:
        if self.metric not in ("dot", "cosine"):
            raise ValueError(f"metric must be 'dot' or 'cosine', got {self.metric!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "metric" or (f.name == "delta_l_deg" and v is None):
                continue
            if not isinstance(v, int | float) or not v >= 0 or math.isinf(v):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {v!r}")

    def with_values(self, values: Mapping[str, str | float]) -> PerceptionConfig:
        """A copy with fields set from ``name=value`` pairs (as given on a command line)."""
        known = {f.name: f for f in fields(self)}
        changes: dict[str, Any] = {}
        for k, v in values.items():
            if k not in known:
                raise ValueError(f"unknown perception setting {k!r}; known: {', '.join(known)}")
            if k == "metric":
                changes[k] = str(v)
            else:
                try:
                    changes[k] = float(v)
                except (TypeError, ValueError):
                    raise ValueError(f"{k}={v!r} is not a number") from None
        return replace(self, **changes)


def debounce(out: bool, since: float | None, raw: bool, t: float, on: float, off: float
             ) -> tuple[bool, float | None]:
    """One step of the hysteresis filter: (output, time the raw value began to differ from it).

    The output follows ``raw`` once ``raw`` has differed from it for ``on`` seconds (to switch
    on) or ``off`` seconds (to switch off)."""
    if raw is out:
        return out, None
    if since is None:
        since = t
    if t - since >= (on if raw else off):
        return raw, None
    return out, since


class Debounce:
    """The hysteresis filter of :func:`debounce` as an object."""

    __slots__ = ("on", "off", "out", "since")

    def __init__(self, on: float, off: float, *, initial: bool = False) -> None:
        self.on, self.off = on, off
        self.out = initial
        self.since: float | None = None

    def update(self, t: float, raw: bool) -> bool:
        self.out, self.since = debounce(self.out, self.since, raw, t, self.on, self.off)
        return self.out


def sound_vector(sound: Sound) -> tuple[float, float, float, bool]:
    """(x, y, z, planar) unit direction of a sound; planar when it has no elevation (a horizontal
    bearing only: localization then compares bearings in the horizontal plane)."""
    az = sound.azimuth_deg
    if az is not None:
        el = sound.elevation_deg
        a = math.radians(az)
        if el is None:
            return math.cos(a), math.sin(a), 0.0, True
        e = math.radians(el)
        return math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e), False
    assert sound.direction is not None
    x, y, z = sound.direction
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n, False


class Association(NamedTuple):
    """Where one sound went: ``person`` (None: rejected), the angle to the best candidate."""
    person: str | None
    candidate: str | None   # the argmax of eq. (1), even when rejected
    angle_deg: float        # angle between the candidate and the sound (nan: nobody to pick)


def localize(positions: Sequence[tuple[str, float, float, float]], sound: Sound,
             delta_l_deg: float = 15.0, metric: str = "dot") -> Association:
    """Eq. (1): X_hat = argmax_i <X_i, S>, rejected when angle(X_hat, S) > delta_l.

    ``positions`` are (id, x, y, z) in the robot frame. Each sound goes to at most one person.
    """
    sx, sy, sz, planar = sound_vector(sound)
    best: str | None = None
    best_score = -math.inf
    best_cos = 0.0
    for pid, x, y, z in positions:
        if planar:
            z = 0.0
        norm = math.sqrt(x * x + y * y + z * z)
        if norm == 0.0:
            continue  # a person at the robot's own position has no direction
        dot = x * sx + y * sy + z * sz                  # <X_i, S>, |S| = 1
        score = dot if metric == "dot" else dot / norm  # eq. (1), or its cosine variant
        if score > best_score:
            best, best_score, best_cos = pid, score, dot / norm
    if best is None:
        return Association(None, None, math.nan)
    angle = math.degrees(math.acos(max(-1.0, min(1.0, best_cos))))
    return Association(best if angle <= delta_l_deg else None, best, angle)


def is_frontal(person: Person, yaw_max_deg: float = 20.0, pitch_max_deg: float = 25.0) -> bool:
    """The frontal-face decision: the detector's ``frontal`` verdict when given, otherwise
    ``|yaw| <= yaw_max`` and ``|pitch| <= pitch_max`` (a missing pitch is not checked); no
    face fields at all means no face was seen."""
    fr = person.frontal
    if fr is not None:
        return fr
    yaw = person.yaw_deg
    if yaw is None:
        return False
    pitch = person.pitch_deg
    return abs(yaw) <= yaw_max_deg and (pitch is None or abs(pitch) <= pitch_max_deg)
