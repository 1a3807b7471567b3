"""The frontal-face decision, from head pose relative to the line of sight to the robot: the
cue extractor of ``f`` (:class:`FrontalFace`, registered in ``frontend.cues``)."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

from ..frame import Person
from .gaze import GazeConditioner

__all__ = ["FrontalFace", "is_frontal"]


class FrontalFace:
    """``f``: the detector's ``frontal`` verdict when given, otherwise ``|yaw| <= yaw_max`` and
    ``|pitch| <= pitch_max`` (a missing pitch is not checked); no face fields at all means no
    face was seen. With ``pose_tau_s``, ``gaze_target = "nearest"`` or ``address_hold_s`` set,
    the front end first conditions the head poses of each frame (``gaze.GazeConditioner``:
    smoothed per track, given to the nearest target, held back after a look at someone else);
    ``__call__`` is the decision on one pose as it stands."""
    kind: ClassVar[Literal["person"]] = "person"
    absent: ClassVar[Literal["off", "unobserved"]] = "unobserved"
    debounce: ClassVar[tuple[float, float]] = (0.0, 0.3)

    __slots__ = ("yaw_max", "pitch_max", "tau", "nearest", "hold")

    def __init__(self, config: Any = None, *, yaw_max_deg: float = 20.0, pitch_max_deg: float = 25.0,
                 pose_tau_s: float = 0.0, gaze_target: str = "limits", address_hold_s: float = 0.0,
                 **_: Any) -> None:
        """Limits from the settings (``PerceptionConfig``) when given, else from the keywords."""
        self.yaw_max = yaw_max_deg if config is None else config.yaw_max_deg
        self.pitch_max = pitch_max_deg if config is None else config.pitch_max_deg
        self.tau = pose_tau_s if config is None else config.pose_tau_s
        self.nearest = (gaze_target if config is None else config.gaze_target) == "nearest"
        self.hold = address_hold_s if config is None else config.address_hold_s

    def conditioner(self) -> GazeConditioner | None:
        """A new per-detector conditioner of head poses, or None when poses are used as they come."""
        c = GazeConditioner(tau_s=self.tau, nearest=self.nearest, hold_s=self.hold, cone_deg=self.yaw_max)
        return c if c.active else None

    @property
    def pose(self) -> tuple[float, float]:
        """(yaw, pitch) limits in degrees: the front end evaluates this cue inline with them."""
        return self.yaw_max, self.pitch_max

    def __call__(self, p: Person) -> bool:
        fr = p.frontal
        if fr is not None:
            return fr
        yaw = p.yaw_deg
        if yaw is None:
            return False
        pitch = p.pitch_deg
        ym, pm = self.yaw_max, self.pitch_max
        return -ym <= yaw <= ym and (pitch is None or -pm <= pitch <= pm)


def is_frontal(person: Person, yaw_max_deg: float = 20.0, pitch_max_deg: float = 25.0) -> bool:
    """The frontal-face decision of :class:`FrontalFace` for given limits (degrees)."""
    return FrontalFace(yaw_max_deg=yaw_max_deg, pitch_max_deg=pitch_max_deg)(person)
