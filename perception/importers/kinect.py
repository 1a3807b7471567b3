"""Azure Kinect Body Tracking output as a frame source (``--format kinect``): the JSON that the
SDK's ``offline_processor`` writes.

Top level ``frames``, each ``timestamp_usec`` and ``bodies``; a body ``body_id`` and
``joint_positions`` (32 x [x, y, z] in millimetres, the depth camera's frame: x right, y down,
z forward, which is the optical frame of ``vision.camera``). Per body, a person with id
``k<body_id>``:

* position: the HEAD joint (26), in the robot frame through the camera's pose (``pose``, as
  ``ioi perceive --camera-pose``);
* head direction: from the face's joints rather than the joint orientations (whose axes the
  SDK documents inconsistently): forward = NOSE (27) - the midpoint of the ears (29, 31),
  then yaw and pitch relative to the line of sight from the head to ``target`` (default: the
  camera), as for the camera pipeline (``vision.head_pose.relative_angles``). A body without
  a usable nose or ears (all zeros, as the SDK writes missing joints) has no face fields.

The file is read whole (the SDK writes one JSON document), at most ``MAX_BYTES``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TraceError, read_small_text
from ..frame import Person
from .base import ImportedSource

__all__ = ["KinectBodies", "MAX_BYTES"]

MAX_BYTES = 2 << 30
HEAD, NOSE, EAR_LEFT, EAR_RIGHT = 26, 27, 29, 31


class KinectBodies(ImportedSource):
    record = "frame"

    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False, pose: Any = None,
                 target: tuple[float, float, float] | None = None) -> None:
        from ..vision.camera import CameraPose
        super().__init__(path, skip_bad_lines=skip_bad_lines, meta={"format": "kinect"})
        self.pose = pose if pose is not None else CameraPose()
        self.target = np.asarray(self.pose.position if target is None else target, dtype=float)
        self.unplaced = 0

    def notes(self) -> list[str]:
        return [f"{self.unplaced} bodies left out: their HEAD joint is missing"] if self.unplaced else []

    def _load(self) -> list[Any]:
        text = read_small_text(str(self.path), limit=MAX_BYTES, error=TraceError, what="body tracking file")
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise TraceError(f"not JSON ({str(exc)[:120] or 'nested too deeply'})",
                             source=self.name) from None
        if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
            raise TraceError("not Azure Kinect body tracking JSON (no list of frames)", source=self.name)
        self.meta.update({k: doc[k] for k in ("k4abt_sdk_version", "source_file") if k in doc})
        frames: list[Any] = doc["frames"]
        return frames

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Any]]]:
        from ..vision.head_pose import relative_angles
        last = -math.inf
        for n, frame in enumerate(self._load(), start=1):
            try:
                stamp = frame["timestamp_usec"]
                if isinstance(stamp, bool) or not isinstance(stamp, int | float):
                    raise ValueError(f"timestamp_usec is not a number ({type(stamp).__name__})")
                t = float(stamp) * 1e-6
                if not math.isfinite(t) or t < last:
                    raise ValueError(f"timestamp_usec {str(stamp)[:30]} is not after the last")
                persons = []
                for body in frame["bodies"]:
                    bid = body["body_id"]
                    if isinstance(bid, bool) or not isinstance(bid, int):
                        raise ValueError(f"body_id is not an integer ({type(bid).__name__})")
                    joints = np.asarray(body["joint_positions"], dtype=float) / 1000.0
                    if joints.shape != (32, 3):
                        raise ValueError(f"joint_positions of shape {joints.shape}: 32 x [x, y, z] expected")
                    if not np.isfinite(joints).all():
                        raise ValueError("a joint position that is not a finite number")
                    if not np.any(joints[HEAD] != 0):     # the SDK's missing joint: nowhere to put the person
                        self.unplaced += 1
                        continue
                    robot = self.pose.to_robot(joints)
                    head = robot[HEAD]
                    yaw = pitch = None
                    if all(np.any(joints[j] != 0) for j in (NOSE, EAR_LEFT, EAR_RIGHT)):
                        forward = robot[NOSE] - (robot[EAR_LEFT] + robot[EAR_RIGHT]) / 2
                        if np.linalg.norm(forward) > 1e-6:
                            y, p = relative_angles(forward, head, self.target)
                            yaw, pitch = round(y, 2), round(max(-90.0, min(90.0, p)), 2)
                    where = (round(float(head[0]), 4), round(float(head[1]), 4), round(float(head[2]), 4))
                    persons.append(Person(f"k{bid}", where, yaw_deg=yaw, pitch_deg=pitch))
            except (KeyError, TypeError, ValueError, OverflowError) as exc:
                self._bad(n, f"not a body tracking frame ({exc})")
                continue
            last = t
            self._seen(t)
            yield round(t, 6), persons, []
