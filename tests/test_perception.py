"""Cues (eq. 1, face decision, debouncing), the detector (online equals offline), the simulator
(seeded, the radio never yields IoI) and the evaluation (matching, AUROC, Table 1's finding)."""

from __future__ import annotations

import hashlib
import itertools
import math
import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ioi_fsm import Event, Program, builtin_spec
from ioi_fsm.perception.decisions.debounce import Debounce, debounce
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.evaluation.matching import Detection, auroc, label_frames, match, percentile
from ioi_fsm.perception.evaluation.paper_table import paper_table
from ioi_fsm.perception.frame import Person, Sound, Truth
from ioi_fsm.perception.frontend.association import localize
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.frontend.face import is_frontal
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_session, make_suite, write_suite

FULL, AV = builtin_spec("ioi"), builtin_spec("av_ioi")


def at(bearing_deg: float, dist: float, z: float = 0.0) -> tuple[float, float, float]:
    a = math.radians(bearing_deg)
    return dist * math.cos(a), dist * math.sin(a), z


# ----------------------------------------------------------------------------- eq. (1)

@pytest.mark.parametrize("offset, accepted", [(0.0, True), (14.9, True), (15.0, True),
                                              (15.1, False), (40.0, False)])
def test_eq1_gate_at_15_degrees(offset: float, accepted: bool) -> None:
    """The argmax person is accepted exactly when the angle is at most delta_l = 15 deg."""
    who = [("p", *at(20.0 + offset, 2.0, 1.3))]
    a = localize(who, Sound(azimuth_deg=20.0))
    assert a.candidate == "p" and a.angle_deg == pytest.approx(offset, abs=1e-9)
    assert (a.person == "p") is accepted


@pytest.mark.parametrize("prob, heard", [(None, True), (0.0, False), (0.49, False), (0.5, True), (1.0, True)])
def test_eq1_takes_only_speech(prob: float | None, heard: bool) -> None:
    """With min_speech_prob 0.5 a sound less likely speech goes to nobody (its candidate is
    still given); a sound without speech_prob is speech; 0 takes every sound; the detector's
    default threshold is 0.3."""
    who = [("p", *at(20.0, 2.0, 1.3))]
    a = localize(who, Sound(azimuth_deg=20.0, speech_prob=prob), 15.0, "cosine", 0.5)
    assert a.candidate == "p" and (a.person == "p") is heard
    assert localize(who, Sound(azimuth_deg=20.0, speech_prob=prob), 15.0, "cosine", 0.0).person == "p"
    det = Detector(FULL)
    assert det.config.min_speech_prob == 0.3
    det.process(0.0, [Person("p", at(20.0, 2.0, 1.3), yaw_deg=0.0)],
                [Sound(azimuth_deg=20.0, speech_prob=prob)])
    assert (det.last_associations[0].person == "p") is (prob is None or prob >= 0.3)
    assert PerceptionConfig.paper().min_speech_prob == 0.0
    with pytest.raises(SettingError, match="min_speech_prob"):
        PerceptionConfig(min_speech_prob=1.5)
    for name in ("s_gap", "f_lead_on", "pose_tau_s", "h_off"):   # a time: at most an hour
        with pytest.raises(SettingError, match="at most 3600 s"):
            PerceptionConfig().with_values({name: "1e9"})
        assert getattr(PerceptionConfig().with_values({name: "3600"}), name) == 3600.0


def test_detector_takes_delta_l_from_the_spec() -> None:
    from conftest import spec_text
    from ioi_fsm import parse_spec
    assert Detector(FULL).config.delta_l_deg == FULL.param("delta_l") == 12.0
    wide = parse_spec(spec_text(), params={"delta_l": 40.0})
    assert Detector(wide).config.delta_l_deg == 40.0
    assert Detector(wide, config=PerceptionConfig(delta_l_deg=10.0)).config.delta_l_deg == 10.0


def test_dot_product_favours_people_further_away() -> None:
    """eq. (1) as written: a far person 12 deg off the bearing beats a near person right on it;
    the angle check then rejects the far one, so the speaker's sound is lost. The cosine
    variant picks the speaker."""
    near, far = ("near", *at(30.0, 1.2)), ("far", *at(42.0, 3.0))
    sound = Sound(azimuth_deg=30.0)
    a = localize([near, far], sound)
    assert a.candidate == "far" and a.person == "far"  # 12 deg: within the gate, wrongly
    b = localize([near, ("far", *at(50.0, 3.0))], sound)
    assert b.candidate == "far" and b.person is None     # 20 deg: rejected, speaker lost
    c = localize([near, ("far", *at(50.0, 3.0))], sound, metric="cosine")
    assert c.person == "near"


