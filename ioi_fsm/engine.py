"""The engine: a spec compiled into tables, and one small machine per person.

Per-step contract (``Machine.step(t, obs)``):

1. ``t`` is the observation's timestamp (seconds, any origin); it must not be
   earlier than the previous step's. Nothing here reads a clock.
2. Timers are brought up to date: a timer whose ``runs_while`` became true
   starts at ``t``; one whose condition became false stops (value 0).
3. Transitions are taken while one is enabled, in the same step, and the step
   ends when none is enabled or when the machine enters the initial state.
   Entering a state restarts the timers that list it in ``reset_on_enter``.
   The loader proved that such a chain never revisits a state, so a step takes
   at most ``len(states) - 1`` transitions (``spec.analysis.max_chain``).
4. The step returns the transitions taken, as :class:`Event` values.

Guards are mutually exclusive (also proved at load), so no ordering decides.
Compilation partially evaluates every guard for each (state, inputs) pair, so a
step costs a table lookup plus, at most, a comparison of a timer with a constant.
After a step that leaves no transition enabled, the machine records until when
(``quiet``) none can become enabled with the same inputs: the next time one of the
candidate guards' timers crosses its constant, less a margin for float rounding.
A step with the same inputs before then only records the time (it could not fire
anything); a property test checks this against full steps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from types import MappingProxyType
from typing import Any, NoReturn, Union

from . import expr as ex
from .errors import ObservationError, SnapshotError, TimeWentBackwards, excerpt
from .spec import Spec, runs_mask

__all__ = ["Program", "Machine", "Event", "MachineState", "Observation", "advance"]

Observation = Union[int, Mapping[str, Any]]
"""An int bit mask (bit i = spec input i; see ``Spec.encode``) or a mapping ``{name: bool}``."""


@dataclass(frozen=True, slots=True)
class Event:
    """One transition taken. ``path`` names the IoI path the transition belongs to: always set
    on a transition into the goal state (``detected``), optional elsewhere."""
    person: str | None
    t: float
    source: str
    target: str
    transition: str
    path: str | None
    detected: bool                 # the target is the goal state: an IoI detection
    inputs: Mapping[str, bool]     # the evidence: the step's inputs ...
    timers: Mapping[str, float]    # ... and the timer values the guard saw

    def to_json(self) -> dict[str, Any]:
        return {"person": self.person, "t": self.t, "source": self.source, "target": self.target,
                "transition": self.transition, "path": self.path, "detected": self.detected,
                "inputs": dict(self.inputs), "timers": dict(self.timers)}


def _finite_time(x: object) -> bool:
    """A time a snapshot may hold: a finite real number (a boolean is not one)."""
    if not isinstance(x, int | float) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:   # an integer too large for a float (JSON allows any length)
        return False


@dataclass(frozen=True, slots=True)
class MachineState:
    """An immutable value of a machine's whole state (what a snapshot holds)."""
    state: str
    t: float | None
    inputs: int
    starts: tuple[float | None, ...]


def _scaled(value: float, unit: float) -> float:
    """``value / unit`` exactly when it is an integer (used to run the machine in ticks)."""
    if unit == 1.0:
        return value
    q = Fraction(repr(value)) / Fraction(repr(unit))
    try:
        return float(q.numerator) if q.denominator == 1 else float(q)
    except OverflowError:   # beyond the largest float in ticks: no timer reaches it
        return math.inf


