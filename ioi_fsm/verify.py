"""Model checking: exhaustive exploration of a spec at a fixed frame period.

Frames come every ``dt`` seconds; at each frame the inputs take any valuation.
The explored state is the machine's own state, in ticks of ``dt``: its mode
plus the value of each running timer, capped at one tick past the largest
constant that timer is compared with. The successor of a state is computed by
the engine itself (a :class:`~ioi_fsm.engine.Program` running in ticks), so
what is checked is the code that runs on the robot, not a second model of it.

Why the capped state space is exact (for frames at period ``dt``): every timer
value is a whole number of ticks; guards and invariants compare a timer only
with constants; for a timer whose largest constant is ``c`` (in ticks) every
value ``>= floor(c) + 1`` satisfies exactly the same comparisons, and the
successor of a capped value (``+1``, or 0 on a restart) is again determined by
the capped value. So capping merges only states that no guard, invariant or
future step can tell apart: the quotient is a bisimulation of the concrete
machine, every concrete run maps onto an explored path and back, and a
property proved here holds for every run at that frame period. Timers no guard
or invariant can read before their next restart ("dead" in a state) are
dropped from the state for the same reason. See docs/verification.md.

The five invariant kinds (declared in the spec, never in code):

* ``on_enter: S, requires: E`` - every transition into S fires in a step where E
  holds (inputs of the step, timers as the guard saw them); ``path`` restricts
  it to transitions of that path;
* ``while_in: S, requires: E`` - after every step that ends in S, E holds;
* ``from: S, when: E, goes_to: T`` - every step that starts in S with E true at
  its start ends in T;
* ``holding: E, within: D, reaches: S`` - bounded response: whenever E holds at
  every frame of a window spanning D seconds (``ceil(D/dt) + 1`` frames), the
  machine is in S after one of those frames;
* ``after_leaving: A, holding: E, for: D, avoids: B`` - fresh evidence: after a step that
  leaves A with E true, as long as E stays true, no step in the next D seconds (frames
  1 .. ceil(D/dt) - 1 after it) enters B. "A new IoI needs new evidence": the same speech
  and the same gaze that led to an IoI that has ended do not start another.

From the same exploration come the shortest input sequence that fires each
transition (model-based tests, :func:`transition_paths`) and the coverage.
"""

from __future__ import annotations

import gc
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from . import expr as ex
from .engine import Event, Machine, Program, _scale_expr
from .errors import VerifyLimitError
from .spec import Invariant, Spec, live_timers, timer_constants

__all__ = ["verify", "Report", "InvariantResult", "Step", "transition_paths", "replay",
           "format_report", "DEFAULT_DT", "MAX_STATES", "MAX_EDGES"]

DEFAULT_DT = 0.1
# The shipped specs have 162 and 5,944 states at dt = 0.1 s. Each state is stepped with
# every input valuation (2**n of them: 16 for the shipped specs, 65,536 for 16 inputs), and
# each step is kept for the path and response checks: about 50,000 steps a second and 0.7 KB
# each here (docs/performance.md), so 1,600,000 steps take about half a minute and 1.1 GB.
MAX_STATES = 200_000
MAX_EDGES = 1_600_000
# A failing response invariant's counterexample holds its condition for within / dt frames:
# past this many, the first ones are shown (a within of 1e6 s would be 10 million frames).
MAX_TRACE_FRAMES = 10_000
Key = tuple[Any, ...]
ROOT: Key = ("root",)


@dataclass(frozen=True)
class Step:
    """One frame of a counterexample or test path."""
    k: int
    t: float
    inputs: dict[str, bool]
    state: str                   # state after the frame
    transitions: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        return {"k": self.k, "t": self.t, "inputs": self.inputs, "state": self.state,
                "transitions": list(self.transitions)}


