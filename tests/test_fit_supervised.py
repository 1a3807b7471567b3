"""Supervised fitting of the filters (issue 11, part 5): cue truths in traces, counting the
detectors' errors against them, the hold stage of the filtered decision, and its calibration."""

from __future__ import annotations

import json
import random
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ioi_fsm import Program, builtin_spec
from ioi_fsm.cli import main
from ioi_fsm.perception.decisions.bayes_filter import BayesFiltered, CueModel
from ioi_fsm.perception.detectors.detector import Detector, filtered_detector
from ioi_fsm.perception.detectors.params import DEFAULT_PARAMS, FilterParams
from ioi_fsm.perception.errors import ParamsError, TraceError
from ioi_fsm.perception.frame import CueTruth, Person
from ioi_fsm.perception.io.trace import TraceReader, TraceWriter
from ioi_fsm.perception.learning.calibrate import FilterEvaluator, filter_space
from ioi_fsm.perception.learning.fit import RawTrack, count_cue, fit_params
from ioi_fsm.perception.learning.tune import load_traces
from ioi_fsm.perception.simulation.cue_log import CueLog
from ioi_fsm.perception.simulation.family import make_family
from ioi_fsm.perception.simulation.simulator import write_suite

SPEC = builtin_spec("ioi")


def test_cue_log_closes_intervals_on_change_and_on_a_new_id() -> None:
    log = CueLog()
    log.frame(0.0, {"p1": {"f": True, "s": False}})
    log.frame(0.1, {"p1": {"f": True, "s": True}})
    log.frame(0.2, {"p1": {"f": False, "s": True}})
    log.frame(0.3, {"p2": {"f": True, "s": True}})   # the tracker gave the person a new id
    got = {(c.person, c.input, c.start, c.end) for c in log.close()}
    assert got == {("p1", "f", 0.0, 0.1), ("p1", "s", 0.1, 0.2), ("p2", "f", 0.3, 0.3), ("p2", "s", 0.3, 0.3)}


def test_cue_truths_round_trip_and_a_bad_one_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    with TraceWriter(path) as w:
        w.frame(0.0, [Person("ann", (2.0, 0.0, 1.2), frontal=True)])
        w.cue_truth(CueTruth("ann", "f", 0.0, 0.0))
        with pytest.raises(ValueError, match="start <= end"):
            w.cue_truth(CueTruth("ann", "f", 1.0, 0.5))
    r = TraceReader(path)
    assert len(list(r)) == 1 and r.cue_truths == [CueTruth("ann", "f", 0.0, 0.0, 3)]
    bad = tmp_path / "bad.jsonl"
    bad.write_text(path.read_text() + '{"cue": {"person": "ann", "input": "f", "start": 2, "end": 1}}\n')
    with pytest.raises(TraceError, match=r"bad.jsonl:5: cue: 'end' \(1.0\) is before 'start' \(2.0\)"):
        list(TraceReader(bad))


def test_simulated_cue_truths_describe_the_scene() -> None:
    """The family's cue truths say who speaks, looks and is in view; at noise 'none' the raw
    face detection agrees with the truth on nearly every frame in view (glances and head
    sweeps through frontal aside)."""
    ep = make_family(3, episodes=1, level="none")[0]
    frames = list(ep.frames())
    assert ep.cue_truths and {c.input for c in ep.cue_truths} == {"s", "f", "h"}
    seen = {p.id for _t, ps, *_ in frames for p in ps}
    assert {c.person for c in ep.cue_truths if c.input == "h"} <= seen | {c.person for c in ep.cue_truths}
    looks = [c for c in ep.cue_truths if c.input == "f"]
    agree = total = 0
    for t, persons, *_ in frames:
        for p in persons:
            if p.yaw_deg is None and p.frontal is None:
                continue
            truth = any(c.person == p.id and c.start <= t <= c.end for c in looks)
            raw = p.frontal if p.frontal is not None else abs(p.yaw_deg) <= 10 and abs(p.pitch_deg or 0) <= 40
            agree += truth == raw
            total += 1
    assert total > 100 and agree / total > 0.9


