"""ioi ros2's latency and CPU over DDS (cyclonedds, loopback, in a network namespace of its
own), as bench/bench_ros1.py measures ioi ros1: 5 people at 30 Hz (their face_<id> TF,
then /humans/persons/tracked stamped with the wall clock when sent), latency from that
stamp to the arrival of the engagement message, side by side with a DDS relay that answers
each tracked message at once (what any cyclonedds Python node pays); the node's CPU from
/proc. Runs itself under `unshare -n` (root; only loopback, never multicast).

    .venv/bin/python bench/bench_ros2.py [--seconds 30] [--json]
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import ros_bench

RELAY = r'''
import time
from ioi_fsm.adapters.ros2_node import loopback_config, _Dds
loopback_config()
d = _Dds()
T = d.types
r = d.sub.DataReader(d.dp, d.topic("/humans/persons/tracked", "hri_msgs/IdsList"), qos=d.qos(False))
ws = d.core.WaitSet(d.dp)
ws.attach(d.core.ReadCondition(r, d.core.SampleState.Any | d.core.ViewState.Any | d.core.InstanceState.Any))
try:
    while True:
        ws.wait(d.util.duration(milliseconds=50))
        for s in r.take(N=64):
            if not s.sample_info.valid_data:
                continue
            for pid in s.ids:
                d.writer(f"/relay/{pid}/engagement_status", "hri_msgs/EngagementLevel").write(
                    T["hri_msgs/EngagementLevel"](header=s.header, level=1))
except KeyboardInterrupt:
    pass
'''


def main() -> int:
    args = ros_bench.options(__doc__)
    if os.environ.get("IOI_BENCH_NETNS") != "1":           # into a network namespace of our own
        script = "ip link set lo up && exec \"$0\" \"$@\""
        r = subprocess.run(["unshare", "-n", "sh", "-c", script, sys.executable, *sys.argv],
                           env={**os.environ, "IOI_BENCH_NETNS": "1",
                                "PATH": f"/usr/sbin:/sbin:{os.environ.get('PATH', '')}"})
        return r.returncode
    from ioi_fsm.adapters.ros2_node import _Dds, loopback_config
    loopback_config()
    ioi = str(Path(sys.executable).with_name("ioi"))
    node = subprocess.Popen([ioi, "ros2", "--loopback", "--duration", str(args.seconds + 30)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    relay = subprocess.Popen([sys.executable, "-c", RELAY], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    procs = [node, relay]
    try:
        d = _Dds()
        T = d.types
        ids = [f"p{k}" for k in range(args.people)]
        readers = {}
        for pid in ids:
            for kind, topic in (("ioi", f"/humans/persons/{pid}/engagement_status"),
                                ("relay", f"/relay/{pid}/engagement_status")):
                readers[topic] = (kind, d.sub.DataReader(d.dp, d.topic(topic, "hri_msgs/EngagementLevel"),
                                                         qos=d.qos(False)))
        for pid in ids:
            d.writer(f"/humans/persons/{pid}/face_id", "std_msgs/String", latched=True).write(
                T["std_msgs/String"](data=pid))
        tf = d.writer("/tf", "tf2_msgs/TFMessage")
        tracked = d.writer("/humans/persons/tracked", "hri_msgs/IdsList")
        deadline = time.monotonic() + 20
        while tracked.get_publication_matched_status().current_count < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        lat: dict[str, list[float]] = {"ioi": [], "relay": []}
        pace = ros_bench.Pacer(args.rate, args.seconds, node.pid)

        def listen(due: float) -> None:     # the node's outputs, until the next frame is due
            while True:
                for kind, r in readers.values():
                    for s in r.take(N=64):
                        if s.sample_info.valid_data and pace.measuring:
                            sent = s.header.stamp.sec + s.header.stamp.nanosec * 1e-9
                            lat[kind].append(1000.0 * (time.time() - sent))
                if time.monotonic() >= due:
                    return
                time.sleep(0.0005)

        for k, _measuring in pace.frames(listen):
            stamp = d.stamp(time.time())
            trs = [T["geometry_msgs/TransformStamped"](
                       header=T["std_msgs/Header"](stamp=stamp, frame_id="base_link"),
                       child_frame_id=f"face_{pid}",
                       transform=T["geometry_msgs/Transform"](T["geometry_msgs/Vector3"](*pos),
                                                              T["geometry_msgs/Quaternion"](*q)))
                   for pid, pos, q in ros_bench.face_poses(ids, k, pace.period)]
            tf.write(T["tf2_msgs/TFMessage"](transforms=trs))
            tracked.write(T["hri_msgs/IdsList"](header=T["std_msgs/Header"](stamp=stamp), ids=ids))
        cpu = pace.cpu
        out = ros_bench.result(args, pace.sent, lat, cpu)
    finally:
        ros_bench.stop(procs)
    ros_bench.report(out, title="ROS 2 (DDS, loopback)", labels=("ioi ros2", "cyclonedds relay (floor)"),
                     as_json=args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