def test_each_sound_goes_to_at_most_one_person_and_radio_is_rejected() -> None:
    people = [("a", *at(10.0, 2.0)), ("b", *at(-20.0, 2.5))]
    radio = Sound(azimuth_deg=67.0)
    r = localize(people, radio)
    assert r.person is None and r.candidate == "a" and r.angle_deg == pytest.approx(57.0)
    det = Detector(FULL)
    persons = [Person("a", at(10.0, 2.0), frontal=True), Person("b", at(-20.0, 2.5), frontal=True)]
    for k in range(40):  # the radio plays for 4 s while both face the robot for less than 2 s
        det.step(k * 0.1, persons if k < 15 else [Person(p.id, p.position) for p in persons], [radio])
        assert all(a.person is None for a in det.last_associations)
    assert set(det.robot.persons.values()) == {"monitoring"}


def test_planar_and_3d_sounds() -> None:
    who = [("p", 2.0, 0.0, 1.5)]  # a head 1.5 m above the robot frame's origin, straight ahead
    assert localize(who, Sound(azimuth_deg=0.0)).angle_deg == pytest.approx(0.0)  # bearing only
    el = math.degrees(math.atan2(1.5, 2.0))
    assert localize(who, Sound(azimuth_deg=0.0, elevation_deg=0.0)).angle_deg == pytest.approx(el)
    assert localize(who, Sound(direction=(2.0, 0.0, 1.5))).angle_deg == pytest.approx(0.0, abs=1e-6)
    assert localize([], Sound(azimuth_deg=0.0)).person is None


# ----------------------------------------------------------------------------- face, debounce

@pytest.mark.parametrize("person, frontal", [
    (Person("a", (1, 0, 1), frontal=True, yaw_deg=80.0), True),    # the detector's verdict wins
    (Person("a", (1, 0, 1), frontal=False, yaw_deg=0.0), False),
    (Person("a", (1, 0, 1), yaw_deg=19.9, pitch_deg=-24.0), True),
    (Person("a", (1, 0, 1), yaw_deg=-20.1), False),
    (Person("a", (1, 0, 1), yaw_deg=5.0, pitch_deg=30.0), False),
    (Person("a", (1, 0, 1), yaw_deg=5.0), True),                    # no pitch: yaw alone decides
    (Person("a", (1, 0, 1)), False),                                # no face seen
])
def test_frontal_face_decision(person: Person, frontal: bool) -> None:
    assert is_frontal(person) is frontal


def test_debounce_tolerates_dropouts_and_filters_blips() -> None:
    d = Debounce(0.15, 0.5)
    seq = [(0.0, True), (0.1, True), (0.2, True), (0.3, False), (0.6, False), (0.7, True),
           (0.8, False), (1.0, False), (1.3, False)]
    out = [d.update(t, raw) for t, raw in seq]
    assert out == [False, False, True, True, True, True, True, True, False]
    assert debounce(False, None, True, 5.0, 0.0, 0.0) == (True, None)  # zero delays follow at once


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 0.5), st.booleans()), max_size=60),
       st.floats(0, 1), st.floats(0, 1))
def test_debounce_matches_its_definition(steps, on: float, off: float) -> None:
    """The output changes exactly when the raw value has differed from it for on/off seconds."""
    d = Debounce(on, off)
    t, hist = 0.0, []
    for gap, raw in steps:
        t += gap
        hist.append((t, raw))
        out = d.update(t, raw)
        prev = hist[-2][1] if len(hist) > 1 else None
        del prev
        # brute force: replay the definition from scratch
        o, since = False, None
        for tt, rr in hist:
            if rr == o:
                since = None
            else:
                since = tt if since is None else since
                if tt - since >= (on if rr else off):
                    o, since = rr, None
        assert out == o


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 0.3), st.booleans()), max_size=60),
       st.floats(0, 1), st.floats(0, 1), st.floats(0, 0.5))
