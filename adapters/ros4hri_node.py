"""The ROS4HRI node, whatever the middleware: which topics it follows, how messages become
frames (waiting for their transforms), and what it publishes after each frame. A ROS 1
(rospy) or ROS 2 (DDS) runtime supplies a :class:`Transport` and calls :meth:`handle` for
every message, in arrival order, from one thread (docs/ros.md says what the topics mean).

Inputs, by the ``kind`` the transport is asked to deliver them as:

=============  ============================================  ======================
kind           topic                                         type
=============  ============================================  ======================
tf, tf_static  ``/tf``, ``/tf_static``                       tf2_msgs/TFMessage
persons        ``/humans/persons/tracked``                   hri_msgs/IdsList
faces          ``/humans/faces/tracked``                     hri_msgs/IdsList
voices         ``/humans/voices/tracked``                    hri_msgs/IdsList
face_id        ``/humans/persons/<id>/face_id`` (latched)    std_msgs/String
voice_id       ``/humans/persons/<id>/voice_id`` (latched)   std_msgs/String
speaking       ``/humans/voices/<id>/is_speaking``           std_msgs/Bool
hark           ``hark_topic``                                hark_msgs/HarkSource
end            ``/ioi/end_interaction``                      std_msgs/String
=============  ============================================  ======================
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from ioi_fsm.perception.importers.ros4hri import Ros4hri, hark_source_of, stamp_of, transform_of

from .node_core import NodeCore, NodeSettings
from .ros_messages import ENGAGEMENT
from .ros_options import NodeOptions

__all__ = ["Ros4hriNode", "Transport", "KINDS", "valid_id", "restore_node_snapshot", "stale_temporaries"]

KINDS = {"tf": "tf2_msgs/TFMessage", "tf_static": "tf2_msgs/TFMessage", "persons": "hri_msgs/IdsList",
         "faces": "hri_msgs/IdsList", "voices": "hri_msgs/IdsList", "face_id": "std_msgs/String",
         "voice_id": "std_msgs/String", "speaking": "std_msgs/Bool", "hark": "hark_msgs/HarkSource",
         "end": "std_msgs/String"}
LATCHED = ("tf_static", "face_id", "voice_id")
# the fixed outputs, advertised at start (a publisher made at its first message would lose it:
# subscribers connect after it appears): topic, type, latched
OUTPUTS = (("/intents", "hri_actions_msgs/Intent", False), ("/ioi/state", "std_msgs/String", True),
           ("/ioi/events", "std_msgs/String", False), ("/ioi/diagnostics", "std_msgs/String", False))

_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def valid_id(text: str) -> bool:
    """Whether an id can be part of a topic name (a ROS name: a letter, then letters, digits
    and underscores); ROS4HRI's ids are such names."""
    return bool(_ID.match(text)) and len(text) <= 200


class Transport(Protocol):
    """What the node needs from a middleware."""

    def advertise(self, topic: str, ros_type: str, *, latched: bool) -> None: ...
    def unadvertise(self, topic: str) -> None: ...
    def subscribe(self, topic: str, kind: str, *, latched: bool) -> None: ...
    def unsubscribe(self, topic: str) -> None: ...
    def engagement(self, person: str, t: float, level: int) -> None: ...
    def release(self, person: str, t: float) -> None: ...
    def intent(self, person: str, modality: str) -> None: ...
    def text(self, topic: str, data: str, *, latched: bool = False) -> None: ...


def restore_node_snapshot(path: str | Path, detector: Any) -> float | None:
    """Put the ``ioi-node`` snapshot at ``path`` into ``detector`` (made as the one that wrote
    it); the stamp of its last frame. Everything is checked first: a SnapshotError names the
    file and what does not fit, and ``detector`` is as it was."""
    import math

    from ioi_fsm.errors import SnapshotError
    from ioi_fsm.perception.detectors.snapshot import restore_detector
    from ioi_fsm.perception.errors import TraceError, read_small_text
    text = read_small_text(str(path), limit=64 << 20, error=TraceError, what="snapshot")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise SnapshotError(f"{path}: not JSON ({str(exc)[:100]})") from None
    if not isinstance(data, dict) or data.get("format") != "ioi-node" or data.get("version") != 1:
        raise SnapshotError(f"{path}: not an ioi-node v1 snapshot")
    last = data.get("last_frame")
    if last is not None and (isinstance(last, bool) or not isinstance(last, int | float)
                             or not math.isfinite(last)):
        raise SnapshotError(f"{path}: last_frame {last!r} is not a time")
    try:
        restore_detector(detector, data.get("detector"))
    except SnapshotError as exc:
        raise SnapshotError(f"{path}: {exc}") from None
    return None if last is None else float(last)


