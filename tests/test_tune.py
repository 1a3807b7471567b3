"""``ioi tune``: objectives, cross-validation over whole traces, the same answer from the batch
and the online engines, and a command that writes a settings file ``ioi eval`` reads back."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ioi_fsm.cli import main
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.evaluation.evaluate import evaluate_files
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.frontend.settings_file import PRESETS, Settings
from ioi_fsm.perception.learning.tune import (
    Counts,
    Dimension,
    Evaluator,
    Objective,
    fold_of,
    load_traces,
    search,
    total,
    tune,
)
from ioi_fsm.perception.simulation.family import make_family
from ioi_fsm.perception.simulation.simulator import write_suite
from ioi_fsm.spec.loader import builtin_spec

SMALL = (Dimension("f_on", (0.0, 0.3)), Dimension("delta_away", (1.0, 3.0)),
         Dimension("metric", ("dot", "cosine")))


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("tune") / "suite"
    write_suite(d, make_family(21, episodes=4, level="mid"))
    return d


def make_spec(params: dict[str, float]):
    return builtin_spec("ioi", params=params)


def test_objectives() -> None:
    c = Counts(tp=8, fp=2, fn=4, duration_s=3600.0)
    assert Objective.parse("f1")(c) == pytest.approx(16 / 22)
    assert Objective.parse("f2")(c) == pytest.approx(5 * 8 / (5 * 8 + 4 * 4 + 2))
    assert Objective.parse("recall@3")(c) == pytest.approx(8 / 12)
    assert Objective.parse("recall@1")(c) == -2.0          # over budget: below any feasible setting
    assert Objective.parse("recall@1")(Counts(tp=1, fn=9, duration_s=3600.0)) > -2.0
    for bad in ("f0", "f-1", "recall@", "recall@-2", "precision", "fnan"):
        with pytest.raises(SettingError):
            Objective.parse(bad)


def test_the_audio_paths_latency_counts_from_the_evidence() -> None:
    """evidence_time: the first moment of a truth at which its person truly speaks and faces
    the robot at once; Counts.of keeps each audio-path true detection's lag from it (none
    without cue truths, none for the vision path), and sums keep them all."""
    from ioi_fsm.perception.evaluation.matching import evidence_time, match
    from ioi_fsm.perception.frame import CueTruth, Detection, Truth
    cues = [CueTruth("p1", "f", 1.0, 6.0), CueTruth("p1", "s", 2.5, 4.0), CueTruth("p1", "s", 5.0, 5.5),
            CueTruth("p2", "s", 0.0, 9.0), CueTruth("p2", "f", 7.0, 8.0), CueTruth("p1", "h", 0.0, 9.0)]
    assert evidence_time(cues, "p1", 0.5, 6.0) == 2.5        # the speech comes after the face
    assert evidence_time(cues, "p1", 4.5, 6.0) == 5.0        # the second turn, within [start, end]
    assert evidence_time(cues, "p1", 3.0, 6.0) == 3.0        # both already hold at the start
    assert evidence_time(cues, "p2", 0.0, 6.5) is None       # never both within it
    assert evidence_time(cues, "p3", 0.0, 9.0) is None
    truths = [Truth("p1", 0.5, 6.0, "speak_and_look"), Truth("p2", 6.0, 9.0, "speak_and_look")]
    found = [Detection("p1", 2.9, "audio"), Detection("p2", 7.5, "vision")]
    m = match(found, truths)
    c = Counts.of(m, 10.0, cues)
    assert c.audio_lags == [pytest.approx(0.4)] and c.latencies == [pytest.approx(2.4), pytest.approx(1.5)]
    assert Counts.of(m, 10.0).audio_lags == []
    assert (c + c).audio_lags == [pytest.approx(0.4)] * 2


def test_counts_add_up_to_an_evaluation_of_all_traces(folder: Path) -> None:
    from ioi_fsm import Program
    from ioi_fsm.perception.detectors.detector import Detector
    paths = sorted(folder.glob("*.jsonl"))
    ev = Evaluator(load_traces(paths), make_spec, engine="online")
    got = total(ev.counts({}), range(len(paths)))
    program = Program(make_spec({}))
    ref = evaluate_files(paths, lambda: Detector(program))
    assert (got.tp, got.fp, got.fn) == (ref.tp, ref.fp, ref.fn) and got.tp > 0
    assert sorted(got.latencies) == sorted(ref.latencies)


def test_folds_are_whole_traces_dealt_evenly_and_seeded() -> None:
    f = fold_of(11, 3, seed=4)
    assert sorted(f.count(k) for k in range(3)) == [3, 4, 4]
    assert f == fold_of(11, 3, seed=4) and f != fold_of(11, 3, seed=5)


def test_search_never_scores_below_its_start_and_is_deterministic(folder: Path) -> None:
    traces = load_traces(sorted(folder.glob("*.jsonl")))
    ev = Evaluator(traces, make_spec)
    f1 = Objective.parse("f1")
    start = f1(total(ev.counts({}), range(len(traces))))
    a = search(ev, [list(range(len(traces)))], f1, space=SMALL)
    b = search(Evaluator(traces, make_spec), [list(range(len(traces)))], f1, space=SMALL)
    assert a == b and a[1] >= start


def test_batch_and_online_engines_tune_alike(folder: Path) -> None:
    pytest.importorskip("numba")
    traces = load_traces(sorted(folder.glob("*.jsonl")))
    f1 = Objective.parse("f1")
    reps = [tune(Evaluator(traces, make_spec, engine=e), f1, folds=2, space=SMALL)
            for e in ("batch", "online")]
    assert reps[0].chosen == reps[1].chosen and reps[0].folds == reps[1].folds
    assert reps[0].score == reps[1].score
    # the detections themselves (``Evaluator.detections``), on a subset of the traces
    cfg = {"s_gap": 0.6, "f_lead_on": 0.3}
    idx = [len(traces) - 1, 0]
    got = [Evaluator(traces, make_spec, engine=e).detections(cfg, idx) for e in ("batch", "online")]
    assert got[0] == got[1] and len(got[0]) == 2 and any(got[0])


def test_a_preset_and_a_file_over_it(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("format: ioi-settings\nversion: 1\nperception:\n  s_on: 0.3\nspec:\n  delta_t1: 2.5\n")
    s = Settings.load(f, base=PRESETS["paper"])
    assert s.perception == PerceptionConfig.paper().with_values({"s_on": 0.3})
    assert s.spec_params == {"delta_v": 0.0, "delta_away": 3.0, "delta_close": 0.0, "delta_t1": 2.5}
    back = tmp_path / "back.yaml"
    back.write_text(s.to_text(comment="round trip"))
    again = Settings.load(back)
    assert again.perception == s.perception and again.spec_params == s.spec_params


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_the_command_writes_settings_that_eval_reads_back(folder: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tuned.yaml"
    code, text, err = _cli(capsys, "tune", str(folder), "-o", str(out), "--folds", "2", "--json",
                           "--grid", "f_on=0,0.3", "--grid", "delta_away=1,3", "--skip", "delta_l_deg",
                           "--rounds", "1")
    assert code == 0, err
    rep = json.loads(text)
    assert len(rep["folds"]) == 2 and rep["held_out"]["tuned"]["f1"]["n"] == 2
    assert out.read_text().startswith("# written by ioi tune")
    code, text, err = _cli(capsys, "eval", str(folder), "--settings", str(out), "--json")
    assert code == 0, err
    assert json.loads(text)["f1"] == pytest.approx(rep["all_traces"]["f1"])


def test_the_command_refuses_bad_requests(folder: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    trace = sorted(folder.glob("*.jsonl"))[0]
    before = trace.read_bytes()
    code, _, err = _cli(capsys, "tune", str(folder), "-o", str(trace))
    assert code == 2 and "overwrites an input" in err and trace.read_bytes() == before
    for args, says in ((["--grid", "zz=1,2"], "neither a perception setting"),
                       (["--grid", "f_on=a,b"], "must be numbers"), (["--skip", "zz"], "not a tuned name"),
                       (["--objective", "auc"], "objective"), (["--folds", "99"], "--folds: 99 folds"),
                       (["--grid", "f_lead_on=-1"], "--grid f_lead_on=-1.0: must be"),
                       (["--grid", "f_lead_on=x"], "numbers (or off)"),
                       (["--guard", "1", "--folds", "0"], "none with --folds 0"),
                       (["-o", "-"], "-o -: this command writes a file, not standard output")):
        code, _, err = _cli(capsys, "tune", str(folder), "-o", str(tmp_path / "x.yaml"), *args)
        assert code == 2 and says in err, (args, err)
        assert not (tmp_path / "x.yaml").exists()
    unlabelled = tmp_path / "u.jsonl"
    unlabelled.write_text('{"format": "ioi-trace", "version": 1}\n{"t": 0.0, "persons": []}\n')
    code, _, err = _cli(capsys, "tune", str(unlabelled), "-o", str(tmp_path / "x.yaml"), "--folds", "0")
    assert code == 2 and "no trace has ground truth" in err


def test_the_atomic_writer_keeps_links_and_special_files(tmp_path: Path) -> None:
    import os
    import stat

    from ioi_fsm.perception.io.atomic import write_text_atomic
    real = tmp_path / "real.yaml"
    real.write_text("old")
    link = tmp_path / "link.yaml"
    link.symlink_to(real)
    write_text_atomic(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        write_text_atomic(fifo, "through the pipe")
        assert os.read(reader, 100) == b"through the pipe"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)   # still a pipe, not replaced by a file
    with pytest.raises(ValueError, match="also an input"):
        write_text_atomic(link, "x", inputs=[real])
    assert real.read_text() == "new" and not list(tmp_path.glob(".*.tmp"))


def test_a_tuned_file_means_the_same_under_any_preset(folder: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "t.yaml"
    code, text, err = _cli(capsys, "tune", str(folder), "-o", str(out), "--folds", "0", "--preset", "paper",
                           "--grid", "metric=dot,cosine", "--grid", "f_on=0,0.2", "--rounds", "1", "--json")
    assert code == 0, err
    f1 = json.loads(text)["all_traces"]["f1"]
    for preset in ([], ["--preset", "paper"], ["--preset", "default"]):
        code, text, err = _cli(capsys, "eval", str(folder), "--settings", str(out), "--json", *preset)
        assert code == 0, err
        assert json.loads(text)["f1"] == pytest.approx(f1), preset


def test_an_unknown_given_input_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "given.jsonl"
    bad.write_text('{"format": "ioi-trace", "version": 1}\n'
                   '{"t": 0.0, "persons": [{"id": "p1", "position": [2, 0, 1]}]}\n'
                   '{"t": 0.1, "persons": [{"id": "p1", "position": [2, 0, 1]}], "given": {"zz": ["p1"]}}\n'
                   '{"truth": {"person": "p1", "start": 0.0, "end": 0.1, "kind": "look"}}\n')
    for argv in (["eval", str(bad)], ["tune", str(bad), "-o", str(tmp_path / "x.yaml"), "--folds", "0"]):
        code, _, err = _cli(capsys, *argv)
        assert code == 2 and str(bad) in err and "'zz'" in err and "Traceback" not in err, err


class _Landscape:
    """A fake evaluator whose one trace scores a setting by a table: only the pair
    (f_on 0.8, f_gap 0.2) beats the start, and each of its two moves alone scores worse."""

    def __init__(self) -> None:
        self.tried: list[dict] = []

    def knows(self, name: str) -> bool:
        return name in ("f_on", "f_gap", "s_on")

    def base_value(self, name: str) -> float:
        return 0.0 if name != "f_on" else 0.3

    def valid(self, cand) -> bool:
        return True

    def counts(self, cfg) -> list[Counts]:
        self.tried.append(dict(cfg))
        tp = {(0.3, 0.0): 6, (0.8, 0.0): 4, (0.3, 0.2): 5, (0.8, 0.2): 9}.get((cfg["f_on"], cfg["f_gap"]), 0)
        return [Counts(tp=tp, fn=10 - tp)]


def test_a_gap_is_searched_jointly_with_its_on_delay() -> None:
    space = (Dimension("f_on", (0.3, 0.8)), Dimension("f_gap", (0.0, 0.2)), Dimension("s_on", (0.0, 0.1)))
    ev = _Landscape()
    cfg, best = search(ev, [[0]], Objective.parse("recall@1000"), space=space)
    assert (cfg["f_on"], cfg["f_gap"]) == (0.8, 0.2) and best == pytest.approx(0.9)
    # without the pairing (no f_on in the space to pair with) the descent stays where it began
    ev2 = _Landscape()
    cfg2, _ = search(ev2, [[0]], Objective.parse("recall@1000"), space=space[1:], start={"f_on": 0.3})
    assert cfg2["f_gap"] == 0.0


def test_a_users_grid_is_where_the_search_ends() -> None:
    """``--grid f_on=0.8,1.0`` (``only``): the start 0.3 scores best of all, yet the setting found
    is one of the grid's values; without ``only`` the start stays, as coordinate descent keeps it."""
    ev = _Landscape()
    cfg, best = search(ev, [[0]], Objective.parse("recall@1000"),
                       space=(Dimension("f_on", (0.8, 1.0), only=True),), start={"f_gap": 0.0})
    assert cfg["f_on"] == 0.8 and best == pytest.approx(0.4)   # (0.8, 0.0) scores 4 of 10, 1.0 none
    cfg, best = search(_Landscape(), [[0]], Objective.parse("recall@1000"),
                       space=(Dimension("f_on", (0.8, 1.0)),), start={"f_gap": 0.0})
    assert cfg["f_on"] == 0.3 and best == pytest.approx(0.6)


