"""The IoI detector as a ROS 1 node (rospy): ROS4HRI (and HARK) in, engagement out.

Inputs (REP 155):

* ``/humans/persons/tracked`` (``hri_msgs/IdsList``): a frame at each message's stamp;
  without it, ``/humans/faces/tracked``, each face a person ``f<id>``;
* ``/humans/persons/<id>/face_id`` and ``voice_id`` (``std_msgs/String``, latched): followed
  for every tracked person, left ``forget_s`` after the person is no longer tracked;
* ``/tf``, ``/tf_static``: the ``face_<id>``, ``body_<id>`` and ``voice_<id>`` frames in
  ``robot_frame`` (``importers.ros4hri`` says how they become positions and head directions);
* ``/humans/voices/<id>/is_speaking`` (``std_msgs/Bool``) for every voice a person has;
* HARK's ``hark_msgs/HarkSource`` on ``hark_topic``;
* ``/ioi/end_interaction`` (``std_msgs/String``, a person id): the application's ``e``.

Outputs: ``/humans/persons/<id>/engagement_status`` (``hri_msgs/EngagementLevel``) for every
person the detector holds, at every frame (the IoI state ENGAGED, monitoring DISENGAGED, the
states between ENGAGING, leaving IoI DISENGAGING); ``/intents``
(``hri_actions_msgs/Intent`` ENGAGE_WITH, ``data`` ``{"recipient": id}``) once per IoI;
``/ioi/state`` (``std_msgs/String``, latched) the robot-level state when it changes;
``/ioi/events`` (``std_msgs/String``) each event as JSON, as an event log's lines; and
``/ioi/diagnostics`` (JSON) every ``diagnostics_s`` of stamp time.

Time is the messages': header stamps, and for a message without a header (the ids, the
speaking flags) the ROS time it was received (``rospy.get_rostime()``, the bag's clock under
``/use_sim_time``). rospy calls back from its own threads; the callbacks only queue the
message (bounded: a full queue drops and counts), and the node's one thread does the rest,
in arrival order, through :class:`NodeCore`.
"""

from __future__ import annotations

import json
import queue
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ioi_fsm.perception.importers.ros4hri import Ros4hri, hark_sources_of, stamp_of, transforms_of

from .node_core import NodeCore, NodeSettings
from .ros_messages import ENGAGEMENT, ros1_classes
from .ros_options import NodeOptions, RuntimeUnavailable

__all__ = ["Ros1Node", "import_rospy", "DEBIAN_PYTHON_PATH"]

DEBIAN_PYTHON_PATH = "/usr/lib/python3/dist-packages"


def import_rospy() -> Any:
    """rospy: as the environment gives it (a sourced ``/opt/ros/<distro>/setup.bash``), else
    Debian's (``apt-get install ros-core python3-rospy``), whose folder is then appended to
    the path (last: this environment's packages come first)."""
    try:
        import rospy
        return rospy
    except ImportError:
        pass
    if Path(DEBIAN_PYTHON_PATH, "rospy").is_dir() and DEBIAN_PYTHON_PATH not in sys.path:
        sys.path.append(DEBIAN_PYTHON_PATH)
        try:
            import rospy
            return rospy
        except ImportError as exc:
            raise RuntimeUnavailable(f"Debian's rospy is installed but does not import here ({exc}); "
                                     "run with the Python it was built for") from None
    raise RuntimeUnavailable("ROS 1's rospy is not installed: source your ROS setup "
                             "(/opt/ros/noetic/setup.bash), or on Debian apt-get install ros-core "
                             "python3-rospy python3-std-msgs python3-geometry-msgs python3-tf2-msgs")


def _level(program: Any, state: str, left_goal: bool) -> int:
    if left_goal:
        return ENGAGEMENT["DISENGAGING"]
    if state == program.states[program.goal]:
        return ENGAGEMENT["ENGAGED"]
    if state == program.states[program.initial]:
        return ENGAGEMENT["DISENGAGED"]
    return ENGAGEMENT["ENGAGING"]