@dataclass(frozen=True)
class InvariantResult:
    name: str
    kind: str
    doc: str
    ok: bool
    problem: str = ""
    counterexample: tuple[Step, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "ok": self.ok, "problem": self.problem,
                "counterexample": [s.to_json() for s in self.counterexample]}


@dataclass(frozen=True)
class Report:
    spec: str
    source: str
    dt: float
    states: int                 # abstract states explored
    edges: int                  # (state, inputs) pairs explored
    invariants: tuple[InvariantResult, ...]
    covered: tuple[str, ...]    # transitions fired somewhere
    dead: tuple[str, ...]       # transitions that never fire at this frame period
    paths: dict[str, tuple[Step, ...]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.invariants)

    @property
    def coverage(self) -> float:
        total = len(self.covered) + len(self.dead)
        return len(self.covered) / total if total else 1.0

    def to_json(self) -> dict[str, Any]:
        return {"spec": self.spec, "source": self.source, "dt": self.dt, "ok": self.ok,
                "states": self.states, "edges": self.edges,
                "invariants": [r.to_json() for r in self.invariants],
                "transitions": {"covered": list(self.covered), "dead": list(self.dead),
                                "coverage": self.coverage},
                "warnings": list(self.warnings),
                "paths": {n: [s.to_json() for s in p] for n, p in self.paths.items()}}


def _ticks(value: float, dt: float) -> Fraction:
    return Fraction(repr(value)) / Fraction(repr(dt))


class _Explorer:
    def __init__(self, spec: Spec, dt: float) -> None:
        self.spec = spec
        self.dt = dt
        self.prog = Program(spec, time_unit=dt)
        consts = timer_constants(spec)
        self.cap = [math.floor(max((_ticks(c, dt) for c in consts[t.name]), default=Fraction(0))) + 1
                    for t in spec.timers]
        live = live_timers(spec)
        self.dead = [frozenset(range(len(spec.timers))) - live[s.name] for s in spec.states]
        self.n_bits = 1 << len(spec.inputs)
        self.warnings: list[str] = []
        for t in spec.timers:
            for c in consts[t.name]:
                if _ticks(c, dt).denominator != 1:
                    self.warnings.append(f"timer {t.name} is compared with {c:g} s, not a whole "
                                         f"number of frames at dt={dt:g} s: the check holds for "
                                         f"this frame period, re-run with a dt that divides it")

    def successors(self, key: Key) -> list[tuple[Key, tuple[Event, ...], list[float], list[float]]]:
        """The successors of a state, one per input valuation (``bits`` 0, 1, ...): (next key,
        events, timers at the step's start, at its end). Each step runs on a fresh machine at
        the state, stepped one tick (the root: created at t=0 and stepped at 0)."""
        prog, cap = self.prog, self.cap
        if key == ROOT:
            elapsed, mode, starts, running = 0, -1, None, 0
        else:
            elapsed, (mode, starts) = 1, key
            running = sum(1 << i for i, s in enumerate(starts) if s is not None)
        out = []
        for bits in range(self.n_bits):
            m = Machine(prog, t=0) if starts is None else Machine._trusted(prog, mode, starts, running)
            before = prog.values_at_step(elapsed, m.starts, bits)
            events = m.step(elapsed, bits)
            after = [0.0 if s is None else float(elapsed - s) for s in m.starts]
            dead = self.dead[m.mode]
            nxt = tuple(None if (s is None or i in dead) else -min(elapsed - s, cap[i])
                        for i, s in enumerate(m.starts))
            out.append(((m.mode, nxt), events, before, after))
        return out


def verify(spec: Spec, *, dt: float = DEFAULT_DT, with_paths: bool = True,
           max_states: int = MAX_STATES, max_edges: int = MAX_EDGES) -> Report:
    """Explore every reachable state at frame period ``dt`` and check the spec's invariants.

    More than ``max_states`` states, or more than ``max_edges`` steps (a state with one
    input valuation), is a VerifyLimitError: before the exploration starts when a lower
    bound (one timer alone counts more frames; every state of the spec times every input
    valuation) already passes it, else as soon as the count passes it.
    """
    # the exploration allocates hundreds of thousands of small tuples and keeps them all, and
    # makes no reference cycles: the cyclic collector would only rescan them (a quarter of
    # the time for the shipped specs), so it is paused meanwhile
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _verify(spec, dt=dt, with_paths=with_paths, max_states=max_states, max_edges=max_edges)
    finally:
        if enabled:
            gc.enable()


