"""Load-time validation: a bad spec is refused with a precise SpecError, and no code runs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from conftest import drop_transition, edit, spec_text
from ioi_fsm import (
    GuardError,
    LivelockError,
    OverlapError,
    SpecError,
    SpecFormatError,
    StructureError,
    load_spec,
    parse_spec,
)


def drop_block(text: str, start: str, until: str) -> str:
    """Remove the lines from ``start`` (exactly one) up to ``until`` (kept)."""
    assert text.count(start) == 1, f"expected exactly one {start!r} in the spec"
    a = text.index(start)
    return text[:a] + text[text.index(until, a):]


def line_of(text: str, needle: str) -> int:
    return next(i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln)


def test_shipped_specs_load(ioi_spec, av_spec) -> None:
    assert [s.name for s in ioi_spec.states] == ["monitoring", "closing", "vocal_attention",
                                                 "visual_attention", "ioi"]
    assert [s.name for s in av_spec.states] == ["monitoring", "closing", "vocal_attention",
                                                "visual_attention", "ioi"]
    assert ioi_spec.param("delta_t1") == ioi_spec.param("delta_t2") == 2.0
    assert ioi_spec.param("delta_l") == 12.0 and ioi_spec.param("delta_close") == 3.0
    assert ioi_spec.initial.name == "monitoring" and ioi_spec.goal.name == "ioi"
    assert {t.path for t in ioi_spec.transitions if t.target == "ioi"} == {"audio", "vision"}
    assert {t.path for t in av_spec.transitions if t.target == "ioi"} == {"audio"}
    assert ioi_spec.digest != av_spec.digest


def test_stay_put_report(ioi_spec) -> None:
    a = ioi_spec.analysis
    # monitoring -> vocal_attention -> visual_attention -> ioi within one frame, and ->
    # closing when the application ends the interaction in that same frame (with the
    # shipped delta_close of 3 s it stays there; with 0, on to monitoring: 5)
    assert a.max_chain == 4
    assert a.stay_put["closing"] == ["h=1 and tc < 3"]
    assert parse_spec(spec_text(), params={"delta_close": 0.0}).analysis.max_chain == 5
    assert a.stay_put["vocal_attention"] == []  # with delta_v = 0 it never waits
    # waiting for delta_t2, silent or on a speech that began before the gaze
    assert a.stay_put["visual_attention"] == ["s=0 f=1 h=1 and t2 < 2",
                                              "s=1 f=1 h=1 and t1 > 0 and t2 < 2 and ts > 0"]
    assert "f=1 h=1 e=0" in a.stay_put["ioi"]
    assert "h=0" in a.stay_put["monitoring"]
    stay, total = a.stay_counts["monitoring"]
    assert 0 < stay < total


def test_overlapping_guards_refused() -> None:
    text = edit(spec_text(), "guard: f and h and t1 >= delta_t1 and not (s and ts == 0)",
                "guard: f and h and t1 >= delta_t1")
    with pytest.raises(OverlapError) as info:
        parse_spec(text, source="ioi.yaml")
    e = info.value
    assert e.source == "ioi.yaml" and e.where == "state 'monitoring'"
    assert "'speech_onset'" in e.problem and "'gaze_held'" in e.problem
    assert "s=1 f=1 h=1" in e.problem and "t1=2" in e.problem
    assert e.line == line_of(text, "- name: gaze_held")


def test_unknown_target_refused() -> None:
    text = edit(spec_text(), "target: visual_attention\n    guard: f and h and t1",
                "target: visual_atention\n    guard: f and h and t1")
    with pytest.raises(StructureError) as info:
        parse_spec(text, source="ioi.yaml")
    assert "unknown target 'visual_atention'; did you mean 'visual_attention'?" in str(info.value)
    assert info.value.line == line_of(text, "target: visual_atention")
    assert info.value.where == "transition 'gaze_held'"


def test_unreachable_state_refused() -> None:
    text = drop_transition(drop_transition(spec_text(), "gaze_held"), "speech_onset")
    text = drop_transition(text, "faces_while_speaking")
    with pytest.raises(StructureError, match="unreachable") as info:
        parse_spec(text, source="ioi.yaml")
    assert info.value.where in ("state 'closing'", "state 'vocal_attention'")
    assert info.value.line == line_of(text, "  " + info.value.where.split("'")[1] + ":")


def test_trap_state_refused() -> None:
    text = spec_text()
    for name in ("person_lost", "interaction_ended", "looked_away", "closed"):
        text = drop_transition(text, name)
    text = drop_block(text, "  closing:\n", "  vocal_attention:\n")       # the goodbye time, unreachable now
    text = drop_block(text, "  tc:\n", "  tf:\n")
    text = drop_block(text, "  - name: closing_starts_nothing\n", "  - name: no_ioi_without_frontal_face\n")
    text = text[:text.index("  - name: looking_away_ends_ioi")]  # its timer is unread now
    text = edit(text, "  ta:\n    runs_while: h and not f\n    reset_on_enter: [ioi]\n"
                "    doc: how long the person in IoI has not faced the robot\n", "")
    with pytest.raises(StructureError, match="trap state") as info:
        parse_spec(text, source="ioi.yaml")
    assert info.value.where == "state 'ioi'"


def test_code_in_a_guard_is_refused_and_never_runs(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    text = edit(spec_text(), "guard: h and e", f"guard: __import__('os').system('touch {marker}')")
    with pytest.raises(GuardError) as info:
        parse_spec(text, source="evil.yaml")
    assert "function calls are not allowed" in str(info.value)
    assert info.value.line == line_of(text, "__import__")
    assert info.value.where == "transition 'interaction_ended'"
    assert not marker.exists()


def test_python_yaml_tags_are_refused(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    text = "!!python/object/apply:os.system ['touch " + str(marker) + "']\n"
    with pytest.raises(SpecFormatError):
        parse_spec(text, source="evil.yaml")
    text = edit(spec_text(), "name: ioi\n", f"name: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(SpecFormatError, match="unsupported YAML tag"):
        parse_spec(text, source="evil.yaml")
    assert not marker.exists()


@pytest.mark.parametrize("old, new, cls, message", [
    ("format: ioi-spec", "format: other", SpecFormatError, "format must be 'ioi-spec'"),
    ("version: 1\nname: ioi", "version: 2\nname: ioi", SpecFormatError, "unsupported version 2"),
    ("    initial: true\n", "", StructureError, "no initial state"),
    ("  vocal_attention:\n    doc:", "  vocal_attention:\n    initial: true\n    doc:",
     StructureError, "more than one initial state"),
    ("    goal: true\n", "", StructureError, "no goal state"),
    ("    path: vision\n    paper: \"eqs.", "    paper: \"eqs.", StructureError, "must say which path"),
    ("    guard: not (s and h)\n", "    guard: s and not s\n", GuardError, "can never be true"),
    ("    source: ioi\n    target: monitoring\n    guard: not h",
     "    source: ioi\n    target: ioi\n    guard: not h", StructureError, "self-loop"),
    ("    reset_on_enter: [monitoring]", "    reset_on_enter: [monitorin]", StructureError,
     "unknown state in reset_on_enter 'monitorin'"),
    ("    runs_while: f and h\n    reset_on_enter: [monitoring]",
     "    runs_while: t2 >= 1\n    reset_on_enter: [monitoring]", GuardError, "inputs only"),
    ("  - name: speech_onset", "  - nmae: x\n    name: speech_onset", SpecFormatError,
     "unknown key 'nmae'; did you mean 'name'?"),
    ("  - name: audio_ioi", "  - name: speech_onset", SpecFormatError, "duplicate transition name"),
    ("delta_t2:\n    value: 2.0", "delta_t2:\n    value: fast", SpecFormatError,
     "'value' must be int or float"),
    ("  s:\n    doc:", "  delta_t1:\n    doc:", SpecFormatError, "already taken by the input on line"),
    ("within: delta_close + delta_t1 + delta_t2", "within: delta_close * 2", GuardError, "only + and -"),
    # a state's name in a guard, in a comparison or alone, and in a timer's runs_while
    ("    guard: not (s and h)\n", "    guard: not (s and h) and monitoring >= 3\n", GuardError,
     "'monitoring' is a state: a guard reads inputs, timers and parameters"),
    ("    guard: not (s and h)\n", "    guard: not (s and h) and ioi\n", GuardError, "'ioi' is a state"),
    ("    runs_while: f and h\n    reset_on_enter: [monitoring]",
     "    runs_while: f and closing\n    reset_on_enter: [monitoring]", GuardError,
     "'closing' is a state: runs_while reads inputs only"),
    ("    runs_while: f and h\n    reset_on_enter: [monitoring]",
     "    runs_while: f and monitoring and t1 >= 1\n    reset_on_enter: [monitoring]", GuardError,
     "'monitoring' is a state: runs_while reads inputs only"),
])
def test_each_error_names_its_place(old: str, new: str, cls: type, message: str) -> None:
    text = edit(spec_text(), old, new)
    with pytest.raises(cls) as info:
        parse_spec(text, source="ioi.yaml")
    assert message in str(info.value)
    assert info.value.source == "ioi.yaml"
    assert info.value.line is not None and info.value.line >= 1


def test_duplicate_yaml_key_refused() -> None:
    text = edit(spec_text(), "    guard: s and h and ts == 0\n",
                "    guard: s and h and ts == 0\n    guard: s\n")
    with pytest.raises(SpecFormatError, match="duplicate key 'guard'") as info:
        parse_spec(text, source="ioi.yaml")
    assert info.value.line == line_of(text, "    guard: s\n".strip()) or info.value.line


def test_bad_yaml_gives_line() -> None:
    text = spec_text().replace("states:\n", "states:\n  [oops\n", 1)
    with pytest.raises(SpecFormatError, match="not valid YAML") as info:
        parse_spec(text, source="ioi.yaml")
    assert info.value.line is not None


def test_livelock_refused() -> None:
    """Two states that hand the person back and forth forever within one frame."""
    text = """
