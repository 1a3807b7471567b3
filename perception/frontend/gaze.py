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
  one is taken as is; its weight would be below 1e-21). A pose without pitch keeps no
  pitch; a pose out of range (not finite) is neither smoothed nor kept. The noise of a
  head-pose estimator (several degrees per frame) falls by about sqrt(2 tau / T) at frame
  period T, at the cost of a lag of about tau.
* ``gaze_target = "nearest"``: a head pose counts toward the robot only when the robot is
  the nearest of its possible targets in the horizontal plane: for every other person q in
  the frame, with yaw_q the yaw at which the head would point at q (the angle at the
  person's position from the line of sight to the robot, at the origin, to the direction
  of q), ``|wrap(yaw - yaw_q)| >= |yaw|``. A person who looks at someone standing near the
  robot's direction is talking to them, not to the robot. ``"limits"`` (the paper) checks
  the yaw and pitch limits only. The robot is the frame's origin, where the frame
  contract's yaw points (a head pose measured toward another ``--target`` errs by the angle
  between the two lines of sight); a person within ``MIN_TARGET_M`` of the robot has no
  line of sight to it here, and a person within ``MIN_TARGET_M`` of another (a duplicate
  track) is no target for them.
* ``address_hold_s`` (H > 0): a face toward the robot is held back while, in an earlier
  frame less than H ago, the head pointed at another person (eq. G3): within ``cone_deg``
  of them (the detector's yaw limit, the tolerance that makes a head "toward" the robot)
  and nearer them than the robot. A speaker in a conversation who glances at the robot mid-sentence does not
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

__all__ = ["GazeConditioner", "line_of_sight_yaw", "FORGET_TAUS", "MIN_TARGET_M"]

FORGET_TAUS = 50.0                  # a smoothed pose older than this many tau is forgotten
MIN_TARGET_M = 0.3                  # a person this close (horizontally) is no gaze target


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
    """Per-track smoothed head poses (eqs. G1-G2), the nearest-target rule and the hold after
    a look at another person (eq. G3), frame by frame.

    Parameters
    ----------
    tau_s : float
        The smoothing time constant (s); 0 leaves poses as they come.
    nearest : bool
        Apply the nearest-target rule.
    hold_s : float
        How long (s) a face toward the robot is held back after the head pointed at another
        person; 0: never.
    cone_deg : float
        How close (deg) to another person's direction the head must point to be at them (the
        detector's yaw limit).
    """

    __slots__ = ("tau", "nearest", "hold", "cone", "state", "addressed", "_dt", "_a")

    def __init__(self, *, tau_s: float = 0.0, nearest: bool = False, hold_s: float = 0.0,
                 cone_deg: float = 10.0) -> None:
        self.tau = float(tau_s)
        self.nearest = bool(nearest)
        self.hold = float(hold_s)
        self.cone = float(cone_deg)
        # key -> (time of the last pose, smoothed yaw, smoothed pitch or None)
        self.state: dict[Hashable, tuple[float, float, float | None]] = {}
        # key -> the last time the head pointed at another person (kept while it holds back)
        self.addressed: dict[Hashable, float] = {}
        self._dt, self._a = math.nan, 0.0     # the last elapsed time and its eq. G1 weight

    @property
    def active(self) -> bool:
        return self.tau > 0 or self.nearest or self.hold > 0

    @property
    def uses_targets(self) -> bool:
        """Whether the rules need the other people's directions (``targets``)."""
        return self.nearest or self.hold > 0

    def to_data(self) -> dict[str, list[list[Any]]]:
        """The state as JSON-ready data (keys must be strings: person ids), for snapshots."""
        return {"poses": [[k, t, y, p] for k, (t, y, p) in self.state.items()],
                "addressed": [[k, t] for k, t in self.addressed.items()]}

    def restore(self, data: Any, *, now: float, where: str = "gaze") -> None:
        """Put :meth:`to_data`'s output back, every value checked first (a ValueError naming
        the entry leaves the state as it was); ``now`` is the restored front end's time, which
        no time in the state may be after."""
        def num(x: Any, at: str, lo: float, hi: float) -> float:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise ValueError(f"{at}: a number is expected, got {x!r}"[:200])
            try:
                v = float(x)
            except OverflowError:
                v = math.inf
            if not lo <= v <= hi:
                raise ValueError(f"{at}: a number in [{lo:g}, {hi:g}] is expected, got {x!r}"[:200])
            return v

        if not isinstance(data, dict) or set(data) != {"poses", "addressed"} or \
                not isinstance(data["poses"], list) or not isinstance(data["addressed"], list):
            raise ValueError(f"{where}: lists of poses and addressed are expected")
        def entries(name: str, shape: str) -> list[tuple[str, str, list[Any]]]:
            """(person id, where, the rest) of each entry of ``data[name]``, each id once."""
            out, seen = [], set()
            for k, item in enumerate(data[name]):
                at = f"{where}.{name}[{k}]"
                if not isinstance(item, list) or len(item) != shape.count(",") + 1 or \
                        not isinstance(item[0], str):
                    raise ValueError(f"{at}: [{shape}] is expected")
                if item[0] in seen:
                    raise ValueError(f"{at}: person {item[0]!r} is given twice")
                seen.add(item[0])
                out.append((item[0], at, item[1:]))
            return out

        state: dict[Hashable, tuple[float, float, float | None]] = {}
        for pid, at, (t, yaw, pitch) in entries("poses", "person id, t, yaw, pitch"):
            state[pid] = (num(t, at, -1.7e308, now), num(yaw, at, -180.0, 180.0),
                          None if pitch is None else num(pitch, at, -90.0, 90.0))
        addressed: dict[Hashable, float] = {pid: num(rest[0], at, -1.7e308, now)
                                            for pid, at, rest in entries("addressed", "person id, t")}
        self.state, self.addressed = state, addressed

    def smooth(self, key: Hashable, t: float, yaw: float, pitch: float | None) -> tuple[float, float | None]:
        """The smoothed (yaw, pitch) of track ``key`` after its pose (yaw, pitch) at time ``t``
        (eqs. G1-G2; degrees, seconds); the pose itself when ``tau_s`` is 0. A pose out of
        range (not finite, |yaw| > 180, |pitch| > 90) is returned as it is and not kept: it
        would stay in the average for good."""
        tau = self.tau
        if tau <= 0 or not -180.0 <= yaw <= 180.0 or not (pitch is None or -90.0 <= pitch <= 90.0):
            return yaw, pitch
        state = self.state
        prev = state.get(key)
        if prev is not None and t - prev[0] <= FORGET_TAUS * tau:
            dt = elapsed(t - prev[0])
            if dt == self._dt:              # frames at a steady rate: one exp()
                a = self._a
            else:
                a = self._a = 1.0 - math.exp(-dt / tau)                         # eq. G1
                self._dt = dt
            yaw = (prev[1] + a * ((yaw - prev[1] + 180.0) % 360.0 - 180.0) + 180.0) % 360.0 - 180.0  # G2
            if pitch is not None and prev[2] is not None:
                pitch = prev[2] + a * (pitch - prev[2])
        elif len(state) >= 64:   # forget the poses too old to count (memory only: see above)
            for k in [k for k, v in state.items() if t - v[0] > FORGET_TAUS * tau]:
                del state[k]
        state[key] = (t, yaw, pitch)
        return yaw, pitch

    def targets(self, i: int, positions: Sequence[Sequence[float]]) -> list[float]:
        """The yaws (deg) at which the head of person ``i`` would point at each other person of
        ``positions`` (m, robot frame); none when ``i`` stands within ``MIN_TARGET_M`` of the
        robot (their line of sight to it is undefined), and none for a person within
        ``MIN_TARGET_M`` of ``i`` (a duplicate track, or the same place: no direction)."""
        me = positions[i]
        mx, my = me[0], me[1]
        if mx * mx + my * my < MIN_TARGET_M * MIN_TARGET_M:
            return []
        to_robot = math.atan2(-my, -mx)
        out = []
        for j, q in enumerate(positions):
            if j != i:
                dx, dy = q[0] - mx, q[1] - my
                if dx * dx + dy * dy >= MIN_TARGET_M * MIN_TARGET_M:
                    out.append(_wrap(math.degrees(math.atan2(dy, dx) - to_robot)))
        return out

    def toward(self, yaw: float, targets: Sequence[float]) -> bool:
        """Whether a head at ``yaw`` (deg) points nearer the robot than any of ``targets``
        (always True without ``nearest``)."""
        if self.nearest:
            for yq in targets:
                if abs(_wrap(yaw - yq)) < abs(yaw):
                    return False
        return True

    def held_back(self, key: Hashable, t: float, yaw: float, targets: Sequence[float]) -> bool:
        """Whether a face of track ``key`` toward the robot at time ``t`` is held back (eq. G3):
        in an earlier frame less than ``hold_s`` ago, its head pointed at another person (within
        ``cone_deg`` of their direction and nearer them than the robot). Then records whether
        it does now; call it for every pose of the track (always False without ``hold_s``)."""
        hold = self.hold
        if hold <= 0:
            return False
        addressed = self.addressed
        last = addressed.get(key)
        held = last is not None and t - last < hold
        cone = self.cone
        for yq in targets:
            off = abs(_wrap(yaw - yq))
            if off <= cone and off < abs(yaw):
                if last is None and len(addressed) >= 64:   # forget what holds nothing back
                    for k in [k for k, v in addressed.items() if t - v >= hold]:
                        del addressed[k]
                addressed[key] = t
                return held
        if last is not None and not held:
            del addressed[key]
        return held

    def frame(self, t: float, keys: Sequence[Hashable], positions: Sequence[Sequence[float]],
              poses: Sequence[tuple[float, float | None] | None]
              ) -> list[tuple[float, float | None, bool] | None]:
        """The conditioned pose of everyone in a frame at time ``t`` (s), person by person:
        :meth:`smooth`, then :meth:`held_back` and :meth:`toward` against :meth:`targets`.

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
            (yaw_deg, pitch_deg or None, toward) per person with a pose, else None;
            ``toward`` is False when the pose goes to another person or is held back.
        """
        out: list[tuple[float, float | None, bool] | None] = []
        rules = self.uses_targets
        for i, pose in enumerate(poses):
            if pose is None:
                out.append(None)
                continue
            yaw, pitch = self.smooth(keys[i], t, pose[0], pose[1])
            if rules:
                targets = self.targets(i, positions)
                held = self.held_back(keys[i], t, yaw, targets)
                out.append((yaw, pitch, self.toward(yaw, targets) and not held))
            else:
                out.append((yaw, pitch, True))
        return out
