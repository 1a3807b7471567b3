"""YAML 1.1 booleans: unquoted ``on``/``off``/``yes``/``no`` (and ``true``/``false``) are
read as the words written wherever the spec expects a string, and stay booleans where it
expects a boolean (docs/spec-format.md, "Names that YAML reads as booleans")."""

from __future__ import annotations

import pytest

from conftest import edit, spec_text
from ioi_fsm import Machine, SpecFormatError, StructureError, parse_spec, verify
from ioi_fsm.errors import GuardError
from ioi_fsm.spec import Spec
from ioi_fsm.spec.yaml_source import _read_yaml
from ioi_fsm.verify import format_report

# A light switch: states, inputs, transitions, a path, a timer and invariants all named
# with words YAML 1.1 reads as booleans; the boolean fields use them as booleans.
SWITCH = """\
format: ioi-spec
version: 1
name: switch
inputs:
  yes: {presence: yes, default: no}
  No: {doc: no}
states:
  off: {initial: yes, doc: on}
  on: {goal: on}
timers:
  On:
    runs_while: yes
    reset_on_enter: off
transitions:
  - name: on
    source: off
    target: on
    guard: yes and not No and On >= 1
    path: no
  - {name: off, source: on, target: off, guard: not yes or No}
invariants:
  - {name: yes, on_enter: on, path: no, requires: yes}
  - {name: no, from: on, when: No, goes_to: off}
  - {name: Off, while_in: off, requires: not yes or No or On < 1}
"""


def line_of(text: str, needle: str) -> int:
    return next(i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln)


def test_words_are_names_and_booleans_stay_booleans() -> None:
    spec = parse_spec(SWITCH, source="switch.yaml")
    assert [s.name for s in spec.states] == ["off", "on"]
    assert spec.initial.name == "off" and spec.goal.name == "on" and spec.state("off").doc == "on"
    assert [(i.name, i.default, i.presence, i.doc) for i in spec.inputs] == [
        ("yes", False, True, ""), ("No", False, False, "no")]
    assert [t.name for t in spec.timers] == ["On"] and spec.timers[0].reset_on_enter == ("off",)
    assert spec.timers[0].runs_while_text == "yes"
    on, off = spec.transitions
    assert (on.name, on.source, on.target, on.path) == ("on", "off", "on", "no")
    assert (off.name, off.source, off.target, off.path) == ("off", "on", "off", None)
    assert on.guard_text == "yes and not No and On >= 1"
    assert [(i.name, i.kind, i.state, i.path, i.goes_to) for i in spec.invariants] == [
        ("yes", "on_enter", "on", "no", None), ("no", "from", "on", None, "off"),
        ("Off", "while_in", "off", None, None)]


def test_quoting_the_words_changes_nothing() -> None:
    quoted = SWITCH
    for old, new in (("  off: {", '  "off": {'), ("  on: {", "  'on': {"),
                     ("    path: no\n", '    path: "no"\n'), ("source: off", "source: 'off'"),
                     ("{name: off,", '{name: "off",')):
        quoted = edit(quoted, old, new)
    assert parse_spec(quoted).digest == parse_spec(SWITCH).digest


def test_switch_runs_and_verifies() -> None:
    spec = parse_spec(SWITCH, source="switch.yaml")
    rep = verify(spec)
    assert rep.ok, format_report(rep)
    assert rep.dead == ()
    m = Machine(spec, person="p")
    assert list(m.step(0.0, {"yes": True})) == []
    events = m.step(1.0, {"yes": True})
    assert [(e.transition, e.target, e.path, e.detected) for e in events] == [("on", "on", "no", True)]
    assert [e.target for e in m.step(1.5, {"yes": True, "No": True})] == ["off"]


def test_a_shipped_state_renamed_off_still_loads(ioi_spec: Spec) -> None:
    """Renaming the initial state of the real spec to the bare word ``off`` everywhere."""
    text = spec_text().replace("monitoring", "off")
    spec = parse_spec(text, source="ioi.yaml")
    assert spec.initial.name == "off"
    assert [t.target for t in spec.transitions].count("off") == \
        [t.target for t in ioi_spec.transitions].count("monitoring")
    assert verify(spec).ok


@pytest.mark.parametrize("old, new, cls, message", [
    # a wrong type still names the file and line, and shows the word as written
    ("version: 1", "version: yes", SpecFormatError, "'version' must be int, got yes (YAML reads it as true)"),
    ("default: no}", "default: maybe}", SpecFormatError, "'default' must be bool, got 'maybe'"),
    ("{initial: yes,", "{initial: 'yes',", SpecFormatError, "'initial' must be bool, got 'yes'"),
    ("{goal: on}", "{goal: 1}", SpecFormatError, "'goal' must be bool, got 1"),
    # null and numbers are not names: they keep their YAML meaning
    ("  on: {goal: on}", "  null: {goal: on}", SpecFormatError, "keys must be strings, got None"),
    ("  on: {goal: on}", "  1: {goal: on}", SpecFormatError, "keys must be strings, got 1"),
    ("target: on\n", "target: 1\n", SpecFormatError, "'target' must be str, got 1"),
    # true/false are not valid names: the word is named in the error
    ("  on: {goal: on}", "  true: {goal: on}", SpecFormatError, "'true' is not a valid name"),
    ("  - {name: off,", "  - {name: False,", SpecFormatError, "'False' is not a valid name"),
    # a word is a name, so an unknown one is an unknown state or input
    ("    target: on\n", "    target: ON\n", StructureError, "unknown target 'ON'; states: off, on"),
    ("guard: not yes or No}", "guard: not yes or no}", GuardError, "unknown name 'no'"),
])
def test_wrong_words_and_types_name_the_place(old: str, new: str, cls: type, message: str) -> None:
    text = edit(SWITCH, old, new)
    with pytest.raises(cls) as info:
        parse_spec(text, source="switch.yaml")
    assert message in str(info.value)
    assert str(info.value).startswith(f"switch.yaml:{line_of(text, new.strip().splitlines()[0])}:")


@pytest.mark.parametrize("word", ["yes", "Yes", "YES", "no", "No", "NO", "on", "On", "ON",
                                  "off", "Off", "OFF", "true", "True", "TRUE", "false", "False", "FALSE"])
def test_every_yaml11_boolean_keeps_its_word(word: str) -> None:
    root = _read_yaml(f"{word}: {word}\nq: '{word}'\n", "x.yaml")
    assert list(root.value) == [word, "q"]  # keys are always the words
    y, q = root.value[word], root.value["q"]
    assert isinstance(y.value, bool) and y.as_text() == word
    assert q.value == word and q.word is None  # quoted: a string already
    # in a guard, true/false stay the constants and the other words become names
    assert y.as_guard() == (y.value if word.lower() in ("true", "false") else word)


def test_guard_constants_true_and_false_are_unchanged() -> None:
    # `false` is the constant (not a name): the guard can never be true
    with pytest.raises(GuardError, match="guard 'false' can never be true"):
        parse_spec(edit(SWITCH, "guard: not yes or No}", "guard: false}"), source="switch.yaml")
    # `TRUE` is the constant: the timer would run while the person is absent
    with pytest.raises(StructureError, match="runs while the person is absent"):
        parse_spec(edit(SWITCH, "runs_while: yes", "runs_while: TRUE"), source="switch.yaml")
