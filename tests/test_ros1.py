"""ioi ros1 on a real ROS 1 master (Debian's ros-core, bound to 127.0.0.1): a trace played
from another process as ROS4HRI and HARK topics, the node's outputs recorded by `rosbag
record` and read back with the rosbags library (an implementation this project did not
write); a replay in a loop resets the node and gives the same events again."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ioi_fsm import Event, Program, builtin_spec
from ioi_fsm.adapters.ros1_node import DEBIAN_PYTHON_PATH

ROOT = Path(__file__).resolve().parents[1]
IOI = str(Path(sys.executable).with_name("ioi"))


def _ros_available() -> str | None:
    if shutil.which("rosmaster") is None or shutil.which("rosbag") is None:
        return "ROS 1 is not installed (as root, make sysdeps installs Debian's ros-core)"
    if not Path(DEBIAN_PYTHON_PATH, "rospy").is_dir():
        try:
            import rospy  # noqa: F401
        except ImportError:
            return "rospy is not installed"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def master(tmp_path_factory: pytest.TempPathFactory):
    why = _ros_available()
    if why:
        pytest.skip(why)
    home = tmp_path_factory.mktemp("ros_home")
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOSTNAME": "127.0.0.1", "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}
    proc = subprocess.Popen(["rosmaster", "--core", "-p", str(port), "-w", "3"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 20
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                pytest.fail("rosmaster did not start")
            time.sleep(0.1)
    yield env
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _trace(tmp: Path, until: float = 40.0, after: float = -1.0, name: str = "session") -> tuple[Path, list]:
    from ioi_fsm.perception.io.trace import TraceWriter
    from ioi_fsm.perception.simulation.simulator import make_session
    frames = [f for f in make_session(3).frames() if after < f[0] <= until]
    path = tmp / f"{name}.jsonl"
    with TraceWriter(path, meta={"test": "ros1"}) as w:
        for t, persons, sounds in frames:
            w.frame(t, persons, sounds)
    return path, frames


def _detections(frames) -> list[tuple[float, str, str]]:
    from ioi_fsm.perception.detectors.detector import Detector
    det = Detector(Program(builtin_spec("ioi")))
    out = []
    for f in frames:
        for e in det.process(f[0], f[1], f[2]):
            if isinstance(e, Event) and e.detected:
                out.append((round(f[0], 3), str(e.person), str(e.path)))
    return out


def _float32(frames: list, offset: float) -> list:
    """The frames a node sees of a trace played as ROS4HRI and HARK: what HARK's float32
    fields keep of the sounds (the bearings rounded as the importer rounds them)."""
    import numpy as np

    from ioi_fsm.perception.frame import Sound
    out = []
    for t, persons, sounds in frames:
        ss = [Sound(azimuth_deg=round(float(np.float32(s.azimuth_deg)), 3), power=float(np.float32(s.power)),
                    source_id=s.source_id) for s in sounds]
        out.append((t + offset, persons, ss))
    return out


def _record(env: dict, bag: Path) -> subprocess.Popen:
    proc = subprocess.Popen(["rosbag", "record", "--tcpnodelay", "-O", str(bag), "-e",
                             "/ioi/.*|/humans/.*|/tf|/HarkSource|/intents"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)                                 # it subscribes to what exists
    return proc


def _stop(proc: subprocess.Popen, timeout: float = 20) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


def _replay(env: dict, trace: Path) -> None:
    r = subprocess.run([IOI, "ros1-replay", str(trace), "--speed", "5", "--offset", "100",
                        "--subscribers", "2"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


LISTENER = r"""
import json, sys, time
sys.path.append("/usr/lib/python3/dist-packages")
import rospy
from std_msgs.msg import String
from ioi_fsm.adapters.ros_messages import ros1_classes
Level = ros1_classes()["hri_msgs/EngagementLevel"]
rospy.init_node("listener", disable_signals=True)
out = open(sys.argv[1], "w")
def write(rec):
    out.write(json.dumps(rec) + "\n")
    out.flush()
def on(pid):
    return lambda msg: write(["level", pid, msg.header.stamp.to_sec(), msg.level])
subs = [rospy.Subscriber(f"/humans/persons/{pid}/engagement_status", Level, on(pid), tcp_nodelay=True)
        for pid in sys.argv[2:]]
subs.append(rospy.Subscriber("/ioi/events", String, lambda m: write(["event", json.loads(m.data)]),
                             tcp_nodelay=True))
print("ready", flush=True)
try:
    while True:
        time.sleep(0.1)
except KeyboardInterrupt:
    out.close()
