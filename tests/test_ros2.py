"""ioi ros2 over DDS (cyclonedds): every message type's CDR bytes against the rosbags
library's serializer, and the node on a simulated session played by `ioi ros2-replay`, both
in a network namespace of their own (only loopback; never multicast on a real network)."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_ros1 import _detections, _float32, _trace

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

BIN = Path(sys.executable).parent


def _store():
    from rosbags.typesys import get_types_from_msg

    from ioi_fsm.adapters.ros_messages import DEFINITIONS
    from ioi_fsm.perception.importers.rosbag import typestore
    store = typestore(True)
    types: dict = {}
    for name, text in DEFINITIONS.items():
        types.update(get_types_from_msg(text, name.replace("/", "/msg/")))
    store.register({k: v for k, v in types.items() if k not in store.types})
    return store


def _samples() -> dict:
    from ioi_fsm.adapters.ros2_idl import TYPES as T
    h = T["std_msgs/Header"](stamp=T["builtin_interfaces/Time"](sec=1_700_000_123, nanosec=999_999_999),
                             frame_id="base_link")
    tr = T["geometry_msgs/TransformStamped"](
        header=h, child_frame_id="face_p1",
        transform=T["geometry_msgs/Transform"](
            T["geometry_msgs/Vector3"](1.5, -0.25, 1.125),
            T["geometry_msgs/Quaternion"](0.0, 0.0, math.sin(0.4), math.cos(0.4))))
    return {
        "std_msgs/String": T["std_msgs/String"](data="état ü"),
        "std_msgs/Bool": T["std_msgs/Bool"](data=True),
        "tf2_msgs/TFMessage": T["tf2_msgs/TFMessage"](transforms=[tr, tr]),
        "hri_msgs/IdsList": T["hri_msgs/IdsList"](header=h, ids=["p1", "p22", ""]),
        "hri_msgs/EngagementLevel": T["hri_msgs/EngagementLevel"](header=h, level=3),
        "hri_actions_msgs/Intent": T["hri_actions_msgs/Intent"](intent="__intent_engage_with__",
                                                               data='{"recipient": "p1"}', source="p1",
                                                               modality="__modality_speech__", priority=128,
                                                               confidence=0.75),
        "hark_msgs/HarkSource": T["hark_msgs/HarkSource"](header=h, count=7, exist_src_num=2, src=[
            T["hark_msgs/HarkSourceVal"](id=3, power=30.5, x=1.0, y=0.0, z=0.0, azimuth=0.0,
                                         elevation=0.0),
            T["hark_msgs/HarkSourceVal"](id=4, power=-2.5, x=0.0, y=1.0, z=0.0, azimuth=90.0,
                                         elevation=12.5)]),
    }


def test_every_message_type_is_byte_for_byte_the_rosbags_serializers() -> None:
    store = _store()
    for name, msg in _samples().items():
        ours = msg.serialize()
        theirs = store.deserialize_cdr(ours, name.replace("/", "/msg/"))
        assert store.serialize_cdr(theirs, name.replace("/", "/msg/")).tobytes() == ours, name
        assert type(msg).deserialize(ours) == msg, name
    raw = _samples()["tf2_msgs/TFMessage"].serialize()
    tf = store.deserialize_cdr(raw, "tf2_msgs/msg/TFMessage")
    assert tf.transforms[1].child_frame_id == "face_p1"
    assert tf.transforms[0].header.stamp.nanosec == 999_999_999


LISTEN = r"""
import json, os, sys, time
from ioi_fsm.adapters.ros2_node import loopback_config, _Dds
loopback_config()
d = _Dds()
names = ["/ioi/events", "/intents", "/ioi/state"]
names += [f"/humans/persons/{p}/engagement_status" for p in sys.argv[3:]]
def kind(n):
    if n == "/intents":
        return "hri_actions_msgs/Intent"
    return "hri_msgs/EngagementLevel" if "engagement" in n else "std_msgs/String"
