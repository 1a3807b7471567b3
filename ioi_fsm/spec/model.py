"""The spec's value types: a loaded machine is a :class:`Spec` of frozen dataclasses.

Nothing here reads YAML or validates; :mod:`ioi_fsm.spec.loader` builds these values
and :mod:`ioi_fsm.spec.analysis` proves what :class:`Analysis` records.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from .. import expr as ex

__all__ = ["FORMAT", "VERSION", "INVARIANT_KINDS", "Input", "Parameter", "Timer", "State",
           "Transition", "Invariant", "Analysis", "Spec"]

FORMAT = "ioi-spec"
VERSION = 1
INVARIANT_KINDS = ("on_enter", "while_in", "from", "response", "fresh")


@dataclass(frozen=True)
class Input:
    name: str
    index: int
    doc: str
    default: bool
    presence: bool
    line: int | None


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    unit: str
    doc: str
    line: int | None


@dataclass(frozen=True)
class Timer:
    """Time for which ``runs_while`` has held, restarted on entering any of ``reset_on_enter``.

    Its value is 0 while ``runs_while`` is false.
    """
    name: str
    index: int
    runs_while: ex.Expr
    runs_while_text: str
    reset_on_enter: tuple[str, ...]
    doc: str
    line: int | None


@dataclass(frozen=True)
class State:
    name: str
    index: int
    doc: str
    initial: bool
    goal: bool
    line: int | None


@dataclass(frozen=True)
class Transition:
    name: str
    index: int
    source: str
    target: str
    guard: ex.Expr
    guard_text: str
    path: str | None
    doc: str
    paper: str
    line: int | None


@dataclass(frozen=True)
class Invariant:
    """A property the model checker proves; see docs/spec-format.md for the five kinds."""
    name: str
    kind: str
    doc: str
    line: int | None
    state: str | None = None          # on_enter / while_in / from; fresh: the state left
    path: str | None = None           # on_enter: only transitions with this path
    requires: ex.Expr | None = None   # on_enter / while_in
    when: ex.Expr | None = None       # from
    goes_to: str | None = None        # from
    holding: ex.Expr | None = None    # response / fresh
    within: float | None = None       # response; fresh: how long (its 'for')
    within_label: str = ""            # response / fresh
    reaches: str | None = None        # response; fresh: the state avoided (its 'avoids')
    text: str = ""                    # the condition as written


@dataclass(frozen=True)
class Analysis:
    """What load-time validation proved about the spec."""
    max_chain: int                          # most transitions one step can take
    stay_put: dict[str, list[str]]          # per state, when it stays (readable)
    stay_counts: dict[str, tuple[int, int]]  # per state, (valuations staying, valuations)
    regions: dict[str, tuple[float, ...]]   # per timer, the representative values used


@dataclass(frozen=True)
class Spec:
    name: str
    doc: str
    source: str
    inputs: tuple[Input, ...]
    parameters: tuple[Parameter, ...]
    timers: tuple[Timer, ...]
    states: tuple[State, ...]
    transitions: tuple[Transition, ...]
    invariants: tuple[Invariant, ...]
    digest: str = ""
    analysis: Analysis | None = field(default=None, compare=False)

    @property
    def initial(self) -> State:
        return next(s for s in self.states if s.initial)

    @property
    def goal(self) -> State:
        return next(s for s in self.states if s.goal)

    @property
    def presence(self) -> Input | None:
        return next((i for i in self.inputs if i.presence), None)

    def state(self, name: str) -> State:
        for s in self.states:
            if s.name == name:
                return s
        raise KeyError(name)

    def transitions_from(self, name: str) -> tuple[Transition, ...]:
        return tuple(t for t in self.transitions if t.source == name)

    def param(self, name: str) -> float:
        for p in self.parameters:
            if p.name == name:
                return p.value
        raise KeyError(name)

    def encode(self, values: Mapping[str, object] | None = None, /, **kw: object) -> int:
        """Input values (by name) to the bit mask the engine uses; unnamed inputs take defaults."""
        merged = {**(values or {}), **kw}
        bits = 0
        for i in self.inputs:
            v = merged.pop(i.name, i.default)
            if v:
                bits |= 1 << i.index
        if merged:
            raise KeyError(f"unknown inputs {sorted(merged)}; spec inputs: "
                           f"{[i.name for i in self.inputs]}")
        return bits

    def decode(self, bits: int) -> dict[str, bool]:
        return {i.name: bool((bits >> i.index) & 1) for i in self.inputs}

    @property
    def absent_bits(self) -> int:
        """Inputs of a person who is not seen: defaults, with the presence input false."""
        pres = self.presence
        bits = self.encode()
        return bits & ~(1 << pres.index) if pres else bits