def test_the_responsive_example_is_the_latency_budget_row() -> None:
    """docs/examples/responsive.yaml loads, and keeps the on-delays within the 0.4 s budget it
    was chosen under (bench/choose_defaults.py --latency-budget 0.4)."""
    root = Path(__file__).resolve().parents[1]
    s = Settings.load(root / "docs" / "examples" / "responsive.yaml")
    p = s.perception
    assert p.f_on <= 0.4 and p.s_on <= 0.4 and (p.f_on, p.f_gap, p.s_off) == (0.4, 0.1, 0.35)
    assert p.f_lead_on is None and p.delta_l_deg == 12.0
    assert s.spec_params == {"delta_v": 0.0, "delta_away": 2.0}


def test_the_within_latency_example_is_the_latency_criterions_row() -> None:
    """docs/examples/within_latency.yaml loads whole (every setting written, so it means the same
    under any preset) with the row of bench/choose_defaults.py --criterion latency."""
    root = Path(__file__).resolve().parents[1]
    s = Settings.load(root / "docs" / "examples" / "within_latency.yaml")
    p = s.perception
    assert (p.f_on, p.f_gap, p.s_on, p.s_off, p.f_lead_on, p.pose_tau_s) == (0.6, 0.1, 0.0, 0.2, None, 0.2)
    assert s.spec_params == {"delta_v": 0.0, "delta_away": 2.0, "delta_close": 3.0}
    paper = Settings.load(root / "docs" / "examples" / "within_latency.yaml", base=PRESETS["paper"])
    assert paper.perception == p


