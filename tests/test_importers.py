"""Importers of what robots record (ODAS's JSON stream, HARK's HarkSource messages) as frame
sources and through ``ioi import``; the samples follow the formats' documentation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from ioi_fsm.cli import main
from ioi_fsm.perception.errors import TraceError
from ioi_fsm.perception.importers.hark import HarkSource
from ioi_fsm.perception.importers.odas import OdasSource

ROOT = Path(__file__).resolve().parents[1]


def _sst(stamp: int, *src: dict) -> str:
    return json.dumps({"timeStamp": stamp, "src": list(src)}, indent=4) + "\n"


def test_odas_sst_and_ssl(tmp_path: Path) -> None:
    frames = list(OdasSource(ROOT / "docs" / "examples" / "odas_sst.json"))
    assert [t for t, _p, _s in frames] == [0.08, 0.088]
    (a,), (b,) = frames[0][2], frames[1][2]          # the empty slot and the quiet source dropped
    assert a.source_id == 3 and a.onset and not b.onset and a.power == 0.98
    assert a.direction == pytest.approx((0.94, 0.342, 0.0))
    turned = list(OdasSource(ROOT / "docs" / "examples" / "odas_sst.json", yaw_deg=90.0))[0][2][0]
    assert turned.direction == pytest.approx((-0.342, 0.94, 0.0))
    ssl = tmp_path / "ssl.odas"
    ssl.write_text(_sst(0, {"x": 1.0, "y": 0.0, "z": 0.0, "E": 0.9},
                        {"x": 0.0, "y": 1.0, "z": 0.0, "E": 0.1}))
    ((_t, _p, (s,)),) = list(OdasSource(ssl))
    assert s.source_id is None and s.power == 0.9


def test_odas_stream_across_chunks_and_bad_objects(tmp_path: Path) -> None:
    """Thousands of objects (well past the reader's 64 KB chunks) in order; a malformed one
    is named by its number, or skipped and counted."""
    path = tmp_path / "long.odas"
    path.write_text("".join(_sst(k, {"id": 1 + k % 3, "tag": "dynamic", "x": math.cos(k / 50),
                                    "y": math.sin(k / 50), "z": 0.0, "activity": 0.9}) for k in range(3000)))
    assert path.stat().st_size > 4 * 65536
    frames = list(OdasSource(path))
    assert len(frames) == 3000 and frames[-1][0] == pytest.approx(2999 / 125)
    bad = tmp_path / "bad.odas"
    broken = '{"timeStamp": 1, "src": [{"id": 2, "x": "a", "y": 0, "z": 0}]}\n'
    bad.write_text(_sst(0) + broken + _sst(2) + "{oops")
    with pytest.raises(TraceError, match="object 2: not an ODAS SSL/SST object"):
        list(OdasSource(bad))
    src = OdasSource(bad, skip_bad_lines=True)
    with pytest.raises(TraceError, match="object 4: not JSON"):
        list(src)
    bad.write_text(_sst(5) + _sst(3))
    with pytest.raises(TraceError, match="backwards"):
        list(OdasSource(bad))


def test_hark_messages(tmp_path: Path) -> None:
    sample = ROOT / "docs" / "examples" / "hark_sources.yaml"
    frames = list(HarkSource(sample))
    assert frames[0][0] == pytest.approx(1700000000.5) and frames[1][2] == []
    (s,) = frames[0][2]
    assert (s.azimuth_deg, s.elevation_deg, s.power, s.source_id, s.onset) == (25.0, 0.0, 28.5, 3, True)
    assert [t for t, _p, _s in HarkSource(sample, relative=True)] == [0.0, 0.1]
    assert list(HarkSource(sample, yaw_deg=170.0))[0][2][0].azimuth_deg == -165.0
    bad = tmp_path / "bad.hark"
    bad.write_text(sample.read_text() + "header:\n  stamp: {secs: x, nsecs: 0}\nsrc: []\n---\n")
    with pytest.raises(TraceError, match="message 3: not a HarkSource message"):
        list(HarkSource(bad))
    bad.write_text("a: [\n")
    with pytest.raises(TraceError, match="not YAML"):
        list(HarkSource(bad))


def test_ioi_import_and_the_commands_read_them(tmp_path: Path, capsys) -> None:
    out = tmp_path / "odas.jsonl"
    assert main(["import", "odas", str(ROOT / "docs" / "examples" / "odas_sst.json"), "-o", str(out),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"output": str(out), "frames": 2, "sounds": 2, "persons": 0,
                                                   "skipped": 0, "notes": []}
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert lines[0]["meta"]["format"] == "odas" and lines[1]["sounds"][0]["source_id"] == 3
    hark = ROOT / "docs" / "examples" / "hark_sources.yaml"
    assert main(["eval", str(hark), "--format", "hark", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 2
    for argv, words in [(["import", "hark", "x.hark", "--rate-hz", "100"], "odas options"),
                        (["import", "odas", "x.odas", "--relative"], "hark option"),
                        (["import", "odas", str(out), "-o", str(out)], "one of the inputs")]:
        assert main(argv) == 2
        assert words in capsys.readouterr().err


def _body(body_id: int, head_mm: tuple[float, float, float], facing: tuple[float, float, float]) -> dict:
    """A body of the SDK's JSON: 32 joints in the depth camera's frame (mm; x right, y down, z
    forward), the face's joints placed around the head so that it faces ``facing``."""
    import numpy as np
    joints = np.zeros((32, 3))
    h = np.asarray(head_mm, dtype=float)
    f = np.asarray(facing, dtype=float) / np.linalg.norm(facing)
    side = np.cross(f, [0.0, -1.0, 0.0])      # the person's left, up being -y
    side /= np.linalg.norm(side)
    joints[26] = h
    joints[27] = h + 90 * f                  # nose
    joints[29] = h + 75 * side - 10 * f      # ear, left
    joints[31] = h - 75 * side - 10 * f      # ear, right
    joints[3] = h + [0, 150, 0]              # neck
    return {"body_id": body_id, "joint_positions": joints.tolist(),
            "joint_orientations": [[1.0, 0.0, 0.0, 0.0]] * 32}


def test_kinect_bodies(tmp_path: Path, capsys) -> None:
    """Two people 2 m in front of the camera: one faces it (yaw and pitch 0 off the line of
    sight, though 0.8 m to the side), the other looks 40 deg away; positions in the robot
    frame; a body without its face joints has no face fields."""
    import numpy as np
    left = np.array([-800.0, 0.0, 2000.0])           # 0.8 m to the camera's left (optical -x)
    doc = {"k4abt_sdk_version": "1.1.2", "source_file": "x.mkv", "joint_names": [], "bone_list": [],
           "frames": [{"timestamp_usec": 1_000_000 + 33_333 * k, "frame_id": k, "num_bodies": 2,
                       "bodies": [_body(1, tuple(left), tuple(-left)),
                                  _body(2, (300.0, 0.0, 2500.0), (math.sin(math.radians(40)) * -1, 0.0,
                                                                  -math.cos(math.radians(40))))]}
                      for k in range(3)]}
    noface = _body(3, (0.0, 0.0, 3000.0), (0.0, 0.0, -1.0))
    for j in (27, 29, 31):
        noface["joint_positions"][j] = [0.0, 0.0, 0.0]
    doc["frames"][2]["bodies"].append(noface)
    path = tmp_path / "bodies.k4abt.json"
    path.write_text(json.dumps(doc))
    from ioi_fsm.perception.importers.kinect import KinectBodies
    from ioi_fsm.perception.vision.camera import CameraPose
    frames = list(KinectBodies(path, pose=CameraPose((0.0, 0.0, 1.2))))
    assert [t for t, _p, _s in frames] == pytest.approx([1.0, 1.033333, 1.066666])
    a, b = frames[0][1]
    assert a.id == "k1" and a.position == pytest.approx((2.0, 0.8, 1.2))
    assert abs(a.yaw_deg) < 0.01 and abs(a.pitch_deg) < 0.01
    # b looks 40 deg clockwise of the camera's axis from 6.8 deg clockwise of it: 33.2 off its
    # line of sight
    assert b.yaw_deg == pytest.approx(-(40 - math.degrees(math.atan2(0.3, 2.5))), abs=0.05)
    assert frames[2][1][2].yaw_deg is None and frames[2][1][2].position == pytest.approx((3.0, 0.0, 1.2))
    out = tmp_path / "k.jsonl"
    assert main(["import", "kinect", str(path), "--camera-pose", "0,0,1.2", "-o", str(out)]) == 0
    assert main(["eval", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["person_frames"] == 7
    broken = {"body_id": 1, "joint_positions": [[0, 0]]}
    path.write_text(json.dumps({"frames": [{"timestamp_usec": 0, "bodies": [broken]}]}))
    with pytest.raises(TraceError, match="frame 1: not a body tracking frame"):
        list(KinectBodies(path))


def _write_bag(path: Path, ros2: bool) -> None:
    """A bag as a ROS4HRI robot records it, written by the rosbags library: the camera 1.2 m up
    on base_link (static), person p1's face f1 2 m ahead and 0.5 m to the left looking at the
    camera, then turned 45 deg away; her voice v1 speaks from 1 s to 2 s; 30 frames at 10 Hz."""
    import numpy as np
    from rosbags.typesys import Stores

    from ioi_fsm.perception.importers.rosbag import typestore
    ts = typestore(ros2)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]

    def header(t: float, frame: str) -> object:
        stamp = Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        return Header(stamp=stamp, frame_id=frame) if ros2 else Header(seq=0, stamp=stamp, frame_id=frame)

    def transform(t: float, parent: str, child: str, p: tuple, yaw: float) -> object:
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        v = T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2])
        return T["geometry_msgs/msg/TransformStamped"](header=header(t, parent), child_frame_id=child,
                                                      transform=T["geometry_msgs/msg/Transform"](translation=v,
                                                                                                 rotation=q))
    if ros2:
        from rosbags.rosbag2 import StoragePlugin, Writer
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    else:
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
    del Stores, np
    with writer:
        conns = {}
        for topic, kind in [("/tf", "tf2_msgs/msg/TFMessage"), ("/tf_static", "tf2_msgs/msg/TFMessage"),
                            ("/humans/persons/tracked", "hri_msgs/msg/IdsList"),
                            ("/humans/persons/p1/face_id", "std_msgs/msg/String"),
                            ("/humans/persons/p1/voice_id", "std_msgs/msg/String"),
                            ("/humans/voices/v1/is_speaking", "std_msgs/msg/Bool")]:
            conns[topic] = writer.add_connection(topic, kind, typestore=ts)

        def put(topic: str, t: float, msg: object) -> None:
            ser = ts.serialize_cdr if ros2 else ts.serialize_ros1
            writer.write(conns[topic], int(t * 1e9), ser(msg, conns[topic].msgtype))
        TF = T["tf2_msgs/msg/TFMessage"]
        put("/tf_static", 0.01, TF(transforms=[transform(0.0, "base_link", "camera", (0.0, 0.0, 1.2), 0.0)]))
        put("/humans/persons/p1/face_id", 0.02, T["std_msgs/msg/String"](data="f1"))
        put("/humans/persons/p1/voice_id", 0.02, T["std_msgs/msg/String"](data="v1"))
        face_at = (2.0, 0.5, 0.0)        # in the camera's frame (REP 103 axes here)
        to_cam = math.atan2(-0.5, -2.0)
        for k in range(30):
            t = 1.0 + k / 10
            yaw = to_cam if k < 15 else to_cam + math.radians(45)
            put("/tf", t, TF(transforms=[transform(t, "camera", "face_f1", face_at, yaw),
                                         transform(t, "camera", "voice_v1", face_at, 0.0)]))
            tracked = T["hri_msgs/msg/IdsList"](header=header(t, ""), ids=["p1"])
            put("/humans/persons/tracked", t + 0.001, tracked)
            if k in (5, 15):
                put("/humans/voices/v1/is_speaking", t, T["std_msgs/msg/Bool"](data=k == 5))