class Program:
    """A spec compiled for stepping; immutable and shared by every machine of the spec.

    ``time_unit`` runs the machine in units of that many seconds (the model
    checker uses its tick so that timer arithmetic is exact); leave it at 1.
    """

    def __init__(self, spec: Spec, *, time_unit: float = 1.0) -> None:
        self.spec = spec
        self.time_unit = time_unit
        self.states: tuple[str, ...] = tuple(s.name for s in spec.states)
        self.index = {n: i for i, n in enumerate(self.states)}
        self.initial = self.index[spec.initial.name]
        self.goal = self.index[spec.goal.name]
        self.timer_names = tuple(t.name for t in spec.timers)
        self.input_names = tuple(i.name for i in spec.inputs)
        self.index_inputs = frozenset(self.input_names)
        self.n_bits = 1 << len(spec.inputs)
        self.absent_bits = spec.absent_bits
        self.run_mask = runs_mask(spec)
        self._flip: dict[int, tuple[int, ...]] = {}
        self.resets = tuple(tuple(tm.index for tm in spec.timers if s.name in tm.reset_on_enter)
                            for s in spec.states)
        tr = spec.transitions
        self.tr_name = tuple(t.name for t in tr)
        self.tr_target = tuple(self.index[t.target] for t in tr)
        self.tr_path = tuple(t.path for t in tr)
        self._decoded: dict[int, Mapping[str, bool]] = {}
        # table[state][bits]: None = stay; int = take that transition; tuple = candidates
        # clocks[state][bits]: the (timer, constant) pairs of the candidates' comparisons; with
        # the inputs unchanged, no candidate can change its value before some start + constant.
        table: list[list[Any]] = []
        clocks: list[list[tuple[tuple[int, float], ...]]] = []
        for s in spec.states:
            trs = spec.transitions_from(s.name)
            row = self._row(tuple(t.guard for t in trs), tuple(t.index for t in trs),
                            len(spec.inputs), time_unit)
            table.append([e for e, _ in row])
            clocks.append([c for _, c in row])
        self.table = tuple(tuple(r) for r in table)
        self.clocks = tuple(tuple(r) for r in clocks)

    @classmethod
    def _row(cls, guards: tuple[ex.Expr, ...], indices: tuple[int, ...], n: int, time_unit: float
             ) -> list[tuple[Any, tuple[tuple[int, float], ...]]]:
        """One state's (entry, clock) for every input valuation, by substituting one input
        at a time (the highest first) and sharing equal residuals: the work follows the
        number of distinct residuals, not the 2**n valuations (16 inputs give 65,536)."""
        memo: dict[tuple[tuple[ex.Expr, ...], int], list[Any]] = {}

        def rec(gs: tuple[ex.Expr, ...], i: int) -> list[Any]:
            # gs has the inputs >= i substituted; the list is indexed by the inputs < i
            key = (gs, i)
            got = memo.get(key)
            if got is None:
                if i == 0 or not any(ex.inputs_of(g) for g in gs):
                    got = [cls._entry(gs, indices, time_unit)] * (1 << i)
                else:
                    m = 1 << (i - 1)
                    got = rec(tuple(ex.specialize(g, 0, m) for g in gs), i - 1) \
                        + rec(tuple(ex.specialize(g, m, m) for g in gs), i - 1)
                memo[key] = got
            return got

        return rec(guards, n)

    @staticmethod
    def _entry(guards: tuple[ex.Expr, ...], indices: tuple[int, ...], time_unit: float
               ) -> tuple[Any, tuple[tuple[int, float], ...]]:
        cands = []
        for g, i in zip(guards, indices):
            res = _scale_expr(ex.specialize(g, 0), time_unit)
            if res != ex.FALSE:
                cands.append((res, i))
        clock = tuple(sorted({(a.index, a.value) for r, _ in cands for a in ex.atoms(r)}))
        if not cands:
            return None, clock
        if len(cands) == 1 and cands[0][0] == ex.TRUE:
            return cands[0][1], clock
        return tuple((ex.compile_timed(r), i) for r, i in cands), clock

    def decoded(self, bits: int) -> Mapping[str, bool]:
        """The inputs of a bit mask by name (read-only, cached)."""
        d = self._decoded.get(bits)
        if d is None:
            d = self._decoded[bits] = MappingProxyType(self.spec.decode(bits))
        return d

    def flip(self, changed: int) -> tuple[int, ...]:
        f = self._flip.get(changed)
        if f is None:
            f = self._flip[changed] = tuple(i for i in range(len(self.timer_names)) if (changed >> i) & 1)
        return f

    def encode(self, obs: Observation) -> int:
        """An observation to its bit mask, refusing unknown names and non-boolean values."""
        if type(obs) is int:
            if not 0 <= obs < self.n_bits:
                raise ObservationError(f"bit mask {obs} out of range for inputs {self.input_names}")
            return obs
        if not isinstance(obs, Mapping):
            raise ObservationError(f"an observation is a mapping of input names to booleans or "
                                   f"an int bit mask, got {type(obs).__name__}")
        bits = 0
        for i, n in enumerate(self.input_names):
            v = obs.get(n, None)
            if v is None:
                v = self.spec.inputs[i].default
            elif not (isinstance(v, bool) or (isinstance(v, int) and v in (0, 1))):
                raise ObservationError(f"input {n!r} must be a boolean, got {v!r}")
            if v:
                bits |= 1 << i
        if len(obs) > len(self.input_names) or any(k not in self.index_inputs for k in obs):
            unknown = sorted(str(k) for k in obs if k not in self.index_inputs)
            raise ObservationError(f"unknown input(s) {unknown}; spec {self.spec.name!r} has "
                                   f"{list(self.input_names)}")
        return bits

    def timer_values(self, t: float, starts: Sequence[float | None]) -> dict[str, float]:
        return {n: (0.0 if s is None else t - s) for n, s in zip(self.timer_names, starts)}

    def values_at_step(self, t: float, starts: Sequence[float | None], bits: int) -> list[float]:
        """Timer values a step at ``t`` with inputs ``bits`` starts from (after the time update),
        given the starts before the step."""
        run = self.run_mask[bits]
        return [t - s if s is not None and (run >> i) & 1 else 0.0 for i, s in enumerate(starts)]


