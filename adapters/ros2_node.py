"""The IoI detector as a ROS 2 node, speaking DDS directly through cyclonedds (``ioi ros2``):
the ROS4HRI topics and types of a ROS 2 robot, without rclpy.

ROS 2 puts a topic ``/a/b`` on DDS as ``rt/a/b``, with the type ``pkg::msg::dds_::Name_``
in CDR (``ros2_idl``); a latched topic is TRANSIENT_LOCAL. This transport makes a reader per
topic the node follows and a writer per topic it publishes, and one loop (``spin``) that
waits on all readers at once, takes what has come and hands it to the node in the order it
was sent (the samples' source timestamps). Messages without a header are stamped with the
wall clock at which they were taken (ROS 2's system time; a node under ``use_sim_time`` is
not supported).

Discovery is the DDS configuration's (``CYCLONEDDS_URI``, the domain ``ROS_DOMAIN_ID``):
as a ROS 2 robot's nodes find each other. :data:`LOOPBACK` is a configuration that stays on
127.0.0.1 without multicast (``ioi ros2 --loopback``; the tests also run in a network
namespace of their own).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable
from typing import Any

from .ros4hri_frames import FrameMessages, paced
from .ros4hri_node import KINDS, Ros4hriNode
from .ros_options import NodeOptions, RuntimeUnavailable

__all__ = ["Ros2Transport", "Ros2Replay", "LOOPBACK", "loopback_config", "make_node"]

LOOPBACK = ("<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/>"
            "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
            "<Peers><Peer address=\"127.0.0.1\"/></Peers><ParticipantIndex>auto</ParticipantIndex>"
            "<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>")


def loopback_config() -> None:
    """Make this process's DDS stay on 127.0.0.1, unicast (before the first participant)."""
    os.environ["CYCLONEDDS_URI"] = LOOPBACK


def _dds() -> Any:
    try:
        from cyclonedds import core, domain, pub, sub, topic, util
    except ImportError:
        raise RuntimeUnavailable("ioi ros2 needs cyclonedds: pip install cyclonedds "
                                 "(or pip install -e '.[ros]')") from None
    from . import ros2_idl
    return core, domain, pub, sub, topic, util, ros2_idl


class _Dds:
    """A participant with topics, readers and writers made on first use."""

    def __init__(self, domain_id: int | None = None) -> None:
        core, domain, pub, sub, topic, util, idl = _dds()
        self.core, self.pub, self.sub, self.topic_mod, self.util, self.idl = core, pub, sub, topic, util, idl
        if domain_id is None:
            domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        try:
            self.dp = domain.DomainParticipant(domain_id)
        except Exception as exc:  # noqa: BLE001 - cyclonedds raises DDSException for a bad configuration
            raise RuntimeUnavailable(f"DDS could not start ({exc}); check CYCLONEDDS_URI") from None
        self.types = idl.TYPES
        self._topics: dict[str, Any] = {}
        self._writers: dict[str, Any] = {}
        self._reaper: Any = None

    def qos(self, latched: bool) -> Any:
        c, d = self.core, self.util.duration
        policies = [c.Policy.Reliability.Reliable(d(milliseconds=100)), c.Policy.History.KeepLast(10)]
        policies.append(c.Policy.Durability.TransientLocal if latched else c.Policy.Durability.Volatile)
        return c.Qos(*policies)

    def topic(self, name: str, ros_type: str) -> Any:
        t = self._topics.get(name)
        if t is None:
            t = self._topics[name] = self.topic_mod.Topic(self.dp, "rt" + name, self.types[ros_type])
        return t

    def writer(self, name: str, ros_type: str, *, latched: bool = False) -> Any:
        w = self._writers.get(name)
        if w is None:
            w = self._writers[name] = self.pub.DataWriter(self.dp, self.topic(name, ros_type),
                                                          qos=self.qos(latched))
        return w

    def drop_writer(self, name: str) -> None:
        """Delete a writer, in a worker thread: DDS lingers on deleting a reliable writer until
        its readers have acknowledged everything (up to a second when one has gone away), which
        would stop the node's loop, and its readers' queues overflow meanwhile."""
        w = self._writers.pop(name, None)
        if w is None:
            return
        if self._reaper is None:
            import queue
            import threading
            self._reaper = queue.Queue()
            threading.Thread(target=self._reap, args=(self._reaper,), name="ioi-dds-reaper",
                             daemon=True).start()
        self._reaper.put(w)

    @staticmethod
    def _reap(q: Any) -> None:
        while True:
            w = q.get()
            del w                   # the last reference: the writer is deleted here

    def stamp(self, t: float) -> Any:
        sec = math.floor(t)
        nanosec = min(999_999_999, int(round((t - sec) * 1e9)))
        return self.types["builtin_interfaces/Time"](sec=int(sec), nanosec=nanosec)

    def header(self, t: float, frame: str = "") -> Any:
        return self.types["std_msgs/Header"](stamp=self.stamp(max(t, 0.0)), frame_id=frame)