def _fold(tuned: float | None, start: float | None) -> dict[str, dict[str, float | None]]:
    return {"tuned": {"objective": tuned}, "start": {"objective": start}}


def test_the_guard_adopts_only_a_held_out_gain() -> None:
    from ioi_fsm.perception.learning.tune import adopts
    gain = [_fold(0.9, 0.8), _fold(0.85, 0.8), _fold(0.8, 0.8)]           # +0.1, +0.05, 0
    loss = [_fold(0.7, 0.8), _fold(0.85, 0.8), _fold(0.8, 0.8)]           # -0.1, +0.05, 0
    assert adopts(gain, 0.0)[0] and not adopts(loss, 0.0)[0]
    assert adopts(loss, None) == (True, "no guard")
    assert adopts([], 1.0)[0]                                              # --folds 0: nothing to judge by
    assert not adopts([_fold(0.8, 0.8)] * 3, 0.0)[0]                       # no gain at all
    assert not adopts([_fold(None, None)] * 2, 0.0)[0]                     # nothing scored
    # mean +0.05, se 0.0289: above 1 se, below 2
    ok, why = adopts(gain, 1.0)
    assert ok and "+0.050" in why and "exceeds 1 se" in why
    assert not adopts(gain, 2.0)[0]
    noisy = [_fold(0.9, 0.8), _fold(0.75, 0.8), _fold(0.82, 0.8)]          # mean +0.023, se 0.043
    assert adopts(noisy, 0.5)[0] and not adopts(noisy, 1.0)[0]
    assert not adopts([_fold(0.9, 0.8), _fold(None, None)], 0.5)[0]        # one fold: no standard error


