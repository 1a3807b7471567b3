"""The perception settings (``--set NAME=VALUE``): eq. (1), the frontal-face decision and the
debounce times, with their defaults and the reasons for them.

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
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from ..errors import SettingError

__all__ = ["PerceptionConfig"]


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
            raise SettingError(f"must be 'dot' or 'cosine', got {self.metric!r}", field="metric")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "metric" or (f.name == "delta_l_deg" and v is None):
                continue
            if not isinstance(v, int | float) or not v >= 0 or math.isinf(v):
                raise SettingError(f"must be a finite number >= 0, got {v!r}", field=f.name)
            if f.name.endswith("_deg") and v > 180:
                raise SettingError(f"an angle of at most 180 deg, got {v!r}", field=f.name)

    @classmethod
    def paper(cls) -> PerceptionConfig:
        """The settings of the Table 1 reproduction (``--preset paper``): eq. (1) as written
        (the raw dot product, the spec's delta_l), faces frontal within 20 deg of yaw and 25
        of pitch, and the debounce times this project has always used with them."""
        return cls(delta_l_deg=None, metric="dot", yaw_max_deg=20.0, pitch_max_deg=25.0, h_on=0.0,
                   h_off=0.5, f_on=0.0, f_off=0.3, s_on=0.15, s_off=0.5)

    def with_values(self, values: Mapping[str, str | float]) -> PerceptionConfig:
        """A copy with fields set from ``name=value`` pairs (as given on a command line)."""
        known = {f.name: f for f in fields(self)}
        changes: dict[str, Any] = {}
        for k, v in values.items():
            if k not in known:
                raise SettingError(f"unknown perception setting; known: {', '.join(known)}", field=k)
            if k == "metric":
                changes[k] = str(v)
            else:
                try:
                    changes[k] = float(v)
                except (TypeError, ValueError):
                    raise SettingError(f"{v!r} is not a number", field=k) from None
        return replace(self, **changes)