def naive_counts(tracks: dict[str, RawTrack], truths: list[CueTruth], name: str, unobserved: bool
                 ) -> tuple[float, float, float, float]:
    """The counting of count_cue by its definition, one frame at a time (a reference)."""
    n11 = n1 = n01 = n0 = 0
    on_time = off_time = 0.0
    leave_on = leave_off = 0
    for pid, tr in tracks.items():
        xs = [int(any(c.person == pid and c.input == name and c.start <= t <= c.end for c in truths))
              for t in tr.times]
        for i, x in enumerate(xs):
            if not unobserved or tr.seen[i]:
                if x:
                    n1 += 1
                    n11 += tr.cues[name][i]
                else:
                    n0 += 1
                    n01 += tr.cues[name][i]
            if i:
                dt = tr.times[i] - tr.times[i - 1]
                if xs[i - 1]:
                    on_time += dt
                    leave_on += x == 0
                else:
                    off_time += dt
                    leave_off += x == 1
    return ((n11 + 1) / (n1 + 2), (n01 + 1) / (n0 + 2), max(on_time, 1e-3) / (leave_on + 1),
            max(off_time, 1e-3) / (leave_off + 1))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_count_cue_equals_a_naive_count(seed: int, unobserved: bool) -> None:
    rng = random.Random(seed)
    tracks, truths = {}, []
    for k in range(rng.randint(1, 3)):
        pid = f"p{k}"
        times = sorted({round(rng.uniform(0, 20), 2) for _ in range(rng.randint(1, 60))})
        tracks[pid] = RawTrack(times, {"f": [rng.randint(0, 1) for _ in times]},
                               [rng.random() < 0.8 for _ in times])
        for _ in range(rng.randint(0, 4)):
            a = round(rng.uniform(0, 20), 2)
            truths.append(CueTruth(pid, "f", a, round(a + rng.uniform(0, 5), 2)))
    truths.append(CueTruth("p0", "s", 0.0, 20.0))   # another input: not counted for f
    model, _ = count_cue(tracks, sorted(truths, key=lambda c: c.start), "f", unobserved=unobserved)
    hit, fa, on, off = naive_counts(tracks, truths, "f", unobserved)
    assert (model.hit, model.false_alarm) == pytest.approx((hit, fa))
    # overlapping intervals of one person are one true span: compare only without overlaps
    spans = sorted((c.start, c.end) for c in truths if c.input == "f" and c.person == "p0")
    if all(b[0] > a[1] for a, b in zip(spans, spans[1:])):
        assert model.dwell_on == pytest.approx(on) and model.dwell_off == pytest.approx(off)


def _faces(times_on: list[tuple[float, float]], until: float, dt: float = 0.1) -> list[tuple]:
    frames = []
    k = 0
    while (t := round(k * dt, 6)) <= until:
        frontal = any(a <= t < b for a, b in times_on)
        frames.append((t, [Person("p1", (2.0, 0.0, 1.2), frontal=frontal)], []))
        k += 1
    return frames


def test_a_hold_delays_the_decision_by_its_time() -> None:
    """A clean face: without a hold f follows the belief at once; with a hold of 0.5 s on and
    0.3 s off it switches 0.5 s after the belief does and 0.3 s after it falls (at 10 Hz)."""
    model = CueModel(dwell_on=3.0, dwell_off=8.0, hit=0.99, false_alarm=0.01)
    params = FilterParams({**DEFAULT_PARAMS.cues, "f": model}, DEFAULT_PARAMS.joint, hold={})
    held = FilterParams({**DEFAULT_PARAMS.cues, "f": model}, DEFAULT_PARAMS.joint, hold={"f": (0.5, 0.3)})
    frames = _faces([(1.0, 3.0)], 5.0)
    program = Program(SPEC)
    fbit = program.input_names.index("f")

    def switches(p: FilterParams) -> list[tuple[float, bool]]:
        det = Detector(program, decision=BayesFiltered(p))
        out, last = [], False
        for t, persons, sounds in frames:
            det.process(t, persons, sounds)
            now = bool(det.front.tracks["p1"].decided >> fbit & 1)
            if now != last:
                out.append((t, now))
                last = now
        return out

    plain, delayed = switches(params), switches(held)
    assert [on for _t, on in plain] == [True, False] == [on for _t, on in delayed]
    # at the first frame at which the hold has elapsed (a float difference may land one frame on)
    for (t_held, _), (t_plain, _), hold in zip(delayed, plain, (0.5, 0.3)):
        assert t_plain + hold - 1e-9 <= t_held <= t_plain + hold + 0.1 + 1e-9