def _verify(spec: Spec, *, dt: float, with_paths: bool, max_states: int, max_edges: int) -> Report:
    if not dt > 0 or not math.isfinite(dt):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    x = _Explorer(spec, dt)
    biggest = max(x.cap, default=0)
    if biggest > max_states:
        t = spec.timers[x.cap.index(biggest)].name
        frames = f"{biggest - 1:,}" if biggest < 10**12 else f"about 10^{len(str(biggest)) - 1}"
        raise VerifyLimitError(f"timer {t} is compared with a time of {frames} frames at dt={dt:g} s: "
                               f"the exploration would pass {max_states:,} states (--max-states raises "
                               "the limit; a larger --dt or a smaller parameter lowers the count)")
    least = max(biggest, len(spec.states)) * x.n_bits
    if least > max_edges:
        raise VerifyLimitError(f"spec {spec.name!r} has {len(spec.inputs)} inputs ({x.n_bits:,} input "
                               f"valuations per state): the exploration would take at least "
                               f"{least:,} steps, past the limit of {max_edges:,} (--max-edges raises "
                               "it; fewer inputs or a larger --dt lower the count)")
    prog = x.prog
    inv = list(spec.invariants)
    comp: dict[str, Any] = {}
    for i in inv:
        for attr in ("requires", "when", "holding"):
            e = getattr(i, attr)
            if e is not None:
                comp[i.name + "." + attr] = ex.compile_values(_scale_expr(e, dt))

    # the step invariants each step can break: "from" ones by the state it starts in,
    # "while_in" ones by the state it ends in, "on_enter" ones when a transition fires
    by_start = [[i for i in inv if i.kind == "from" and i.state == n] for n in prog.states]
    by_end = [[i for i in inv if i.kind == "while_in" and i.state == n] for n in prog.states]
    on_enter = [i for i in inv if i.kind == "on_enter"]
    parent: dict[Key, tuple[Key, int] | None] = {ROOT: None}
    depth: dict[Key, int] = {ROOT: 0}
    succ: dict[Key, list[tuple[Key, tuple[Event, ...], list[float]]]] = {}
    violations: dict[str, tuple[Key, int, str]] = {}
    first_fire: dict[str, tuple[Key, int]] = {}
    queue: deque[Key] = deque([ROOT])
    edges = 0
    while queue:
        q = queue.popleft()
        row = []
        mode_q = prog.initial if q == ROOT else q[0]
        if edges + x.n_bits > max_edges:
            raise VerifyLimitError(f"the exploration would pass {max_edges:,} steps ({len(parent):,} states "
                                   f"found, {x.n_bits:,} input valuations each) at dt={dt:g} s (--max-edges "
                                   "raises the limit; a larger --dt lowers the count)")
        checks = by_start[mode_q]
        for bits, (q2, events, before, after) in enumerate(x.successors(q)):
            edges += 1
            row.append((q2, events, before))
            if q2 not in parent:
                parent[q2] = (q, bits)
                depth[q2] = depth[q] + 1
                queue.append(q2)
                if len(parent) > max_states:
                    raise VerifyLimitError(f"the exploration passed {max_states:,} states at dt={dt:g} s "
                                           "(--max-states raises the limit; a larger --dt lowers the count)")
            for e in events:
                first_fire.setdefault(e.transition, (q, bits))
            for i in (checks + by_end[q2[0]] + on_enter) if events else checks + by_end[q2[0]]:
                if i.name in violations:
                    continue
                bad = _check_step(i, comp, prog, mode_q, bits, events, before, after,
                                  prog.states[q2[0]])
                if bad:
                    violations[i.name] = (q, bits, bad)
        succ[q] = row

    results = []
    for i in inv:
        if i.kind == "response":
            results.append(_check_response(i, comp, x, succ, parent, depth))
        elif i.kind == "fresh":
            results.append(_check_fresh(i, comp, x, succ, parent, depth))
        elif i.name in violations:
            q, bits, problem = violations[i.name]
            results.append(InvariantResult(i.name, i.kind, i.doc, False, problem,
                                           _trace(x, parent, q, [bits])))
        else:
            results.append(InvariantResult(i.name, i.kind, i.doc, True))
    covered = tuple(t.name for t in spec.transitions if t.name in first_fire)
    dead = tuple(t.name for t in spec.transitions if t.name not in first_fire)
    warnings = list(x.warnings)
    for d in dead:
        warnings.append(f"transition {d} never fires at dt={dt:g} s with these parameters")
    paths = {n: _trace(x, parent, q, [b]) for n, (q, b) in first_fire.items()} if with_paths else {}
    return Report(spec.name, spec.source, dt, len(parent), edges, tuple(results), covered, dead,
                  paths, tuple(warnings))


