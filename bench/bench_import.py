"""Converting a long ROS bag with ROS4HRI topics (issue 15's target: a one-hour bag with 5
people at 30 Hz in <= 30 s).

Writes (with the rosbags library, not timed) a ROS 2 MCAP bag of ``--minutes`` minutes: 5
people, their faces' TF at 30 Hz (one TFMessage of 5 transforms per frame) and
``/humans/persons/tracked`` at 30 Hz; then times ``RosbagSource`` reading it into frames and
``ioi import rosbag`` writing the ioi-trace, and prints the seconds and frames per second.

    python bench/bench_import.py [--minutes 60] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from pathlib import Path


def write(path: Path, minutes: float, people: int = 5, rate: float = 30.0) -> int:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ioi_fsm.perception.importers.rosbag import typestore
    ts = typestore(True)
    T = ts.types
    ids = [f"p{i}" for i in range(people)]
    n = int(minutes * 60 * rate)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        tracked = w.add_connection("/humans/persons/tracked", "hri_msgs/msg/IdsList", typestore=ts)
        links = [w.add_connection(f"/humans/persons/{p}/face_id", "std_msgs/msg/String", typestore=ts)
                 for p in ids]
        for c, p in zip(links, ids):
            w.write(c, 1, ts.serialize_cdr(T["std_msgs/msg/String"](data=f"f{p}"), c.msgtype))
        for k in range(n):
            t = 1.0 + k / rate
            stamp = T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int((t % 1) * 1e9))
            trs = []
            for i, p in enumerate(ids):
                yaw = math.sin(t / 7 + i)
                trs.append(T["geometry_msgs/msg/TransformStamped"](
                    header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link"),
                    child_frame_id=f"face_f{p}",
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=2.0 + i * 0.3, y=i - 2.0, z=1.3),
                        rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                                  w=math.cos(yaw / 2)))))
            w.write(tf, int(t * 1e9),
                    ts.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=trs), tf.msgtype))
            msg = T["hri_msgs/msg/IdsList"](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
                                            ids=ids)
            w.write(tracked, int(t * 1e9) + 1000, ts.serialize_cdr(msg, tracked.msgtype))
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from ioi_fsm.cli import main as ioi_main
    from ioi_fsm.perception.importers.rosbag import RosbagSource
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        t0 = time.perf_counter()
        n = write(bag, args.minutes)
        written = time.perf_counter() - t0
        t0 = time.perf_counter()
        frames = sum(1 for _ in RosbagSource(bag))
        read = time.perf_counter() - t0
        t0 = time.perf_counter()
        code = ioi_main(["import", "rosbag", str(bag), "-o", str(Path(tmp) / "out.jsonl")])
        converted = time.perf_counter() - t0
        if code != 0:
            print("ioi import failed", file=sys.stderr)
            return 1
    res = {"minutes": args.minutes, "frames": frames, "messages": 2 * n, "write_s": round(written, 1),
           "read_s": round(read, 2), "import_s": round(converted, 2),
           "frames_per_s": round(frames / converted, 0),
           "machine": f"{platform.machine()}, Python {platform.python_version()}"}
    print(json.dumps(res) if args.json else "\n".join(f"{k:14s} {v}" for k, v in res.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