def stale_temporaries(path: Path) -> list[Path]:
    """What a write of ``path`` killed half-way left beside it (``ioi_fsm.atomic``'s names)."""
    return sorted(path.parent.glob(f".{path.name}.*.tmp"))


def after_goal(spec: Any) -> frozenset[str]:
    """The states entered only from the goal (the shipped specs' ``closing``: the goodbye time
    after the application ends an interaction), which are disengaging, not engaging."""
    goal = spec.goal.name
    into: dict[str, set[str]] = {}
    for tr in spec.transitions:
        into.setdefault(tr.target, set()).add(tr.source)
    return frozenset(st for st, sources in into.items() if st != goal and sources == {goal})


def _level(program: Any, state: str, left_goal: bool, after: frozenset[str]) -> int:
    if left_goal or state in after:
        return ENGAGEMENT["DISENGAGING"]
    if state == program.states[program.goal]:
        return ENGAGEMENT["ENGAGED"]
    if state == program.states[program.initial]:
        return ENGAGEMENT["DISENGAGED"]
    return ENGAGEMENT["ENGAGING"]


class Ros4hriNode:
    def __init__(self, make_detector: Callable[[], Any], transport: Transport, *,
                 options: NodeOptions | None = None, log: Callable[[str], None] | None = None,
                 name: str = "ioi", snapshot: str | Path | None = None) -> None:
        self.transport = transport
        self.options = o = options or NodeOptions()
        self.log = log or (lambda text: None)
        self.name = name
        self.state = Ros4hri(robot_frame=o.robot_frame, target=o.target, max_age=o.max_age,
                             hark_elevation=o.hark_elevation)
        self.core = NodeCore(make_detector, settings=NodeSettings(reorder_s=o.reorder_s, jump_s=o.jump_s),
                             on_frame=self._published, on_error=self._error, clock=time.perf_counter)
        self.topics: set[str] = set()               # per person and voice topics followed
        self._last_tracked: dict[str, float] = {}   # person -> stamp last tracked
        self._first_tracked: dict[str, float] = {}  # person -> stamp first tracked
        self._last_voice: dict[str, float] = {}     # voice -> when last heard of
        self._waiting: list[tuple[float, float, list[str], float]] = []   # frames waiting for inputs
        self._ends: list[str] = []                  # /ioi/end_interaction ids for the next frame
        self._logged: dict[str, int] = {}           # how often each kind of problem was logged
        self._next_idle_diag = 0.0
        self._engaged: set[str] = set()             # persons whose engagement is published
        self._after_goal: tuple[Any, frozenset[str]] = (None, frozenset())   # (program, its after_goal)
        self._faces_only = True
        self._robot_state: str | None = None
        self._next_diag: float | None = None
        self._next_forget = float("-inf")
        self._errors = 0
        self.bad_ids = 0
        self.snapshot_path = None if snapshot is None else Path(snapshot)
        self._next_snapshot: float | None = None
        self._unsaved = False                       # frames handed on since the last snapshot
        self._last_frame_wall = 0.0
        self.snapshots = self.snapshot_failures = 0
        self.extra: Callable[[], dict[str, Any]] = dict     # the transport's own diagnostics

    def start(self) -> None:
        """Restore the snapshot (when there is one), advertise the fixed outputs and subscribe
        to the fixed inputs."""
        if self.snapshot_path is not None:
            for tmp in stale_temporaries(self.snapshot_path):     # a save killed half-way
                tmp.unlink(missing_ok=True)
                self.log(f"{self.name}: removed {tmp}, left by a save that was killed")
            if self.snapshot_path.exists():
                self._restore(self.snapshot_path)
        for topic, ros_type, latched in OUTPUTS:
            self.transport.advertise(topic, ros_type, latched=latched)
        for topic, kind in (("/tf", "tf"), ("/tf_static", "tf_static"),
                            ("/humans/persons/tracked", "persons"), ("/humans/faces/tracked", "faces"),
                            ("/humans/voices/tracked", "voices"),
                            (self.options.hark_topic, "hark"), ("/ioi/end_interaction", "end")):
            self.transport.subscribe(topic, kind, latched=kind in LATCHED)

    @property
    def waiting(self) -> bool:
        return bool(self._waiting)

    # ------------------------------------------------------------------ messages

    def handle(self, kind: str, topic: str, msg: Any, received: float, arrived: float) -> None:
        """One message: ``received`` its ROS time of arrival, ``arrived`` the same on the
        latency clock (``time.perf_counter``)."""
        try:
            if kind in ("tf", "tf_static"):
                for k, one in enumerate(msg.transforms):       # a bad one is left out, not the rest
                    try:
                        parent, child, t, m = transform_of(one, received)
                    except (AttributeError, TypeError, ValueError, OverflowError) as exc:
                        self.core.malformed(f"{topic}: transform {k} cannot be read ({str(exc)[:100]})")
                        continue
                    self.state.transform(parent, child, t, m, static=kind == "tf_static")
            elif kind == "persons" or (kind == "faces" and self._faces_only):
                ids = self._ids(msg, topic)
                if kind == "persons":
                    self._faces_only = False
                else:
                    for i in ids:
                        self.state.link(f"f{i}", "face_id", received, i)
                    ids = [f"f{i}" for i in ids]
                self._frame(round(stamp_of(msg, received), 6), received, ids, arrived,
                            follow=kind == "persons")
            elif kind in ("face_id", "voice_id"):
                person = topic.split("/")[3]
                self.state.link(person, kind, received, str(msg.data))
                if kind == "voice_id" and msg.data:
                    self._follow_voice(str(msg.data), received)
            elif kind == "voices":
                for v in self._ids(msg, topic):
                    self._follow_voice(v, received)
            elif kind == "speaking":
                vid = topic.split("/")[3]
                self._last_voice[vid] = received
                self.state.speaks(vid, received, bool(msg.data))
            elif kind == "hark":
                sources = []
                for k, v in enumerate(msg.src):
                    try:
                        sources.append(hark_source_of(v))
                    except (AttributeError, TypeError, ValueError, OverflowError) as exc:
                        self.core.malformed(f"{topic}: source {k} cannot be read ({str(exc)[:100]})")
                self.state.hark_message(stamp_of(msg, received), str(msg.header.frame_id), sources)
            elif kind == "end":           # for the next frame that comes (its stamp may be on another clock)
                self._ends.append(str(msg.data))
        except (AttributeError, TypeError, ValueError, IndexError, OverflowError) as exc:
            self.core.malformed(f"a message on {topic} that cannot be read ({str(exc)[:120]})")
        if self._waiting:
            self.release()

    def _ids(self, msg: Any, topic: str) -> list[str]:
        ids = [str(i) for i in msg.ids]
        good = [i for i in ids if valid_id(i)]
        if len(good) != len(ids):
            self.bad_ids += len(ids) - len(good)
            bad = next(i for i in ids if not valid_id(i))
            self._error(f"{topic}: id {bad[:40]!r} is not a ROS name (a letter, then letters, digits, _): "
                        "left out")
        return list(dict.fromkeys(good))                     # each once, in order

    def _frame(self, t: float, received: float, ids: list[str], arrived: float, *, follow: bool) -> None:
        last = self.core.last_frame
        if last is not None and t < last - self.options.jump_s:
            # the stamps went back (a bag in a loop): what waits goes first, then the history
            self.release(everything=True)
            self.state.reset()
            self._first_tracked = {p: t for p in self._first_tracked}
            self._last_tracked = {p: t for p in self._last_tracked}
            self._next_forget = t                   # the periodic jobs start again from t
            self._next_snapshot = self._next_diag = None
        for pid in ids:      # (faces only: the persons f<id>, whose links come with the list)
            if pid not in self._last_tracked:
                if follow:
                    for kind in ("face_id", "voice_id"):
                        self._follow(f"/humans/persons/{pid}/{kind}", kind)
                # the person's engagement topic appears with the person, so that subscribers
                # have connected by its first message (an IoI at once would otherwise be lost)
                self.transport.advertise(f"/humans/persons/{pid}/engagement_status",
                                         "hri_msgs/EngagementLevel", latched=False)
                self._first_tracked[pid] = t
            self._last_tracked[pid] = t
        self._waiting.append((t, received, ids, arrived))

    def release(self, *, everything: bool = False) -> None:
        """Hand on the frames whose inputs have come (``Ros4hri.ready``), any frame a newer one
        follows, and any that has waited ``frame_wait_s`` of wall time."""
        wait = self.options.frame_wait_s
        while self._waiting:
            t, received, ids, arrived = self._waiting[0]
            if not (everything or len(self._waiting) > 1 or time.perf_counter() - arrived >= wait
                    or self.state.ready(t, received, ids, first_seen=self._first_tracked)):
                return
            self._waiting.pop(0)
            persons, sounds = self.state.frame(t, received, ids)
            if self._ends:
                self.core.given(t, "e", self._ends)
                self._ends = []
            self.core.persons(t, persons, sounds, arrived=arrived)
            self._last_frame_wall = time.perf_counter()
            if t >= self._next_forget or t < self._next_forget - self.options.jump_s - 1.0:
                self._forget(t)

    def finish(self) -> None:
        """Every waiting frame handed on (the node stops), and the last snapshot written."""
        self.release(everything=True)
        self.core.flush()
        if self._unsaved:
            self.save()

    def idle(self) -> None:
        """Nothing came for a while (the transport's loop says so): frames that waited are
        handed on, after half a second without frames the state is saved, and without frames
        the diagnostics still go out every ``diagnostics_s`` of wall time (a dead tracker, a
        wrong remapping show)."""
        self.release()
        now = time.perf_counter()
        if self._unsaved and now - self._last_frame_wall > 0.5:
            self.save()
        if now - self._last_frame_wall > self.options.diagnostics_s and now >= self._next_idle_diag:
            self._next_idle_diag = now + self.options.diagnostics_s
            self.transport.text("/ioi/diagnostics", json.dumps(self.diagnostics(), sort_keys=True))

    # ------------------------------------------------------------------ snapshots

    def save(self) -> None:
        """Write the snapshot (atomically: a crash leaves the previous one)."""
        if self.snapshot_path is None:
            return
        from ioi_fsm.atomic import write_text_atomic
        from ioi_fsm.perception.detectors.snapshot import detector_snapshot
        data = {"format": "ioi-node", "version": 1, "last_frame": self.core.last_frame,
                "detector": detector_snapshot(self.core.detector)}
        try:
            write_text_atomic(self.snapshot_path, json.dumps(data, allow_nan=False))
        except OSError as exc:
            self.snapshot_failures += 1
            self._error(f"cannot write the snapshot {self.snapshot_path}: {exc.strerror or exc}")
            return
        self._unsaved = False
        self.snapshots += 1

    def _restore(self, path: Path) -> None:
        last = restore_node_snapshot(path, self.core.detector)
        self.core.resume(last)
        held = self.core.detector.robot.persons
        self.log(f"{self.name}: restored from {path} (t={last}, {len(held)} persons held)")

    def _follow(self, topic: str, kind: str) -> None:
        if topic not in self.topics:
            self.topics.add(topic)
            self.transport.subscribe(topic, kind, latched=kind in LATCHED)

    def _leave(self, topic: str) -> None:
        if topic in self.topics:
            self.topics.discard(topic)
            self.transport.unsubscribe(topic)

    def _follow_voice(self, vid: str, t: float) -> None:
        if not valid_id(vid):
            self.bad_ids += 1
            return
        self._last_voice[vid] = t
        self._follow(f"/humans/voices/{vid}/is_speaking", "speaking")

    def _forget(self, t: float) -> None:
        """Leave the topics of persons gone for ``forget_s``; drop the history no frame uses."""
        o = self.options
        self._next_forget = t + 1.0
        self.state.forget(t - o.max_age - 1.0)
        gone = [p for p, last in self._last_tracked.items() if t - last > o.forget_s or last > t + o.jump_s]
        for pid in gone:
            del self._last_tracked[pid]
            self._first_tracked.pop(pid, None)
            for kind in ("face_id", "voice_id"):
                self._leave(f"/humans/persons/{pid}/{kind}")
            if pid not in self._engaged:        # else its release, when the detector lets it go
                self.transport.unadvertise(f"/humans/persons/{pid}/engagement_status")
            self.state.drop(person=pid)
        for vid in [v for v, last in self._last_voice.items() if abs(t - last) > o.forget_s]:
            del self._last_voice[vid]
            self._leave(f"/humans/voices/{vid}/is_speaking")
            self.state.drop(voice=vid)

    # ------------------------------------------------------------------ outputs

    def _published(self, t: float, events: list[Any]) -> None:
        """After each frame: events, intents, every held person's engagement, the state."""
        tr = self.transport
        program = self.core.detector.robot.program
        goal = program.states[program.goal]
        if self._after_goal[0] is not program:
            self._after_goal = (program, after_goal(program.spec))
        after = self._after_goal[1]
        left: set[str] = set()
        for e in events:
            rec = e.to_json()
            kind = getattr(e, "event_kind", None) or ("focus" if "focus" in rec else "transition")
            tr.text("/ioi/events", json.dumps({"event": kind, **rec}, sort_keys=True))   # an ioi-events line
            if getattr(e, "detected", False):
                tr.intent(str(e.person), "__modality_speech__" if e.path == "audio" else "__modality_other__")
            if getattr(e, "source", None) == goal and getattr(e, "target", goal) != goal:
                left.add(str(e.person))
        held = self.core.detector.robot.persons
        for pid, st in held.items():
            self._engaged.add(pid)
            tr.engagement(pid, t, _level(program, st, pid in left, after))
        for pid in [p for p in self._engaged if p not in held]:      # released: last word, then leave
            self._engaged.discard(pid)
            if pid in left:                                          # lost while in IoI
                tr.engagement(pid, t, ENGAGEMENT["DISENGAGING"])
            if pid in self._last_tracked:     # still tracked: its last word, the topic stays
                tr.engagement(pid, t, ENGAGEMENT["DISENGAGED"])
            else:
                tr.release(pid, t)
        state = self.core.detector.robot.state
        if state != self._robot_state:
            self._robot_state = state
            tr.text("/ioi/state", state, latched=True)
        self._unsaved = True
        if self.snapshot_path is not None and (self._next_snapshot is None or t >= self._next_snapshot
                                               or t < self._next_snapshot - self.options.jump_s - 1):
            self._next_snapshot = t + self.options.snapshot_s
            self.save()
        if self._next_diag is None or t >= self._next_diag or t < self._next_diag - self.options.jump_s - 1:
            self._next_diag = t + self.options.diagnostics_s
            tr.text("/ioi/diagnostics", json.dumps(self.diagnostics(), sort_keys=True))

    def diagnostics(self) -> dict[str, Any]:
        return {**self.core.diagnostics(), **self.extra(), "subscriptions": len(self.topics),
                "engagement_publishers": len(self._engaged), "unplaced": self.state.unplaced,
                "hark_unplaced": self.state.hark_unplaced, "voice_unplaced": self.state.voice_unplaced,
                "bad_ids": self.bad_ids, "held_values": self.state.size(), "snapshots": self.snapshots,
                "snapshot_failures": self.snapshot_failures}

    def _error(self, why: str) -> None:
        """Log a problem: each kind (the text before its first ':') three times, then a note
        that the rest of that kind is only counted (in /ioi/diagnostics)."""
        self._errors += 1
        key = why.split(":", 1)[0].split(" at ", 1)[0][:60]
        n = self._logged[key] = self._logged.get(key, 0) + 1
        if n <= 3:
            self.log(f"{self.name}: {why}")
        elif n == 4:
            self.log(f"{self.name}: more of '{key}' are counted in /ioi/diagnostics only")