def _check_step(i: Invariant, comp: dict[str, Any], prog: Program, mode: int, bits: int,
                events: tuple[Event, ...], before: list[float], after: list[float],
                end_state: str) -> str:
    start_state = prog.states[mode]
    if i.kind == "on_enter":
        f = comp[i.name + ".requires"]
        for e in events:
            if e.target == i.state and (i.path is None or e.path == i.path):
                vals = [e.timers[n] for n in prog.timer_names]
                if not f(bits, vals):
                    return (f"transition {e.transition} entered {i.state} with {i.text} false "
                            f"({_evidence(prog, bits, vals)})")
    elif i.kind == "while_in" and end_state == i.state:
        if not comp[i.name + ".requires"](bits, after):
            return f"in {i.state} after the step with {i.text} false ({_evidence(prog, bits, after)})"
    elif i.kind == "from" and start_state == i.state:
        if comp[i.name + ".when"](bits, before) and end_state != i.goes_to:
            return (f"a step from {i.state} with {i.text} ended in {end_state}, not {i.goes_to} "
                    f"({_evidence(prog, bits, before)})")
    return ""


def _evidence(prog: Program, bits: int, vals: Sequence[float]) -> str:
    ins = " ".join(f"{n}={(bits >> k) & 1}" for k, n in enumerate(prog.input_names))
    unit = Fraction(repr(prog.time_unit))
    tms = " ".join(f"{n}={float(Fraction(v) * unit):g}s" for n, v in zip(prog.timer_names, vals))
    return f"{ins}; {tms}"


