"""What the ROS nodes share, without a running ROS: frames to ROS4HRI messages and back,
flat memory over ten thousand track ids, node options from a settings file, and the message
classes generated with genpy checked against the rosbags library's definitions and bytes."""

from __future__ import annotations

import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from ioi_fsm.adapters.ros4hri_frames import FrameMessages
from ioi_fsm.adapters.ros_messages import DEFINITIONS, ros1_message_text
from ioi_fsm.adapters.ros_options import NodeOptions
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.importers.ros4hri import Ros4hri
from ioi_fsm.perception.importers.tf_buffer import matrix
from ioi_fsm.perception.simulation.simulator import make_session


def _feed(state: Ros4hri, fm: FrameMessages, tb: float) -> None:
    for child, p, q in fm.transforms:
        state.transform("base_link", child, fm.t, matrix(p, q))
    for pid in fm.ids:
        state.link(pid, "face_id", tb, pid)


def test_frames_to_ros4hri_and_back_keep_position_and_head_direction() -> None:
    frames = list(make_session(5).frames())[:400]
    state = Ros4hri(hark_elevation=False)
    compared = 0
    for t, persons, sounds in frames:
        fm = FrameMessages.of(t + 1.0, persons, sounds)
        _feed(state, fm, t + 1.0)
        back, _ = state.frame(t + 1.0, t + 1.0, fm.ids)
        assert [b.id for b in back] == [p.id for p in persons]
        for p, b in zip(persons, back):
            assert np.allclose(b.position, p.position, atol=1e-4)
            if p.yaw_deg is not None:
                assert abs(b.yaw_deg - p.yaw_deg) < 0.02 and abs(b.pitch_deg - p.pitch_deg) < 0.02
                compared += 1
            else:
                assert b.yaw_deg is None
    assert compared > 300


def test_ten_thousand_track_ids_at_flat_memory() -> None:
    """A person at a time, each tracked for 0.3 s at 10 Hz with a face, a voice and HARK: what
    the state holds stays bounded when the node forgets now and then."""
    state = Ros4hri(max_persons=200)

    def run(first: int, last: int) -> None:
        t = first * 1.0
        for k in range(first, last):
            pid = f"p{k}"
            for i in range(3):
                t = k + i / 10
                state.transform("base_link", f"face_{pid}", t, matrix((2, 0, 1.2), (0, 0, 1, 0)))
                state.link(pid, "face_id", t, pid)
                state.link(pid, "voice_id", t, f"v{k}")
                state.speaks(f"v{k}", t, i % 2 == 0)
                state.hark_message(t, "", [(k, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)])
                state.frame(t, t, [pid])
            state.forget(t - 2.0)

    run(0, 1000)
    tracemalloc.start()
    run(1000, 2000)
    at_2k = tracemalloc.get_traced_memory()[0]
    run(2000, 10000)
    at_10k = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert state.size() < 1000
    assert len(state.links["face_id"]) == 200 and len(state.speaking) == 200
    assert at_10k < 1.2 * at_2k + 200_000, (at_2k, at_10k)


def test_node_options_from_a_settings_file(tmp_path: Path) -> None:
    from ioi_fsm.perception.frontend.settings_file import Settings
    f = tmp_path / "robot.yaml"
    f.write_text("format: ioi-settings\nversion: 1\nnode:\n  robot_frame: base_footprint\n"
                 "  target: 0,0,1.0\n  hark_elevation: false\n")
    s = Settings.load(f)
    o = NodeOptions().with_text(dict(s.node), source=str(f))
    assert (o.robot_frame, o.target, o.hark_elevation) == ("base_footprint", (0.0, 0.0, 1.0), False)
    assert "node:" in s.to_text()
    f.write_text("format: ioi-settings\nversion: 1\nnode:\n  robot_frame: base_link\n  reorder: 2\n")
    with pytest.raises(SettingError, match=r"robot.yaml:5 node.reorder: unknown node option"):
        NodeOptions().with_text(dict(Settings.load(f).node), source=str(f))
    for bad, why in (("max_age: -1", "seconds from 0 to 1e6"), ("jump_s: 1e7", "seconds from 0 to 1e6"),
                     ("hark_topic: bad//topic", "not a ROS topic name"), ("queue_size: 0", "whole number"),
                     ("hark_elevation: maybe", "true or false"), ("target: 1,2", "x,y,z"),
                     ("max_age: nan", "finite")):
        f.write_text(f"format: ioi-settings\nversion: 1\nnode:\n  {bad}\n")
        with pytest.raises(SettingError, match=rf"robot.yaml:4 node\.{bad.split(':')[0]}: .*{why}"):
            NodeOptions().with_text(dict(Settings.load(f).node), source=str(f))