def test_debounce_with_a_gap_matches_its_definition(steps, on: float, off: float, gap: float) -> None:
    """With a gap, the on-delay runs from the first frame of a run of raw detections, where runs
    apart by an absence of at most ``gap`` (first frame without to next frame with) are one run;
    switching off is the plain hysteresis."""
    from ioi_fsm.perception.decisions.debounce import _DebouncedTrack
    tr = _DebouncedTrack(((1, on, off),), 1, 0, (gap,))
    t, hist = 0.0, []
    for dt, raw in steps:
        t += dt
        hist.append((t, raw))
        out = bool(tr.decide(None, int(raw), t, True))
        o, since, absent = False, None, None   # the definition, replayed from scratch
        for tt, rr in hist:
            if not o:
                if rr:
                    if since is None or (absent is not None and (gap <= 0 or tt - absent > gap + 1e-9)):
                        since = tt
                    absent = None
                    if tt - since >= on:
                        o, since = True, None
                elif since is not None and absent is None:
                    absent = tt
            elif rr:
                since = None
            else:
                since = tt if since is None else since
                if tt - since >= off:
                    o, since, absent = False, None, None
        assert out == o
    for gaps in (None, (0.0,)):        # no gap, or a gap of 0: debounce()'s plain hysteresis
        zero = _DebouncedTrack(((1, on, off),), 1, 0, gaps)
        assert [bool(zero.decide(None, int(r), tt, True)) for tt, r in hist] == \
               [plain.update(tt, r) for plain in [Debounce(on, off)] for tt, r in hist]


def test_a_gap_bridges_a_broken_face() -> None:
    """A face broken for one frame in two switches on after f_on with a gap, never without."""
    from ioi_fsm.perception.decisions.debounce import _DebouncedTrack
    seq = [(k * 0.1, k % 3 != 2) for k in range(12)]      # two frames with, one without
    plain = _DebouncedTrack(((1, 0.5, 0.3),), 1, 0)
    gapped = _DebouncedTrack(((1, 0.5, 0.3),), 1, 0, (0.15,))
    assert not any(plain.decide(None, int(r), t, True) for t, r in seq)
    got = [bool(gapped.decide(None, int(r), t, True)) for t, r in seq]
    assert got.index(True) == 6                            # at 0.6 s, the first frame with it after 0.5 s


def test_a_gap_of_exactly_the_absence_bridges_it_wherever_it_falls() -> None:
    """At 10 Hz one missed frame is an absence of 0.1 s: ``f_gap = 0.1`` bridges it at every
    position of the trace, whatever the rounding of t - t' (the engines' GAP_SLACK)."""
    from ioi_fsm.perception.decisions import debounce
    from ioi_fsm.perception.decisions.debounce import _DebouncedTrack
    from ioi_fsm.perception.evaluation import _batch_kernel
    assert _batch_kernel.GAP_SLACK == debounce.GAP_SLACK
    for start in range(600):
        ts = [round((start + k) / 10, 6) for k in range(8)]
        tr = _DebouncedTrack(((1, 0.55, 0.3),), 1, 0, (0.1,))
        got = [bool(tr.decide(None, int(k != 3), t, True)) for k, t in enumerate(ts)]
        assert got == [False] * 6 + [True] * 2, start   # on at the first frame 0.55 s after the run began


# ----------------------------------------------------------------------------- detector

def test_online_equals_offline(tmp_path: Path) -> None:
    """Frame by frame with dicts (any runtime) and a trace file give the same decisions."""
    session = make_session(5, sensors=NOISE_LEVELS["paper"], per_type=1)
    path = write_suite(tmp_path, [session], noise="paper")[0]
    online, offline = Detector(FULL), Detector(FULL)
    got_online = []
    for t, persons, sounds in session.frames():
        as_dicts = [{k: v for k, v in (("id", p.id), ("position", list(p.position)),
                                       ("yaw_deg", p.yaw_deg), ("pitch_deg", p.pitch_deg)) if v is not None}
                    for p in persons]
        got_online.append((t, online.step(t, as_dicts, [{"azimuth_deg": s.azimuth_deg} for s in sounds])))
    got_offline = list(offline.run(TraceReader(path)))
    assert got_online == got_offline
    assert any(isinstance(e, Event) and e.detected for _, ev in got_online for e in ev)


def test_step_validates_before_changing_anything() -> None:
    det = Detector(FULL)
    det.step(1.0, [{"id": "a", "position": [2, 0, 1], "frontal": True}])
    with pytest.raises(ValueError, match="position"):
        det.step(1.1, [{"id": "a", "position": [2, 0]}])
    with pytest.raises(ValueError, match="time went backwards"):
        det.step(0.5, [])
    assert det.t == 1.0 and list(det.tracks) == ["a"]


