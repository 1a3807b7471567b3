"""The home scenario family (``ioi simulate --family home``): its worlds are drawn from the
documented ranges, its timelines are whole, it is deterministic, and the application's
ends of interaction travel through the trace to the detector."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import subprocess
import sys

import pytest

from ioi_fsm import Program
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.io.sources import open_source
from ioi_fsm.perception.io.trace import TraceReader, TraceWriter
from ioi_fsm.perception.runner import Runner
from ioi_fsm.perception.simulation.family import NOISE, Ranges, bearing, make_episode, make_family
from ioi_fsm.perception.simulation.simulator import write_suite
from ioi_fsm.spec.loader import builtin_spec

EPISODES = [make_episode(seed, level="mid") for seed in range(200, 260)]


def test_worlds_stay_in_the_documented_ranges() -> None:
    rg = Ranges()
    for ep in EPISODES:
        w = ep.world
        assert rg.people[0] <= len(w.agents) <= rg.people[1]
        assert rg.half_fov_deg[0] <= w.half_fov_deg <= rg.half_fov_deg[1]
        assert rg.rate_hz[0] <= w.rate_hz <= rg.rate_hz[1]
        bearings = [bearing(a.place) for a in w.agents]
        for a in w.agents:
            assert rg.distance_m[0] <= math.hypot(a.place[0], a.place[1]) <= rg.distance_m[1]
            assert abs(bearing(a.place)) <= w.half_fov_deg
        for b1, b2 in itertools.combinations(bearings, 2):
            assert abs(b1 - b2) >= rg.min_separation_deg - 1e-9


def test_the_family_covers_its_hard_cases() -> None:
    """Across 60 episodes every documented variety occurs: close pairs, both face formats,
    both sound formats, a radio or TV within 15 deg of a person, application ends, every
    behaviour and both kinds of truth."""
    close = min(abs(bearing(a.place) - bearing(b.place)) for ep in EPISODES
                for a, b in itertools.combinations(ep.world.agents, 2))
    assert close < 10.0
    assert {a.face for ep in EPISODES for a in ep.world.agents} == {"pose", "flag"}
    assert {ep.world.elevation for ep in EPISODES} == {True, False}
    assert {ep.world.app_ends for ep in EPISODES} == {True, False}
    near = [(s, a) for ep in EPISODES for s in ep.world.sources for a in ep.world.agents
            if abs((bearing(s.place) - bearing(a.place) + 180) % 360 - 180) <= 15.0]
    assert near and {s.kind for s, _ in near} == {"radio", "tv"}
    kinds = {k for ep in EPISODES for k, *_ in ep.scenes}
    assert kinds == {"turn_then_speak", "speak_then_turn", "long_look", "reinitiate", "glance",
                     "conversation", "passer_by", "idle"}
    assert {k for ep in EPISODES for *_, k in ep.truths_true} == {"speak_and_look", "look"}
    sizes = {len(ep.world.agents) for ep in EPISODES}
    assert sizes == {1, 2, 3, 4}


def test_every_timeline_is_whole_and_truths_lie_in_it() -> None:
    for ep in EPISODES[:20]:
        for segs in ep.segs.values():
            segs = sorted(segs, key=lambda s: s.t0)
            assert segs[0].t0 == 0.0 and segs[-1].t1 >= ep.duration - 1e-9
            for a, b in zip(segs, segs[1:]):
                assert abs(a.t1 - b.t0) < 1e-9
        for who, start, end, _kind in ep.truths_true:
            assert 0 <= start < end <= ep.duration and who in ep.segs


def test_frames_are_irregular_and_ordered_with_noise_and_regular_without() -> None:
    ep = EPISODES[0]
    times = [f[0] for f in ep.frames()]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert min(gaps) > 0
    assert max(gaps) / min(gaps) > 1.5   # jitter and dropped frames
    clean = make_episode(EPISODES[0].seed, level="none")
    times = [f[0] for f in clean.frames()]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert max(gaps) - min(gaps) < 1e-5


def test_a_seed_gives_the_same_files(tmp_path) -> None:
    a = write_suite(tmp_path / "a", make_family(3, episodes=2, level="high"))
    b = write_suite(tmp_path / "b", make_family(3, episodes=2, level="high"))
    c = write_suite(tmp_path / "c", make_family(4, episodes=2, level="high"))
    assert [p.read_bytes() for p in a] == [p.read_bytes() for p in b]
    assert [p.read_bytes() for p in a] != [p.read_bytes() for p in c]
    about = json.loads((tmp_path / "a" / "suite.json").read_text())
    assert about["family"] == "home" and about["noise"] == "high" and about["seeds"] == [3000, 3001]


def test_noise_levels_are_ordered() -> None:
    for name in ("yaw_sigma_deg", "speech_miss_prob", "doa_sigma_deg", "dropout_rate_hz", "jitter"):
        values = [getattr(NOISE[k], name) for k in ("none", "low", "mid", "high")]
        assert values[0] == 0 and values == sorted(values) and values[1] < values[3]


def test_the_application_end_travels_through_a_trace(tmp_path) -> None:
    """A trace's ``given`` is read back and handed to the detector: ``e`` ends an IoI."""
    path = tmp_path / "t.jsonl"
    face = {"id": "p1", "position": [2.0, 0.0, 1.2], "yaw_deg": 0.0}
    with TraceWriter(path) as w:
        for k in range(60):
            w.frame(k / 10, [face], given={"e": ["p1"]} if k == 50 else None)
    frames = list(TraceReader(path))
    assert [len(f) for f in frames].count(4) == 1 and frames[50][3] == {"e": ["p1"]}
    det = Detector(Program(builtin_spec("ioi")))
    ended = []
    runner = Runner(after_frame=lambda t, evs: ended.extend(
        (round(t, 1), e.transition) for e in evs if getattr(e, "transition", None) == "interaction_ended"))
    runner.run(open_source(path), [det])
    assert ended == [(5.0, "interaction_ended")]