"""


def _listen(env: dict, path: Path, ids: list[str]) -> subprocess.Popen:
    """Events, and the engagement messages of these persons, subscribed before anyone
    publishes them (rosbag record finds a new topic only when it next polls the master)."""
    proc = subprocess.Popen([sys.executable, "-c", LISTENER, str(path), *ids], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _bag_outputs(bag: Path) -> dict:
    from rosbags.highlevel import AnyReader

    from ioi_fsm.perception.importers.rosbag import typestore
    out: dict = {"events": [], "intents": [], "engagement": {}, "state": [], "diagnostics": []}
    with AnyReader([bag], default_typestore=typestore(False)) as reader:
        for conn, _ns, raw in reader.messages():
            topic = conn.topic
            if not topic.startswith(("/ioi/", "/intents")) and not topic.endswith("/engagement_status"):
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            if topic == "/ioi/events":
                out["events"].append(json.loads(msg.data))
            elif topic == "/ioi/state":
                out["state"].append(msg.data)
            elif topic == "/ioi/diagnostics":
                out["diagnostics"].append(json.loads(msg.data))
            elif topic == "/intents":
                out["intents"].append(msg)
            else:
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                out["engagement"].setdefault(topic.split("/")[3], []).append((t, msg.level))
    return out


def test_node_on_a_real_master_publishes_the_detectors_decisions(master: dict, tmp_path: Path) -> None:
    from ioi_fsm.perception.importers.rosbag import RosbagSource
    trace, frames = _trace(tmp_path)
    expected = [(round(t + 100, 3), p, path) for t, p, path in _detections(frames)]
    assert expected, "the test session has IoIs in its first 40 s"
    settings = tmp_path / "robot.yaml"      # the trace's sounds are bearings: HARK's elevation 0 is none
    settings.write_text("format: ioi-settings\nversion: 1\nnode:\n  hark_elevation: false\n")
    node = subprocess.Popen([IOI, "ros1", "--duration", "300", "--settings", str(settings)], env=master,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        bags, heard = [], []
        ids = sorted({p.id for f in frames for p in f[1]})
        for k in range(2):          # the second pass goes back in time: a bag replayed in a loop
            bag, levels = tmp_path / f"run{k}.bag", tmp_path / f"levels{k}.jsonl"
            rec, listener = _record(master, bag), _listen(master, levels, ids)
            _replay(master, trace)
            time.sleep(1.0)
            _stop(rec)
            _stop(listener)
            bags.append(bag)
            heard.append(levels)
    finally:
        code = _stop(node)
        err = node.stderr.read() if node.stderr else ""
    assert code == 130, err
    assert "1 resets" in err and "time went back" in err, err
    # sounds the node could not place (they came after their frame was handed on: a loaded
    # machine) are in the bag but not in the node's frames: then a decision may move by a frame
    lossy = sum(int(n) for n in re.findall(r"(\d+) (?:unplaced|late)", err)) > 0
    slack = 0.25 if lossy else 0.15
    for bag, levels in zip(bags, heard):
        got = _bag_outputs(bag)
        in_bag = got["engagement"]      # a second recorder of the same topics
        got["engagement"] = {}
        for line in levels.read_text().splitlines():
            rec = json.loads(line)
            if rec[0] == "level":
                got["engagement"].setdefault(rec[1], []).append((rec[2], rec[3]))
        hits = [(round(e["t"], 3), e["person"], e["path"]) for e in got["events"] if e.get("detected")]
        # the node decided what the detector decides on the bag's recording of the topics
        # (read by the bag importer); against the trace itself, HARK's float32 fields can move
        # a decision by a frame
        offline = _detections(RosbagSource(bag, hark_elevation=False))
        if lossy:
            assert [h[1:] for h in hits] == [o[1:] for o in offline], (hits, offline, err[-2000:])
            assert all(abs(a[0] - b[0]) <= slack for a, b in zip(hits, offline)), (hits, offline, err[-2000:])
        else:
            assert hits == offline, (hits, offline, err[-2000:])
        imported = bag.with_suffix(".jsonl")        # the same through `ioi import rosbag --hark-bearings`
        r = subprocess.run([IOI, "import", "rosbag", str(bag), "--hark-bearings", "-o", str(imported)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        from ioi_fsm.perception.io.sources import open_source
        assert _detections(open_source(imported)) == offline
        assert [(p, path) for _t, p, path in hits] == [(p, path) for _t, p, path in expected]
        assert all(abs(a[0] - b[0]) <= slack for a, b in zip(hits, expected)), (hits, expected)
        assert len(got["intents"]) == len(expected)
        for intent, (_t, person, _path) in zip(got["intents"], hits):
            assert intent.intent == "__intent_engage_with__"
            assert json.loads(intent.data) == {"recipient": person}
        for t, person, _path in hits:
            levels = got["engagement"][person]
            # ENGAGED at the IoI, heard by the listener or by rosbag record (either connection
            # can miss a message published as it is being set up; the node advertises a
            # person's topic when the person is first tracked, so an IoI at once is heard)
            seen = sorted(levels + in_bag.get(person, []))
            assert any(lv == 3 and abs(ts - t) < 1e-3 for ts, lv in seen), \
                (t, person, [x for x in seen if abs(x[0] - t) < 1.0])
            first = min(h[0] for h in hits if h[1] == person)
            assert all(lv != 3 for ts, lv in levels if ts < first - 1e-3)
        assert "ioi" in got["state"]            # the robot-level state reached IoI
        assert got["diagnostics"] and got["diagnostics"][-1]["malformed"] == 0


def test_a_node_killed_and_restarted_goes_on_from_its_snapshot(master: dict, tmp_path: Path) -> None:
    """Killed (SIGKILL) 0.8 s after an IoI, restarted on the same snapshot: no IoI is lost, and
    none is repeated (a fresh detector would detect the same person again 0.4 s later)."""
    _trace(tmp_path, until=40.0)
    first, _ = _trace(tmp_path, until=6.5, name="first")
    second, _ = _trace(tmp_path, after=6.5, until=40.0, name="second")
    _p, frames = _trace(tmp_path, until=40.0)
    expected = [(round(t, 3), p, path) for t, p, path in _detections(_float32(frames, 100.0))]
    settings = tmp_path / "robot.yaml"
    settings.write_text("format: ioi-settings\nversion: 1\nnode:\n  hark_elevation: false\n")
    snap = tmp_path / "state.json"
    cmd = [IOI, "ros1", "--duration", "120", "--settings", str(settings), "--snapshot", str(snap)]
    events = tmp_path / "events.jsonl"
    listener = _listen(master, events, [])
    try:
        node = subprocess.Popen(cmd, env=master, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        r = subprocess.run([IOI, "ros1-replay", str(first), "--speed", "5", "--offset", "100"], env=master,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        time.sleep(1.5)                       # idle: the node saves its state
        node.kill()                           # a crash: no chance to save anything more
        node.wait(10)
        assert json.loads(snap.read_text())["format"] == "ioi-node"
        node = subprocess.Popen(cmd, env=master, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        r = subprocess.run([IOI, "ros1-replay", str(second), "--speed", "5", "--offset", "100"], env=master,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        time.sleep(1.0)
        assert _stop(node) == 130
        err = node.stderr.read() if node.stderr else ""
    finally:
        _stop(listener)
    assert "restored from" in err and "2 persons held" in err, err
    got = [rec[1] for rec in map(json.loads, events.read_text().splitlines()) if rec[0] == "event"]
    hits = [(round(e["t"], 3), e["person"], e["path"]) for e in got if e.get("detected")]
    assert hits == expected, (hits, expected)


def test_bad_options_are_one_line_before_ros_is_touched(tmp_path: Path) -> None:
    bad_snap = tmp_path / "snap.json"
    bad_snap.write_text("{not json")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    env = {**os.environ, "ROS_HOME": str(tmp_path / "ros"), "ROS_MASTER_URI": "http://127.0.0.1:9"}
    cases = [
        (["--name", "x/y"], 2, "a node's name"),
        (["a:=b:=c"], 2, "a remapping is FROM:=TO"),
        (["_robot_frame:=odom"], 2, "private parameters are not read"),
        (["--snapshot", str(tmp_path / "nowhere" / "s.json")], 2, "does not exist"),
        (["--snapshot", str(bad_snap), "--settings-check"], 2, "snap.json: not JSON"),
        (["--snapshot", "/dev/zero", "--settings-check"], 2, "longer than"),
        (["--snapshot", str(fifo), "--settings-check"], 2, "not a regular file"),
        (["--settings", str(fifo), "--settings-check"], 2, "not a regular file"),
        (["--hark-topic", "1abc", "--settings-check"], 2, "not a ROS topic name"),
        (["--robot-frame", "base link", "--settings-check"], 2, "not a TF frame name"),
    ]
    if _ros_available() is None:
        cases += [(["--wait-master", "0"], 3, "no ROS master at http://127.0.0.1:9")]
    for args, code, text in cases:
        r = subprocess.run([IOI, "ros1", *args], env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == code and text in r.stderr, (args, r.returncode, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    if _ros_available() is None:
        r = subprocess.run([IOI, "ros1", "--wait-master", "0"], env={**env, "ROS_MASTER_URI": "garbage"},
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 3 and "is not a master's address" in r.stderr and "Traceback" not in r.stderr