def test_track_dropouts_are_bridged_and_lost_people_released() -> None:
    det = Detector(FULL)
    p = Person("a", (2.0, 0.0, 1.2), frontal=True)
    events = []
    for k in range(60):
        t = k * 0.1
        seen = [] if 20 <= k < 24 else [p]  # a 0.4 s dropout in the middle of a 6 s gaze
        events += [e for e in det.process(t, seen, []) if isinstance(e, Event)]
    assert [e.transition for e in events] == ["gaze_held", "gaze_ioi"]
    # 4 s of gaze after the face counts (f_on), or a frame later where k / 10 - f_on falls a
    # hair short of a whole tenth
    assert 4.0 + det.config.f_on - 1e-9 <= events[-1].t <= 4.1 + det.config.f_on + 1e-9
    gone = 60 + round(det.config.h_off / 0.1)   # forgotten h_off after the last frame in view
    for k in range(60, gone - 1):
        det.process(k * 0.1, [], [])
    assert list(det.tracks) == ["a"]
    for k in range(gone - 1, gone + 2):
        det.process(k * 0.1, [], [])
    assert list(det.tracks) == [] and len(det.robot) == 0


def test_end_of_interaction_input() -> None:
    det = Detector(FULL)
    p = [Person("a", (2.0, 0.0, 1.2), frontal=True)]
    for k in range(55):
        det.process(k * 0.1, p, [])
    assert det.robot.persons == {"a": "ioi"}
    ev = det.process(5.5, p, [], end={"a"})
    # with the spec's delta_close of the test (FULL) the goodbye time ends in the same step or later
    names = [e.transition for e in ev if isinstance(e, Event)]
    assert names[0] == "interaction_ended" and names[1:] in ([], ["closed"])
    assert det.robot.persons["a"] in ("closing", "monitoring")


# ----------------------------------------------------------------------------- simulator

def test_simulator_is_seeded_and_reproducible(tmp_path: Path) -> None:
    def digest(folder: Path) -> str:
        h = hashlib.sha256()
        for p in sorted(folder.glob("*.jsonl")):
            h.update(p.read_bytes())
        return h.hexdigest()
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    write_suite(a, make_suite(3, sessions=2))
    write_suite(b, make_suite(3, sessions=2))
    write_suite(c, make_suite(4, sessions=2))
    assert digest(a) == digest(b) != digest(c)
    r = TraceReader(a / "session_00.jsonl")
    list(r)
    assert {t.kind for t in r.truths} == {"speak_and_look", "look"}
    assert {s["type"] for s in r.meta["scenes"]} == {"speak", "look", "glance", "radio",
                                                     "conversation", "walk"}


def test_people_stay_in_the_field_of_view_and_noise_levels_scale() -> None:
    s = make_session(1, sensors=NOISE_LEVELS["none"])
    for _t, persons, _sounds in itertools.islice(s.frames(), 0, None, 7):
        for p in persons:
            assert abs(math.degrees(math.atan2(p.position[1], p.position[0]))) <= 37.5
    assert NOISE_LEVELS["none"].doa_sigma_deg == 0 and NOISE_LEVELS["high"].doa_sigma_deg == 10.0
    assert NOISE_LEVELS["high"].rate_hz == NOISE_LEVELS["paper"].rate_hz


def _detections(spec, session, cfg=None):
    det = Detector(spec, config=cfg)
    out = []
    for t, persons, sounds in session.frames():
        out += [Detection(e.person, e.t, e.path) for e in det.process(t, persons, sounds)
                if isinstance(e, Event) and e.detected]
    return out