def _scale_expr(e: ex.Expr, unit: float) -> ex.Expr:
    if unit == 1.0:
        return e
    if isinstance(e, ex.Cmp):
        return ex.Cmp(e.timer, e.index, e.op, _scaled(e.value, unit), e.label)
    if isinstance(e, ex.And):
        return ex.And(tuple(_scale_expr(i, unit) for i in e.items))
    if isinstance(e, ex.Or):
        return ex.Or(tuple(_scale_expr(i, unit) for i in e.items))
    if isinstance(e, ex.Not):
        return ex.Not(_scale_expr(e.item, unit))
    return e


class Machine:
    """The IoI machine of one person: mutable, deterministic, no clock, no threads.

    ``t`` is the creation time: timers that run while the person is absent start
    then. Without it the machine behaves as if created at its first step.
    """

    __slots__ = ("program", "person", "mode", "t", "bits", "running", "starts", "quiet")

    def __init__(self, program: Program | Spec, *, person: str | None = None,
                 t: float | None = None) -> None:
        if isinstance(program, Spec):
            program = Program(program)
        self.program = program
        self.person = person
        self.quiet = -math.inf  # until then, with the same inputs, no transition can fire
        self.mode = program.initial
        self.bits = program.absent_bits
        n = len(program.timer_names)
        if t is None:
            self.t = -math.inf
            self.running = 0
            self.starts: list[float | None] = [None] * n
        else:
            _check_finite(t, person)
            self.t = t
            self.running = program.run_mask[self.bits]
            self.starts = [t if (self.running >> i) & 1 else None for i in range(n)]

    @property
    def state(self) -> str:
        return self.program.states[self.mode]

    @property
    def in_goal(self) -> bool:
        return self.mode == self.program.goal

    def timers(self, t: float | None = None) -> dict[str, float]:
        """Timer values at ``t`` (default: the last step's time)."""
        return self.program.timer_values(self.t if t is None else t, self.starts)

    def step(self, t: float, obs: Observation) -> tuple[Event, ...]:  # noqa: C901 - hot path
        """Advance to time ``t`` with observation ``obs``; return the transitions taken."""
        try:  # check_time(), inlined on the hot path
            ok = t >= self.t and t - t == 0  # false for NaN and infinities
        except TypeError:
            ok = False
        if not ok:
            _bad_time(t, self.t, self.person)
        if obs == self.bits and t < self.quiet and type(obs) is int:
            self.t = t  # same inputs, before any timer comparison can change: nothing fires
            return ()
        p = self.program
        if type(obs) is not int or not 0 <= obs < p.n_bits:
            obs = p.encode(obs)
        run = p.run_mask[obs]
        if run != self.running:
            starts = self.starts
            for i in p.flip(run ^ self.running):
                starts[i] = t if (run >> i) & 1 else None
            self.running = run
        self.t = t
        self.bits = obs
        entry = p.table[self.mode][obs]
        if entry is None:
            self.quiet = math.inf
            return ()
        return self._fire(entry, t, obs)

    def _fire(self, entry: Any, t: float, bits: int) -> tuple[Event, ...]:
        p = self.program
        starts = self.starts
        events = []
        mode = self.mode
        while entry is not None:
            if type(entry) is int:
                tr = entry
            else:
                tr = next((i for fn, i in entry if fn(t, starts)), -1)
                if tr < 0:
                    break
            target = p.tr_target[tr]
            events.append(Event(self.person, t, p.states[mode], p.states[target], p.tr_name[tr],
                                p.tr_path[tr], target == p.goal, p.decoded(bits),
                                p.timer_values(t, starts)))
            mode = target
            for i in p.resets[target]:
                starts[i] = t if (self.running >> i) & 1 else None
            if target == p.initial:
                mode = -1 - mode  # the step ended on entering the initial state
                break
            entry = p.table[target][bits]
        if mode < 0:  # transitions out of the initial state are evaluated next step
            self.mode = -1 - mode
            self.quiet = t
        else:
            self.mode = mode
            self.quiet = self._next_change(t, p.clocks[mode][bits])
        return tuple(events)

    def _next_change(self, t: float, clocks: tuple[tuple[int, float], ...]) -> float:
        """How long, with the same inputs, the current candidates surely stay disabled.

        A running timer only grows, so a comparison ``timer op c`` can change only when the
        timer crosses c, at ``start + c``; once well past it, it never changes again. A margin
        covers float rounding: a crossing within the margin of ``t`` forces a full step next
        time (returns ``t``), a later one bounds the quiet time (less the margin)."""
        quiet = math.inf
        starts = self.starts
        for i, c in clocks:
            s = starts[i]
            if s is None:
                continue  # a stopped timer stays 0 until the inputs change
            when = s + c
            margin = 1e-9 + 1e-12 * abs(when)
            if when > t + margin:
                if when - margin < quiet:
                    quiet = when - margin
            elif when >= t - margin:
                return t
        return quiet

    # ----------------------------------------------------------------- state values

    def value(self) -> MachineState:
        return MachineState(self.state, None if self.t == -math.inf else self.t, self.bits,
                            tuple(self.starts))

    @classmethod
    def _trusted(cls, program: Program, mode: int, starts: Sequence[float | None],
                 running: int) -> Machine:
        """A machine at t=0 with inputs 0 from values known to be valid (the model checker's
        states, built once per step; ``running`` has bit i set iff ``starts[i]`` is not
        None): :meth:`from_value` without its checks."""
        m = cls.__new__(cls)
        m.program, m.person, m.quiet, m.mode, m.t, m.bits = program, None, -math.inf, mode, 0, 0
        m.starts = list(starts)
        m.running = running
        return m

    @classmethod
    def from_value(cls, program: Program, value: MachineState, *, person: str | None = None) -> Machine:
        m = cls(program, person=person)
        if not isinstance(value.state, str) or value.state not in program.index:
            raise SnapshotError(f"unknown state {value.state!r} for spec {program.spec.name!r}")
        if len(value.starts) != len(program.timer_names):
            raise SnapshotError(f"{len(value.starts)} timers given, spec {program.spec.name!r} "
                                f"has {len(program.timer_names)}")
        if type(value.inputs) is not int or not 0 <= value.inputs < program.n_bits:
            raise SnapshotError(f"inputs {value.inputs!r} out of range")
        if value.t is not None and not _finite_time(value.t):
            raise SnapshotError(f"t {excerpt(value.t)} is not a finite time in seconds")
        m.mode = program.index[value.state]
        m.t = -math.inf if value.t is None else value.t
        m.bits = value.inputs
        m.starts = list(value.starts)
        m.running = sum(1 << i for i, s in enumerate(m.starts) if s is not None)
        for n, s in zip(program.timer_names, m.starts):
            if s is not None and (not _finite_time(s) or s > m.t):
                raise SnapshotError(f"timer {n!r} start {excerpt(s)} is not a time at or before "
                                    f"t={excerpt(value.t)}")
        return m

    def snapshot(self) -> dict[str, Any]:
        """A JSON-ready dict; :meth:`restore` gives back an identical machine."""
        v = self.value()
        p = self.program
        return {"format": "ioi-machine", "version": 1, "spec": p.spec.name,
                "digest": p.spec.digest, "time_unit": p.time_unit, "person": self.person,
                "state": v.state, "t": v.t, "inputs": p.spec.decode(v.inputs),
                "timers": dict(zip(p.timer_names, v.starts))}

    @classmethod
    def restore(cls, program: Program, data: Mapping[str, Any]) -> Machine:
        try:
            version = data.get("version")
            if data.get("format") != "ioi-machine" or type(version) is not int or version != 1:
                raise SnapshotError("not an ioi-machine v1 snapshot")
            unit = data.get("time_unit", 1.0)
            if isinstance(unit, bool) or not isinstance(unit, int | float):
                raise SnapshotError(f"time_unit {excerpt(unit)} is not a number")
            person = data.get("person")
            if person is not None and not isinstance(person, str):
                raise SnapshotError(f"person {excerpt(person)} is not an id (a string)")
            given = data["inputs"]
            if not isinstance(given, Mapping):
                raise SnapshotError(f"inputs {excerpt(given)} are not a mapping of input names to "
                                    f"true or false")
            for k, v in given.items():
                if not isinstance(v, bool):   # a snapshot writes booleans: 0, 1 or null are not
                    raise SnapshotError(f"inputs: input {excerpt(k)} must be a boolean, got {excerpt(v)}")
            if data["digest"] != program.spec.digest:
                raise SnapshotError(f"snapshot was taken with another spec (digest "
                                    f"{str(data['digest'])[:12]}, this spec "
                                    f"{program.spec.digest[:12]}: {program.spec.source})")
            if data.get("time_unit", 1.0) != program.time_unit:
                raise SnapshotError("snapshot was taken with another time unit")
            timers = data["timers"]
            if set(timers) != set(program.timer_names):
                raise SnapshotError(f"timers {sorted(timers)} do not match {list(program.timer_names)}")
            try:
                inputs = program.encode(data["inputs"])   # booleans only, known names only
            except ObservationError as exc:
                raise SnapshotError(f"inputs: {exc}") from None
            value = MachineState(data["state"], data["t"], inputs,
                                 tuple(timers[n] for n in program.timer_names))
        except (KeyError, TypeError, AttributeError) as exc:
            raise SnapshotError(f"malformed snapshot: {exc!r}") from None
        return cls.from_value(program, value, person=data.get("person"))


def advance(program: Program, value: MachineState, t: float, obs: Observation, *,
            person: str | None = None) -> tuple[MachineState, tuple[Event, ...]]:
    """The step as a pure function: (state, t, observation) -> (new state, events)."""
    m = Machine.from_value(program, value, person=person)
    events = m.step(t, obs)
    return m.value(), events


def check_time(t: float, previous: float, person: str | None = None) -> None:
    """Refuse a step time that is not a finite number or is earlier than ``previous``."""
    try:
        ok = t >= previous and t - t == 0
    except TypeError:
        ok = False
    if not ok:
        _bad_time(t, previous, person)


def _bad_time(t: object, previous: float, person: str | None) -> NoReturn:
    _check_finite(t, person)
    raise TimeWentBackwards(person=person, previous=previous, given=t)  # type: ignore[arg-type]


def _check_finite(t: object, person: str | None) -> None:
    if isinstance(t, bool) or not isinstance(t, int | float) or math.isnan(t) or math.isinf(t):
        who = f"person {person!r}: " if person is not None else ""
        raise ObservationError(f"{who}time must be a finite number of seconds, got {t!r}")
