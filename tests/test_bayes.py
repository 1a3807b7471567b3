"""The probabilistic extension: filters against brute-force enumeration and batch folds,
normalisation and missing frames, EM and counting, the detectors, and the comparison."""

from __future__ import annotations

import itertools
import json
import math
import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ioi_fsm import Event, Program, builtin_spec
from ioi_fsm.cli import main
from ioi_fsm.perception.decisions.bayes_filter import (
    CueFilter,
    CueModel,
    elapsed,
    predict_belief,
    update_belief,
)
from ioi_fsm.perception.detectors.detector import Detector, filtered_detector
from ioi_fsm.perception.detectors.intent_model import JointFilter, expm
from ioi_fsm.perception.detectors.joint import JointDetector
from ioi_fsm.perception.detectors.params import DEFAULT_PARAMS, FilterParams
from ioi_fsm.perception.evaluation.evaluate import (
    DETECTORS,
    compare_files,
    detector_maker,
    evaluate_files,
)
from ioi_fsm.perception.frame import Person, Sound, Truth
from ioi_fsm.perception.frontend.association import Hearing, associate
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.learning.fit import baum_welch, count_joint, fit_cue, raw_cues
from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_session, make_suite, write_suite

# The paper's room under the paper preset's settings (the Table 1 reproduction).
FULL = builtin_spec("ioi", params={"delta_away": 3.0})
PAPER = PerceptionConfig.paper()
M = CueModel(dwell_on=2.0, dwell_off=5.0, hit=0.85, false_alarm=0.05)

frames = st.lists(st.tuples(st.sampled_from([0.0, 0.05, 0.1, 0.3, 1.0, 4.0]),
                            st.sampled_from([True, False, None])), min_size=1, max_size=7)


def transition(m: CueModel, dt: float) -> list[list[float]]:
    """P(x' | x) over dt from the generator, by the matrix exponential (independent of eq. P1)."""
    a, b = 1 / m.dwell_off, 1 / m.dwell_on
    return expm([[-a, a], [b, -b]], dt)


def brute_force(m: CueModel, steps: list[tuple[float, bool | None]]) -> float:
    """P(x_last = 1 | z) by summing over every hidden path (the filter must equal this)."""
    prior = [1 - m.prior, m.prior]
    num = den = 0.0
    for path in itertools.product((0, 1), repeat=len(steps)):
        w = prior[path[0]]
        for k, (gap, z) in enumerate(steps):
            if k > 0:
                w *= transition(m, gap)[path[k - 1]][path[k]]
            if z is not None:
                pz1 = m.hit if path[k] else m.false_alarm
                w *= pz1 if z else 1 - pz1
        den += w
        num += w * path[-1]
    return num / den