def _check_response(i: Invariant, comp: dict[str, Any], x: _Explorer,
                    succ: dict[Key, list[tuple[Key, tuple[Event, ...], list[float]]]],
                    parent: dict[Key, tuple[Key, int] | None], depth: dict[Key, int]) -> InvariantResult:
    prog = x.prog
    assert i.within is not None and i.reaches is not None
    n = math.ceil(_ticks(i.within, x.dt))
    target = prog.index[i.reaches]
    hold = comp[i.name + ".holding"]
    keys = list(succ)
    allowed = {q: [(b, q2) for b, (q2, _ev, before) in enumerate(succ[q]) if hold(b, before)]
               for q in keys}
    # done[q]: the most holding frames a run from q can take without entering the target
    # (absent: unbounded, a cycle of such frames is reachable). A window of j+1 holding frames
    # from q always ends in the target after one of them iff done[q] <= j. Found backwards
    # from the states whose every holding frame enters the target (Kahn's order on the
    # graph of holding frames that do not), so each frame is looked at twice.
    out = {q: [q2 for _b, q2 in allowed[q] if q2[0] != target] for q in keys}
    waiting = {q: len(o) for q, o in out.items()}
    preds: dict[Key, list[Key]] = {q: [] for q in keys}
    for q, o in out.items():
        for q2 in o:
            preds[q2].append(q)
    done: dict[Key, int] = {}   # the states whose longest run is bounded
    ready = deque(q for q in keys if waiting[q] == 0)
    while ready:
        q = ready.popleft()
        done[q] = 1 + max((done[q2] for q2 in out[q]), default=-1)
        for p in preds[q]:
            waiting[p] -= 1
            if waiting[p] == 0:
                ready.append(p)

    def fails(q: Key, j: int) -> bool:
        """A window of j+1 holding frames from q can avoid the target."""
        d = done.get(q)
        return d is None or d > j
    bad = [q for q in keys if fails(q, n) and allowed[q]]
    if not bad:
        return InvariantResult(i.name, i.kind, i.doc, True)
    q = min(bad, key=lambda k: depth[k])
    inputs = []
    cur = q
    for j in range(n, max(-1, n - MAX_TRACE_FRAMES), -1):   # a counterexample of bounded length
        for b, q2 in allowed[cur]:
            if q2[0] != target and (j == 0 or fails(q2, j - 1)):
                inputs.append(b)
                cur = q2
                break
    trace = _trace(x, parent, q, inputs)
    shown = "" if len(inputs) > n else f" (the first {len(inputs):,} of them shown)"
    problem = (f"{i.text} held for {n + 1:,} frames{shown} ({i.within_label} = {i.within:g} s) "
               f"from frame {len(trace) - len(inputs)} without reaching {i.reaches}")
    return InvariantResult(i.name, i.kind, i.doc, False, problem, trace)


def _check_fresh(i: Invariant, comp: dict[str, Any], x: _Explorer,
                 succ: dict[Key, list[tuple[Key, tuple[Event, ...], list[float]]]],
                 parent: dict[Key, tuple[Key, int] | None], depth: dict[Key, int]) -> InvariantResult:
    """``after_leaving: A, holding: E, for: D, avoids: B``: from every step that leaves A with E
    true, and along every continuation in which E stays true, no step before D seconds have
    passed (the frames 1 .. ceil(D/dt) - 1 after it) enters B. Explored level by level over
    the reachable graph, keeping one shortest input sequence per frontier state."""
    prog = x.prog
    assert i.within is not None and i.reaches is not None and i.state is not None
    n = math.ceil(_ticks(i.within, x.dt))
    left, avoid = prog.index[i.state], i.reaches
    hold = comp[i.name + ".holding"]
    # frontier: state after the leaving step -> (the state before it, inputs from there)
    frontier: dict[Key, tuple[Key, list[int]]] = {}
    for q in sorted(succ, key=lambda k: depth[k]):
        if q == ROOT or q[0] != left:
            continue
        for b, (q2, _ev, before) in enumerate(succ[q]):
            if q2[0] != left and hold(b, before) and q2 not in frontier:
                frontier[q2] = (q, [b])
    seen_levels: set[frozenset[Key]] = set()
    for _j in range(1, n):
        # the next level depends only on this one's set of states: a set seen before means
        # every later level has been checked already (the frontier cycles)
        level_set = frozenset(frontier)
        if level_set in seen_levels:
            break
        seen_levels.add(level_set)
        nxt: dict[Key, tuple[Key, list[int]]] = {}
        for q, (origin, inputs) in frontier.items():
            for b, (q2, events, before) in enumerate(succ[q]):
                if not hold(b, before):
                    continue
                if prog.states[q2[0]] == avoid or any(e.target == avoid for e in events):
                    trace = _trace(x, parent, origin, inputs + [b])
                    problem = (f"{i.text} held from the step that left {i.state} (frame "
                               f"{len(trace) - len(inputs) - 1}), and {avoid} was entered "
                               f"{len(inputs)} frame(s) later, before {i.within_label} = {i.within:g} s")
                    return InvariantResult(i.name, i.kind, i.doc, False, problem, trace)
                if q2 not in nxt:
                    nxt[q2] = (origin, inputs + [b])
        frontier = nxt
        if not frontier:
            break
    return InvariantResult(i.name, i.kind, i.doc, True)


