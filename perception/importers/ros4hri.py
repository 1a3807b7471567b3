"""ROS4HRI (REP 155) and HARK inputs to frames, one message at a time: what a bag importer
and a live ROS node share.

The inputs are the messages' contents (the middleware's objects are read by attribute, so
rospy's, rosbags' and a ROS 2 binding's all fit): transforms, the tracked ids, the persons'
face and voice links, the voices' speaking flags and HARK's localized sources. A frame is
made at the stamp of a tracked-persons message:

* a person's position and head direction come from the ``face_<face id>`` transform in
  ``robot_frame`` (x out of the face): yaw and pitch relative to the line of sight from the
  head to ``target`` (``vision.head_pose.relative_angles``); without one, or when a
  ``body_<id>`` transform is newer (the face was lost, the body is still tracked),
  ``body_<id>`` gives the position only; with neither (stale after ``max_age``) the person is left out and
  counted (``unplaced``);
* a voice that speaks gives a sound in the direction of its ``voice_<id>`` frame (an onset
  when it starts); HARK's sources give sounds as the ``hark`` importer does, from the latest
  message within ``max_age``, turned into the robot frame by the TF of its header's frame
  (``hark_elevation`` False: bearings only, for an array that localizes in azimuth alone,
  whose elevation 0 would otherwise be taken as level with the array).

Each kind of input is stamped as the caller says: the transforms and HARK by their header,
the links and speaking flags (``std_msgs`` without a header) by their receive time, and the
frame has both (``t`` its stamp, ``tb`` its receive time). Memory stays flat over a long run:
:meth:`Ros4hri.forget` drops what is older than any lookup can still use, and the links of at
most ``max_persons`` persons are kept (the least recently tracked go first).
"""

from __future__ import annotations

import bisect
import math
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from ..frame import Person, Sound
from .tf_buffer import TfBuffer, matrix

__all__ = ["Ros4hri", "stamp_of", "transforms_of", "transform_of", "hark_sources_of", "hark_source_of"]

LINK_TOLERANCE_S = 0.05   # a face or voice id received just after its frame still belongs to it
LINK_WAIT_S = 0.5         # a live node waits this long (stamps) for a new person's face link


def stamp_of(msg: Any, fallback: float) -> float:
    """The seconds of a message's ``header.stamp`` (ROS 1 ``secs/nsecs`` or ROS 2
    ``sec/nanosec``); ``fallback`` when it has none or it is zero (never set)."""
    h = getattr(msg, "header", None)
    st = getattr(h, "stamp", None)
    if st is None:
        return fallback
    secs = getattr(st, "sec", getattr(st, "secs", 0))
    nsecs = getattr(st, "nanosec", getattr(st, "nsecs", 0))
    t = float(secs) + float(nsecs) * 1e-9
    return t if t > 0 else fallback


def transform_of(tr: Any, fallback: float) -> tuple[str, str, float, np.ndarray]:
    """One ``geometry_msgs/TransformStamped``: (parent, child, stamp, 4 x 4 matrix); a
    ValueError for a zero quaternion or a value that is not finite."""
    p, q = tr.transform.translation, tr.transform.rotation
    return (str(tr.header.frame_id), str(tr.child_frame_id), stamp_of(tr, fallback),
            matrix((p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))


def transforms_of(msg: Any, fallback: float) -> Iterator[tuple[str, str, float, np.ndarray]]:
    """A ``tf2_msgs/TFMessage``'s transforms (the first bad one raises)."""
    for tr in msg.transforms:
        yield transform_of(tr, fallback)


def hark_source_of(v: Any) -> tuple[int, float, float, float, float, float, float]:
    """One ``hark_msgs/HarkSourceVal``: (id, power, x, y, z, azimuth, elevation)."""
    vals = (v.power, v.x, v.y, v.z, v.azimuth, v.elevation)
    if not all(math.isfinite(float(x)) for x in vals):
        raise ValueError("a source value that is not a finite number")
    power, x, y, z, az, el = (float(x) for x in vals)
    return int(v.id), power, x, y, z, az, el


def hark_sources_of(msg: Any) -> list[tuple[int, float, float, float, float, float, float]]:
    """A ``hark_msgs/HarkSource``'s sources (the first bad one raises)."""
    return [hark_source_of(v) for v in msg.src]


class _Timed:
    """A value that changes over time: ``at(t)`` is the latest set at or before ``t``."""
    __slots__ = ("times", "values")

    def __init__(self) -> None:
        self.times: list[float] = []
        self.values: list[Any] = []

    def set(self, t: float, value: Any) -> None:
        i = bisect.bisect_right(self.times, t)
        if i > 0 and self.values[i - 1] == value and i == len(self.times):
            return                      # the same value again (a latched topic, a flag at rate)
        self.times.insert(i, t)
        self.values.insert(i, value)

    def at(self, t: float, max_age: float | None = None) -> Any:
        i = bisect.bisect_right(self.times, t) - 1
        if i < 0 or (max_age is not None and t - self.times[i] > max_age):
            return None
        return self.values[i]

    def forget(self, before: float) -> None:
        """Drop what no lookup at or after ``before`` can see (the value then is kept)."""
        i = bisect.bisect_right(self.times, before) - 1
        if i > 0:
            del self.times[:i], self.values[:i]


def _place(p: np.ndarray) -> tuple[float, float, float]:
    return (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))