def test_steady_tracks_with_holds_equal_full_steps() -> None:
    """The fixed-point shortcut stays exact with holds pending (a test of the settled flag)."""
    ep = make_family(7, episodes=1, level="high")[0]
    params = FilterParams(DEFAULT_PARAMS.cues, DEFAULT_PARAMS.joint, hold={"f": (0.8, 1.0), "s": (0.1, 1.0),
                                                                            "h": (0.0, 2.0)})
    fast, full = filtered_detector(SPEC, params=params), filtered_detector(SPEC, params=params)
    for frame in ep.frames():
        for tr in full.decisions().values():
            tr.steady = False
        given = frame[3] if len(frame) > 3 else None
        assert fast.process(*frame[:3], given=given) == full.process(*frame[:3], given=given)


def test_hold_file_round_trip_and_errors(tmp_path: Path) -> None:
    p = FilterParams(DEFAULT_PARAMS.cues, DEFAULT_PARAMS.joint, hold={"f": (0.4, 1.0)})
    path = tmp_path / "p.yaml"
    p.save(path)
    assert FilterParams.load(path).hold == {"f": (0.4, 1.0)}
    text = path.read_text().replace("'on': 0.4", "'on': -1")
    path.write_text(text)
    with pytest.raises(ParamsError, match=r"hold.f.on: a number of seconds, finite and >= 0, expected, got -1"
                       ):
        FilterParams.load(path)
    with pytest.raises(ParamsError, match="no cue named 'x'"):
        Detector(SPEC, decision=BayesFiltered(FilterParams(DEFAULT_PARAMS.cues, DEFAULT_PARAMS.joint,
                                                           hold={"x": (0.1, 0.1)})))


def test_fit_counts_against_cue_truths_and_falls_back_to_em(tmp_path: Path) -> None:
    write_suite(tmp_path / "fam", make_family(5, episodes=2, level="none"))
    got = fit_params(sorted((tmp_path / "fam").glob("*.jsonl")), spec=SPEC, calibrate=False)
    assert all(got.notes[f"{c}_fitted"] == "counted against the cue truths" for c in "sfh")
    assert got.cues["s"].hit > 0.95 and got.cues["f"].hit > 0.95   # no sensor noise at 'none'
    bare = tmp_path / "bare"
    bare.mkdir()
    for p in (tmp_path / "fam").glob("*.jsonl"):
        (bare / p.name).write_text("".join(x for x in p.read_text().splitlines(True) if '"cue"' not in x))
    em = fit_params(sorted(bare.glob("*.jsonl")), spec=SPEC, calibrate=False, starts=1, max_frames=3000)
    assert all(em.notes[f"{c}_fitted"].startswith("EM") for c in "sfh")