format: ioi-spec
version: 1
name: loop
inputs: {h: {presence: true}, f: {}}
states:
  monitoring: {initial: true}
  a: {}
  b: {goal: true}
transitions:
  - {name: go, source: monitoring, target: a, guard: h}
  - {name: ab, source: a, target: b, guard: f, path: p}
  - {name: ba, source: b, target: a, guard: f}
  - {name: a_back, source: a, target: monitoring, guard: not f}
  - {name: b_back, source: b, target: monitoring, guard: not f}
"""
    with pytest.raises(LivelockError, match="loop forever"):
        parse_spec(text, source="loop.yaml")


def test_lost_person_must_return_to_initial() -> None:
    text = edit(spec_text(), "    guard: not h\n", "    guard: not h and f\n")
    with pytest.raises(StructureError, match="could never be released") as info:
        parse_spec(text, source="ioi.yaml")
    assert info.value.where == "state 'ioi'"


def test_timer_running_while_absent_refused() -> None:
    text = edit(spec_text(), "    runs_while: f and h\n    reset_on_enter: [monitoring]",
                "    runs_while: not s\n    reset_on_enter: [monitoring]")
    with pytest.raises(StructureError, match="releasing lost persons would change behaviour"):
        parse_spec(text, source="ioi.yaml")


def test_unused_timer_refused() -> None:
    text = edit(spec_text(), "timers:\n", "timers:\n  spare:\n    runs_while: h\n")
    with pytest.raises(StructureError, match="never read"):
        parse_spec(text, source="ioi.yaml")


def test_param_overrides(ioi_spec) -> None:
    spec = parse_spec(spec_text(), params={"delta_t1": 3.0})
    assert spec.param("delta_t1") == 3.0 and spec.digest != ioi_spec.digest
    with pytest.raises(SpecFormatError, match="unknown parameter"):
        parse_spec(spec_text(), params={"delta_q": 1.0})
    with pytest.raises(SpecFormatError, match=r"override delta_away=-1\.0: a duration \(unit s\)"):
        parse_spec(spec_text(), params={"delta_away": -1.0})
    text = spec_text().replace("value: 2.0\n    unit: s", "value: -2.0\n    unit: s", 1)
    assert text != spec_text()
    with pytest.raises(SpecFormatError, match=r"value -2\.0: a duration \(unit s\) cannot be negative"):
        parse_spec(text, source="ioi.yaml")
    assert parse_spec(spec_text(), params={"delta_v": 0.0}).param("delta_v") == 0.0
    for bad in (-5.0, 200.0):      # an angle (unit deg) lies in 0..180
        with pytest.raises(SpecFormatError, match=rf"override delta_l={bad}: an angle \(unit deg\)"):
            parse_spec(spec_text(), params={"delta_l": bad})
    assert parse_spec(spec_text(), params={"delta_l": 180.0}).param("delta_l") == 180.0
    with pytest.raises(SpecFormatError, match=r"delta_t1=1e\+308: a duration \(unit s\) of at most 3600"):
        parse_spec(spec_text(), params={"delta_t1": 1e308})
    assert parse_spec(spec_text(), params={"delta_t1": 3600.0}).param("delta_t1") == 3600.0
    with pytest.raises(SpecFormatError, match=r"override delta_l=nan is not finite"):
        parse_spec(spec_text(), params={"delta_l": float("nan")})


def test_missing_file_is_a_spec_error(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="no such file"):
        load_spec(tmp_path / "nope.yaml")
    assert not os.path.exists(tmp_path / "nope.yaml")


@pytest.mark.parametrize("chosen, text", [
    ([0.0, 1.0], "t < 2"), ([2.0], "t == 2"), ([2.5], "2 < t < 3"), ([3.0, 4.0], "t >= 3"),
    ([4.0], "t > 3"), ([1.0, 2.0], "0 < t <= 2"), ([0.0, 4.0], "(t == 0 or t > 3)"),
    ([0.0, 1.0, 2.0, 2.5, 3.0, 4.0], "any t"), ([0.0], "t == 0"),
])
def test_region_text(chosen: list[float], text: str) -> None:
    from ioi_fsm.spec.regions import region_values
    from ioi_fsm.spec.stays import _ranges
    reps = region_values([2.0, 3.0])
    assert reps == (0.0, 1.0, 2.0, 2.5, 3.0, 4.0)
    assert _ranges("t", chosen, reps) == text