@pytest.mark.parametrize("noise", ["none", "paper", "high"])
def test_radio_scenes_never_yield_ioi(noise: str) -> None:
    """The suite's radio scenes (radio on, people silent, one glance) give no detection (at
    high noise, no more than with the gate open, the face-leads-speech rule aside); with the
    eq. (1) gate opened (delta_l = 180 deg) the radio is pinned on the glancing person."""
    # at high noise (10 deg of DOA noise) the default 25 deg gate lets a radio through now and
    # then, and each time it does the speech cue switches on: an onset inside a glance, which
    # the face-leads-speech rule answers sooner (docs/perception.md); the gate's own effect is
    # compared without the rule
    lead = {} if noise != "high" else {"f_lead_on": None}
    gate, open_gate = PerceptionConfig(**lead), PerceptionConfig(delta_l_deg=180.0, **lead)
    in_radio = {"gate": 0, "open": 0}
    for s in make_suite(1, sessions=10, sensors=NOISE_LEVELS[noise]):
        radio = [(a, b) for k, a, b, _w in s.scenes if k == "radio"]
        for key, cfg in (("gate", gate), ("open", open_gate)):
            for spec in (FULL, AV):
                dets = _detections(spec, s, cfg)
                in_radio[key] += sum(1 for d in dets if any(a <= d.t < b for a, b in radio))
    if noise != "high":  # at high noise the glance's face is often missed
        assert in_radio["gate"] == 0 and in_radio["open"] > 0
    else:
        assert in_radio["gate"] <= in_radio["open"]


# ----------------------------------------------------------------------------- evaluation

def test_matching_rules() -> None:
    truths = [Truth("a", 10.0, 12.0, "look"), Truth("a", 20.0, 21.0, "speak_and_look"),
              Truth("b", 10.0, 12.0, "look")]
    dets = [Detection("a", 9.9, "vision"),    # before the start: false positive
            Detection("a", 11.0, "vision"),   # TP
            Detection("a", 11.5, "vision"),   # the interval is used up: FP
            Detection("a", 21.9, "audio"),    # within end + 1.0 s: TP
            Detection("b", 13.5, "vision")]   # past end + tolerance: FP; b's interval is a FN
    m = match(dets, truths, tolerance=1.0)
    assert [(d.t, tr.start) for d, tr in m.tp] == [(11.0, 10.0), (21.9, 20.0)]
    assert [d.t for d in m.fp] == [9.9, 11.5, 13.5]
    assert m.fn == [truths[2]]
    assert len(match(dets, truths, tolerance=2.0).tp) == 3


def test_matching_is_maximal_with_overlapping_intervals() -> None:
    truths = [Truth("a", 0.0, 10.0, "look"), Truth("a", 2.0, 3.0, "look")]
    m = match([Detection("a", 2.5, None), Detection("a", 5.0, None)], truths, tolerance=0.0)
    assert len(m.tp) == 2 and not m.fp and not m.fn


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.booleans()), min_size=2, max_size=40))
def test_auroc_equals_pairwise_definition(pairs) -> None:
    scores, labels = [round(s, 1) for s, _ in pairs], [y for _, y in pairs]
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    got = auroc(scores, labels)
    if not pos or not neg:
        assert got is None
        return
    want = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p in pos for n in neg) / (len(pos) * len(neg))
    assert got == pytest.approx(want)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["a", "b"]), st.integers(0, 20), st.integers(0, 8)), max_size=5),
       st.lists(st.tuples(st.integers(0, 30), st.sampled_from(["a", "b", "c"])), max_size=30))
def test_label_frames_equals_its_definition(intervals, frames) -> None:
    """A person-frame is positive iff it lies in one of that person's intervals (ends included),
    overlapping intervals too."""
    truths = [Truth(pid, a / 2, (a + n) / 2, "speech", 0) for pid, a, n in intervals]
    scored = [(t / 2, pid, float(k)) for k, (t, pid) in enumerate(frames)]
    scores, labels = label_frames(scored, truths)
    assert scores == [v for _, _, v in scored]
    assert labels == [any(tr.person == pid and tr.start <= t <= tr.end for tr in truths)
                      for t, pid, _ in scored]


def test_percentile() -> None:
    assert percentile([], 90) is None
    assert percentile([1.0, 2.0, 3.0, 4.0], 90) == pytest.approx(3.7)
    xs = [random.Random(1).random() for _ in range(11)]
    assert percentile(xs, 50) == pytest.approx(sorted(xs)[5])


def test_table1_finding_comes_out_of_the_simulation() -> None:
    """What holds on every one of 20 seeds (the documented suites): AV-IoI misses every
    silent gazer and Full-IoI finds nearly all, so Full-IoI's recall and F-measure are the
    higher ones; and over the seeds the precision of the two stays comparable."""
    res = paper_table(seeds=range(1, 21), sessions=10)
    for r in res["per_seed"]:
        av, full = r["rows"]["AV-IoI"], r["rows"]["Full-IoI"]
        assert av["recall_by_kind"]["look"] == 0.0 and full["recall_by_kind"]["look"] >= 0.85, r["seed"]
        assert av["recall"] < full["recall"] - 0.3 and av["f1"] < full["f1"], r["seed"]
    s = res["summary"]
    assert abs(s["AV-IoI"]["precision"]["mean"] - s["Full-IoI"]["precision"]["mean"]) < 0.2