class Ros2Transport(_Dds):
    """The node's ROS 2 side (:class:`ros4hri_node.Transport`)."""

    def __init__(self, *, domain_id: int | None = None) -> None:
        super().__init__(domain_id)
        self.waitset = self.core.WaitSet(self.dp)
        self.readers: dict[str, tuple[Any, Any, str]] = {}     # topic -> (reader, condition, kind)
        self.node: Ros4hriNode | None = None

    def advertise(self, topic: str, ros_type: str, *, latched: bool) -> None:
        self.writer(topic, ros_type, latched=latched)

    def subscribe(self, topic: str, kind: str, *, latched: bool) -> None:
        c = self.core
        reader = self.sub.DataReader(self.dp, self.topic(topic, KINDS[kind]), qos=self.qos(latched))
        cond = c.ReadCondition(reader, c.SampleState.Any | c.ViewState.Any | c.InstanceState.Any)
        self.waitset.attach(cond)
        self.readers[topic] = (reader, cond, kind)

    def unsubscribe(self, topic: str) -> None:
        entry = self.readers.pop(topic, None)
        if entry is not None:
            self.waitset.detach(entry[1])

    def engagement(self, person: str, t: float, level: int) -> None:
        msg = self.types["hri_msgs/EngagementLevel"](header=self.header(t), level=level)
        self.writer(f"/humans/persons/{person}/engagement_status", "hri_msgs/EngagementLevel").write(msg)

    def release(self, person: str, t: float) -> None:
        self.engagement(person, t, 1)
        self.drop_writer(f"/humans/persons/{person}/engagement_status")

    def unadvertise(self, topic: str) -> None:
        self.drop_writer(topic)

    def intent(self, person: str, modality: str) -> None:
        import json
        msg = self.types["hri_actions_msgs/Intent"](intent="__intent_engage_with__",
                                                   data=json.dumps({"recipient": person}), source=person,
                                                   modality=modality, priority=128, confidence=1.0)
        self.writer("/intents", "hri_actions_msgs/Intent").write(msg)

    def text(self, topic: str, data: str, *, latched: bool = False) -> None:
        self.writer(topic, "std_msgs/String", latched=latched).write(self.types["std_msgs/String"](data=data))

    def diagnostics(self) -> dict[str, Any]:
        """Samples DDS lost or rejected on the node's readers (a reader's queue overflowed)."""
        lost = 0
        for reader, _cond, _kind in list(self.readers.values()):
            try:
                lost += int(reader.get_sample_lost_status().total_count)
                lost += int(reader.get_sample_rejected_status().total_count)
            except Exception:  # noqa: BLE001 - a reader being deleted
                continue
        return {"dds_lost": lost}

    def spin(self, node: Ros4hriNode, *, duration: float | None = None,
             stop: Callable[[], bool] | None = None) -> None:
        """Take and handle samples until ``stop()`` (or ``duration`` wall seconds)."""
        ms = self.util.duration
        end = None if duration is None else time.monotonic() + duration
        while (end is None or time.monotonic() < end) and not (stop is not None and stop()):
            self.waitset.wait(ms(milliseconds=10 if node.waiting else 50))
            batch: list[tuple[int, int, str, str, Any]] = []
            for topic, (reader, _cond, kind) in list(self.readers.items()):
                for sample in reader.take(N=256):
                    info = getattr(sample, "sample_info", None)
                    if info is not None and not info.valid_data:
                        continue
                    batch.append((getattr(info, "source_timestamp", 0), len(batch), kind, topic, sample))
            batch.sort(key=lambda b: (b[0], b[1]))
            for _ts, _n, kind, topic, sample in batch:
                node.handle(kind, topic, sample, time.time(), time.perf_counter())
            if not batch:
                node.idle()
        node.finish()