def test_a_bad_given_names_the_line(tmp_path) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text('{"format": "ioi-trace", "version": 1}\n'
                    '{"t": 0.0, "persons": [], "given": {"e": "p1"}}\n')
    from ioi_fsm.perception.errors import TraceError
    with pytest.raises(TraceError) as info:
        list(TraceReader(path))
    assert info.value.line == 2 and "given" in str(info.value)


def _ioi(*args: str, cwd) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ioi_fsm.cli", *args], capture_output=True, text=True,
                          cwd=cwd)


def test_simulate_family_from_the_command_line(tmp_path) -> None:
    r = _ioi("simulate", "--family", "home", "--noise", "low", "--sessions", "2", "-o", "fam", "--json",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["family"] == "home" and summary["noise"] == "low" and summary["sessions"] == 2
    assert sum(summary["truths"].values()) > 0
    r = _ioi("eval", "fam", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["tp"] > 0
    for bad, says in ((["--noise", "paper"], "home family's levels"), (["--per-type", "2"], "--per-type")):
        r = _ioi("simulate", "--family", "home", "-o", "x", *bad, cwd=tmp_path)
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
    r = _ioi("simulate", "-o", "y", "--noise", "mid", cwd=tmp_path)
    assert r.returncode == 2 and "--family home" in r.stderr


def test_compare_sweep_over_seeds_of_the_family(tmp_path, capsys) -> None:
    from ioi_fsm.cli import main
    code = main(["compare", "--sweep", "--family", "home", "--seeds", "1-2", "--sessions", "1",
                 "--levels", "none,high", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    rows = {(r["noise"], r["detector"]): r for r in data["sweep"]}
    assert set(rows) == {(lv, d) for lv in ("none", "high") for d in ("deterministic", "filtered", "joint")}
    det = rows[("none", "deterministic")]
    assert det["seeds"] == 2 and len(det["per_seed"]) == 2
    assert det["f1"] == pytest.approx(sum(det["per_seed"]) / 2)
    assert 0 <= rows[("high", "filtered")]["seeds_within_0.01"] <= 2
    for args, says in ((["--levels", "paper"], "home family's levels"),
                       (["--plots", str(tmp_path / "p")], "--plots"),
                       (["--levels", "none,none"], "repeated"),
                       (["--levels", "1,2"], "home family's levels")):
        with contextlib.suppress(SystemExit):   # argparse's own errors exit
            assert main(["compare", "--sweep", "--family", "home", "--seeds", "1", *args]) == 2
        assert says in capsys.readouterr().err
    assert main(["compare", "--sweep", "--levels", "low"]) == 2
    assert "names are the home family's" in capsys.readouterr().err
    assert main(["compare", str(tmp_path), "--seeds", "1-2"]) == 2
    assert "go with --sweep" in capsys.readouterr().err
