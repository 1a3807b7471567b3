"""The head-pose conditioning before the frontal-face decision (perception/frontend/gaze.py):
smoothing against a naive reference, the nearest-target rule against geometry, and the
front end's f against the conditioned decision."""

from __future__ import annotations

import math
import random

import pytest

from ioi_fsm import Program
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.frame import Person
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.frontend.gaze import FORGET_TAUS, GazeConditioner, line_of_sight_yaw
from ioi_fsm.perception.runner import Runner
from ioi_fsm.spec.loader import builtin_spec


def _naive(times: list[float], values: list[float], tau: float) -> list[float]:
    """The exponentially weighted mean of the values so far, weights exp(-(t_n - t_k) / tau)
    for the newest and (1 - a) products back: the recursion's closed form, summed directly."""
    out = []
    for n in range(len(values)):
        w = [1.0] * (n + 1)
        for k in range(n, 0, -1):   # y_n = sum_k values_k * a_k * prod_{j>k} (1 - a_j), a_0 = 1
            a = 1.0 - math.exp(-(times[k] - times[k - 1]) / tau)
            w[k] *= a
            for j in range(k):
                w[j] *= 1.0 - a
        out.append(sum(wk * v for wk, v in zip(w, values[: n + 1])))
    return out


def test_smoothing_matches_the_closed_form_at_irregular_times() -> None:
    rng = random.Random(4)
    times, t = [], 0.0
    for _ in range(40):
        t += rng.choice((0.033, 0.05, 0.1, 0.2, 0.7))
        times.append(round(t, 6))
    values = [rng.uniform(-30, 30) for _ in times]
    cond = GazeConditioner(tau_s=0.3)
    got = [cond.frame(t, ["a"], [(1.0, 0.0, 1.0)], [(v, v / 2)])[0] for t, v in zip(times, values)]
    want = _naive(times, values, 0.3)
    for g, w in zip(got, want):
        assert g is not None and g[2]
        assert g[0] == pytest.approx(w, abs=1e-6)
        assert g[1] == pytest.approx(w / 2, abs=1e-6)


def test_smoothing_reduces_noise_and_wraps_at_180() -> None:
    rng = random.Random(1)
    cond = GazeConditioner(tau_s=0.3)
    raw = [rng.gauss(0.0, 10.0) for _ in range(600)]
    got = [cond.frame(k / 30, ["a"], [(2.0, 0.0, 1.2)], [(z, None)])[0] for k, z in enumerate(raw)]
    smooth = [g[0] for g in got[60:] if g is not None]
    sd = math.sqrt(sum(y * y for y in smooth) / len(smooth))
    assert sd < 4.0 < 9.0 < math.sqrt(sum(z * z for z in raw) / len(raw))
    assert all(g is not None and g[1] is None for g in got)   # no pitch stays no pitch
    # a head turned right around, its estimate flipping between +179 and -179, stays near 180
    cond = GazeConditioner(tau_s=0.3)
    ys = [cond.frame(k / 30, ["b"], [(2.0, 0.0, 1.2)], [(179.0 if k % 2 else -179.0, 0.0)])[0]
          for k in range(30)]
    assert all(y is not None and abs(y[0]) > 177.0 for y in ys)


def test_each_track_is_smoothed_alone_and_an_old_pose_is_forgotten() -> None:
    cond = GazeConditioner(tau_s=0.2)
    cond.frame(0.0, ["a", "b"], [(1, 0, 1), (2, 1, 1)], [(40.0, 0.0), (-40.0, 0.0)])
    a, b = cond.frame(0.1, ["a", "b"], [(1, 0, 1), (2, 1, 1)], [(0.0, 0.0), (0.0, 0.0)])
    assert a is not None and b is not None and a[0] == pytest.approx(-b[0]) and 0 < a[0] < 40
    late = cond.frame(0.1 + FORGET_TAUS * 0.2 + 1.0, ["a"], [(1, 0, 1)], [(5.0, None)])[0]
    assert late == (5.0, None, True)
    assert GazeConditioner().frame(0.0, ["a"], [(1, 0, 1)], [(12.5, 3.0)]) == [(12.5, 3.0, True)]


def test_line_of_sight_yaw_geometry() -> None:
    # a person 2 m ahead of the robot: the robot is straight ahead of their line of sight (0),
    # someone 1 m to the robot's left (+y) is, seen from the person, to their right (negative)
    me = (2.0, 0.0, 1.2)
    assert line_of_sight_yaw(me, (0.0, 0.0, 0.0)) == pytest.approx(0.0)
    assert line_of_sight_yaw(me, (0.0, 1.0, 1.2)) == pytest.approx(-math.degrees(math.atan2(1.0, 2.0)))
    assert line_of_sight_yaw(me, (2.0, 1.0, 1.2)) == pytest.approx(-90.0)


