"""The frontal-face decision, from head pose relative to the line of sight to the robot."""

from __future__ import annotations

from ..frame import Person

__all__ = ["is_frontal"]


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
