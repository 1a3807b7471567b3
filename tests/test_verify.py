"""The model checker: the shipped specs pass, broken ones fail with the shortest counterexample,
and every transition's shortest path runs as a test on the real engine."""

from __future__ import annotations

import pytest

from conftest import SPECS, drop_transition, edit, spec_text
from ioi_fsm import Machine, Program, load_spec, parse_spec, verify
from ioi_fsm.verify import format_report

FULL = load_spec(SPECS / "ioi.yaml")
AV = load_spec(SPECS / "av_ioi.yaml")


def test_shipped_specs_verify() -> None:
    for spec in (FULL, AV):
        rep = verify(spec)
        assert rep.ok, format_report(rep)
        assert len(rep.invariants) == len(spec.invariants) >= 7
        assert rep.states > 50 and rep.edges == rep.states * 16
    rep = verify(FULL)
    assert rep.dead == ("speech_lost",)  # with delta_v = 0 vocal attention never waits
    assert verify(parse_spec(spec_text(), params={"delta_v": 0.5})).dead == ()


def test_ioi_without_frontal_face_fails_with_counterexample() -> None:
    text = edit(spec_text(), "    guard: s and f and h\n    path: audio\n    paper: \"eq. (2); IV-A",
                "    guard: s and h\n    path: audio\n    paper: \"eq. (2); IV-A")
    text = drop_transition(text, "no_frontal_face")
    rep = verify(parse_spec(text, source="bad.yaml"))
    assert not rep.ok
    bad = {r.name: r for r in rep.invariants if not r.ok}
    assert set(bad) == {"no_ioi_without_frontal_face"}
    cx = bad["no_ioi_without_frontal_face"].counterexample
    assert len(cx) == 1  # shortest: speaking without facing, in the very first frame
    assert cx[0].inputs["f"] is False and cx[0].state == "ioi"
    assert "audio_ioi" in cx[0].transitions


def test_vision_shortcut_fails_sustained_gaze_invariant() -> None:
    text = edit(spec_text(), "guard: not s and f and h and t2 >= delta_t2",
                "guard: not s and f and h and t2 >= delta_t2 - 1")
    rep = verify(parse_spec(text, source="bad.yaml"))
    bad = [r for r in rep.invariants if not r.ok]
    assert [r.name for r in bad] == ["vision_ioi_needs_sustained_gaze"]
    cx = bad[0].counterexample
    assert cx[-1].state == "ioi" and "gaze_ioi" in cx[-1].transitions
    assert len(cx) == 31  # 2 s + 1 s of frontal face at 10 Hz, plus the first frame


def test_slow_response_fails_bounded_response() -> None:
    text = edit(spec_text(), "guard: not s and f and h and t2 >= delta_t2",
                "guard: not s and f and h and t2 >= delta_t2 + 0.5")
    rep = verify(parse_spec(text, source="bad.yaml"))
    bad = [r for r in rep.invariants if not r.ok]
    assert [r.name for r in bad] == ["sustained_gaze_reaches_ioi"]
    cx = bad[0].counterexample
    assert all(s.state != "ioi" for s in cx)
    assert all(s.inputs["f"] and s.inputs["h"] for s in cx[-41:])
    assert "without reaching ioi" in bad[0].problem


def test_from_invariant_violation() -> None:
    text = edit(spec_text(), "    guard: not (f and h)\n", "    guard: not h\n")
    text = edit(text, "guard: not s and f and h and t2 >= delta_t2",
                "guard: not s and h and t2 >= delta_t2")
    text = edit(text, "    guard: s and f and h\n    path: audio\n    paper: \"eq. (6)",
                "    guard: s and h\n    path: audio\n    paper: \"eq. (6)")
    rep = verify(parse_spec(text, source="bad.yaml"))
    names = {r.name for r in rep.invariants if not r.ok}
    assert "face_loss_ends_visual_attention" in names
    assert "no_ioi_without_frontal_face" in names


def test_counterexamples_are_shortest_and_real() -> None:
    """A bug needing two frames: the counterexample has two, replays to a real violation on
    the engine (seen by the run-time Monitor), and no single frame violates (brute force)."""
    import itertools

    from ioi_fsm.verify import Monitor
    text = edit(spec_text(), "    guard: s and f and h\n    path: audio\n    paper: \"eq. (2); IV-A",
                "    guard: s and h and (f or (tv >= 0.1 and tv < delta_v))\n    path: audio\n"
                "    paper: \"IV-A")
    spec = parse_spec(text, source="bad.yaml", params={"delta_v": 0.2})
    rep = verify(spec)
    bad = {r.name: r for r in rep.invariants if not r.ok}
    assert set(bad) == {"no_ioi_without_frontal_face"}
    cx = bad["no_ioi_without_frontal_face"].counterexample
    assert len(cx) == 2

    def violations(seq) -> list[str]:
        prog = Program(spec, time_unit=0.1)
        m, mon = Machine(prog, t=0), Monitor(prog)
        found = []
        for k, bits in enumerate(seq):
            found += mon.step(m, k, bits)[1]
        return found

    assert any("no_ioi_without_frontal_face" in v for v in violations([spec.encode(s.inputs)
                                                                       for s in cx]))
    for n in range(1, len(cx)):
        for seq in itertools.product(range(16), repeat=n):
            assert not violations(seq)


@pytest.mark.parametrize("spec", [FULL, AV], ids=["ioi", "av_ioi"])
def test_every_transition_has_a_shortest_path_that_fires_it(spec) -> None:
    rep = verify(spec)
    assert set(rep.paths) == set(rep.covered)
    assert rep.coverage == len(rep.covered) / len(spec.transitions)


def _model_based_cases():
    for spec in (FULL, AV, parse_spec(spec_text(), source="ioi.yaml[delta_v=0.5]",
                                      params={"delta_v": 0.5})):
        rep = verify(spec, dt=0.125)
        for name, steps in rep.paths.items():
            yield pytest.param(spec, name, steps, id=f"{spec.name}:{spec.source.split('[')[-1]}:{name}")


@pytest.mark.parametrize("spec, name, steps", list(_model_based_cases()))
def test_model_based_path(spec, name, steps) -> None:
    """Replay the checker's shortest path on the real engine, in seconds at 8 Hz."""
    m = Machine(Program(spec), t=0.0)
    for i, s in enumerate(steps):
        events = m.step(s.t, s.inputs)
        fired = [e.transition for e in events]
        assert fired == list(s.transitions)
        assert m.state == s.state
        if i < len(steps) - 1:
            assert name not in fired or name in steps[i].transitions
    assert name in fired


def test_verify_rejects_bad_dt() -> None:
    with pytest.raises(ValueError):
        verify(FULL, dt=0)


def test_report_text_and_json() -> None:
    rep = verify(AV)
    text = format_report(rep)
    assert "verified: all invariants hold" in text and "transitions fired: 7/8" in text
    data = rep.to_json()
    assert data["ok"] is True and data["transitions"]["dead"] == ["speech_lost"]