def test_the_nearest_target_rule() -> None:
    cond = GazeConditioner(nearest=True)
    me, other = (3.0, 0.0, 1.2), (1.5, 0.4, 1.2)     # the other person stands between, a little aside
    yq = line_of_sight_yaw(me, other)
    assert -20 < yq < -10
    poses = [(yq, 0.0), None]
    looking_at_other = cond.frame(0.0, ["me", "q"], [me, other], poses)
    assert looking_at_other[0] is not None and looking_at_other[0][2] is False and looking_at_other[1] is None
    at_robot = cond.frame(0.1, ["me", "q"], [me, other], [(-2.0, 0.0), None])
    assert at_robot[0] == (-2.0, 0.0, True)
    halfway = cond.frame(0.2, ["me", "q"], [me, other], [(yq / 2 + 0.5, 0.0), None])   # nearer the robot
    assert halfway[0] is not None and halfway[0][2] is True
    alone = cond.frame(0.3, ["me"], [me], [(yq, 0.0)])
    assert alone[0] is not None and alone[0][2] is True


def test_the_front_end_decides_f_on_the_conditioned_pose() -> None:
    program = Program(builtin_spec("ioi"))
    me, other = (3.0, 0.0, 1.2), (1.5, 0.4, 1.2)
    yaw = line_of_sight_yaw(me, other) * 0.8    # within a 15 deg limit, but nearer the other person
    frames = [(k * 0.1, [Person("me", me, yaw_deg=yaw, pitch_deg=0.0), Person("q", other)], [])
              for k in range(60)]
    faced = {}
    for target in ("limits", "nearest"):
        det = Detector(program, config=PerceptionConfig(yaw_max_deg=15.0, gaze_target=target))
        faced[target] = Runner().run(frames, [det]).detections[0]
    assert faced["limits"] and faced["limits"][0].path == "vision"   # 4 s of gaze: an IoI
    assert faced["nearest"] == []                                    # given to the other person


def test_settings_are_checked() -> None:
    with pytest.raises(SettingError, match="gaze_target"):
        PerceptionConfig(gaze_target="robot")
    with pytest.raises(SettingError, match="pose_tau_s"):
        PerceptionConfig(pose_tau_s=-1.0)
    cfg = PerceptionConfig().with_values({"gaze_target": "nearest", "pose_tau_s": "0.25"})
    assert cfg.gaze_target == "nearest" and cfg.pose_tau_s == 0.25


def test_a_face_toward_the_robot_just_after_one_toward_a_person_is_held_back() -> None:
    me, other = (2.0, 1.5, 1.2), (2.0, -1.0, 1.2)      # the other person to the robot's right
    at_q = line_of_sight_yaw(me, other)
    cond = GazeConditioner(nearest=True, hold_s=1.0, cone_deg=10.0)
    pos = [me, other]
    t, got = 0.0, []
    for k in range(30):                       # 1.5 s looking at the other person, then the robot
        t = k * 0.1
        pose = (at_q + 4.0, 0.0) if k < 15 else (1.0, 0.0)
        got.append(cond.frame(t, ["me", "q"], pos, [pose, None])[0])
    toward = [g is not None and g[2] for g in got]
    assert not any(toward[:15])
    first = toward.index(True)
    assert 1.0 - 1e-9 <= first * 0.1 - 1.4 <= 1.1 + 1e-9   # a second after the last look at them
    assert all(toward[first:])
    # a look away from everyone (not within the cone of anybody) holds nothing back
    cond = GazeConditioner(nearest=True, hold_s=1.0, cone_deg=10.0)
    cond.frame(0.0, ["me", "q"], pos, [(120.0, 0.0), None])
    assert cond.frame(0.1, ["me", "q"], pos, [(1.0, 0.0), None])[0] == (1.0, 0.0, True)


def test_the_conditioner_state_goes_through_a_snapshot() -> None:
    from ioi_fsm.perception.detectors.snapshot import detector_snapshot, restore_detector
    program = Program(builtin_spec("ioi"))
    cfg = PerceptionConfig(pose_tau_s=0.3, address_hold_s=1.0)
    me, other = (2.0, 1.5, 1.2), (2.0, -1.0, 1.2)
    at_q = line_of_sight_yaw(me, other)
    frames = [(k * 0.1, [Person("me", me, yaw_deg=at_q if k < 20 else 0.5, pitch_deg=0.0),
                         Person("q", other)], []) for k in range(80)]
    whole = Detector(program, config=cfg)
    a = Detector(program, config=cfg)
    for f in frames:
        whole.process(*f)
    for f in frames[:22]:
        a.process(*f)
    snap = detector_snapshot(a)
    assert snap["front"]["gaze"]["addressed"] and snap["front"]["gaze"]["poses"]
    b = Detector(program, config=cfg)
    restore_detector(b, snap)
    for f in frames[22:]:
        b.process(*f)
    assert b.robot.snapshot() == whole.robot.snapshot()
    from ioi_fsm.errors import SnapshotError
    from ioi_fsm.perception.detectors.snapshot import _digest
    bad = {k: v for k, v in snap.items() if k != "sha256"}
    bad["front"] = {**snap["front"], "gaze": {"poses": [["me", 1.0, "x", None]], "addressed": []}}
    bad["sha256"] = _digest(bad)
    fresh = Detector(program, config=cfg)
    with pytest.raises(SnapshotError, match=r"front\.gaze\.poses\[0\]: a number is expected"):
        restore_detector(fresh, bad)
    assert fresh.front.gaze is not None and fresh.front.gaze.state == {}   # left as it was
    now = snap["front"]["t"]
    for poses, addressed, why in (
            ([["me", now + 1.0, 0.0, None]], [], r"poses\[0\]: a number in"),        # a pose from the future
            ([["me", now, 0.0, None], ["me", now, 1.0, None]], [], "given twice"),
            ([["me", now, 1e308, None]], [], r"poses\[0\]: a number in"),
            ([["me", 10**400, 0.0, None]], [], r"poses\[0\]: a number in"),
            ([], [["me", now + 5.0]], r"addressed\[0\]: a number in")):
        bad = {k: v for k, v in snap.items() if k != "sha256"}
        bad["front"] = {**snap["front"], "gaze": {"poses": poses, "addressed": addressed}}
        bad["sha256"] = _digest(bad)
        with pytest.raises(SnapshotError, match=why):
            restore_detector(Detector(program, config=cfg), bad)