def test_tune_keeps_the_start_settings_when_the_guard_says_so(folder: Path) -> None:
    traces = load_traces(sorted(folder.glob("*.jsonl")))
    f1 = Objective.parse("f1")
    free = tune(Evaluator(traces, make_spec), f1, folds=2, space=SMALL, guard=None)
    assert free.adopted and free.chosen == free.found
    for guard in (0.0, 1.0, 50.0):
        rep = tune(Evaluator(traces, make_spec), f1, folds=2, space=SMALL, guard=guard)
        assert rep.found == free.found and rep.folds == free.folds
        if guard == 50.0:
            assert not rep.adopted
        base = {d.name: Evaluator(traces, make_spec).base_value(d.name) for d in SMALL}
        assert rep.chosen == (rep.found if rep.adopted else base)
        ev = Evaluator(traces, make_spec)
        assert rep.score == pytest.approx(f1(total(ev.counts(rep.chosen), range(len(traces)))))
    with pytest.raises(SettingError, match="--guard"):
        tune(Evaluator(traces, make_spec), f1, folds=2, space=SMALL, guard=-1.0)


def test_the_command_reports_and_obeys_its_guard(folder: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    common = [str(folder), "--folds", "2", "--grid", "f_on=0,0.3", "--skip", "delta_l_deg", "--rounds", "1"]
    out = tmp_path / "g.yaml"
    code, text, err = _cli(capsys, "tune", *common, "-o", str(out), "--guard", "50")
    assert code == 0, err
    assert "kept the starting settings" in text and "does not exceed 50 se" in text
    code, text, err = _cli(capsys, "tune", *common, "-o", str(out), "--guard", "off", "--json")
    rep = json.loads(text)
    assert code == 0 and rep["adopted"] and rep["chosen"] == rep["found"] and rep["guard"]["se"] is None
    for bad in ("-1", "nan", "inf", "some"):
        code, _, err = _cli(capsys, "tune", *common, "-o", str(tmp_path / "n.yaml"), "--guard", bad)
        assert code == 2 and "--guard" in err and not (tmp_path / "n.yaml").exists(), (bad, err)


def test_a_fold_without_truth_counts_the_false_alarms_of_either_side() -> None:
    """A held-out fold with no truth: where one setting makes false alarms and the other makes
    none, the one without scores a perfect 1 (the guard sees the loss); where neither detects
    anything the fold is left out for both."""
    from ioi_fsm.perception.learning import tune as T

    class Fake:
        traces = [T.Trace(f"t{i}", [], [], 60.0) for i in range(4)]
        base = Settings()
        runs = person_frames = 0
        seconds = 0.0

        def counts(self, cfg):
            noisy = cfg.get("f_on") == 0.0
            # traces 0-1 labelled; 2-3 without truth, where f_on 0 makes false alarms
            hit = Counts(tp=1, duration_s=60.0) if noisy else Counts(fn=1, duration_s=60.0)
            return [hit, hit, Counts(fp=3 if noisy else 0, duration_s=60.0), Counts(duration_s=60.0)]

        def knows(self, name):
            return name == "f_on"

        def base_value(self, name):
            return 1.0

        def valid(self, cfg):
            return True

        def settings(self, cfg):
            return Settings()

    rep = T.tune(Fake(), Objective.parse("f1"), folds=4, space=(Dimension("f_on", (0.0, 1.0)),), guard=0.0)
    by = {tuple(f["traces"]): f for f in rep.folds}
    assert rep.found == {"f_on": 0.0}
    assert (by[("t2",)]["tuned"]["objective"], by[("t2",)]["start"]["objective"]) == (0.0, 1.0)
    assert by[("t3",)]["tuned"]["objective"] is None and by[("t3",)]["start"]["objective"] is None
    assert "+0.333" in rep.reason and "3 folds" in rep.reason           # gains +1, +1, -1
    assert rep.adopted and not T.adopts(rep.folds, 0.5)[0]


def test_a_fold_over_the_false_alarm_budget_prints_its_rate(folder: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """recall@N: a held-out fold over the budget shows N/h (its false alarms per hour) and a
    note, never a negative objective in the fold table."""
    code, text, err = _cli(capsys, "tune", str(folder), "-o", str(tmp_path / "r.yaml"),
                           "--objective", "recall@0", "--folds", "2", "--rounds", "1")
    assert code == 0, err
    rows = [line.split() for line in text.splitlines() if line.strip()[:1].isdigit()]
    assert len(rows) == 2 and all(not c.startswith("-") for r in rows for c in r[2:])
    assert any(c.endswith("/h") for r in rows for c in r[2:])      # this suite makes false alarms
    assert "over the budget of 0 false alarms per hour" in text


def test_a_files_spec_parameter_errors_name_its_line(folder: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A spec parameter of a settings file that the spec does not declare, or that its loader
    refuses, is reported at the file's line (not the spec's), by every command that reads it."""
    for body, says in (("spec:\n  s_gap: 0.6\n", "spec.s_gap: not a parameter of this spec"),
                       ("spec:\n  delta_l: 200\n", "spec.delta_l: override delta_l=200.0: an angle"),
                       ("spec:\n  delta_away: -1\n",
                        "spec.delta_away: override delta_away=-1.0: a duration")):
        f = tmp_path / "bad.yaml"
        f.write_text("format: ioi-settings\nversion: 1\n" + body)
        for cmd in (["eval", str(folder)], ["tune", str(folder), "-o", str(tmp_path / "o.yaml")]):
            code, _, err = _cli(capsys, *cmd, "--settings", str(f))
            assert code == 2 and f"{f}:4 {says}" in err, (cmd, err)
            assert not (tmp_path / "o.yaml").exists()


def test_eval_refuses_events_on_its_report_stream(folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _cli(capsys, "eval", str(folder), "--events", "-")
    assert code == 2 and "--events -: ioi eval prints its report on standard output" in err