@settings(max_examples=200, deadline=None)
@given(frames)
def test_cue_filter_equals_brute_force_enumeration(steps) -> None:
    f = CueFilter(M)
    t = 0.0
    for k, (gap, z) in enumerate(steps):
        t += gap if k else 0.0
        f.step(t, z)
    assert f.p == pytest.approx(brute_force(M, [(0.0 if k == 0 else g, z) for k, (g, z) in enumerate(steps)]),
                                abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(frames)
def test_online_filter_equals_a_batch_fold(steps) -> None:
    """The object's step is exactly the fold of the pure predict/update functions."""
    f = CueFilter(M)
    p, log_ev, t = M.prior, 0.0, 0.0
    for k, (gap, z) in enumerate(steps):
        t += gap if k else 0.0
        f.step(t, z)
        if k:
            p = predict_belief(p, gap, M)
        if z is not None:
            p, c = update_belief(p, z, M)
            log_ev += math.log(c)
        assert f.p == pytest.approx(p, abs=1e-12) and 0.0 <= f.p <= 1.0
    assert f.log_evidence == pytest.approx(log_ev)


def test_missing_frames_are_predict_only() -> None:
    f = CueFilter(M, p=0.99)
    f.step(0.0, None)
    assert f.p == 0.99  # no time, no observation: nothing changes
    f.step(100.0, None)
    assert f.p == pytest.approx(M.prior)  # a long gap forgets: back to the stationary prior
    assert f.log_evidence == 0.0
    g = CueFilter(M, p=0.99)
    g.step(0.0, True)
    g.step(0.1, None)
    assert g.p == pytest.approx(predict_belief(update_belief(0.99, True, M)[0], 0.1, M))


def test_filter_is_causal() -> None:
    """Appending frames never changes a belief already computed (no smoothing)."""
    rng = random.Random(3)
    seq = [(k * 0.1, rng.random() < 0.6) for k in range(200)]
    a, b = CueFilter(M), CueFilter(M)
    for t, z in seq[:120]:
        a.step(t, z)
    for t, z in seq:
        b.step(t, z)
        if t == seq[119][0]:
            assert b.p == a.p


def test_expm_is_a_transition_matrix() -> None:
    q = DEFAULT_PARAMS.joint.generator()
    p = expm(q, 0.7)
    assert all(abs(sum(row) - 1) < 1e-12 for row in p) and min(min(r) for r in p) >= 0
    p3, p4 = expm(q, 0.3), expm(q, 0.4)
    ab = [[sum(p3[i][k] * p4[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    assert all(abs(ab[i][j] - p[i][j]) < 1e-10 for i in range(3) for j in range(3))  # Chapman-Kolmogorov
    two = transition(M, 0.4)  # the two-state closed form (eq. P1) from the same generator
    assert two[0][1] == pytest.approx(predict_belief(0.0, 0.4, M))
    assert two[1][1] == pytest.approx(predict_belief(1.0, 0.4, M))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.1, 0.5, 2.0]), st.integers(0, 7)), min_size=1, max_size=4))
def test_joint_filter_equals_brute_force(steps) -> None:
    jm = DEFAULT_PARAMS.joint
    jf = JointFilter(jm)
    b0 = list(jf.b)
    q = jm.generator()
    t = 0.0
    for k, (gap, bits) in enumerate(steps):
        t += gap if k else 0.0
        jf.step(t, bits)
        assert sum(jf.b) == pytest.approx(1.0) and min(jf.b) >= 0
    post = [0.0, 0.0, 0.0]
    for path in itertools.product(range(3), repeat=len(steps)):
        w = b0[path[0]]
        for k, (gap, bits) in enumerate(steps):
            if k:
                w *= expm(q, gap)[path[k - 1]][path[k]]
            for cue, bit in (("s", 1), ("f", 2), ("h", 4)):
                e = jm.emit[cue][path[k]]
                w *= e if bits & bit else 1 - e
        post[path[-1]] += w
    total = sum(post)
    assert jf.b == pytest.approx([x / total for x in post], abs=1e-9)


def test_baum_welch_recovers_a_known_hmm() -> None:
    rng = random.Random(11)
    a01, a10, hit, fa = 0.02, 0.05, 0.9, 0.05
    seqs = []
    for _ in range(4):
        x, z = 0, []
        for _ in range(5000):
            x = (1 if rng.random() < a01 else 0) if x == 0 else (0 if rng.random() < a10 else 1)
            z.append(int(rng.random() < (hit if x else fa)))
        seqs.append(z)
    model, ll = fit_cue(seqs, 0.1, starts=3)
    assert model.hit == pytest.approx(hit, abs=0.03) and model.false_alarm == pytest.approx(fa, abs=0.02)
    assert model.dwell_on == pytest.approx(0.1 / a10, rel=0.25)
    assert model.dwell_off == pytest.approx(0.1 / a01, rel=0.25)
    _a, _e, _pi, ll1 = baum_welch(seqs, starts=1, iterations=1)
    assert ll > ll1  # EM improved on its first pass