def test_a_pose_out_of_range_is_neither_smoothed_nor_kept() -> None:
    program = Program(builtin_spec("ioi"))
    det = Detector(program)           # the defaults smooth
    frames = [(k * 0.1, [Person("a", (2.0, 0.0, 1.2), yaw_deg=math.nan if k == 3 else 0.0,
                                pitch_deg=0.0)], []) for k in range(60)]
    found = Runner().run(frames, [det]).detections[0]
    assert [d.path for d in found] == ["vision"]      # one NaN frame does not blind the detector
    assert det.front.gaze is not None and all(math.isfinite(v[1]) for v in det.front.gaze.state.values())


def test_a_duplicate_track_or_a_person_at_the_robot_is_no_gaze_target() -> None:
    cond = GazeConditioner(nearest=True, hold_s=1.0, cone_deg=20.0)
    me, twin = (2.0, 0.0, 1.2), (1.95, 0.01, 1.2)      # one person tracked twice, 5 cm apart
    assert cond.targets(0, [me, twin]) == []
    assert cond.frame(0.0, ["a", "b"], [me, twin], [(-8.0, 0.0), None])[0] == (-8.0, 0.0, True)
    at_robot = (0.1, 0.05, 1.0)                           # no line of sight to the robot
    assert cond.targets(0, [at_robot, me]) == []
    assert cond.frame(0, ["o", "a"], [(0, 0, 1), (0, -2, 1)], [(50.0, None), None]) == \
        cond.frame(0, ["o", "a"], [(-0.0, 0.0, 1.0), (0.0, -2.0, 1.0)], [(50.0, None), None])


def test_the_hold_looks_only_at_earlier_frames_and_forgets() -> None:
    me, other = (2.0, 1.5, 1.2), (2.0, -1.0, 1.2)
    at_q = line_of_sight_yaw(me, other)
    cond = GazeConditioner(hold_s=0.001, cone_deg=20.0)   # gaze_target "limits"
    assert cond.frame(0.0, ["me", "q"], [me, other], [(at_q, 0.0), None])[0] == (at_q, 0.0, True)
    cond = GazeConditioner(hold_s=1.0, cone_deg=10.0)
    for k in range(200):                                  # fresh ids that look at someone once
        cond.frame(k * 2.0, [f"p{k}", "q"], [me, other], [(at_q, 0.0), None])
    assert len(cond.addressed) <= 65


def test_the_annotated_frames_draw_the_detectors_verdict_not_the_raw_rule() -> None:
    """``ioi perceive --annotate`` colours a face by what the detector took it for: a head that
    points at a person standing between it and the robot, a few degrees off the robot's line,
    is inside the yaw limit but nearer that person: not frontal under the default
    nearest-target rule."""
    from ioi_fsm.perception.commands.perceive import frontal_verdict
    det = Detector(Program(builtin_spec("ioi")))
    verdict = frontal_verdict(det)
    b = Person("b", (1.0, 0.1, 1.2), yaw_deg=0.0, pitch_deg=0.0)
    yaw = line_of_sight_yaw((2.0, 0.0, 1.2), b.position)      # a looks at b
    a = Person("a", (2.0, 0.0, 1.2), yaw_deg=yaw, pitch_deg=0.0)
    stranger = Person("c", (1.0, 1.0, 1.2), yaw_deg=0.0, pitch_deg=0.0)
    assert 1.0 < abs(yaw) < det.config.yaw_max_deg / 2 and det.config.gaze_target == "nearest"
    assert verdict(a)                            # before any frame: the plain pose rule
    det.process(0.0, [a, b], [])
    assert not verdict(a)                        # nearer b than the robot: not frontal
    assert verdict(b) and verdict(stranger)      # b looks at the robot; c has no track: the rule
