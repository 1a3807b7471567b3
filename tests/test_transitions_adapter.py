"""Differential test: the transitions-library build of the spec equals the core engine."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SPECS
from ioi_fsm import Machine, Program, TimeWentBackwards, load_spec

pytest.importorskip("transitions")
from ioi_fsm.adapters.transitions_machine import TransitionsIoI  # noqa: E402

SPECS_LOADED = [load_spec(SPECS / "ioi.yaml"), load_spec(SPECS / "av_ioi.yaml"),
                load_spec(SPECS / "ioi.yaml", params={"delta_v": 0.4, "delta_away": 1.0})]

stream = st.lists(st.tuples(st.sampled_from([0.0, 0.05, 0.1, 0.125, 0.5, 1.0, 2.5]),
                            st.integers(0, 15), st.integers(1, 40)), min_size=1, max_size=40)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(range(len(SPECS_LOADED))), stream)
def test_same_states_and_events(which: int, segments) -> None:
    spec = SPECS_LOADED[which]
    core = Machine(Program(spec), person="p")
    other = TransitionsIoI(spec, person="p")
    t = 0.0
    for gap, bits, n in segments:
        for _ in range(n):
            t += gap
            assert core.step(t, bits) == other.step(t, bits)
            assert core.state == other.state


def test_it_is_a_real_transitions_machine() -> None:
    from transitions import Machine as TMachine
    m = TransitionsIoI(SPECS_LOADED[0], person="x")
    assert isinstance(m.machine, TMachine)
    assert set(m.machine.states) == {"monitoring", "closing", "vocal_attention", "visual_attention", "ioi"}
    targets = [e.target for e in m.step(0.0, {"s": 1, "f": 1, "h": 1})]
    assert targets == ["vocal_attention", "visual_attention", "ioi"]
    assert m.state == "ioi"
    with pytest.raises(TimeWentBackwards):
        m.step(-1.0, {})