class Ros2Replay(_Dds):
    """Frames published on DDS as a ROS 2 ROS4HRI stack would (as ``Ros1Replay`` does on
    ROS 1): the persons' latched face_id, ``/tf``, ``/HarkSource`` and the tracked list."""

    def __init__(self, *, robot_frame: str = "base_link",
                 target: tuple[float, float, float] = (0.0, 0.0, 1.2), domain_id: int | None = None) -> None:
        super().__init__(domain_id)
        self.robot_frame, self.target = robot_frame, target
        self._linked: set[str] = set()
        self.frames = 0

    def matched(self, topic: str, ros_type: str, *, latched: bool = False) -> int:
        """How many readers the writer of ``topic`` has found."""
        status = self.writer(topic, ros_type, latched=latched).get_publication_matched_status()
        return int(status.current_count)

    def wait_for(self, readers: int = 1, timeout: float = 10.0, settle: float = 1.0) -> bool:
        """Wait until ``readers`` readers of the tracked persons are matched (a consumer is up),
        then ``settle`` seconds: this side matching first does not mean the reader has found
        this writer too, and what is sent before it has is lost (VOLATILE)."""
        end = time.monotonic() + timeout
        while self.matched("/humans/persons/tracked", "hri_msgs/IdsList") < readers:
            if time.monotonic() > end:
                return False
            time.sleep(0.05)
        time.sleep(settle)
        return True

    def play(self, frames: Iterable[tuple[Any, ...]], *, speed: float = 1.0, offset: float = 0.0,
             readers: int = 1, link_wait: float = 2.0) -> int:
        """Publish every frame; a new person's frame waits (at most ``link_wait`` s) until
        ``readers`` readers have matched its face_id, and the latched sample has travelled."""
        for fm in paced(frames, speed=speed, offset=offset, target=self.target):
            new = [p for p in fm.ids if p not in self._linked]
            self.publish(fm)
            if new and readers > 0:
                end = time.monotonic() + link_wait
                topics = [f"/humans/persons/{p}/face_id" for p in new]
                while time.monotonic() < end and any(
                        self.matched(tp, "std_msgs/String", latched=True) < readers for tp in topics):
                    time.sleep(0.005)
                time.sleep(0.02)
        return self.frames

    def publish(self, fm: FrameMessages) -> None:
        T = self.types
        header = self.header(fm.t, self.robot_frame)
        for pid in fm.ids:
            if pid not in self._linked:
                self._linked.add(pid)
                self.writer(f"/humans/persons/{pid}/face_id", "std_msgs/String", latched=True).write(
                    T["std_msgs/String"](data=pid))
        trs = [T["geometry_msgs/TransformStamped"](
            header=header, child_frame_id=child,
            transform=T["geometry_msgs/Transform"](translation=T["geometry_msgs/Vector3"](*p),
                                                   rotation=T["geometry_msgs/Quaternion"](*q)))
            for child, p, q in fm.transforms]
        if trs:
            self.writer("/tf", "tf2_msgs/TFMessage").write(T["tf2_msgs/TFMessage"](transforms=trs))
        src = [T["hark_msgs/HarkSourceVal"](**v) for v in fm.hark]
        self.writer("/HarkSource", "hark_msgs/HarkSource").write(T["hark_msgs/HarkSource"](
            header=self.header(fm.t), count=self.frames, exist_src_num=len(src), src=src))
        self.writer("/humans/persons/tracked", "hri_msgs/IdsList").write(
            T["hri_msgs/IdsList"](header=self.header(fm.t), ids=list(fm.ids)))
        self.frames += 1


def make_node(make_detector: Callable[[], Any], *, options: NodeOptions | None = None,
              log: Callable[[str], None] | None = None, name: str = "ioi", snapshot: str | None = None,
              domain_id: int | None = None) -> tuple[Ros4hriNode, Ros2Transport]:
    """A ROS4HRI node on a ROS 2 transport, subscribed."""
    transport = Ros2Transport(domain_id=domain_id)
    node = Ros4hriNode(make_detector, transport, options=options, log=log, name=name, snapshot=snapshot)
    node.extra = transport.diagnostics
    node.start()
    return node, transport
