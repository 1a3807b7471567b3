"""The model checker: the shipped specs pass, broken ones fail with the shortest counterexample,
and every transition's shortest path runs as a test on the real engine."""

from __future__ import annotations

import pytest

from conftest import SPECS, drop_transition, edit, spec_text
from ioi_fsm import Machine, Program, load_spec, parse_spec, verify
from ioi_fsm.verify import format_report

FULL = load_spec(SPECS / "ioi.yaml")
AV = load_spec(SPECS / "av_ioi.yaml")


# the audio path's step into visual attention (speaker_localized), as spec/ioi.yaml writes it
SPEAKER = "    target: visual_attention\n    guard: s and f and h\n    path: audio"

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
    text = edit(spec_text(), SPEAKER, "    target: ioi\n    guard: s and h\n    path: audio")
    text = drop_transition(text, "no_frontal_face")
    rep = verify(parse_spec(text, source="bad.yaml"))
    assert not rep.ok
    bad = {r.name: r for r in rep.invariants if not r.ok}
    assert set(bad) == {"no_ioi_without_frontal_face"}
    cx = bad["no_ioi_without_frontal_face"].counterexample
    assert len(cx) == 1  # shortest: speaking without facing, in the very first frame
    assert cx[0].inputs["f"] is False and cx[0].state == "ioi"
    assert "speaker_localized" in cx[0].transitions


def test_vision_shortcut_fails_sustained_gaze_invariant() -> None:
    text = edit(spec_text(), "guard: f and h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))",
                "guard: f and h and t2 >= delta_t2 - 1 and not (s and (ts == 0 or t1 == 0))")
    rep = verify(parse_spec(text, source="bad.yaml"))
    bad = [r for r in rep.invariants if not r.ok]
    # the gaze is too short for the vision path, and (after an IoI ends) the same speech or
    # gaze re-enters IoI before delta_t1 + delta_t2: the fresh-evidence invariants see it too
    assert [r.name for r in bad] == ["vision_ioi_needs_sustained_gaze", "no_new_ioi_from_the_same_speech",
                                     "no_new_ioi_from_the_same_gaze"]
    cx = bad[0].counterexample
    assert cx[-1].state == "ioi" and "gaze_ioi" in cx[-1].transitions
    assert len(cx) == 31  # 2 s + 1 s of frontal face at 10 Hz, plus the first frame


def test_slow_response_fails_bounded_response() -> None:
    text = edit(spec_text(), "guard: f and h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))",
                "guard: f and h and t2 >= delta_t2 + 0.5 and not (s and (ts == 0 or t1 == 0))")
    rep = verify(parse_spec(text, source="bad.yaml"))
    bad = [r for r in rep.invariants if not r.ok]
    assert [r.name for r in bad] == ["sustained_gaze_reaches_ioi"]
    cx = bad[0].counterexample
    assert all(s.state != "ioi" for s in cx)
    assert all(s.inputs["f"] and s.inputs["h"] for s in cx[-41:])
    assert "without reaching ioi" in bad[0].problem


def test_from_invariant_violation() -> None:
    text = edit(spec_text(), "    guard: not (f and h)\n", "    guard: not h\n")
    text = edit(text, "guard: f and h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))",
                "guard: h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))")
    text = edit(text, "guard: s and f and h and (ts == 0 or t1 == 0)",
                "guard: s and h and (ts == 0 or t1 == 0)")
    rep = verify(parse_spec(text, source="bad.yaml"))
    names = {r.name for r in rep.invariants if not r.ok}
    assert "face_loss_ends_visual_attention" in names
    assert "no_ioi_without_frontal_face" in names


def test_counterexamples_are_shortest_and_real() -> None:
    """A bug needing two frames: the counterexample has two, replays to a real violation on
    the engine (seen by the run-time Monitor), and no single frame violates (brute force)."""
    import itertools

    from ioi_fsm.monitor import Monitor
    text = edit(spec_text(), SPEAKER,
                "    target: ioi\n    guard: s and h and (f or (tv >= 0.1 and tv < delta_v))\n"
                "    path: audio")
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
    assert "verified: all invariants hold" in text and "transitions fired: 9/11" in text
    data = rep.to_json()
    assert data["ok"] is True and data["transitions"]["dead"] == ["gaze_lost", "speech_lost"]