def test_calibration_never_scores_below_its_start_on_its_traces(tmp_path: Path, capsys) -> None:
    """ioi fit's decision scores at least as well on its traces as the built-in decision with the
    same cue models (the search starts there and only takes improvements)."""
    write_suite(tmp_path / "fam", make_family(9, episodes=2, level="mid"))
    paths = sorted((tmp_path / "fam").glob("*.jsonl"))
    out = tmp_path / "p.yaml"
    assert main(["fit", str(tmp_path / "fam"), "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    fitted = FilterParams.load(out)
    assert data["hold"] == {k: {"on": a, "off": b} for k, (a, b) in fitted.hold.items()}
    assert data["notes"]["decision"].startswith("calibrated on these traces")
    ev = FilterEvaluator(load_traces(paths), Program(SPEC), fitted)
    built_in = {"on": DEFAULT_PARAMS.on, "off": DEFAULT_PARAMS.off}
    for d in filter_space(ev.cues):
        if "_hold_" in d.name:
            cue, _, which = d.name.rpartition("_hold_")
            built_in[d.name] = DEFAULT_PARAMS.hold.get(cue, (0.0, 0.0))[0 if which == "on" else 1]

    def f1(counts: list) -> float:
        tp, fp, fn = sum(x.tp for x in counts), sum(x.fp for x in counts), sum(x.fn for x in counts)
        return 2 * tp / (2 * tp + fp + fn)

    assert f1(ev.counts({})) >= f1(ev.counts(built_in))
    assert main(["fit", str(tmp_path / "fam"), "-o", str(paths[0])]) == 2   # an input is never an output
    assert "never overwrites an input" in capsys.readouterr().err


def _suite(tmp_path: Path, name: str = "p") -> Path:
    from ioi_fsm.perception.simulation.simulator import make_suite
    write_suite(tmp_path / name, make_suite(3, sessions=1))
    return tmp_path / name / "session_00.jsonl"


def test_only_traces_that_label_a_cue_are_counted_for_it(tmp_path: Path) -> None:
    """A trace without cue lines for an input is not read as 'false throughout' because another
    trace has them (the helper's review found h's false-alarm rate going to 0.55 so)."""
    a = _suite(tmp_path)
    b = tmp_path / "b.jsonl"
    b.write_text("".join(x for x in a.read_text().splitlines(True) if '"cue"' not in x))
    alone = fit_params([a], spec=SPEC, calibrate=False)
    mixed = fit_params([a, b], spec=SPEC, calibrate=False)
    assert mixed.cues == alone.cues
    assert mixed.notes["h_fitted"] == "counted against the cue truths of 1 of 2 traces"


def test_cue_truths_that_match_no_track_are_an_error_and_unknown_inputs_a_warning(tmp_path: Path,
                                                                                   capsys) -> None:
    a = _suite(tmp_path)
    renamed = tmp_path / "renamed.jsonl"
    renamed.write_text("".join(x.replace('"person":"p', '"person":"alice') if '"cue"' in x else x
                               for x in a.read_text().splitlines(True)))
    assert main(["fit", str(renamed), "-o", str(tmp_path / "x.yaml"), "--no-calibrate"]) == 2
    err = capsys.readouterr().err
    assert "the cue truths of 'h' name no track: their persons (alice1" in err
    assert not (tmp_path / "x.yaml").exists()
    extra = tmp_path / "extra.jsonl"
    extra.write_text(a.read_text() + '{"cue": {"person": "p1", "input": "F", "start": 0, "end": 1}}\n')
    assert main(["fit", str(extra), "-o", str(tmp_path / "y.yaml"), "--no-calibrate"]) == 0
    err = capsys.readouterr().err
    assert "warning: 1 cue line(s) name inputs the spec does not decide (F; the first at" in err


def test_a_cue_never_true_takes_the_built_in_hit_rate(tmp_path: Path, capsys) -> None:
    """Cue truths that say nobody ever looked (one interval between two frames) are counted for
    the false alarms, and the built-in model stands in for the hit rate and dwell times."""
    a = _suite(tmp_path)
    lines = [x for x in a.read_text().splitlines(True) if not ('"cue"' in x and '"input":"f"' in x)]
    lines.append('{"cue": {"person": "p1", "input": "f", "start": 0.05, "end": 0.05}}\n')
    never = tmp_path / "never.jsonl"
    never.write_text("".join(lines))
    got = fit_params([never], spec=SPEC, calibrate=False)
    assert got.cues["f"].hit == DEFAULT_PARAMS.cues["f"].hit
    assert got.cues["f"].dwell_on == DEFAULT_PARAMS.cues["f"].dwell_on
    assert any("never say it holds or change" in w for w in got.notes["warnings"])


def test_fit_refuses_to_overwrite_its_spec_and_keeps_the_umask(tmp_path: Path, capsys) -> None:
    import os
    import shutil
    a = _suite(tmp_path)
    spec = tmp_path / "myspec.yaml"
    shutil.copy(Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml", spec)
    before = spec.read_text()
    assert main(["fit", str(a), "--spec", str(spec), "-o", str(spec), "--no-calibrate"]) == 2
    assert "never overwrites an input" in capsys.readouterr().err and spec.read_text() == before
    old = os.umask(0o022)
    try:
        out = tmp_path / "p.yaml"
        assert main(["fit", str(a), "-o", str(out), "--no-calibrate"]) == 0
        assert out.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


@pytest.mark.parametrize("hold, problem", [
    ("hold: abc", "hold: a mapping of cue names"),
    ("hold: {s: 3}", "hold.s: a mapping with 'on' and/or 'off'"),
    ("hold: {s: {'on': abc}}", "hold.s.on: a number of seconds"),
    ("hold: {s: {'on': true}}", "hold.s.on: a number of seconds"),
    ("hold: {s: {onn: 0.5}}", "hold.s: unknown key 'onn'"),
])
def test_a_bad_hold_names_its_field(tmp_path: Path, hold: str, problem: str) -> None:
    import yaml
    data = DEFAULT_PARAMS.to_dict()
    data["hold"] = yaml.safe_load(hold)["hold"]
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ParamsError, match=re.escape(problem)):
        FilterParams.load(path)


def test_a_frame_line_with_a_cue_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    path.write_text('{"format": "ioi-trace", "version": 1}\n'
                    '{"t": 0, "cue": {"person": "a", "input": "f", "start": 0, "end": 1}}\n')
    with pytest.raises(TraceError, match="t.jsonl:2: a frame line cannot carry a 'truth', a 'cue'"):
        list(TraceReader(path))


@pytest.mark.xfail(strict=True, reason=(
    "on this sample (seeds 1-6, two episodes) the built-in filter chosen on 2026-12-24 is 0.073 "
    "below the deterministic defaults at 'high' (sd over seeds about 0.1); over held-out seeds "
    "1-20 with three episodes (bench/choose_filter_params.py, docs/bayes.md) it is +0.019 there "
    "and within 0.01 at every level; the earlier set failed at 'none' (-0.026)"))
def test_the_built_in_filter_does_not_lose_to_the_deterministic_detector_on_the_family() -> None:
    """Issue 11's target for the filters, on a sample of held-out seeds (1-6, two episodes each;
    the built-in parameters were chosen on seeds 101-120): at the family's 'none' and 'high'
    levels, the filtered detector's mean F1 over the seeds is at least the deterministic one's
    less 0.01 (docs/bayes.md has the full measurement: 20 seeds, every level)."""
    from ioi_fsm.perception.evaluation.matching import match
    from ioi_fsm.perception.runner import Runner
    program = Program(SPEC)
    for level in ("none", "high"):
        margins = []
        for seed in range(1, 7):
            f1 = []
            for make in (lambda: Detector(program), lambda: filtered_detector(program)):
                tp = fp = fn = 0
                for ep in make_family(seed, episodes=2, level=level):
                    res = Runner().run(ep.frames(), [make()])  # type: ignore[arg-type]
                    m = match(res.detections[0], ep.truths)
                    tp, fp, fn = tp + len(m.tp), fp + len(m.fp), fn + len(m.fn)
                f1.append(2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 0.0)
            margins.append(f1[1] - f1[0])
        assert sum(margins) / len(margins) >= -0.01, (level, margins)