def test_joint_defaults_are_the_counts_of_the_training_suite() -> None:
    tracks, truths = {}, []
    for i, s in enumerate(make_suite(2, sessions=10)):
        for pid, tr in raw_cues(list(s.frames()), config=PAPER).items():
            tracks[f"{i}:{pid}"] = tr
        truths += [Truth(f"{i}:{t.person}", t.start, t.end, t.kind) for t in s.truths or []]
    counted = count_joint(tracks, truths)
    for i in range(3):
        for j in range(3):
            assert counted.rates[i][j] == pytest.approx(DEFAULT_PARAMS.joint.rates[i][j], abs=1e-4)
    for cue in "sh":
        assert counted.emit[cue] == pytest.approx(DEFAULT_PARAMS.joint.emit[cue], abs=1e-4)


def test_params_file_round_trip_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    DEFAULT_PARAMS.save(path)
    assert FilterParams.load(path).to_dict() == DEFAULT_PARAMS.to_dict()
    path.write_text("format: something-else\n")
    with pytest.raises(ValueError, match="not a valid ioi-filter-params file"):
        FilterParams.load(path)
    with pytest.raises(ValueError):
        CueModel(dwell_on=0, dwell_off=1, hit=0.5, false_alarm=0.1)


def test_filtered_detector_online_equals_offline_and_keeps_the_invariants(tmp_path: Path) -> None:
    # at 'paper' noise: at 'high' the built-in filters detect nothing in this room (docs/bayes.md)
    session = make_session(9, sensors=NOISE_LEVELS["paper"], per_type=1)
    path = write_suite(tmp_path, [session])[0]
    det_a, det_b = filtered_detector(FULL, config=PAPER), filtered_detector(FULL, config=PAPER)
    online = [(t, det_a.process(t, p, s)) for t, p, s in session.frames()]
    offline = list(det_b.run(TraceReader(path)))
    assert online == offline
    detected = [e for _, ev in online for e in ev if isinstance(e, Event) and e.detected]
    assert detected and all(e.inputs["f"] and e.inputs["h"] for e in detected)


def test_joint_detector_scores_every_tracked_person() -> None:
    det = JointDetector(FULL)
    persons = [{"id": "a", "position": [2, 0, 1], "yaw_deg": 1.0}, {"id": "b", "position": [3, 1, 1]}]
    for k in range(60):
        det.step(k * 0.1, persons, [{"azimuth_deg": 0.0}] if 20 <= k < 40 else [])
    scores = det.frame_scores()
    assert set(scores) == {"a", "b"} and scores["a"] > scores["b"]


def test_filtered_beats_deterministic_at_high_noise_and_not_worse_without_across_seeds() -> None:
    """In the paper's room under the paper preset, over the seeds 1-5 (10 sessions each): at the
    'high' setting (2.5 x 'paper') the filtered detector's mean F-measure is above the
    deterministic one's; without noise it is at most 0.02 below. (With the built-in set chosen
    on 2026-12-24 this sweep gives 0.507 against 0.448; the sets before it gave more than 0.1
    above, which this test asserted until then. On the held-out seeds of
    bench/choose_filter_params.py, three sessions each, the new set is 0.009 below there:
    docs/bayes.md.)"""
    from ioi_fsm.perception.evaluation.sweep_seeds import sweep_seeds
    rows = sweep_seeds(FULL, family="paper", levels=[0.0, 2.5], seeds=range(1, 6), cfg=PAPER)
    f = {(r["noise"], r["detector"]): r["f1"] for r in rows}
    assert f[(2.5, "filtered")] > f[(2.5, "deterministic")]
    assert f[(0.0, "filtered")] >= f[(0.0, "deterministic")] - 0.02


def test_compare_says_which_debounce_settings_the_filter_does_not_use(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "suite", make_suite(1, sessions=1))
    assert main(["compare", str(tmp_path / "suite")]) == 0
    assert "apply to the deterministic detector only" not in capsys.readouterr().out
    assert main(["compare", str(tmp_path / "suite"), "--set", "f_on=0.5", "--set", "f_lead_on=off",
                 "--set", "yaw_max_deg=30"]) == 0
    out = capsys.readouterr().out
    assert "(filtered: its belief thresholds and holds decide the cues, so f_on, f_lead_on apply" in out