def test_t1_not_restarted_on_monitoring_fails_the_fresh_evidence_invariants() -> None:
    """Issue 11: a spec whose t1 carries the gaze of an ended IoI over is refused."""
    text = edit(spec_text(), "    runs_while: f and h\n    reset_on_enter: [monitoring]\n",
                "    runs_while: f and h\n")
    rep = verify(parse_spec(text, source="bad.yaml"))
    bad = {r.name: r for r in rep.invariants if not r.ok}
    assert set(bad) == {"no_new_ioi_from_the_same_speech", "no_new_ioi_from_the_same_gaze"}
    cx = bad["no_new_ioi_from_the_same_gaze"].counterexample
    left = next(k for k, s in enumerate(cx) if "interaction_ended" in s.transitions)
    assert cx[-1].state == "ioi" and all(s.inputs["f"] and s.inputs["h"] for s in cx[left:])
    # re-entered before delta_close + delta_t1 + delta_t2 (3 + 2 + 2 s)
    assert (len(cx) - 1 - left) * 0.1 < 7.0 - 1e-9


def test_the_hole_found_in_review_fails_verification() -> None:
    """The old guard (any speech in visual attention) re-entered IoI after delta_t1 of gaze
    on the speech of an IoI the application had ended."""
    text = edit(spec_text(), "guard: s and f and h and (ts == 0 or t1 == 0)", "guard: s and f and h")
    text = edit(text, "guard: f and h and t2 >= delta_t2 and not (s and (ts == 0 or t1 == 0))",
                "guard: not s and f and h and t2 >= delta_t2")
    rep = verify(parse_spec(text, source="old.yaml"))
    bad = {r.name: r for r in rep.invariants if not r.ok}
    assert set(bad) == {"no_new_ioi_from_the_same_speech"}
    cx = bad["no_new_ioi_from_the_same_speech"].counterexample
    assert "interaction_ended" in " ".join(t for s in cx for t in s.transitions)
    assert cx[-1].transitions[-1] == "audio_ioi" and cx[-1].inputs["s"]
    assert "before delta_close + delta_t1 + delta_t2 = 7 s" in bad["no_new_ioi_from_the_same_speech"].problem


def test_the_monitor_checks_fresh_evidence_in_seconds() -> None:
    from ioi_fsm.monitor import Monitor
    text = edit(spec_text(), "    runs_while: f and h\n    reset_on_enter: [monitoring]\n",
                "    runs_while: f and h\n")
    prog = Program(parse_spec(text, source="bad.yaml"))
    m, mon = Machine(prog, t=0.0), Monitor(prog)
    found = []
    # 15 Hz: speaks facing (IoI), the application ends it, the gaze goes on
    # IoI at 0.2 s, ended at 0.67 s, the goodbye time to 3.67 s, re-entered at 5.67 s: 5 s
    # later, before delta_close + delta_t1 + delta_t2 = 7 s
    for k in range(90):
        obs = {"s": k == 3, "f": True, "h": True, "e": k == 10}
        found += mon.step(m, k / 15, obs)[1]
    assert any(v.startswith("no_new_ioi_from_the_same_gaze:") for v in found)
    good = Program(FULL)
    m, mon = Machine(good, t=0.0), Monitor(good)
    found = []
    for k in range(120):
        found += mon.step(m, k / 15, {"s": k == 3, "f": True, "h": True, "e": k == 10})[1]
    # back in IoI, but only after the 3 s goodbye time and 4 s of new gaze (at 7.67 s)
    assert found == [] and m.state == "ioi" and m.t >= 7.6


def test_fresh_invariant_keys_are_checked() -> None:
    from ioi_fsm.errors import SpecFormatError
    base = spec_text()
    item = ("  - name: fresh_x\n    after_leaving: ioi\n    holding: f and h\n    for: {d}\n"
            "    avoids: ioi\n")
    anchor = "  - name: sustained_gaze_reaches_ioi"
    with pytest.raises(SpecFormatError, match="'for' must be a finite number >= 0"):
        parse_spec(edit(base, anchor, item.format(d="-1") + anchor), source="x.yaml")
    with pytest.raises(SpecFormatError, match="missing required key 'avoids'"):
        parse_spec(edit(base, anchor, item.format(d="1").replace("    avoids: ioi\n", "") + anchor),
                   source="x.yaml")
    with pytest.raises(SpecFormatError, match="do not belong"):
        parse_spec(edit(base, anchor, item.format(d="1") + "    within: 3\n" + anchor), source="x.yaml")