def test_frame_level_auroc_for_a_detector_that_scores(tmp_path: Path) -> None:
    """A detector exposing frame_scores() gets a frame-level AUROC; ours exposes none."""
    from ioi_fsm.perception.evaluation.evaluate import evaluate_files

    class Scoring(Detector):
        def frame_scores(self):  # a crude score: 1 when the robot-level machine says IoI
            return {pid: float(state == "ioi") for pid, state in self.robot.persons.items()}

    paths = write_suite(tmp_path, make_suite(2, sessions=2))
    plain = evaluate_files(paths, lambda: Detector(FULL)).to_json()
    scored = evaluate_files(paths, lambda: Scoring(FULL)).to_json()
    assert plain["frame_auroc"] is None
    assert 0.5 < scored["frame_auroc"] <= 1.0
    assert {k: scored[k] for k in ("tp", "fp", "fn")} == {k: plain[k] for k in ("tp", "fp", "fn")}


_angles = st.one_of(st.none(), st.floats(-90, 90), st.sampled_from([-20.0, 20.0, -25.0, 25.0, 0.0]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.one_of(st.none(), st.booleans()), _angles, _angles), min_size=1, max_size=4),
       st.sampled_from([0.0, 10.0, 20.0]), st.sampled_from([0.0, 25.0, 40.0]))
def test_the_front_ends_inline_face_cue_equals_the_extractor(faces, yaw_max, pitch_max) -> None:
    """The front end evaluates the head-pose cue inline (for speed); it must say what
    FrontalFace.__call__ says, for any face fields and limits."""
    from ioi_fsm.perception.frontend.cues import cue_layout
    from ioi_fsm.perception.frontend.face import FrontalFace
    from ioi_fsm.perception.frontend.front_end import FrontEnd
    from ioi_fsm.perception.frontend.tracks import Track

    class Raw(Track):
        __slots__ = ("pos", "last_seen", "raw", "decided", "repeats")

        def decide(self, dt, raw, t, seen):
            return raw

        def present(self, t):
            return False

    cfg = PerceptionConfig(yaw_max_deg=yaw_max, pitch_max_deg=pitch_max)
    program = Program(FULL)
    layout = cue_layout(FULL, program.input_names, cfg)
    persons = [Person(id=f"p{k}", position=(2.0, 0.0, 1.0), frontal=fr, yaw_deg=y, pitch_deg=pi)
               for k, (fr, y, pi) in enumerate(faces)]
    got = FrontEnd(layout, lambda pid: Raw()).pipeline(lambda t, out: out, timed=False)(0.0, persons, [])
    face = FrontalFace(cfg)
    assert {pid: bool(bits & layout.bits["f"]) for pid, bits in got.items()} == \
        {p.id: face(p) for p in persons}


def test_f_measure_of_a_detector_that_found_nothing_is_zero() -> None:
    from ioi_fsm.perception.evaluation.matching import Scores
    assert Scores(tp=0, fp=0, fn=3).f1 == 0.0          # no detection at all: precision n/a, F 0
    assert Scores(tp=0, fp=2, fn=3).f1 == 0.0
    assert Scores(tp=0, fp=0, fn=0).f1 is None         # nothing to count
    assert Scores(tp=0, fp=2, fn=0).f1 is None         # no truth: recall n/a
    assert Scores(tp=3, fp=1, fn=1).f1 == pytest.approx(0.75)


def _lead_track(lead_on: float | None, f_on: float = 1.0, slack: float = 0.0):
    from ioi_fsm.perception.decisions.debounce import _DebouncedTrack
    from ioi_fsm.perception.frontend.cues import lead_rule
    cues = [(1, 0.0, 0.5), (2, f_on, 0.5), (4, 0.15, 1.2)]          # h, f, s
    rule = lead_rule(("h", "f", "s"), cues, lead_on, slack)
    return _DebouncedTrack(tuple(cues), 1, 0, None, rule[:5] if rule else None, rule[5] if rule else 0.0)


def _run(tr, frames) -> list[int]:
    return [tr.decide(None, 1 | (2 if f else 0) | (4 if s else 0), t, True) & 2 for t, f, s in frames]


