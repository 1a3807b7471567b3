"""Frames (an ioi-trace's persons and sounds) as the ROS4HRI and HARK messages a robot
would publish for them: the inverse of ``importers.ros4hri``, for test rigs, benchmarks and
``ioi ros1 --replay`` (a trace played to a node, or to a bag).

A person ``<id>`` becomes a tracked id, a latched ``face_id`` ``<id>`` and a ``face_<id>``
transform in the robot frame whose x axis points where the head does: yaw and pitch relative
to the line of sight to ``target`` (eq. R1); a person whose face is a flag only (``frontal``)
faces the target when frontal and looks 90 deg aside when not; a person without a face is a
``body_<id>`` transform. A sound is a ``HarkSourceVal`` (its azimuth, elevation, power and id).

    forward = (cos e cos a, cos e sin a, sin e),
    a = atan2(los_y, los_x) + yaw,  e = atan2(los_z, |los_xy|) + pitch,  los = target - head   (R1)
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["FrameMessages", "face_quaternion", "paced"]


def face_quaternion(head: Sequence[float], yaw_deg: float, pitch_deg: float,
                    target: Sequence[float]) -> tuple[float, float, float, float]:
    """Eq. R1: the orientation (x, y, z, w) of a face frame (x out of the face, z up) at
    ``head`` looking ``yaw_deg``, ``pitch_deg`` off the line of sight to ``target``."""
    los = [float(target[i]) - float(head[i]) for i in range(3)]
    a = math.atan2(los[1], los[0]) + math.radians(yaw_deg)
    e = math.atan2(los[2], math.hypot(los[0], los[1])) + math.radians(pitch_deg)
    # R = Rz(a) Ry(-e): x along forward, y level, z up (no roll)
    cy, sy, cp, sp = math.cos(a / 2), math.sin(a / 2), math.cos(-e / 2), math.sin(-e / 2)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)


@dataclass(frozen=True)
class FrameMessages:
    """One frame's messages as plain values (the runtime builds its classes from them)."""
    t: float
    ids: list[str]
    transforms: list[tuple[str, tuple[float, float, float], tuple[float, float, float, float]]]
    hark: list[dict[str, Any]]          # HarkSourceVal fields: id, power, x, y, z, azimuth, elevation

    @classmethod
    def of(cls, t: float, persons: Sequence[Any], sounds: Sequence[Any], *,
           target: Sequence[float] = (0.0, 0.0, 1.2)) -> FrameMessages:
        ids, transforms, hark = [], [], []
        for p in persons:
            pid = str(p.id)
            pos = (float(p.position[0]), float(p.position[1]), float(p.position[2]))
            ids.append(pid)
            yaw, pitch = p.yaw_deg, p.pitch_deg
            if yaw is None and p.frontal is not None:
                yaw, pitch = (0.0 if p.frontal else 90.0), 0.0
            if yaw is None:
                transforms.append((f"body_{pid}", pos, (0.0, 0.0, 0.0, 1.0)))
            else:
                transforms.append((f"face_{pid}", pos, face_quaternion(pos, yaw, pitch or 0.0, target)))
        for k, s in enumerate(sounds):
            az, el = s.azimuth_deg, s.elevation_deg
            if az is None and s.direction is not None:
                x, y, z = s.direction
                az = math.degrees(math.atan2(y, x))
                el = math.degrees(math.atan2(z, math.hypot(x, y)))
            sid = s.source_id if isinstance(s.source_id, int) else k
            a, e = math.radians(float(az or 0.0)), math.radians(float(el or 0.0))
            hark.append({"id": int(sid), "power": float(s.power if s.power is not None else 1.0),
                         "x": math.cos(e) * math.cos(a), "y": math.cos(e) * math.sin(a), "z": math.sin(e),
                         "azimuth": float(az or 0.0), "elevation": float(el or 0.0)})
        return cls(float(t), ids, transforms, hark)


def paced(frames: Iterable[tuple[Any, ...]], *, speed: float = 1.0, offset: float = 0.0,
          target: Sequence[float] = (0.0, 0.0, 1.2)) -> Iterator[FrameMessages]:
    """Each frame's messages (stamps + ``offset``) when it is due: at ``speed`` times the
    frames' own rate from the first (0: at once). The caller publishes them."""
    start_wall = start_t = None
    for frame in frames:
        t = float(frame[0])
        if speed > 0:
            if start_wall is None or start_t is None:
                start_wall, start_t = time.monotonic(), t
            delay = start_wall + (t - start_t) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        yield FrameMessages.of(t + offset, frame[1], frame[2], target=target)
