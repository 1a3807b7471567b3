"""ROS bags (ROS 1 ``.bag``, ROS 2 folders with MCAP or SQLite3) with ROS4HRI topics, or HARK's,
as a frame source (``--format rosbag``), read with the ``rosbags`` library (no ROS needed).

ROS4HRI (REP 155) as a robot records it:

* ``/humans/persons/tracked`` (``hri_msgs/IdsList``): a frame at each message's stamp, its
  ids the persons (without a persons topic: ``/humans/faces/tracked``, the faces as persons);
* ``/humans/persons/<id>/face_id`` and ``.../voice_id`` (``std_msgs/String``): which face and
  voice are the person's;
* TF (``/tf``, ``/tf_static``): ``face_<id>`` (x out of the face) gives the person's position
  and head direction in ``robot_frame``; yaw and pitch are relative to the line of sight to
  ``target`` (``vision.head_pose.relative_angles``); without a face frame, ``body_<id>`` gives
  the position only; a person with neither at the frame's time (stale after ``max_age``) is
  left out and counted (``meta["unplaced"]``);
* ``/humans/voices/<id>/is_speaking`` (``std_msgs/Bool``) with the ``voice_<id>`` frame: a
  sound in the voice's direction while it speaks, ``source_id`` the voice id;
* HARK's ``hark_msgs/HarkSource`` (``hark_topic``): its sources as sounds (as ``importers.hark``),
  from the latest message within ``max_age`` of the frame.

``hri_msgs`` and ``hark_msgs`` are registered from their message definitions here (a ROS 1 bag
carries its own). The bag is read once, into memory (the transforms and the few states),
then the frames are made in time order.
"""

from __future__ import annotations

import bisect
import math
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TraceError
from ..frame import Person, Sound
from .base import ImportedSource
from .tf_buffer import TfBuffer, matrix

__all__ = ["RosbagSource", "MESSAGE_DEFINITIONS"]

MESSAGE_DEFINITIONS = {
    "hri_msgs/msg/IdsList": "std_msgs/Header header\nstring[] ids\n",
    "hark_msgs/msg/HarkSourceVal": "int32 id\nfloat32 power\nfloat32 x\nfloat32 y\nfloat32 z\n"
                                   "float32 azimuth\nfloat32 elevation\n",
    "hark_msgs/msg/HarkSource": "std_msgs/Header header\nint32 count\nint32 exist_src_num\n"
                                "hark_msgs/HarkSourceVal[] src\n",
}


def typestore(ros2: bool) -> Any:
    """A rosbags typestore with the standard messages and hri_msgs / hark_msgs."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    types: dict[str, Any] = {}
    for name, text in MESSAGE_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    if "tf2_msgs/msg/TFMessage" not in store.types:
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms\n",
                                        "tf2_msgs/msg/TFMessage"))
    store.register(types)
    return store


def _stamp(msg: Any, fallback: float) -> float:
    h = getattr(msg, "header", None)
    st = getattr(h, "stamp", None)
    if st is None:
        return fallback
    secs = getattr(st, "sec", getattr(st, "secs", 0))
    nsecs = getattr(st, "nanosec", getattr(st, "nsecs", 0))
    t = float(secs) + float(nsecs) * 1e-9
    return t if t > 0 else fallback


_READ = ("tf2_msgs/msg/TFMessage", "hri_msgs/msg/IdsList", "std_msgs/msg/String", "std_msgs/msg/Bool",
         "hark_msgs/msg/HarkSource")


def _place(p: np.ndarray) -> tuple[float, float, float]:
    return (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))


class _Timed:
    """A value that changes over time: ``at(t)`` is the latest set at or before ``t``."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.values: list[Any] = []

    def set(self, t: float, value: Any) -> None:
        i = bisect.bisect_right(self.times, t)
        self.times.insert(i, t)
        self.values.insert(i, value)

    def at(self, t: float, max_age: float | None = None) -> Any:
        i = bisect.bisect_right(self.times, t) - 1
        if i < 0 or (max_age is not None and t - self.times[i] > max_age):
            return None
        return self.values[i]


