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
  left out and counted (``notes()``, which ``ioi import`` prints);
* ``/humans/voices/<id>/is_speaking`` (``std_msgs/Bool``) with the ``voice_<id>`` frame: a
  sound in the voice's direction while it speaks, ``source_id`` the voice id;
* HARK's ``hark_msgs/HarkSource`` (``hark_topic``): its sources as sounds (as ``importers.hark``),
  from the latest message within ``max_age`` of the frame.

``hri_msgs`` and ``hark_msgs`` are registered from their message definitions here (a ROS 1 bag
carries its own). The bag is read once, into memory (the transforms and the few states),
then the frames are made in time order.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import TraceError
from ..frame import Person, Sound
from .base import ImportedSource
from .ros4hri import Ros4hri, hark_sources_of, stamp_of, transforms_of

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


def _expected(topic: str, hark_topic: str) -> str | None:
    """The message type read on ``topic`` (None: a topic this importer does not read)."""
    if topic in ("/tf", "/tf_static"):
        return "tf2_msgs/msg/TFMessage"
    if topic in ("/humans/persons/tracked", "/humans/faces/tracked"):
        return "hri_msgs/msg/IdsList"
    if topic.startswith("/humans/persons/") and topic.rsplit("/", 1)[-1] in ("face_id", "voice_id") \
            and topic.count("/") == 4:
        return "std_msgs/msg/String"
    if topic.startswith("/humans/voices/") and topic.endswith("/is_speaking") and topic.count("/") == 4:
        return "std_msgs/msg/Bool"
    if topic == hark_topic:
        return "hark_msgs/msg/HarkSource"
    return None


def _why(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:160]


class RosbagSource(ImportedSource):
    record = "message"

    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False, robot_frame: str = "base_link",
                 target: tuple[float, float, float] = (0.0, 0.0, 1.2), max_age: float = 0.5,
                 hark_topic: str = "/HarkSource", hark_elevation: bool = True) -> None:
        super().__init__(path, skip_bad_lines=skip_bad_lines,
                         meta={"format": "rosbag", "robot_frame": robot_frame})
        self.robot_frame, self.target = robot_frame, target
        self.max_age, self.hark_topic, self.hark_elevation = max_age, hark_topic, hark_elevation
        self.topics: list[str] = []
        self.ignored: dict[str, int] = defaultdict(int)
        self.unplaced = self.reordered = self.hark_unplaced = 0

    def _read(self) -> tuple[list[tuple[float, float, list[str]]], Ros4hri]:
        try:
            from rosbags.highlevel import AnyReader
        except ImportError:
            raise TraceError("reading rosbags needs the rosbags package: pip install rosbags",
                             source=self.name) from None
        if not self.path.exists():
            raise TraceError("no such file or folder", source=self.name)
        state = Ros4hri(robot_frame=self.robot_frame, target=self.target, max_age=self.max_age,
                        max_persons=10**9, hark_elevation=self.hark_elevation)
        frames: list[tuple[float, float, list[str]]] = []
        faces_frames: list[tuple[float, float, list[str]]] = []
        ros2 = self.path.is_dir()
        try:
            reader = AnyReader([self.path], default_typestore=typestore(ros2))
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises many classes for a bad bag
            raise TraceError(f"not a readable ROS bag ({_why(exc)})", source=self.name) from None
        n = 0
        try:
            self.topics = sorted({c.topic for c in reader.connections})
            for conn, bag_ns, raw in reader.messages():
                n += 1
                topic, bag_t = conn.topic, bag_ns * 1e-9
                want = _expected(topic, self.hark_topic)
                if want is None:
                    continue
                if conn.msgtype != want:
                    self.ignored[f"{topic} ({conn.msgtype}, not {want})"] += 1
                    continue
                try:
                    msg: Any = reader.deserialize(raw, conn.msgtype)
                    if topic in ("/tf", "/tf_static"):
                        for parent, child, t, m in transforms_of(msg, bag_t):
                            state.transform(parent, child, t, m, static=topic == "/tf_static")
                    elif topic == "/humans/persons/tracked":
                        frames.append((stamp_of(msg, bag_t), bag_t, [str(i) for i in msg.ids]))
                    elif topic == "/humans/faces/tracked":
                        faces_frames.append((stamp_of(msg, bag_t), bag_t, [str(i) for i in msg.ids]))
                    elif topic.startswith("/humans/persons/"):
                        state.link(topic.split("/")[3], topic.rsplit("/", 1)[-1], bag_t, str(msg.data))
                    elif topic.startswith("/humans/voices/"):
                        state.speaks(topic.split("/")[3], bag_t, bool(msg.data))
                    else:   # HARK
                        state.hark_message(stamp_of(msg, bag_t), str(msg.header.frame_id),
                                           hark_sources_of(msg))
                except (AttributeError, TypeError, ValueError, KeyError, IndexError, OverflowError) as exc:
                    self._bad(n, f"a {conn.msgtype} on {topic} that cannot be read ({_why(exc)})")
        except TraceError:
            raise
        except Exception as exc:  # noqa: BLE001 - a damaged bag, whatever the library raises
            raise TraceError(f"message {n + 1}: the bag is damaged ({_why(exc)})", source=self.name) from None
        finally:
            reader.close()
        if not frames:
            frames = [(t, tb, [f"f{i}" for i in ids]) for t, tb, ids in faces_frames]
            for _t, tb, ids in faces_frames:     # a face is its own person
                for i in ids:
                    state.link(f"f{i}", "face_id", tb, i)
        if not frames:     # a HARK-only bag: a frame at each of its messages, sounds only
            frames = [(t, t, []) for t in state.hark.times]
        order = sorted(range(len(frames)), key=lambda k: frames[k][0])
        self.reordered = sum(1 for a, b in zip(order, order[1:]) if b < a)
        return [frames[k] for k in order], state

    def notes(self) -> list[str]:
        out = []
        if self.unplaced:
            out.append(f"{self.unplaced} person-frames left out: no face_<id> or body_<id> transform at "
                       "their time")
        for what, count in sorted(self.ignored.items()):
            out.append(f"{count} messages on {what} ignored")
        if self.reordered:
            out.append(f"{self.reordered} tracked-persons messages out of stamp order (put in order)")
        if self.hark_unplaced:
            out.append(f"{self.hark_unplaced} HARK messages whose frame TF does not place: their directions "
                       "taken as the robot frame's")
        return out

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Sound]]]:
        frames, state = self._read()
        self.meta["topics"] = self.topics
        for t, tb, ids in frames:
            persons, sounds = state.frame(t, tb, ids)
            self.unplaced, self.hark_unplaced = state.unplaced, state.hark_unplaced
            self._seen(t)
            yield round(t, 6), persons, sounds