def _genpy():
    try:
        from ioi_fsm.adapters.ros1_node import import_rospy
        import_rospy()
        import genpy  # noqa: F401
    except Exception as exc:  # noqa: BLE001
        pytest.skip(f"genpy (ROS 1) is not installed: {exc}")


def test_generated_ros1_classes_match_rosbags_definitions_and_bytes() -> None:
    """MD5 sums (what a ROS 1 subscriber checks) and serialized bytes agree with the rosbags
    library's, for every message type the node generates."""
    _genpy()
    from io import BytesIO

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from std_msgs.msg import Header

    from ioi_fsm.adapters.ros_messages import ros1_classes
    store = get_typestore(Stores.ROS1_NOETIC)
    types: dict = {}
    for name, text in DEFINITIONS.items():
        types.update(get_types_from_msg(text, name.replace("/", "/msg/")))
    store.register(types)
    classes = ros1_classes()
    for name, cls in classes.items():
        _text, md5 = store.generate_msgdef(name.replace("/", "/msg/"))
        assert cls._md5sum == md5, name
        assert "MSG: std_msgs/Header" in ros1_message_text(name, Header._full_text) or "header" not in \
            DEFINITIONS[name]
    Level, Intent = classes["hri_msgs/EngagementLevel"], classes["hri_actions_msgs/Intent"]
    Hark, Val = classes["hark_msgs/HarkSource"], classes["hark_msgs/HarkSourceVal"]
    lv = Level(level=3)
    lv.header.stamp.secs, lv.header.stamp.nsecs, lv.header.frame_id = 12, 5000, "base_link"
    intent = Intent(intent="__intent_engage_with__", data='{"recipient": "p1"}', source="p1",
                    modality="__modality_other__", priority=128, confidence=1.0)
    hark = Hark(count=7, exist_src_num=1, src=[Val(id=3, power=30.5, x=1.0, y=0.0, z=0.0, azimuth=0.0,
                                                    elevation=math.pi)])
    for msg, name in ((lv, "hri_msgs/msg/EngagementLevel"), (intent, "hri_actions_msgs/msg/Intent"),
                      (hark, "hark_msgs/msg/HarkSource")):
        buf = BytesIO()
        msg.serialize(buf)
        back = store.deserialize_ros1(buf.getvalue(), name)
        assert store.serialize_ros1(back, name).tobytes() == buf.getvalue()
    assert store.deserialize_ros1(_bytes(lv), "hri_msgs/msg/EngagementLevel").header.stamp.nanosec == 5000