def test_a_huge_bound_ends_at_a_fixed_point_and_infinity_is_refused() -> None:
    """``for: 1e9`` that holds: the frontier cycles, so the check ends (it used to run for
    ever); ``within`` likewise; .inf and .nan are refused at load."""
    from ioi_fsm.errors import SpecFormatError
    text = edit(spec_text(), "    holding: s and f and h\n    for: delta_close + delta_t1 + delta_t2\n",
                "    holding: h and not f\n    for: 1e9\n")
    rep = verify(parse_spec(text, source="x.yaml"))
    assert rep.ok
    text = edit(spec_text(), "    within: delta_close + delta_t1 + delta_t2\n", "    within: 1e9\n")
    assert verify(parse_spec(text, source="x.yaml")).ok
    for bad in (".inf", ".nan"):
        with pytest.raises(SpecFormatError, match="finite"):
            parse_spec(edit(spec_text(), "    within: delta_close + delta_t1 + delta_t2\n",
                            f"    within: {bad}\n"), source="x.yaml")


def _windows_reference(spec, dt: float, name: str) -> bool:
    """The bounded-response check as its definition reads, by brute force over the explored
    graph: from every reachable state, every run of ceil(within/dt) + 1 holding frames is in
    the target after one of them (a naive loop over window lengths, no fixed point)."""
    import math
    from fractions import Fraction

    from ioi_fsm import expr as ex
    from ioi_fsm.engine import _scale_expr
    from ioi_fsm.verify import ROOT, _Explorer
    inv = next(i for i in spec.invariants if i.name == name)
    x = _Explorer(spec, dt)
    held = _scale_expr(inv.holding, dt)

    def hold(bits, values):
        return ex.evaluate(held, bits, values)
    succ, todo = {}, [ROOT]
    while todo:
        q = todo.pop()
        if q in succ:
            continue
        succ[q] = x.successors(q)
        todo += [q2 for q2, *_ in succ[q]]
    target = x.prog.index[inv.reaches]
    n = math.ceil(Fraction(repr(inv.within)) / Fraction(repr(dt)))
    avoid = {q: True for q in succ}   # a run of 0 frames avoids the target
    for _ in range(n + 1):            # avoid[q]: some run of j holding frames from q avoids it
        avoid = {q: any(q2[0] != target and avoid[q2]
                        for b, (q2, _ev, before, _a) in enumerate(succ[q]) if hold(b, before))
                 for q in succ}
    return not any(avoid.values())


@pytest.mark.parametrize("within", [0.5, 2.0, 4.0, 5.5, 6.0, 6.5, 7.0, 8.0])
def test_bounded_response_agrees_with_a_naive_loop(within) -> None:
    """The response check (the longest avoiding run, found backwards once) against the
    definition's loop over window lengths, at bounds on both sides of the true one."""
    for holding, reaches in (("f and h and not e", "ioi"), ("s and f and h", "ioi"),
                             ("h and not f", "monitoring")):
        shipped = ("    holding: f and h and not e\n    within: delta_close + delta_t1 + delta_t2\n"
                   "    reaches: ioi\n")
        text = edit(spec_text(), shipped,
                    f"    holding: {holding}\n    within: {within}\n    reaches: {reaches}\n")
        spec = parse_spec(text, source="x.yaml")
        rep = verify(spec, dt=0.5, with_paths=False)
        got = {r.name: r.ok for r in rep.invariants}["sustained_gaze_reaches_ioi"]
        assert got == _windows_reference(spec, 0.5, "sustained_gaze_reaches_ioi"), (holding, within)


def test_the_explorers_steps_are_the_checked_machines() -> None:
    """Each explored step (``_Explorer.successors``, on machines built without checks) is what
    a machine restored through ``Machine.from_value`` (every check) does on the same inputs."""
    from ioi_fsm.engine import MachineState
    from ioi_fsm.verify import ROOT, _Explorer
    for spec in (AV, parse_spec(spec_text(), params={"delta_close": 1.0, "delta_away": 1.0})):
        x = _Explorer(spec, 0.5)
        seen, todo = {ROOT}, [ROOT]
        while todo:
            q = todo.pop()
            for bits, (q2, events, before, after) in enumerate(x.successors(q)):
                if q != ROOT:
                    m = Machine.from_value(x.prog, MachineState(x.prog.states[q[0]], 0, 0, q[1]))
                    assert x.prog.values_at_step(1, m.starts, bits) == before
                    assert m.step(1, bits) == events and m.mode == q2[0]
                    assert [0.0 if s is None else float(1 - s) for s in m.starts] == after
                if q2 not in seen:
                    seen.add(q2)
                    todo.append(q2)
        assert len(seen) > 20