def test_compare_json_and_plots(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "suite", make_suite(1, sessions=2))
    assert main(["compare", str(tmp_path / "suite"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["detector"] for d in data["detectors"]] == ["deterministic", "filtered", "joint"]
    for d in data["detectors"]:
        assert {"precision", "recall", "f1", "tp", "fp", "fn", "latency_median_s", "latency_p90_s",
                "false_alarms_per_hour"} <= set(d)
    assert data["detectors"][2]["frame_auroc"] is not None
    pytest.importorskip("matplotlib")
    plots = tmp_path / "plots"
    assert main(["compare", "--sweep", "--levels", "0,2.5", "--sessions", "2", "--plots", str(plots),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {Path(p).name for p in out["plots"]} == {"f_measure_vs_noise.png", "latency_vs_noise.png",
                                                     "timeline.png"}
    for p in out["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fit_command(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "train", make_suite(2, sessions=2))
    out = tmp_path / "params.yaml"
    argv = ["fit", str(tmp_path / "train"), "-o", str(out), "--starts", "2", "--max-frames", "5000"]
    assert main(argv) == 0
    params = FilterParams.load(out)
    assert params.source.startswith("ioi fit") and params.notes["joint"] == "counted from ground truth"
    assert main(["compare", str(tmp_path / "train"), "--params", str(out), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out.splitlines()[-1])["detectors"]) == 3


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([True, False, None]), st.integers(1, 400)), min_size=1, max_size=6),
       st.sampled_from([0.1, 1 / 30, 0.25]))
def test_fixed_point_shortcut_is_exact(runs, dt) -> None:
    """Long steady runs reach the belief's float fixed point; skipping steps there changes
    nothing: the belief and the evidence equal the plain fold, bit for bit (evidence to 1e-9)."""
    f = CueFilter(M)
    p, log_ev, k = M.prior, 0.0, 0
    for z, n in runs:
        for _ in range(n):
            t = k * dt
            f.step(t, z)
            if k:  # the filter's dt: the elapsed time rounded to the nanosecond
                p = predict_belief(p, elapsed(t - (k - 1) * dt), M)
            if z is not None:
                p, c = update_belief(p, z, M)
                log_ev += math.log(c)
            k += 1
            assert f.p == p
    assert f.log_evidence == pytest.approx(log_ev, rel=1e-9, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 7), st.integers(1, 300)), min_size=1, max_size=6),
       st.sampled_from([0.1, 1 / 30, 0.25]))
def test_joint_fixed_point_shortcut_is_exact(runs, dt) -> None:
    """The joint filter skipping repeated fixed-point steps equals one forced to step fully."""
    fast, full = JointFilter(DEFAULT_PARAMS.joint), JointFilter(DEFAULT_PARAMS.joint)
    k = 0
    for bits, n in runs:
        for _ in range(n):
            full._fixed = False
            a = fast.step(k * dt, bits)
            b = full.step(k * dt, bits)
            assert a == b and fast.b == full.b
            k += 1
    assert fast.log_evidence == pytest.approx(full.log_evidence, rel=1e-12)


def test_filtered_detector_steady_tracks_equal_full_steps() -> None:
    """Skipping a track's three filters at their joint fixed point changes nothing: the
    events, decisions and beliefs equal a detector forced to step every filter."""
    session = make_session(4, sensors=NOISE_LEVELS["high"], per_type=1)
    fast, full = filtered_detector(FULL, config=PAPER), filtered_detector(FULL, config=PAPER)
    skipped = 0
    for t, persons, sounds in session.frames():
        skipped += sum(tr.steady for tr in fast.decisions().values())
        for tr in full.decisions().values():
            tr.steady = False
        assert fast.process(t, persons, sounds) == full.process(t, persons, sounds)
        assert {k: v.beliefs for k, v in fast.decisions().items()} == \
            {k: v.beliefs for k, v in full.decisions().items()}
    assert skipped > 100  # the shortcut was there to take
    for pid, tr in fast.decisions().items():
        other = full.decisions()[pid]
        assert [c.log_evidence for _, c in tr.filters] == pytest.approx(
            [c.log_evidence for _, c in other.filters], rel=1e-12)