class Ros1Node:
    """Subscribe, queue, and decide in one thread (see the module's text)."""

    def __init__(self, make_detector: Callable[[], Any], *, options: NodeOptions | None = None,
                 rospy: Any = None, log: Callable[[str], None] | None = None) -> None:
        self.rospy = rospy if rospy is not None else import_rospy()
        self.options = o = options or NodeOptions()
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.msgs = ros1_classes()
        from std_msgs.msg import Bool, String
        from tf2_msgs.msg import TFMessage
        self._std = {"String": String, "Bool": Bool, "TFMessage": TFMessage}
        self.state = Ros4hri(robot_frame=o.robot_frame, target=o.target, max_age=o.max_age,
                             hark_elevation=o.hark_elevation)
        self.core = NodeCore(make_detector, settings=NodeSettings(reorder_s=o.reorder_s, jump_s=o.jump_s),
                             on_frame=self._published, on_error=self._error, clock=time.perf_counter)
        self.inbox: queue.Queue[tuple[str, str, Any, float, float]] = queue.Queue(maxsize=o.queue_size)
        self.dropped = 0
        self._subs: dict[str, Any] = {}          # topic -> Subscriber (per person and voice)
        self._last_tracked: dict[str, float] = {}   # person -> stamp last tracked
        self._last_voice: dict[str, float] = {}     # voice -> when last heard of
        self._first_tracked: dict[str, float] = {}  # person -> stamp first tracked
        self._waiting: list[tuple[float, float, list[str], float]] = []   # frames waiting for inputs
        self._engagement: dict[str, Any] = {}    # person -> Publisher
        self._faces_only = True
        self._robot_state: str | None = None
        self._next_diag: float | None = None
        self._next_forget = float("-inf")
        self._errors_logged = 0

    # ------------------------------------------------------------------ wiring

    def start(self) -> None:
        """Subscribe to the fixed inputs and advertise the outputs (after ``init_node``)."""
        r, m, std = self.rospy, self.msgs, self._std
        self.pub_intent = r.Publisher("/intents", m["hri_actions_msgs/Intent"], queue_size=10)
        self.pub_state = r.Publisher("/ioi/state", std["String"], queue_size=1, latch=True)
        self.pub_events = r.Publisher("/ioi/events", std["String"], queue_size=100)
        self.pub_diag = r.Publisher("/ioi/diagnostics", std["String"], queue_size=1)
        self._subscribe("/tf", std["TFMessage"], "tf")
        self._subscribe("/tf_static", std["TFMessage"], "tf_static")
        self._subscribe("/humans/persons/tracked", m["hri_msgs/IdsList"], "persons")
        self._subscribe("/humans/faces/tracked", m["hri_msgs/IdsList"], "faces")
        self._subscribe("/humans/voices/tracked", m["hri_msgs/IdsList"], "voices")
        self._subscribe(self.options.hark_topic, m["hark_msgs/HarkSource"], "hark")
        self._subscribe("/ioi/end_interaction", std["String"], "end")

    def _subscribe(self, topic: str, cls: Any, kind: str) -> None:
        inbox, rospy = self.inbox, self.rospy

        def queued(msg: Any) -> None:      # rospy's thread: stamp the arrival, queue, return
            try:
                inbox.put_nowait((kind, topic, msg, rospy.get_rostime().to_sec(), time.perf_counter()))
            except queue.Full:
                self.dropped += 1
        self._subs[topic] = self.rospy.Subscriber(topic, cls, queued, queue_size=100, tcp_nodelay=True)

    def _unsubscribe(self, topic: str) -> None:
        sub = self._subs.pop(topic, None)
        if sub is not None:
            sub.unregister()

    # ------------------------------------------------------------------ the node's thread

    def spin(self, *, duration: float | None = None) -> None:
        """Handle queued messages until ROS shuts down (or ``duration`` wall seconds)."""
        end = None if duration is None else time.monotonic() + duration
        while not self.rospy.is_shutdown() and (end is None or time.monotonic() < end):
            try:
                item = self.inbox.get(timeout=0.01 if self._waiting else 0.05)
            except queue.Empty:
                self._release()
                continue
            self.handle(*item)
        self._release(everything=True)
        self.core.flush()

    def handle(self, kind: str, topic: str, msg: Any, received: float, arrived: float) -> None:
        """One message (in the node's thread)."""
        try:
            if kind in ("tf", "tf_static"):
                for parent, child, t, m in transforms_of(msg, received):
                    self.state.transform(parent, child, t, m, static=kind == "tf_static")
            elif kind == "persons" or (kind == "faces" and self._faces_only):
                ids = [str(i) for i in msg.ids]
                if kind == "persons":
                    self._faces_only = False
                else:
                    for i in ids:
                        self.state.link(f"f{i}", "face_id", received, i)
                    ids = [f"f{i}" for i in ids]
                self._frame(stamp_of(msg, received), received, ids, arrived, follow=kind == "persons")
            elif kind in ("face_id", "voice_id"):
                person = topic.split("/")[3]
                self.state.link(person, kind, received, str(msg.data))
                if kind == "voice_id" and msg.data:
                    self._follow_voice(str(msg.data), received)
            elif kind == "voices":
                for v in msg.ids:
                    self._follow_voice(str(v), received)
            elif kind == "speaking":
                vid = topic.split("/")[3]
                self._last_voice[vid] = received
                self.state.speaks(vid, received, bool(msg.data))
            elif kind == "hark":
                self.state.hark_message(stamp_of(msg, received), str(msg.header.frame_id),
                                        hark_sources_of(msg))
            elif kind == "end":
                self.core.given(received, "e", [str(msg.data)])
        except (AttributeError, TypeError, ValueError, IndexError, OverflowError) as exc:
            self.core.malformed(f"a message on {topic} that cannot be read ({str(exc)[:120]})")
        if self._waiting:
            self._release()

    def _frame(self, t: float, received: float, ids: list[str], arrived: float, *, follow: bool) -> None:
        if follow:
            for pid in ids:
                if pid not in self._last_tracked:
                    for kind in ("face_id", "voice_id"):
                        self._subscribe_person(pid, kind)
                    self._first_tracked[pid] = t
                self._last_tracked[pid] = t
        self._waiting.append((t, received, ids, arrived))

    def _release(self, *, everything: bool = False) -> None:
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
            self.core.persons(t, persons, sounds, arrived=arrived)
            if t >= self._next_forget:
                self._forget(t)

    def _subscribe_person(self, pid: str, kind: str) -> None:
        topic = f"/humans/persons/{pid}/{kind}"
        if topic not in self._subs:
            self._subscribe(topic, self._std["String"], kind)

    def _follow_voice(self, vid: str, t: float) -> None:
        self._last_voice[vid] = t
        topic = f"/humans/voices/{vid}/is_speaking"
        if topic not in self._subs:
            self._subscribe(topic, self._std["Bool"], "speaking")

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
                self._unsubscribe(f"/humans/persons/{pid}/{kind}")
        for vid in [v for v, last in self._last_voice.items() if abs(t - last) > o.forget_s]:
            del self._last_voice[vid]
            self._unsubscribe(f"/humans/voices/{vid}/is_speaking")

    # ------------------------------------------------------------------ outputs

    def _published(self, t: float, events: list[Any]) -> None:
        """After each frame: events, intents, every held person's engagement, the state."""
        r, m = self.rospy, self.msgs
        stamp = r.Time.from_sec(max(t, 0.0))
        program = self.core.detector.robot.program
        left: set[str] = set()
        String = self._std["String"]
        for e in events:
            rec = e.to_json()
            rec["kind"] = "focus" if "focus" in rec else "transition"
            self.pub_events.publish(String(data=json.dumps(rec, sort_keys=True)))
            if getattr(e, "detected", False):
                self.pub_intent.publish(m["hri_actions_msgs/Intent"](
                    intent="__intent_engage_with__", data=json.dumps({"recipient": e.person}),
                    source=str(e.person),
                    modality="__modality_speech__" if e.path == "audio" else "__modality_other__",
                    priority=128, confidence=1.0))
            goal = program.states[program.goal]
            if getattr(e, "source", None) == goal and getattr(e, "target", goal) != goal:
                left.add(str(e.person))
        held = self.core.detector.robot.persons
        Level = m["hri_msgs/EngagementLevel"]
        for pid, st in held.items():
            pub = self._engagement.get(pid)
            if pub is None:
                pub = self._engagement[pid] = r.Publisher(f"/humans/persons/{pid}/engagement_status", Level,
                                                          queue_size=10)
            msg = Level(level=_level(program, st, pid in left))
            msg.header.stamp = stamp
            pub.publish(msg)
        for pid in [p for p in self._engagement if p not in held]:      # released: last word, then leave
            msg = Level(level=ENGAGEMENT["DISENGAGED"])
            msg.header.stamp = stamp
            pub = self._engagement.pop(pid)
            pub.publish(msg)
            pub.unregister()
        state = self.core.detector.robot.state
        if state != self._robot_state:
            self._robot_state = state
            self.pub_state.publish(String(data=state))
        if self._next_diag is None or t >= self._next_diag or t < self._next_diag - self.options.jump_s - 1:
            self._next_diag = t + self.options.diagnostics_s
            self.pub_diag.publish(String(data=json.dumps(self.diagnostics(), sort_keys=True)))

    def diagnostics(self) -> dict[str, Any]:
        return {**self.core.diagnostics(), "queue_dropped": self.dropped, "queued": self.inbox.qsize(),
                "subscriptions": len(self._subs), "engagement_publishers": len(self._engagement),
                "unplaced": self.state.unplaced, "held_values": self.state.size()}

    def _error(self, why: str) -> None:
        self._errors_logged += 1
        if self._errors_logged <= 20:
            self.log(f"ioi ros1: {why}")
        elif self._errors_logged == 21:
            self.log("ioi ros1: further problems are counted in /ioi/diagnostics only")