@pytest.mark.parametrize("ros2", [True, False], ids=["ros2-mcap", "ros1"])
def test_rosbag_with_ros4hri_topics(tmp_path: Path, ros2: bool, capsys) -> None:
    pytest.importorskip("rosbags")
    from ioi_fsm.perception.importers.rosbag import RosbagSource
    bag = tmp_path / ("bag2" if ros2 else "x.bag")
    _write_bag(bag, ros2)
    src = RosbagSource(bag)
    frames = list(src)
    assert len(frames) == 30 and frames[0][0] == pytest.approx(1.0)
    p = frames[0][1][0]
    assert p.id == "p1" and p.position == pytest.approx((2.0, 0.5, 1.2))
    assert abs(p.yaw_deg) < 0.01 and abs(p.pitch_deg) < 0.01           # looking at the camera
    assert frames[20][1][0].yaw_deg == pytest.approx(45.0, abs=0.01)   # turned 45 deg away
    speaking = [t for t, _p, s in frames if s]
    assert speaking[0] == pytest.approx(1.5) and speaking[-1] == pytest.approx(2.4)
    s = frames[5][2][0]
    assert s.source_id == "v1" and s.onset and s.direction == pytest.approx(
        tuple(v / math.hypot(2.0, 0.5, 1.2) for v in (2.0, 0.5, 1.2)))
    assert src.unplaced == 0 and src.notes() == [] and "/tf" in src.meta["topics"]
    if ros2:    # a ROS 2 bag is a folder: the commands take it as one recording, found by its metadata
        assert main(["eval", str(bag), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["person_frames"] == 30
    out = tmp_path / "t.jsonl"
    assert main(["import", "rosbag", str(bag), "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["eval", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["person_frames"] == 30
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(TraceError, match="not a readable ROS bag"):
        list(RosbagSource(tmp_path / "junk.bag"))


def test_importers_refuse_and_count_what_is_wrong(tmp_path: Path, capsys) -> None:
    """The hostile review's cases: an output inside a ROS 2 bag folder; YAML aliases that would
    expand a value; text that is not UTF-8; a Kinect body id that is not an integer; a body
    without its head joint (counted); a message of another type on a topic that is read
    (counted)."""
    pytest.importorskip("rosbags")
    bag = tmp_path / "bag2"
    _write_bag(bag, True)
    mcap = next(bag.glob("*.mcap"))
    before = mcap.read_bytes()
    assert main(["import", "rosbag", str(bag), "-o", str(mcap)]) == 2
    assert "inside the recording's folder" in capsys.readouterr().err and mcap.read_bytes() == before
    laughs = tmp_path / "l.hark"
    rows = ["a: &a [1,2,3,4,5,6,7,8,9]"] + [f"{c}: &{c} [{', '.join(['*' + p] * 9)}]"
                                           for p, c in zip("abcdef", "bcdefg")]
    laughs.write_text("\n".join(rows) + "\nheader: {stamp: {secs: 1, nsecs: 0}}\n"
                      "src: [{id: 1, power: 1, azimuth: *g, elevation: 0}]\n")
    with pytest.raises(TraceError, match="azimuth is not a number"):
        list(HarkSource(laughs))
    junk = tmp_path / "j.odas"
    junk.write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(TraceError, match="not UTF-8"):
        list(OdasSource(junk))
    from ioi_fsm.perception.importers.kinect import KinectBodies
    k = tmp_path / "b.k4abt.json"
    head_missing = _body(2, (0.0, 0.0, 2000.0), (0.0, 0.0, -1.0))
    head_missing["joint_positions"][26] = [0.0, 0.0, 0.0]
    k.write_text(json.dumps({"frames": [{"timestamp_usec": 0, "bodies": [head_missing]}]}))
    src = KinectBodies(k)
    assert list(src)[0][1] == [] and src.notes() == ["1 bodies left out: their HEAD joint is missing"]
    float_id = {**head_missing, "body_id": 1.7}
    k.write_text(json.dumps({"frames": [{"timestamp_usec": 0, "bodies": [float_id]}]}))
    with pytest.raises(TraceError, match="body_id is not an integer"):
        list(KinectBodies(k))
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ioi_fsm.perception.importers.rosbag import RosbagSource, typestore
    ts = typestore(True)
    odd = tmp_path / "odd"
    with Writer(odd, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/humans/persons/tracked", "std_msgs/msg/Int32", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/Int32"](data=3), c.msgtype))
    src = RosbagSource(odd)
    assert list(src) == [] and src.notes() == [
        "1 messages on /humans/persons/tracked (std_msgs/msg/Int32, not hri_msgs/msg/IdsList) ignored"]


def test_odas_from_its_socket_sink(tmp_path: Path) -> None:
    """ODAS connects to the address its socket sink names and streams its JSON objects: `ioi
    import odas tcp://127.0.0.1:PORT` listens there and writes what the file gives."""
    import socket
    import subprocess
    import sys
    import time
    sample = ROOT / "docs" / "examples" / "odas_sst.json"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out, ref = tmp_path / "live.jsonl", tmp_path / "file.jsonl"
    ioi = str(Path(sys.executable).with_name("ioi"))
    proc = subprocess.Popen([ioi, "import", "odas", f"tcp://127.0.0.1:{port}", "-o", str(out)],
                            stderr=subprocess.PIPE, text=True)
    data = sample.read_bytes()
    deadline = time.monotonic() + 20
    while True:
        try:
            conn = socket.create_connection(("127.0.0.1", port), timeout=1)
            break
        except OSError:
            assert time.monotonic() < deadline and proc.poll() is None, "the importer did not listen"
            time.sleep(0.05)
    with conn:
        for k in range(0, len(data), 7):          # in small pieces, as a stream comes
            conn.sendall(data[k:k + 7])
    assert proc.wait(20) == 0, proc.stderr.read() if proc.stderr else ""
    assert main(["import", "odas", str(sample), "-o", str(ref)]) == 0
    frames = [line for line in out.read_text().splitlines() if '"t"' in line]
    assert frames and frames == [line for line in ref.read_text().splitlines() if '"t"' in line]
    with pytest.raises(TraceError, match="expected tcp://HOST:PORT"):
        list(OdasSource("tcp://nowhere"))


def test_odas_from_a_named_pipe_stopped_by_ctrl_c_keeps_what_came(tmp_path: Path) -> None:
    """ODAS writing into a FIFO is a live stream: each object is read as soon as it has come (not
    once 64 KB have), and stopped by Ctrl-C, `ioi import odas FIFO -o FILE` keeps the frames that
    came in a whole trace (exit 130), as from its socket sink."""
    import os
    import signal
    import subprocess
    import sys
    import time
    fifo = tmp_path / "odas.fifo"
    os.mkfifo(fifo)
    assert OdasSource(fifo).live and not OdasSource(ROOT / "docs" / "examples" / "odas_sst.json").live
    out = tmp_path / "live.jsonl"
    ioi = str(Path(sys.executable).with_name("ioi"))
    proc = subprocess.Popen([ioi, "import", "odas", str(fifo), "-o", str(out)], stderr=subprocess.PIPE,
                            text=True)
    with open(fifo, "wb") as w:                      # blocks until the importer opens it
        w.write((ROOT / "docs" / "examples" / "odas_sst.json").read_bytes())
        w.flush()
        time.sleep(2.0)                              # the pipe still open: more could come
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=30)[1]
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
    assert main(["eval", str(out)]) == 0             # whole: its end record counts its frames
    assert out.read_text().count('"t":') == 2