def _trace(x: _Explorer, parent: dict[Key, tuple[Key, int] | None], q: Key,
           tail: list[int]) -> tuple[Step, ...]:
    """Replay the shortest input sequence to ``q`` followed by ``tail`` on a fresh machine."""
    path: list[int] = []
    cur = q
    while (p := parent[cur]) is not None:
        cur, bits = p
        path.append(bits)
    path.reverse()
    return replay(x.spec, path + list(tail), dt=x.dt)


def replay(spec: Spec, seq: Sequence[int], *, dt: float) -> tuple[Step, ...]:
    """Run an input sequence (frames 0, 1, ... at period dt) on a fresh machine, in ticks."""
    prog = Program(spec, time_unit=dt)
    m = Machine(prog, t=0)
    steps = []
    for k, bits in enumerate(seq):
        events = m.step(k, bits)
        steps.append(Step(k, float(Fraction(repr(dt)) * k), spec.decode(bits), m.state,
                          tuple(e.transition for e in events)))
    return tuple(steps)


def transition_paths(spec: Spec, *, dt: float = DEFAULT_DT) -> dict[str, tuple[Step, ...]]:
    """For each transition that can fire, the shortest frame sequence whose last frame fires it."""
    return verify(spec, dt=dt).paths


def format_report(rep: Report) -> str:
    """The human-readable report printed by ``ioi verify``."""
    lines = [f"spec {rep.spec} ({rep.source}): {rep.states} states, {rep.edges} steps explored "
             f"at dt = {rep.dt:g} s"]
    for r in rep.invariants:
        mark = "ok  " if r.ok else "FAIL"
        lines.append(f"  {mark} {r.name} ({r.kind})")
        if not r.ok:
            lines.append(f"       {r.problem}")
            lines.append("       shortest counterexample:")
            lines += ["       " + ln for ln in format_steps(rep, r.counterexample)]
    total = len(rep.covered) + len(rep.dead)
    lines.append(f"  transitions fired: {len(rep.covered)}/{total} ({100 * rep.coverage:.0f}%)"
                 + (f"; never: {', '.join(rep.dead)}" if rep.dead else ""))
    for w in rep.warnings:
        lines.append(f"  warning: {w}")
    lines.append("verified: all invariants hold" if rep.ok else
                 f"FAILED: {sum(not r.ok for r in rep.invariants)} invariant(s) violated")
    return "\n".join(lines)


def format_steps(rep: Report, steps: Sequence[Step]) -> list[str]:
    if not steps:
        return []
    names = list(steps[0].inputs)
    out = ["frame     t  " + " ".join(names) + "  state after        transitions"]
    shown = _elide(list(steps))
    for s in shown:
        if s is None:
            out.append("  ...")
            continue
        bits = " ".join(str(int(s.inputs[n])).rjust(len(n)) for n in names)
        out.append(f"{s.k:5d} {s.t:5.1f}  {bits}  {s.state:<18} {', '.join(s.transitions)}")
    return out


def _elide(steps: list[Step]) -> list[Step | None]:
    """Collapse runs of identical quiet frames so long counterexamples stay readable."""
    out: list[Step | None] = []
    i = 0
    while i < len(steps):
        j = i
        while (j + 1 < len(steps) and not steps[j + 1].transitions and not steps[i].transitions
               and steps[j + 1].inputs == steps[i].inputs and steps[j + 1].state == steps[i].state):
            j += 1
        if j - i >= 3:
            out += [steps[i], None, steps[j]]
        else:
            out += steps[i:j + 1]
        i = j + 1
    return out