readers = {n: d.sub.DataReader(d.dp, d.topic(n, kind(n)), qos=d.qos(n == "/ioi/state")) for n in names}
# until the script says the replay has ended (a file appears) and a second more has passed to
# drain what is in flight, or 120 s: a fixed time once ended before a slow replay under load
stop, end, drained = sys.argv[2], time.monotonic() + 120.0, None
with open(sys.argv[1], "w") as out:
    print("ready", flush=True)
    while time.monotonic() < end and (drained is None or time.monotonic() < drained):
        if drained is None and os.path.exists(stop):
            drained = time.monotonic() + 1.0
        for n, r in readers.items():
            for s in r.take(N=100):
                if not s.sample_info.valid_data:     # a writer gone (the replay ended)
                    continue
                if "engagement" in n:
                    rec = [n.split("/")[3], s.header.stamp.sec + s.header.stamp.nanosec * 1e-9, s.level]
                elif n == "/intents":
                    rec = [s.intent, s.data]
                else:
                    rec = s.data
                out.write(json.dumps([n, rec]) + "\n")
        time.sleep(0.01)
"""

SCRIPT = """
set -e
ip link set lo up
{bin}/ioi ros2 --loopback --duration 60 --settings {settings} > {tmp}/node.out 2> {tmp}/node.err &
NODE=$!
for k in 0 1; do
  {python} -c "$LISTEN" {tmp}/heard$k.jsonl {tmp}/stop$k {ids} > {tmp}/listen$k.out &
  L=$!
  sleep 1.5
  {bin}/ioi ros2-replay {trace} --loopback --speed 5 --offset 100 2> {tmp}/replay$k.err
  touch {tmp}/stop$k
  wait $L
done
kill -TERM $NODE
wait $NODE || echo "node exit $?" > {tmp}/node.code
"""


def _netns() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (iproute2) is missing"
    r = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, text=True)
    return None if r.returncode == 0 else f"no network namespace here ({r.stderr.strip()[:80]})"


def test_ros2_node_over_dds_in_its_own_network_namespace(tmp_path: Path) -> None:
    why = _netns()
    if why:
        pytest.skip(why)
    trace, frames = _trace(tmp_path)
    settings = tmp_path / "robot.yaml"
    settings.write_text("format: ioi-settings\nversion: 1\nnode:\n  hark_elevation: false\n")
    ids = sorted({p.id for f in frames for p in f[1]})
    script = SCRIPT.format(bin=BIN, python=sys.executable, settings=settings, tmp=tmp_path, trace=trace,
                           ids=" ".join(ids))
    path = f"/usr/sbin:/sbin:{os.environ.get('PATH', '')}"
    env = {**os.environ, "LISTEN": LISTEN, "PATH": path}
    r = subprocess.run(["unshare", "-n", "sh", "-c", script], env=env, capture_output=True, text=True,
                       timeout=240)
    err = (tmp_path / "node.err").read_text()
    assert r.returncode == 0, r.stderr + err
    assert "time went back" in err and "1 resets" in err, err
    expected = [(round(t, 3), p, path) for t, p, path in _detections(_float32(frames, 100.0))]
    assert expected
    for k in (0, 1):
        heard = [json.loads(line) for line in (tmp_path / f"heard{k}.jsonl").read_text().splitlines()]
        events = [json.loads(rec) for topic, rec in heard if topic == "/ioi/events"]
        hits = [(round(e["t"], 3), e["person"], e["path"]) for e in events if e.get("detected")]
        assert hits == expected, (k, hits, expected)
        intents = [rec for topic, rec in heard if topic == "/intents"]
        assert [json.loads(d)["recipient"] for _i, d in intents] == [p for _t, p, _x in expected]
        levels = [rec for topic, rec in heard if topic.endswith("/engagement_status")]
        for t, person, _path in hits:
            assert any(p == person and lv == 3 and abs(ts - t) < 1e-3 for p, ts, lv in levels)
        first = {p: min(t for t, q, _x in hits if q == p) for _t, p, _x in hits}
        assert all(lv != 3 for p, ts, lv in levels if p in first and ts < first[p] - 1e-3)


def test_a_bad_domain_id_is_one_line() -> None:
    for value in ("abc", "999", "-1"):
        r = subprocess.run([str(BIN / "ioi"), "ros2", "--settings-check"], capture_output=True, text=True,
                           env={**os.environ, "ROS_DOMAIN_ID": value}, timeout=60)
        assert r.returncode == 2 and "ROS_DOMAIN_ID" in r.stderr and "Traceback" not in r.stderr, r.stderr