class RosbagSource(ImportedSource):
    record = "message"

    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False, robot_frame: str = "base_link",
                 target: tuple[float, float, float] = (0.0, 0.0, 1.2), max_age: float = 0.5,
                 hark_topic: str = "/HarkSource") -> None:
        super().__init__(path, skip_bad_lines=skip_bad_lines,
                         meta={"format": "rosbag", "robot_frame": robot_frame})
        self.robot_frame, self.target = robot_frame, target
        self.max_age, self.hark_topic = max_age, hark_topic

    def _read(self) -> tuple[list[tuple[float, list[str]]], Any]:
        try:
            from rosbags.highlevel import AnyReader, AnyReaderError
        except ImportError:
            raise TraceError("reading rosbags needs the rosbags package: pip install rosbags",
                             source=self.name) from None
        tf = TfBuffer(max_age=self.max_age)
        frames: list[tuple[float, list[str]]] = []
        faces_frames: list[tuple[float, list[str]]] = []
        links: dict[str, dict[str, _Timed]] = {"face_id": defaultdict(_Timed),
                                               "voice_id": defaultdict(_Timed)}
        speaking: dict[str, _Timed] = defaultdict(_Timed)
        hark = _Timed()
        ros2 = self.path.is_dir()
        try:
            reader = AnyReader([self.path], default_typestore=typestore(ros2))
            reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise TraceError(f"not a readable ROS bag ({str(exc).splitlines()[0][:160]})",
                             source=self.name) from None
        n = 0
        try:
            self.meta["topics"] = sorted({c.topic for c in reader.connections})
            for conn, bag_ns, raw in reader.messages():
                n += 1
                topic, bag_t = conn.topic, bag_ns * 1e-9
                try:
                    if conn.msgtype not in _READ:
                        continue
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                    if topic in ("/tf", "/tf_static"):
                        for tr in msg.transforms:
                            p, q = tr.transform.translation, tr.transform.rotation
                            tf.add(tr.header.frame_id, tr.child_frame_id, _stamp(tr, bag_t),
                                   matrix((p.x, p.y, p.z), (q.x, q.y, q.z, q.w)),
                                   static=topic == "/tf_static")
                    elif topic == "/humans/persons/tracked":
                        frames.append((_stamp(msg, bag_t), [str(i) for i in msg.ids]))
                    elif topic == "/humans/faces/tracked":
                        faces_frames.append((_stamp(msg, bag_t), [str(i) for i in msg.ids]))
                    elif topic.startswith("/humans/persons/") and topic.rsplit("/", 1)[-1] in links:
                        pid, kind = topic.split("/")[3], topic.rsplit("/", 1)[-1]
                        links[kind][pid].set(bag_t, str(msg.data))
                    elif topic.startswith("/humans/voices/") and topic.endswith("/is_speaking"):
                        speaking[topic.split("/")[3]].set(bag_t, bool(msg.data))
                    elif topic == self.hark_topic:
                        hark.set(_stamp(msg, bag_t),
                                 [(s.id, s.power, s.azimuth, s.elevation) for s in msg.src])
                except (AttributeError, TypeError, ValueError, KeyError, IndexError) as exc:
                    self._bad(n, f"a {conn.msgtype} on {topic} that cannot be read ({exc})")
        finally:
            reader.close()
        if not frames:
            frames = [(t, [f"f{i}" for i in ids]) for t, ids in faces_frames]
            for t, ids in faces_frames:     # a face is its own person
                for i in ids:
                    links["face_id"][f"f{i}"].set(t, i)
        frames.sort(key=lambda f: f[0])
        return frames, (tf, links, speaking, hark)

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Sound]]]:
        from ..vision.head_pose import relative_angles
        frames, (tf, links, speaking, hark) = self._read()
        target = np.asarray(self.target, dtype=float)
        unplaced = 0
        seen_voices: set[str] = set()
        seen_hark: set[Any] = set()
        last = -math.inf
        for t, ids in frames:
            if t < last:
                continue
            last = t
            persons = []
            for pid in ids:
                fid = links["face_id"][pid].at(t) if pid in links["face_id"] else None
                face = tf.lookup(self.robot_frame, f"face_{fid}", t) if fid else None
                if face is not None:
                    head = face[:3, 3]
                    yaw, pitch = relative_angles(face[:3, 0], head, target)
                    persons.append(Person(pid, _place(head), yaw_deg=round(yaw, 2),
                                          pitch_deg=round(max(-90.0, min(90.0, pitch)), 2)))
                    continue
                body = tf.lookup(self.robot_frame, f"body_{pid}", t)
                if body is None:
                    unplaced += 1
                    continue
                b = body[:3, 3]
                persons.append(Person(pid, _place(b)))
            sounds = []
            for pid in ids:
                vid = links["voice_id"][pid].at(t) if pid in links["voice_id"] else None
                if vid is None or not (speaking.get(vid) and speaking[vid].at(t)):
                    continue
                voice = tf.lookup(self.robot_frame, f"voice_{vid}", t)
                if voice is None or not np.linalg.norm(voice[:3, 3]) > 0:
                    continue
                d = voice[:3, 3] / np.linalg.norm(voice[:3, 3])
                sounds.append(Sound(direction=(float(d[0]), float(d[1]), float(d[2])), source_id=str(vid),
                                    onset=vid not in seen_voices))
                seen_voices.add(vid)
            for sid, power, az, el in hark.at(t, self.max_age) or []:
                sounds.append(Sound(azimuth_deg=float(az), elevation_deg=float(el), power=float(power),
                                    source_id=int(sid), onset=sid not in seen_hark))
                seen_hark.add(sid)
            self._seen(t)
            yield round(t, 6), persons, sounds
        self.meta["unplaced"] = unplaced
