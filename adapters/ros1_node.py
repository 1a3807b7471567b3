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
states between ENGAGING, leaving IoI and the goodbye time after it DISENGAGING); ``/intents``
(``hri_actions_msgs/Intent`` ENGAGE_WITH, ``data`` ``{"recipient": id}``) once per IoI;
``/ioi/state`` (``std_msgs/String``, latched) the robot-level state when it changes;
``/ioi/events`` (``std_msgs/String``) each event as JSON, as an event log's lines; and
``/ioi/diagnostics`` (JSON) every ``diagnostics_s`` of stamp time.

Time is the messages': header stamps, and for a message without a header (the ids, the
speaking flags) the ROS time it was received (``rospy.get_rostime()``, the bag's clock under
``/use_sim_time``). rospy calls back from its own threads; the callbacks only queue the
message (bounded: a full queue drops and counts), and the node's one thread does the rest
(only registering new subscriptions with the master is left to a worker thread),
in arrival order, through :class:`ros4hri_node.Ros4hriNode` (what ROS 1 and ROS 2 share).
"""

from __future__ import annotations

import json
import queue
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .ros4hri_node import KINDS, Ros4hriNode
from .ros_messages import ENGAGEMENT, ros1_classes
from .ros_options import NodeOptions, RuntimeUnavailable

__all__ = ["Ros1Transport", "make_node", "import_rospy", "DEBIAN_PYTHON_PATH"]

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


class Ros1Transport:
    """The node's ROS 1 side (:class:`ros4hri_node.Transport`): rospy subscribers that queue,
    publishers made on first use, and the loop that empties the queue into the node."""

    def __init__(self, rospy: Any, *, queue_size: int = 2000) -> None:
        self.rospy = rospy
        self.msgs = ros1_classes()
        from std_msgs.msg import Bool, String
        from tf2_msgs.msg import TFMessage
        self.classes = {**self.msgs, "std_msgs/String": String, "std_msgs/Bool": Bool,
                        "tf2_msgs/TFMessage": TFMessage}
        self.inbox: queue.Queue[tuple[str, str, Any, float, float]] = queue.Queue(maxsize=queue_size)
        self.dropped = 0
        self._subs: dict[str, Any] = {}
        self._pubs: dict[str, Any] = {}
        # Subscribing registers with the master (XML-RPC, milliseconds each): once the node
        # runs, a worker thread does it, so that new people do not hold up the frames
        self._requests: queue.Queue[tuple[str, str, str] | None] | None = None
        self._retired: dict[str, Any] = {}
        self._worker: threading.Thread | None = None

    def run_in_background(self) -> None:
        """From now on, subscribe and unsubscribe in a worker thread (the node runs)."""
        if self._worker is None:
            self._requests = queue.Queue()
            self._worker = threading.Thread(target=self._work, name="ioi-subscriptions", daemon=True)
            self._worker.start()

    def _work(self) -> None:
        assert self._requests is not None
        while True:
            item = self._requests.get()
            if item is None:
                return
            op, topic, kind = item
            try:
                if op == "subscribe":
                    self._subscribe_now(topic, kind)
                elif op == "unsubscribe":
                    self._unsubscribe_now(topic)
                else:
                    self._retired.pop(topic).unregister()
            except Exception:  # noqa: BLE001 - rospy shutting down under us
                return

    def stop_background(self) -> None:
        if self._requests is not None and self._worker is not None:
            self._requests.put(None)
            self._worker.join(2.0)

    def subscribe(self, topic: str, kind: str, *, latched: bool) -> None:
        if self._requests is not None:
            self._requests.put(("subscribe", topic, kind))
        else:
            self._subscribe_now(topic, kind)

    def unsubscribe(self, topic: str) -> None:
        if self._requests is not None:
            self._requests.put(("unsubscribe", topic, ""))
        else:
            self._unsubscribe_now(topic)

    def _subscribe_now(self, topic: str, kind: str) -> None:
        inbox, rospy = self.inbox, self.rospy

        def queued(msg: Any) -> None:      # rospy's thread: stamp the arrival, queue, return
            try:
                inbox.put_nowait((kind, topic, msg, rospy.get_rostime().to_sec(), time.perf_counter()))
            except queue.Full:
                self.dropped += 1
        self._subs[topic] = rospy.Subscriber(topic, self.classes[KINDS[kind]], queued, queue_size=100,
                                             tcp_nodelay=True)

    def _unsubscribe_now(self, topic: str) -> None:
        sub = self._subs.pop(topic, None)
        if sub is not None:
            sub.unregister()

    def advertise(self, topic: str, ros_type: str, *, latched: bool) -> None:
        self._pub(topic, ros_type, latched=latched)

    def _pub(self, topic: str, ros_type: str, *, latched: bool = False) -> Any:
        pub = self._pubs.get(topic)
        if pub is None:
            pub = self._pubs[topic] = self.rospy.Publisher(topic, self.classes[ros_type], queue_size=100,
                                                           latch=latched)
        return pub

    def engagement(self, person: str, t: float, level: int) -> None:
        Level = self.msgs["hri_msgs/EngagementLevel"]
        msg = Level(level=level)
        msg.header.stamp = self.rospy.Time.from_sec(max(t, 0.0))
        self._pub(f"/humans/persons/{person}/engagement_status", "hri_msgs/EngagementLevel").publish(msg)

    def release(self, person: str, t: float) -> None:
        self.engagement(person, t, ENGAGEMENT["DISENGAGED"])
        self.unadvertise(f"/humans/persons/{person}/engagement_status")

    def unadvertise(self, topic: str) -> None:
        pub = self._pubs.pop(topic, None)
        if pub is None:
            return
        if self._requests is not None and topic not in self._retired:
            self._retired[topic] = pub                      # unregistered by the worker
            self._requests.put(("unadvertise", topic, ""))
        else:
            pub.unregister()

    def intent(self, person: str, modality: str) -> None:
        self._pub("/intents", "hri_actions_msgs/Intent").publish(self.msgs["hri_actions_msgs/Intent"](
            intent="__intent_engage_with__", data=json.dumps({"recipient": person}), source=person,
            modality=modality, priority=128, confidence=1.0))

    def text(self, topic: str, data: str, *, latched: bool = False) -> None:
        msg = self.classes["std_msgs/String"](data=data)
        self._pub(topic, "std_msgs/String", latched=latched).publish(msg)

    def diagnostics(self) -> dict[str, Any]:
        return {"queue_dropped": self.dropped, "queued": self.inbox.qsize()}

    def spin(self, node: Ros4hriNode, *, duration: float | None = None) -> None:
        """Handle queued messages until ROS shuts down (or ``duration`` wall seconds)."""
        self.run_in_background()
        end = None if duration is None else time.monotonic() + duration
        while not self.rospy.is_shutdown() and (end is None or time.monotonic() < end):
            try:
                item = self.inbox.get(timeout=0.01 if node.waiting else 0.05)
            except queue.Empty:
                node.idle()
                continue
            node.handle(*item)
        node.finish()
        self.stop_background()


def make_node(make_detector: Callable[[], Any], *, rospy: Any, options: NodeOptions | None = None,
              log: Callable[[str], None] | None = None, name: str = "ioi",
              snapshot: str | None = None) -> tuple[Ros4hriNode, Ros1Transport]:
    """A ROS4HRI node on rospy (after ``init_node``), subscribed."""
    o = options or NodeOptions()
    transport = Ros1Transport(rospy, queue_size=o.queue_size)
    node = Ros4hriNode(make_detector, transport, options=o, name=name, snapshot=snapshot,
                       log=log or (lambda text: print(text, file=sys.stderr, flush=True)))
    node.extra = transport.diagnostics
    node.start()
    return node, transport