def test_a_face_that_leads_the_speech_switches_on_sooner() -> None:
    """f_lead_on: a face held before the person speaks switches on once the speech does and the
    face has lasted f_lead_on; a face that comes during an ongoing speech (a glance mid-
    sentence) still needs f_on; without the setting the rule is off."""
    dt = 0.125                                                       # exact in binary
    lead = [(k * dt, k >= 2, k >= 5) for k in range(25)]             # face from 0.25, speech from 0.625
    first_on = lambda out: next(i for i, v in enumerate(out) if v) * dt  # noqa: E731
    # the speech switches on at 0.875 (0.25 >= s_on); the face has lasted 0.625 >= 0.3 then
    assert first_on(_run(_lead_track(0.3), lead)) == 0.875
    assert first_on(_run(_lead_track(None), lead)) == 1.25                # f_on from 0.25
    assert first_on(_run(_lead_track(0.7), lead)) == 1.0                  # 0.7 of face, at 0.95
    glance = [(k * dt, k >= 5, True) for k in range(25)]                  # the speech first
    assert first_on(_run(_lead_track(0.3), glance)) == 1.625              # f_on from 0.625
    assert _run(_lead_track(0.3), glance) == _run(_lead_track(None), glance)
    # a face run that breaks after the speech began is a new run: the rule no longer applies
    broken = [(k * dt, k >= 2 and k != 8, k >= 5) for k in range(25)]
    assert first_on(_run(_lead_track(0.8), broken)) == 2.125              # f_on from 1.125
    # a delay at least f_on's: no rule at all
    assert _lead_track(1.0).lead is None and _lead_track(2.0).lead is None


def test_the_lead_slack_lets_a_face_that_began_just_after_the_speech_lead_it() -> None:
    """f_lead_slack: a face run that began at most the slack after the speech's raw run still
    leads it (the smoothed head pose turns frontal later than the head); a later one, as a
    glance mid-sentence, still waits f_on; a slack of 0 is the rule as before."""
    dt = 0.125
    first_on = lambda out: next(i for i, v in enumerate(out) if v) * dt  # noqa: E731
    # the speech's raw run from 0.5 (on at 0.75), the face from 0.625: 0.125 after it
    late = [(k * dt, k >= 5, k >= 4) for k in range(30)]
    assert first_on(_run(_lead_track(0.3), late)) == 1.625                  # f_on from 0.625
    assert _run(_lead_track(0.3, slack=0.0), late) == _run(_lead_track(0.3), late)
    # with a slack of 0.25 it leads: on at the first frame with 0.3 of face after the speech's switch-on
    assert first_on(_run(_lead_track(0.3, slack=0.25), late)) == 1.0
    # exactly the slack after it does not lead (the face must begin before speech + slack)
    assert first_on(_run(_lead_track(0.3, slack=0.125), late)) == 1.625
    # a face 0.5 after the speech: beyond a slack of 0.25
    glance = [(k * dt, k >= 8, k >= 4) for k in range(30)]
    assert first_on(_run(_lead_track(0.3, slack=0.25), glance)) == 2.0     # f_on from 1.0


def test_a_lead_slack_without_the_lead_rule_does_nothing_and_the_commands_say_so(tmp_path, capsys) -> None:
    """f_lead_slack with f_lead_on off changes no decision; the settings say it is inert, and the
    commands print that as a note (not an error: a shared settings file may hold it)."""
    dt = 0.125
    late = [(k * dt, k >= 5, k >= 4) for k in range(30)]
    assert _run(_lead_track(None, slack=0.25), late) == _run(_lead_track(None), late)
    assert PerceptionConfig(f_lead_on=None, f_lead_slack=0.25).inert() == [
        "f_lead_slack=0.25 has no effect while f_lead_on is off"]
    assert PerceptionConfig(f_lead_slack=0.25).inert() == [] and PerceptionConfig.paper().inert() == []
    from ioi_fsm.cli import main
    trace = write_suite(tmp_path / "suite", make_suite(sessions=1, per_type=1, seed=1))[0]
    assert main(["eval", str(trace), "--preset", "paper", "--set", "f_lead_slack=0.2", "--json"]) == 0
    assert "ioi eval: note: f_lead_slack=0.2 has no effect while f_lead_on is off" in capsys.readouterr().err
    assert main(["eval", str(trace), "--set", "f_lead_slack=0.2", "--json"]) == 0
    assert "note:" not in capsys.readouterr().err
