"""An ioi-trace played to ROS 1 as a robot's ROS4HRI and HARK topics (``ioi ros1-replay``):
to try ``ioi ros1`` (or any ROS4HRI consumer) without a robot, and to test and benchmark it.

Each frame, in this order: ``/clock`` (with ``clock``: the frame's time, for nodes under
``/use_sim_time``), a person's latched ``/humans/persons/<id>/face_id`` when the person is
new, ``/tf`` (the ``face_<id>`` or ``body_<id>`` frames in ``robot_frame``),
``/HarkSource`` (the frame's sounds, ``hark_msgs/HarkSource``) and
``/humans/persons/tracked``. Stamps are the trace's times (plus ``offset``). Frames are paced
at ``speed`` times the trace's rate (0: as fast as the messages go). A new person's frame
waits, at most ``link_wait`` wall seconds, until ``subscribers`` nodes have subscribed to the
person's face_id, so that a consumer that subscribes when it first sees the person has the
link before the next frame.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from .ros4hri_frames import FrameMessages, paced
from .ros_messages import ros1_classes

__all__ = ["Ros1Replay"]


class Ros1Replay:
    def __init__(self, rospy: Any, *, robot_frame: str = "base_link", target: tuple[float, float, float] =
                 (0.0, 0.0, 1.2), clock: bool = False, subscribers: int = 1, link_wait: float = 2.0,
                 hark_frame: str = "") -> None:
        from geometry_msgs.msg import TransformStamped
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage
        self.rospy, self.robot_frame, self.target = rospy, robot_frame, target
        self.subscribers, self.link_wait, self.hark_frame = subscribers, link_wait, hark_frame
        m = ros1_classes()
        self.IdsList, self.Hark = m["hri_msgs/IdsList"], m["hark_msgs/HarkSource"]
        self.HarkVal = m["hark_msgs/HarkSourceVal"]
        self.String, self.TFMessage, self.Clock = String, TFMessage, Clock
        self.TransformStamped = TransformStamped
        self.pub_tracked = rospy.Publisher("/humans/persons/tracked", self.IdsList, queue_size=100)
        self.pub_tf = rospy.Publisher("/tf", TFMessage, queue_size=100)
        self.pub_hark = rospy.Publisher("/HarkSource", self.Hark, queue_size=100)
        self.pub_clock = rospy.Publisher("/clock", Clock, queue_size=10) if clock else None
        self._links: dict[str, Any] = {}
        self.frames = 0

    def wait_for(self, subscribers: int = 1, timeout: float = 10.0) -> bool:
        """Wait until ``subscribers`` nodes listen to the tracked persons (a consumer is up)."""
        end = time.monotonic() + timeout
        while self.pub_tracked.get_num_connections() < subscribers:
            if time.monotonic() > end or self.rospy.is_shutdown():
                return False
            time.sleep(0.05)
        return True

    def play(self, frames: Iterable[tuple[Any, ...]], *, speed: float = 1.0, offset: float = 0.0) -> int:
        """Publish every frame (``ros4hri_frames.paced``); the number published."""
        for fm in paced(frames, speed=speed, offset=offset, target=self.target):
            if self.rospy.is_shutdown():
                break
            self.publish(fm)
        return self.frames

    def publish(self, fm: FrameMessages) -> None:
        r = self.rospy
        stamp = r.Time.from_sec(fm.t)
        if self.pub_clock is not None:
            self.pub_clock.publish(self.Clock(clock=stamp))
        new = [pid for pid in fm.ids if pid not in self._links]
        for pid in new:
            pub = self._links[pid] = r.Publisher(f"/humans/persons/{pid}/face_id", self.String, queue_size=1,
                                                 latch=True)
            pub.publish(self.String(data=pid))
        trs = []
        for child, (x, y, z), (qx, qy, qz, qw) in fm.transforms:
            tr = self.TransformStamped()
            tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp, self.robot_frame, child
            tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = x, y, z
            tr.transform.rotation.x, tr.transform.rotation.y = qx, qy
            tr.transform.rotation.z, tr.transform.rotation.w = qz, qw
            trs.append(tr)
        if trs:
            self.pub_tf.publish(self.TFMessage(transforms=trs))
        hark = self.Hark(count=self.frames, exist_src_num=len(fm.hark))
        hark.header.stamp, hark.header.frame_id = stamp, self.hark_frame
        hark.src = [self.HarkVal(**v) for v in fm.hark]
        self.pub_hark.publish(hark)
        tracked = self.IdsList(ids=fm.ids)
        tracked.header.stamp = stamp
        self.pub_tracked.publish(tracked)
        self.frames += 1
        if new and self.subscribers > 0:          # the consumer subscribes on seeing them
            end = time.monotonic() + self.link_wait
            while time.monotonic() < end and any(self._links[p].get_num_connections() < self.subscribers
                                                 for p in new):
                time.sleep(0.005)
            time.sleep(0.02)                      # and the latched message travels
