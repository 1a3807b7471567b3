"""Where a head points, before the frontal-face decision: the head pose smoothed over time
per track, and the gaze target (the robot, or another person in the frame).

Three settings of :class:`~.config.PerceptionConfig`, all off in the paper preset:

* ``pose_tau_s`` (tau > 0): a first-order low-pass on each track's yaw and pitch, for frames
  at any times. With z the head pose of a frame and y the smoothed one,

      a = 1 - exp(-dt / tau)                                                     (eq. G1)
      y = y_prev + a * wrap(z - y_prev)        wrap(x) = (x + 180) % 360 - 180     (eq. G2)

  where dt is the time since the track's last head pose (``frame.elapsed``): a long gap
  weighs the old pose as it deserves (e^-dt/tau), so a face lost for a while restarts
  from its new pose, and a pose older than ``FORGET_TAUS`` tau is forgotten (the next
  one is taken as is; its weight would be below 1e-21). A pose without pitch keeps no pitch. The noise
  of a head-pose estimator (several degrees per frame) falls by about sqrt(2 tau / T) at
  frame period T, at the cost of a lag of about tau.
* ``gaze_target = "nearest"``: a head pose counts toward the robot only when the robot is
  the nearest of its possible targets in the horizontal plane: for every other person q in
  the frame, with yaw_q the yaw at which the head would point at q (the angle at the
  person's position from the line of sight to the robot, at the origin, to the direction
  of q), ``|wrap(yaw - yaw_q)| >= |yaw|``. A person who looks at someone standing near the
  robot's direction is talking to them, not to the robot. ``"limits"`` (the paper) checks
  the yaw and pitch limits only.
* ``address_hold_s`` (H > 0): a face toward the robot is held back while the head pointed at
  another person less than H ago (eq. G3): within ``cone_deg`` of them (the detector's yaw
  limit, the tolerance that makes a head "toward" the robot) and nearer them than the
  robot. A speaker in a conversation who glances at the robot mid-sentence does not
  initiate by it; one who turns from the partner to the robot does, H later. A look away
  from everyone holds nothing back.

The same :class:`GazeConditioner` runs in the online front end (``front_end``) and in the
batch evaluation path (``evaluation.batch``), so that both compute the same floats. A
frontal verdict given by a face detector (``Person.frontal``) carries no pose and is used
as is.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

from ..frame import elapsed

__all__ = ["GazeConditioner", "line_of_sight_yaw", "FORGET_TAUS", "TARGETS"]

FORGET_TAUS = 50.0                  # a smoothed pose older than this many tau is forgotten
TARGETS = ("limits", "nearest")


def _wrap(x: float) -> float:
    return (x + 180.0) % 360.0 - 180.0


def line_of_sight_yaw(me: Sequence[float], target: Sequence[float]) -> float:
    """The yaw (degrees, counter-clockwise seen from above) at which a head at ``me`` points
    at ``target``: the angle from ``me``'s line of sight to the robot (the origin) to the
    direction of ``target`` (positions in metres, robot frame)."""
    to_robot = math.atan2(-me[1], -me[0])
    to_target = math.atan2(target[1] - me[1], target[0] - me[0])
    return _wrap(math.degrees(to_target - to_robot))


class GazeConditioner:
    """Per-track smoothed head poses (eqs. G1-G2) and the nearest-target rule, frame by frame.

    Parameters
    ----------
    tau_s : float
        The smoothing time constant (s); 0 leaves poses as they come.
    nearest : bool
        Apply the nearest-target rule.
    """

    __slots__ = ("tau", "nearest", "hold", "cone", "state", "addressed")

    def __init__(self, *, tau_s: float = 0.0, nearest: bool = False, hold_s: float = 0.0,
                 cone_deg: float = 10.0) -> None:
        self.tau = float(tau_s)
        self.nearest = bool(nearest)
        self.hold = float(hold_s)
        self.cone = float(cone_deg)
        # key -> (time of the last pose, smoothed yaw, smoothed pitch or None)
        self.state: dict[Hashable, tuple[float, float, float | None]] = {}
        # key -> the last time the head pointed at another person
        self.addressed: dict[Hashable, float] = {}

    @property
    def active(self) -> bool:
        return self.tau > 0 or self.nearest or self.hold > 0

    def to_data(self) -> dict[str, list[list[Any]]]:
        """The state as JSON-ready data (keys must be strings: person ids), for snapshots."""
        return {"poses": [[k, t, y, p] for k, (t, y, p) in self.state.items()],
                "addressed": [[k, t] for k, t in self.addressed.items()]}

    def restore(self, data: Any, where: str = "gaze") -> None:
        """Put :meth:`to_data`'s output back, every value checked first (a ValueError naming
        the entry leaves the state as it was)."""
        def num(x: Any, at: str) -> float:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ValueError(f"{at}: a finite number is expected, got {x!r}"[:200])
            return float(x)

        if not isinstance(data, dict) or set(data) != {"poses", "addressed"}:
            raise ValueError(f"{where}: poses and addressed are expected")
        state: dict[Hashable, tuple[float, float, float | None]] = {}
        addressed: dict[Hashable, float] = {}
        for k, item in enumerate(data["poses"] if isinstance(data["poses"], list) else [None]):
            at = f"{where}.poses[{k}]"
            if not isinstance(item, list) or len(item) != 4 or not isinstance(item[0], str):
                raise ValueError(f"{at}: [person id, t, yaw, pitch] is expected")
            pitch = None if item[3] is None else num(item[3], at)
            state[item[0]] = (num(item[1], at), num(item[2], at), pitch)
        for k, item in enumerate(data["addressed"] if isinstance(data["addressed"], list) else [None]):
            at = f"{where}.addressed[{k}]"
            if not isinstance(item, list) or len(item) != 2 or not isinstance(item[0], str):
                raise ValueError(f"{at}: [person id, t] is expected")
            addressed[item[0]] = num(item[1], at)
        self.state, self.addressed = state, addressed

    def smooth(self, key: Hashable, t: float, yaw: float, pitch: float | None) -> tuple[float, float | None]:
        """The smoothed (yaw, pitch) of track ``key`` after its pose (yaw, pitch) at time ``t``
        (eqs. G1-G2; degrees, seconds); the pose itself when ``tau_s`` is 0."""
        tau = self.tau
        if tau <= 0:
            return yaw, pitch
        state = self.state
        prev = state.get(key)
        if prev is not None and t - prev[0] <= FORGET_TAUS * tau:
            a = 1.0 - math.exp(-elapsed(t - prev[0]) / tau)                     # eq. G1
            yaw = (prev[1] + a * ((yaw - prev[1] + 180.0) % 360.0 - 180.0) + 180.0) % 360.0 - 180.0  # G2
            if pitch is not None and prev[2] is not None:
                pitch = prev[2] + a * (pitch - prev[2])
        elif len(state) >= 64:   # forget the poses too old to count (memory only: see above)
            for k in [k for k, v in state.items() if t - v[0] > FORGET_TAUS * tau]:
                del state[k]
        state[key] = (t, yaw, pitch)
        return yaw, pitch

    def toward(self, i: int, yaw: float, positions: Sequence[Sequence[float]]) -> bool:
        """Whether the head of person ``i`` (of ``positions``, m, robot frame) at ``yaw`` (deg)
        points nearer the robot than any other person (always True without ``nearest``)."""
        if not self.nearest:
            return True
        me = positions[i]
        for j, q in enumerate(positions):
            if j != i and abs(_wrap(yaw - line_of_sight_yaw(me, q))) < abs(yaw):
                return False
        return True

    def held_back(self, key: Hashable, t: float, i: int, yaw: float,
                  positions: Sequence[Sequence[float]]) -> bool:
        """Whether a pose toward the robot is held back (eq. G3): the head of person ``i`` (key
        ``key``) pointed at another person, within ``cone_deg`` of them and nearer them than
        the robot, less than ``hold_s`` ago (now included). Updates the track's record; call
        it for every pose of the track (always False without ``hold_s``)."""
        if self.hold <= 0:
            return False
        me, cone = positions[i], self.cone
        for j, q in enumerate(positions):
            if j != i:
                off = abs(_wrap(yaw - line_of_sight_yaw(me, q)))
                if off <= cone and off < abs(yaw):
                    self.addressed[key] = t
                    return True
        last = self.addressed.get(key)
        if last is None:
            return False
        if t - last < self.hold:
            return True
        del self.addressed[key]
        return False

    def frame(self, t: float, keys: Sequence[Hashable], positions: Sequence[Sequence[float]],
              poses: Sequence[tuple[float, float | None] | None]
              ) -> list[tuple[float, float | None, bool] | None]:
        """The conditioned pose of everyone in a frame at time ``t`` (s): :meth:`smooth`, then
        :meth:`toward`, person by person.

        Parameters
        ----------
        keys : sequence of hashable, length n
            Each person's track key (the person id online, a track index in the batch path).
        positions : sequence of (3,) floats, length n
            Each person's position (m, robot frame).
        poses : sequence of (yaw_deg, pitch_deg or None) or None, length n
            Each person's head pose (None: no pose in this frame).

        Returns
        -------
        list, length n
            (yaw_deg, pitch_deg or None, toward) per person with a pose, else None.
        """
        out: list[tuple[float, float | None, bool] | None] = []
        for i, pose in enumerate(poses):
            if pose is None:
                out.append(None)
            else:
                yaw, pitch = self.smooth(keys[i], t, pose[0], pose[1])
                held = self.held_back(keys[i], t, i, yaw, positions)
                out.append((yaw, pitch, self.toward(i, yaw, positions) and not held))
        return out