def _bytes(msg) -> bytes:
    from io import BytesIO
    buf = BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def test_a_stale_face_transform_leaves_the_person_out_and_a_body_takes_over() -> None:
    """The face's TF stops (the face detector lost it): the person keeps the last face for
    max_age, then is left out (counted); a body transform newer than the face places them
    without a head direction; a new face transform brings the head back."""
    state = Ros4hri(max_age=0.5)
    q = (0.0, 0.0, 1.0, 0.0)          # facing back toward the robot
    state.link("p1", "face_id", 0.0, "f1")
    for k in range(10):
        state.transform("base_link", "face_f1", k / 10, matrix((2.0, 0.0, 1.2), q))
    face_at = [state.frame(t, t, ["p1"])[0] for t in (0.9, 1.3, 1.5)]
    assert face_at[0][0].yaw_deg == 0.0 and face_at[1][0].yaw_deg == 0.0     # 0.4 s old: still used
    assert face_at[2] == [] and state.unplaced == 1                           # 0.6 s old: stale
    state.transform("base_link", "body_p1", 1.6, matrix((2.1, 0.1, 1.0), (0, 0, 0, 1)))
    (p,), _ = state.frame(1.6, 1.6, ["p1"])
    assert p.position == (2.1, 0.1, 1.0) and p.yaw_deg is None
    state.transform("base_link", "face_f1", 1.7, matrix((2.0, 0.0, 1.2), q))
    (p,), _ = state.frame(1.7, 1.7, ["p1"])
    assert p.yaw_deg == 0.0
    assert state.ready(1.8, 1.8, ["p1"], first_seen={"p1": 0.0}) is False    # waits for its transforms
    state.transform("base_link", "face_f1", 1.8, matrix((2.0, 0.0, 1.2), q))
    state.transform("base_link", "body_p1", 1.8, matrix((2.1, 0.1, 1.0), (0, 0, 0, 1)))
    assert state.ready(1.8, 1.8, ["p1"], first_seen={"p1": 0.0}) is True


class _FakeTransport:
    """A middleware that records: what the node subscribes to and publishes."""

    def __init__(self) -> None:
        self.subscribed: set[str] = set()
        self.advertised: set[str] = set()
        self.levels: list[tuple[str, float, int]] = []
        self.texts: list[tuple[str, str]] = []
        self.intents: list[tuple[str, str]] = []
        self.released: list[str] = []

    def advertise(self, topic, ros_type, *, latched):
        self.advertised.add(topic)

    def unadvertise(self, topic):
        self.advertised.discard(topic)

    def subscribe(self, topic, kind, *, latched):
        assert topic not in self.subscribed
        self.subscribed.add(topic)

    def unsubscribe(self, topic):
        self.subscribed.remove(topic)

    def engagement(self, person, t, level):
        self.levels.append((person, t, level))

    def release(self, person, t):
        self.released.append(person)

    def intent(self, person, modality):
        self.intents.append((person, modality))

    def text(self, topic, data, *, latched=False):
        self.texts.append((topic, data))


def _msg(**fields):
    from types import SimpleNamespace
    return SimpleNamespace(**fields)