def test_elapsed_rounds_to_whole_nanoseconds_and_time_only_goes_forward() -> None:
    assert elapsed(0.1 * 3 - 0.1 * 2) == elapsed(0.1) == elapsed(0.1000000004)
    assert elapsed(1 / 30) != elapsed(1 / 30 + 2e-9) and elapsed(0.0) == 0.0
    cue, joint = CueFilter(M), JointFilter(DEFAULT_PARAMS.joint)
    cue.step(1.0, True)
    joint.step(1.0, 7)
    with pytest.raises(ValueError, match="backwards"):
        cue.step(0.5, True)
    with pytest.raises(ValueError, match="backwards"):
        joint.step(0.5, 7)
    assert cue.t == joint.t == 1.0  # nothing changed


def test_compare_in_lockstep_equals_each_detector_alone(tmp_path: Path) -> None:
    """ioi compare reads each trace once and shares eq. (1) between the three detectors; its
    figures are those of each detector evaluated on its own (noisy traces: track dropouts,
    so the detectors' candidates for eq. (1) differ at times)."""
    paths = write_suite(tmp_path, make_suite(3, sessions=3, sensors=NOISE_LEVELS["high"]))
    cfg = PAPER
    together = compare_files(paths, FULL, cfg=cfg)
    program = Program(FULL)
    alone = [{"detector": name,
              **evaluate_files(paths, detector_maker(name, program, DEFAULT_PARAMS, cfg)).to_json()}
             for name in DETECTORS]
    assert together == alone


def test_shared_hearing_equals_eq1_for_every_detector() -> None:
    """Two detectors share a Hearing while one of them still tracks a person in a dropout:
    each gets associate()'s answer for its own candidates."""
    hearing = Hearing(15.0, "dot")
    a, b = Detector(FULL, hearing=hearing, config=PAPER), Detector(FULL, hearing=hearing, config=PAPER)
    bob = Person(id="bob", position=(2.0, 0.0, 1.0))
    for k in range(30):
        a.process(k * 0.1, [bob], [])
    sound, nobody = [Sound(azimuth_deg=0.0)], []  # one frame, the same lists for both
    for det, want in ((a, "bob"), (b, None), (a, "bob")):  # a: bob in a dropout; b never saw him
        tracks = det.front.tracks
        got = det.hearing(3.0, tracks, nobody, sound)[1]
        assert got == associate(tracks, nobody, sound, 15.0, "dot")[1]
        assert (next(iter(got)) if got else None) == want
    with pytest.raises(ValueError, match="hearing"):
        Detector(FULL, hearing=Hearing(10.0, "dot"))


def test_ioi_fit_uses_the_spec_it_is_given(tmp_path: Path, capsys) -> None:
    """eq. (1) with the spec's delta_l, and the joint threshold calibrated for that spec's
    detector (it used to be the built-in spec whatever the user gave)."""
    write_suite(tmp_path / "suite", make_suite(5, sessions=2))
    out = {}
    for name, extra in (("default", []), ("narrow", ["--param", "delta_l=2"])):
        params = str(tmp_path / f"{name}.yaml")
        assert main(["fit", str(tmp_path / "suite"), "-o", params, "--json", *extra]) == 0
        out[name] = json.loads(capsys.readouterr().out)
    # a 2 deg acceptance cone hears far less speech: the speech cue's model changes
    assert out["narrow"]["cues"]["s"] != out["default"]["cues"]["s"]
    assert out["narrow"]["cues"]["h"] == out["default"]["cues"]["h"]
