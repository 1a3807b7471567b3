"""ioi ros1's latency and CPU on a real ROS 1 master (issue 15's target: from an input
message to the engagement message, median <= 5 ms and p99 <= 20 ms at 30 Hz with 5 people;
the node's CPU <= 10 % of one core).

A master on 127.0.0.1; the node (``ioi ros1``) in its own process; this process publishes 5
people at 30 Hz (their ``face_<id>`` TF, then ``/humans/persons/tracked`` stamped with the
wall clock when sent) and listens to their engagement_status, whose stamp is the frame's:
latency = arrival - stamp, on one machine's clock. Side by side, in the same run, a relay
node that answers each tracked message with an EngagementLevel at once (rospy's own cost:
the floor any rospy node pays). The node's CPU from /proc over the measured span.

    .venv/bin/python bench/bench_ros1.py [--seconds 30] [--json]
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import ros_bench

sys.path.append("/usr/lib/python3/dist-packages")

RELAY = r'''
import sys; sys.path.append("/usr/lib/python3/dist-packages")
import rospy
from ioi_fsm.adapters.ros_messages import ros1_classes
m = ros1_classes()
rospy.init_node("relay", disable_signals=True)
pubs = {}
def on(msg):
    for pid in msg.ids:
        if pid not in pubs:
            pubs[pid] = rospy.Publisher(f"/relay/{pid}/engagement_status", m["hri_msgs/EngagementLevel"],
                                        queue_size=10)
        out = m["hri_msgs/EngagementLevel"](level=1)
        out.header.stamp = msg.header.stamp
        pubs[pid].publish(out)
rospy.Subscriber("/humans/persons/tracked", m["hri_msgs/IdsList"], on, tcp_nodelay=True)
try:
    rospy.spin()
except KeyboardInterrupt:
    pass
'''


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    args = ros_bench.options(__doc__)
    port = _port()
    home = Path(f"/tmp/ioi_bench_ros1_{port}")
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}
    os.environ.update(env)
    procs = [subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    time.sleep(1.5)
    ioi = str(Path(sys.executable).with_name("ioi"))
    node = subprocess.Popen([ioi, "ros1", "--duration", str(args.seconds + 30)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    relay = subprocess.Popen([sys.executable, "-c", RELAY], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    procs += [node, relay]
    try:
        import rospy
        from geometry_msgs.msg import TransformStamped
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage

        from ioi_fsm.adapters.ros_messages import ros1_classes
        m = ros1_classes()
        rospy.init_node("bench_ros1", disable_signals=True)
        ids = [f"p{k}" for k in range(args.people)]
        lat: dict[str, list[float]] = {"ioi": [], "relay": []}
        measuring = {"on": False}

        def listener(kind: str):
            def got(msg):
                if measuring["on"]:
                    lat[kind].append(1000.0 * (time.time() - msg.header.stamp.to_sec()))
            return got
        for pid in ids:
            rospy.Subscriber(f"/humans/persons/{pid}/engagement_status", m["hri_msgs/EngagementLevel"],
                             listener("ioi"), tcp_nodelay=True)
            rospy.Subscriber(f"/relay/{pid}/engagement_status", m["hri_msgs/EngagementLevel"],
                             listener("relay"), tcp_nodelay=True)
        pub_tf = rospy.Publisher("/tf", TFMessage, queue_size=100)
        pub_ids = rospy.Publisher("/humans/persons/tracked", m["hri_msgs/IdsList"], queue_size=100)
        links = {pid: rospy.Publisher(f"/humans/persons/{pid}/face_id", String, queue_size=1, latch=True)
                 for pid in ids}
        for pid, pub in links.items():
            pub.publish(data=pid)
        deadline = time.monotonic() + 20
        while pub_ids.get_num_connections() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        pace = ros_bench.Pacer(args.rate, args.seconds, node.pid)
        for k, now_measuring in pace.frames():
            measuring["on"] = now_measuring
            stamp = rospy.Time.from_sec(time.time())
            trs = []
            for pid, pos, q in ros_bench.face_poses(ids, k, pace.period):
                tr = TransformStamped()
                tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp, "base_link", f"face_{pid}"
                tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = pos
                (tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z,
                 tr.transform.rotation.w) = q
                trs.append(tr)
            pub_tf.publish(TFMessage(transforms=trs))
            msg = m["hri_msgs/IdsList"](ids=ids)
            msg.header.stamp = stamp
            pub_ids.publish(msg)
        cpu = pace.cpu
        measuring["on"] = False
        time.sleep(0.3)
        out = ros_bench.result(args, pace.sent, lat, cpu)
        rospy.signal_shutdown("done")
    finally:
        ros_bench.stop(procs)
    ros_bench.report(out, title="ROS 1", labels=("ioi ros1", "rospy relay (floor)"), as_json=args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