def _stamped(t: float, **fields):
    sec = int(t)
    return _msg(header=_msg(stamp=_msg(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id="base_link"),
                **fields)


def test_the_node_over_two_thousand_people_keeps_flat_state() -> None:
    """The middleware-neutral node (no ROS): one person after another, each looking at the robot
    for 5 s at 10 Hz; every one reaches IoI once, and what the node follows, publishes to and
    holds stays bounded."""
    from ioi_fsm import Program, builtin_spec
    from ioi_fsm.adapters.ros4hri_frames import face_quaternion
    from ioi_fsm.adapters.ros4hri_node import Ros4hriNode
    from ioi_fsm.perception.detectors.detector import Detector
    program = Program(builtin_spec("ioi"))
    tr = _FakeTransport()
    node = Ros4hriNode(lambda: Detector(program), tr)
    node.start()
    assert {"/humans/persons/tracked", "/tf"} <= tr.subscribed and "/ioi/events" in tr.advertised
    fixed, fixed_out = len(tr.subscribed), len(tr.advertised)
    q = face_quaternion((2.0, 0.0, 1.2), 0.0, 0.0, (0.0, 0.0, 1.2))
    t = 1.0
    sizes = []
    for k in range(2000):
        pid = f"p{k}"
        for i in range(50):
            t = 1.0 + k * 6.0 + i / 10
            transform = _msg(header=_msg(stamp=_stamped(t).header.stamp, frame_id="base_link"),
                             child_frame_id=f"face_{pid}",
                             transform=_msg(translation=_msg(x=2.0, y=0.0, z=1.2),
                                            rotation=_msg(x=q[0], y=q[1], z=q[2], w=q[3])))
            node.handle("tf", "/tf", _msg(transforms=[transform]), t, 0.0)
            if i == 0:
                node.handle("face_id", f"/humans/persons/{pid}/face_id", _msg(data=pid), t, 0.0)
            node.handle("persons", "/humans/persons/tracked", _stamped(t, ids=[pid]), t, 0.0)
        node.handle("persons", "/humans/persons/tracked", _stamped(t + 1.0, ids=[]), t + 1.0, 0.0)
        if k in (500, 1999):
            sizes.append((len(tr.subscribed), node.state.size(), len(node.core.detector.robot.persons),
                          len(node._last_tracked), len(tr.advertised)))
    node.finish()
    assert len(tr.intents) == 2000 and {p for p, _m in tr.intents} == {f"p{k}" for k in range(2000)}
    assert sizes[0] == sizes[1], sizes                          # flat: the same at 500 and 2000
    assert sizes[1][0] - fixed <= 2 * 4 and sizes[1][1] < 200, sizes   # a few recent persons' topics
    assert sizes[1][4] - fixed_out <= 4, sizes                  # and a few engagement topics
    last = {}
    for p, _t, lv in tr.levels:
        last[p] = lv
    assert sum(lv == 1 for lv in last.values()) >= 1990         # each left DISENGAGED


def _play(node, frames, *, offset: float = 100.0, wall: float = 1000.0, tf: bool = True,
          bad_first_transform: bool = False) -> float:
    """Frames given to a node as ROS4HRI messages (TF, face ids, HARK, tracked), in order."""
    from ioi_fsm.adapters.ros4hri_frames import FrameMessages
    for t, persons, sounds in frames:
        fm = FrameMessages.of(t + offset, persons, sounds)
        wall += 0.02
        trs = [_msg(header=_stamped(fm.t).header, child_frame_id=c,
                    transform=_msg(translation=_msg(x=p[0], y=p[1], z=p[2]),
                                   rotation=_msg(x=q[0], y=q[1], z=q[2], w=q[3])))
               for c, p, q in fm.transforms]
        if bad_first_transform:
            zero = _msg(translation=_msg(x=0, y=0, z=0), rotation=_msg(x=0, y=0, z=0, w=0))
            trs.insert(0, _msg(header=_stamped(fm.t).header, child_frame_id="odom", transform=zero))
        if tf:
            node.handle("tf", "/tf", _msg(transforms=trs), wall, 0.0)
        for pid in fm.ids:
            node.handle("face_id", f"/humans/persons/{pid}/face_id", _msg(data=pid), wall, 0.0)
        src = [_msg(**v) for v in fm.hark]
        node.handle("hark", "/HarkSource", _stamped(fm.t, src=src), wall, 0.0)
        node.handle("persons", "/humans/persons/tracked", _stamped(fm.t, ids=fm.ids), wall, 0.0)
    return wall


def _node(**options):
    from ioi_fsm import Program, builtin_spec
    from ioi_fsm.adapters.ros4hri_node import Ros4hriNode
    from ioi_fsm.perception.detectors.detector import Detector
    program = Program(builtin_spec("ioi"))
    tr = _FakeTransport()
    node = Ros4hriNode(lambda: Detector(program), tr, options=NodeOptions(hark_elevation=False, **options))
    node.start()
    return node, tr


def _session40() -> list:
    return [f for f in make_session(3).frames() if f[0] <= 40]


def _frames_to_ioi(frames: list, pid: str) -> int:
    """How many of ``frames`` a fresh node needs to put ``pid`` in IoI (the defaults decide when)."""
    node, _tr = _node()
    for i, f in enumerate(frames):
        _play(node, [f])
        if node.core.detector.robot.persons.get(pid) == "ioi":
            return i + 1
    raise AssertionError(f"{pid} never reaches IoI")


def test_the_node_on_faults_a_robot_has() -> None:
    """A bad transform costs only itself; a loop back in time resets the perception history too;
    the application's end of an interaction applies to the next frame whatever its clock."""
    frames = _session40()
    ref, ref_tr = _node()
    _play(ref, frames)
    ref.finish()
    node, tr = _node()
    _play(node, frames, bad_first_transform=True)
    assert tr.intents == ref_tr.intents and len(ref_tr.intents) == 2
    assert node.core.counts["malformed"] == len(frames) and node.state.unplaced == ref.state.unplaced
    # the same session again from the start, without any transform: nobody can be placed
    before = node.state.unplaced
    _play(node, frames, tf=False, wall=5000.0)
    assert node.core.counts["resets"] == 1
    assert node.state.unplaced - before == sum(len(f[1]) for f in frames)     # no stale transform used
    # /ioi/end_interaction, stamped by a wall clock far from the frames' stamps
    node, tr = _node()
    first_ioi = _frames_to_ioi(frames, "p2")
    _play(node, frames[:first_ioi])
    assert node.core.detector.robot.persons["p2"] == "ioi"
    node.handle("end", "/ioi/end_interaction", _msg(data="p2"), 1e9, 0.0)
    _play(node, frames[first_ioi:first_ioi + 1], wall=2000.0)
    assert node.core.detector.robot.persons["p2"] != "ioi"
    events = [json.loads(d) for topic, d in tr.texts if topic == "/ioi/events"]
    ended = [e for e in events if e["event"] == "transition" and e["person"] == "p2"
             and e["source"] == "ioi"][-1]
    assert ended["inputs"]["e"] is True and ended["source"] == "ioi"
    assert events[-1] == {"event": "focus", **events[-1]} and events[-1]["focus"] is None
    # the goodbye time (the spec's closing) is published as DISENGAGING, not ENGAGING
    assert node.core.detector.robot.persons["p2"] == "closing"
    _play(node, frames[first_ioi + 1:first_ioi + 4], wall=2000.0)
    assert [lv for p, _t, lv in tr.levels if p == "p2"][-4:] == [4, 4, 4, 4]


def test_a_person_lost_in_ioi_is_disengaging_then_disengaged_and_idle_diagnostics() -> None:
    frames = _session40()
    node, tr = _node()
    cut = _frames_to_ioi(frames, "p2") + 3
    _play(node, frames[:cut])
    assert node.core.detector.robot.persons["p2"] == "ioi"
    gone = [(t, [p for p in ps if p.id != "p2"], ss) for t, ps, ss in frames[cut:cut + 80]]
    _play(node, gone)
    levels = [lv for p, _t, lv in tr.levels if p == "p2"]
    topic = "/humans/persons/p2/engagement_status"
    assert levels[-2:] == [4, 1] and topic in tr.advertised  # DISENGAGING, then DISENGAGED; the topic
    _play(node, [(t + 12.0, ps, ss) for t, ps, ss in gone])  # stays while p2 may come back (forget_s),
    assert topic not in tr.advertised and "p2" not in tr.released   # and goes once p2 is forgotten
    n = sum(1 for topic, _d in tr.texts if topic == "/ioi/diagnostics")
    import time
    node._last_frame_wall = time.perf_counter() - 5.0       # no frame for five seconds
    node.idle()
    assert sum(1 for topic, _d in tr.texts if topic == "/ioi/diagnostics") == n + 1


def test_faces_only_persons_get_their_engagement_topic_when_first_seen_and_lose_it_when_forgotten() -> None:
    """Without /humans/persons/tracked the node takes each tracked face as a person f<id>: its
    engagement topic is advertised at the face's first list, before any decision about it,
    and left once the face has been gone for forget_s."""
    node, tr = _node()
    topic = "/humans/persons/fa/engagement_status"
    node.handle("faces", "/humans/faces/tracked", _stamped(1.0, ids=["a"]), 1.0, 0.0)
    assert topic in tr.advertised
    for k in range(1, 160):          # the face goes away; 16 s of empty lists follow
        t = 1.0 + k / 10
        node.handle("faces", "/humans/faces/tracked", _stamped(t, ids=[]), t, 0.0)
    assert topic not in tr.advertised