class Ros4hri:
    """The state of the ROS4HRI inputs, and frames made from it (see the module's text)."""

    def __init__(self, *, robot_frame: str = "base_link",
                 target: tuple[float, float, float] = (0.0, 0.0, 1.2), max_age: float = 0.5,
                 max_persons: int = 1000, hark_elevation: bool = True) -> None:
        self.robot_frame = robot_frame.lstrip("/")
        self.target = np.asarray(target, dtype=float)
        self.max_age, self.max_persons, self.hark_elevation = max_age, max_persons, hark_elevation
        self.tf = TfBuffer(max_age=max_age)
        self.links: dict[str, OrderedDict[str, _Timed]] = {"face_id": OrderedDict(),
                                                          "voice_id": OrderedDict()}
        self.speaking: OrderedDict[str, _Timed] = OrderedDict()
        self.hark = _Timed()
        self.hark_newest = -math.inf          # the newest HARK stamp received (kept apart: the same
                                              # message again is not stored)
        self._talking: set[str] = set()
        self._seen_hark: set[int] = set()
        self.unplaced = self.hark_unplaced = self.voice_unplaced = 0

    # ------------------------------------------------------------------ inputs

    def transform(self, parent: str, child: str, t: float, m: np.ndarray, *, static: bool = False) -> None:
        self.tf.add(parent, child, t, m, static=static)

    def link(self, person: str, kind: str, t: float, value: str) -> None:
        """``/humans/persons/<person>/<kind>`` (``face_id`` or ``voice_id``) received at ``t``."""
        table = self.links[kind]
        entry = table.get(person)
        if entry is None:
            entry = table[person] = _Timed()
            while len(table) > self.max_persons:
                table.popitem(last=False)
        table.move_to_end(person)
        entry.set(t, value)

    def speaks(self, voice: str, t: float, on: bool) -> None:
        """``/humans/voices/<voice>/is_speaking`` received at ``t``."""
        entry = self.speaking.get(voice)
        if entry is None:
            entry = self.speaking[voice] = _Timed()
            while len(self.speaking) > self.max_persons:
                self.speaking.popitem(last=False)
        self.speaking.move_to_end(voice)
        entry.set(t, bool(on))

    def hark_message(self, t: float, frame: str, sources: list[Any]) -> None:
        self.hark.set(t, (frame, sources))
        self.hark_newest = max(self.hark_newest, t)

    # ------------------------------------------------------------------ frames

    def frame(self, t: float, tb: float, ids: Iterable[str]) -> tuple[list[Person], list[Sound]]:
        """The persons ``ids`` (tracked at stamp ``t``, received at ``tb``) and the sounds then."""
        from ..vision.head_pose import relative_angles
        ids = list(ids)
        persons = []
        for pid in ids:
            table = self.links["face_id"]
            fid = table[pid].at(tb + LINK_TOLERANCE_S) if pid in table else None
            if pid in table:
                table.move_to_end(pid)
            face = self.tf.lookup(self.robot_frame, f"face_{fid}", t) if fid else None
            if face is not None and fid:       # a body seen since the face was: the face is gone
                body_t = self.tf.stamp_at(f"body_{pid}", t)
                if body_t is not None and body_t > (self.tf.stamp_at(f"face_{fid}", t) or -math.inf):
                    face = None
            if face is not None:
                head = face[:3, 3]
                yaw, pitch = relative_angles(face[:3, 0], head, self.target)
                persons.append(Person(pid, _place(head), yaw_deg=round(yaw, 2),
                                      pitch_deg=round(max(-90.0, min(90.0, pitch)), 2)))
                continue
            body = self.tf.lookup(self.robot_frame, f"body_{pid}", t)
            if body is None:
                self.unplaced += 1
                continue
            persons.append(Person(pid, _place(body[:3, 3])))
        sounds = []
        for pid in ids:
            table = self.links["voice_id"]
            vid = table[pid].at(tb + LINK_TOLERANCE_S) if pid in table else None
            on = vid is not None and vid in self.speaking and bool(self.speaking[vid].at(tb))
            if not on:
                self._talking.discard(str(vid))
                continue
            voice = self.tf.lookup(self.robot_frame, f"voice_{vid}", t)
            if voice is None or not np.linalg.norm(voice[:3, 3]) > 0:
                self.voice_unplaced += 1
                continue
            d = voice[:3, 3] / np.linalg.norm(voice[:3, 3])
            sounds.append(Sound(direction=(float(d[0]), float(d[1]), float(d[2])), source_id=str(vid),
                                onset=vid not in self._talking))
            self._talking.add(str(vid))
        sounds += self._hark_sounds(t)
        return persons, sounds

    def _hark_sounds(self, t: float) -> list[Sound]:
        msg = self.hark.at(t, self.max_age)
        if msg is None:
            return []
        frame, srcs = msg
        rot = None
        if frame and frame.lstrip("/") != self.robot_frame:
            m = self.tf.lookup(self.robot_frame, frame, t)
            if m is None:
                self.hark_unplaced += 1
            else:
                rot = m[:3, :3]
        out = []
        for sid, power, x, y, z, az, el in srcs:
            if rot is not None and math.hypot(x, y, z) > 0:
                d = rot @ np.array([x, y, z]) / math.hypot(x, y, z)
                az = math.degrees(math.atan2(d[1], d[0]))
                el = math.degrees(math.asin(max(-1.0, min(1.0, float(d[2])))))
            elevation = round(max(-90.0, min(90.0, el)), 3) if self.hark_elevation else None
            out.append(Sound(azimuth_deg=round(float(az), 3), elevation_deg=elevation,
                             power=power, source_id=sid, onset=sid not in self._seen_hark))
            self._seen_hark.add(sid)
        if len(self._seen_hark) > 4 * self.max_persons:    # HARK's ids only grow: keep the recent
            self._seen_hark = {s[0] for s in srcs}
        return out

    def ready(self, t: float, tb: float, ids: Iterable[str], *, first_seen: dict[str, float]) -> bool:
        """Whether what a frame at ``t`` (received at ``tb``) of persons ``ids`` needs has come,
        for a live node that waits for it: each person's face link (for ``LINK_WAIT_S`` after
        the person is first tracked, ``first_seen``), then a face or body transform stamped at
        or after ``t`` (where one has ever come), and HARK's message for ``t`` while HARK
        publishes."""
        for pid in ids:
            table = self.links["face_id"]
            fid = table[pid].at(tb + LINK_TOLERANCE_S) if pid in table else None
            if fid is None and t - first_seen.get(pid, t) < LINK_WAIT_S:
                return False
            newest = [n for n in (self.tf.newest(f"face_{fid}") if fid else None,
                                  self.tf.newest(f"body_{pid}")) if n is not None]
            if newest and max(newest) < t - 1e-6:          # stamps rounded to the microsecond
                return False
        last = self.hark_newest
        return last >= t - 1e-6 or t - last > self.max_age

    def forget(self, before: float) -> None:
        """Drop the history no frame stamped at or after ``before`` can use (a live node calls
        this now and then; a bag importer, which looks up every time, never does)."""
        self.tf.forget(before)
        self.hark.forget(before)
        for table in (*self.links.values(), self.speaking):
            for entry in table.values():
                entry.forget(before - LINK_TOLERANCE_S)

    def reset(self) -> None:
        """The stamps went back (a bag in a loop): the timed history goes; the face and voice
        links stay (latched topics are not sent again), valid from any time."""
        self.tf = TfBuffer(max_age=self.max_age)
        self.hark = _Timed()
        self.hark_newest = -math.inf
        self.speaking.clear()
        self._talking.clear()
        self._seen_hark.clear()
        for table in self.links.values():
            for entry in table.values():
                if entry.values:
                    entry.times, entry.values = [-math.inf], [entry.values[-1]]

    def drop(self, *, person: str | None = None, voice: str | None = None) -> None:
        """Forget a person's links, or a voice's speaking flags (gone for good: a live node's
        ``forget_s``)."""
        if person is not None:
            for table in self.links.values():
                table.pop(person, None)
        if voice is not None:
            self.speaking.pop(voice, None)
            self._talking.discard(voice)

    def size(self) -> int:
        """How many values are held (for a memory check)."""
        return (self.tf.size() + len(self.hark.times) + sum(len(e.times) for table in self.links.values()
                                                             for e in table.values())
                + sum(len(e.times) for e in self.speaking.values()))
