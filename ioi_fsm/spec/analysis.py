"""What loading proves about a spec, beyond its types (see docs/verification.md).

* structure: every state reachable from the initial state and able to return to it
  (no trap), and every timer read by some guard or invariant;
* by enumerating every input valuation and every timer region
  (:mod:`ioi_fsm.spec.regions`): the guards from one state are mutually exclusive,
  every guard can be true, a step never revisits a state (so it ends), and a person who
  is lost returns to the initial state in one step and can be released without changing
  behaviour.

Each failed proof is a :class:`~ioi_fsm.errors.SpecError` naming the place. What is
proved is recorded in an :class:`~ioi_fsm.spec.model.Analysis`, with the stay-put
descriptions of :mod:`ioi_fsm.spec.stays`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from .. import expr as ex
from ..errors import GuardError, LivelockError, OverlapError, StructureError
from .model import Analysis, Spec, Transition
from .regions import live_timers, region_values, runs_mask, timer_constants, timer_valuations
from .stays import _describe_stays
from .yaml_source import _Reader


def _check_structure(spec: Spec, r: _Reader) -> None:
    names = [s.name for s in spec.states]
    succ: dict[str, set[str]] = {n: set() for n in names}
    pred: dict[str, set[str]] = {n: set() for n in names}
    for t in spec.transitions:
        succ[t.source].add(t.target)
        pred[t.target].add(t.source)

    def closure(start: str, edges: dict[str, set[str]]) -> set[str]:
        seen, todo = {start}, [start]
        while todo:
            for n in edges[todo.pop()]:
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        return seen

    init = spec.initial.name
    reach = closure(init, succ)
    for s in spec.states:
        if s.name not in reach:
            raise r.fail(StructureError, f"unreachable: no path of transitions leads from the "
                         f"initial state {init!r} to it", s.line, f"state {s.name!r}")
    back = closure(init, pred)
    for s in spec.states:
        if not succ[s.name]:
            raise r.fail(StructureError, "trap state: it has no outgoing transition", s.line,
                         f"state {s.name!r}")
        if s.name not in back:
            raise r.fail(StructureError, f"trap state: no path leads from it back to the initial "
                         f"state {init!r}", s.line, f"state {s.name!r}")
    used: set[str] = set()
    for t in spec.transitions:
        used |= ex.timers_of(t.guard)
    for inv in spec.invariants:
        for e in (inv.requires, inv.when, inv.holding):
            if e is not None:
                used |= ex.timers_of(e)
    for tm in spec.timers:
        if tm.name not in used:
            raise r.fail(StructureError, "timer is never read by a guard or an invariant",
                         tm.line, f"timer {tm.name!r}")


def _bits_text(spec: Spec, bits: int) -> str:
    return " ".join(f"{i.name}={(bits >> i.index) & 1}" for i in spec.inputs)


def _vals_text(spec: Spec, vals: Sequence[float], timers: Iterable[int]) -> str:
    return ", ".join(f"{spec.timers[i].name}={vals[i]:g}" for i in timers)


def _analyse(spec: Spec, r: _Reader) -> Analysis:
    consts = timer_constants(spec)
    regions = {t.name: region_values(consts[t.name]) for t in spec.timers}
    run = runs_mask(spec)
    guards = [ex.compile_values(t.guard) for t in spec.transitions]
    out: dict[str, list[Transition]] = {s.name: [] for s in spec.states}
    for t in spec.transitions:
        out[t.source].append(t)
    n_bits = 1 << len(spec.inputs)
    ever_true = [False] * len(spec.transitions)
    stay_put: dict[str, list[str]] = {}
    stay_counts: dict[str, tuple[int, int]] = {}

    for s in spec.states:
        trs = out[s.name]
        used = sorted({a.index for t in trs for a in ex.atoms(t.guard)})
        stays: dict[int, list[tuple[float, ...]]] = {}
        total = staying = 0
        for bits in range(n_bits):
            for vals in timer_valuations(spec, used, regions, run[bits]):
                total += 1
                on = [t for t in trs if guards[t.index](bits, vals)]
                for t in on:
                    ever_true[t.index] = True
                if len(on) > 1:
                    a, b = on[0], on[1]
                    raise OverlapError(
                        f"transitions {a.name!r} (line {a.line}) and {b.name!r} (line {b.line}) "
                        f"are both enabled when {_bits_text(spec, bits)}"
                        + (f", {_vals_text(spec, vals, used)}" if used else "")
                        + ": guards from one state must be mutually exclusive",
                        source=spec.source, line=b.line, where=f"state {s.name!r}")
                if not on:
                    staying += 1
                    stays.setdefault(bits, []).append(tuple(vals[i] for i in used))
        stay_counts[s.name] = (staying, total)
        stay_put[s.name] = _describe_stays(spec, stays, used, regions, run)

    for t in spec.transitions:
        if not ever_true[t.index]:
            raise GuardError(f"guard {t.guard_text!r} can never be true", source=spec.source,
                             line=t.line, where=f"transition {t.name!r}")

    # A step follows enabled transitions until none is enabled or it enters the initial
    # state. Prove by enumeration that it never revisits a state, so it ends.
    init = spec.initial.name
    all_timers = sorted({a.index for t in spec.transitions for a in ex.atoms(t.guard)})
    resets = {s.name: [tm.index for tm in spec.timers if s.name in tm.reset_on_enter]
              for s in spec.states}
    max_chain = 0
    pres = spec.presence
    absent = spec.absent_bits
    for s in spec.states:
        for bits in range(n_bits):
            for vals in timer_valuations(spec, all_timers, regions, run[bits]):
                chain = _chain(spec, s.name, bits, vals, out, guards, resets)
                if chain is None:
                    raise LivelockError(
                        f"a step can loop forever starting here when {_bits_text(spec, bits)}, "
                        f"{_vals_text(spec, vals, all_timers)}: transitions within one step "
                        f"must not revisit a state (entering {init!r} ends a step)",
                        source=spec.source, line=s.line, where=f"state {s.name!r}")
                max_chain = max(max_chain, len(chain))
                if pres is not None and bits == absent and s.name != init:
                    end = chain[-1].target if chain else s.name
                    if end != init:
                        raise StructureError(
                            f"when the person is lost ({_bits_text(spec, bits)}"
                            + (f", {_vals_text(spec, vals, all_timers)}" if all_timers else "")
                            + f") this state does not return to {init!r} in one step, so a lost "
                            f"person could never be released", source=spec.source, line=s.line,
                            where=f"state {s.name!r}")
    if pres is not None:
        _check_release(spec, r, run, absent)
    return Analysis(max_chain, stay_put, stay_counts, regions)


def _chain(spec: Spec, start: str, bits: int, vals: list[float], out: Mapping[str, list[Transition]],
           guards: Sequence[ex.ValuesFn], resets: Mapping[str, list[int]]) -> list[Transition] | None:
    """Transitions one step takes from ``start``; None if it would revisit a state."""
    vals = list(vals)
    state, seen = start, {start}
    taken: list[Transition] = []
    init = spec.initial.name
    while True:
        nxt = next((t for t in out[state] if guards[t.index](bits, vals)), None)
        if nxt is None:
            return taken
        taken.append(nxt)
        state = nxt.target
        if state == init:
            return taken
        if state in seen:
            return None
        seen.add(state)
        for i in resets[state]:
            vals[i] = 0.0


def _check_release(spec: Spec, r: _Reader, run: Sequence[int], absent: int) -> None:
    """Releasing a lost person (and later starting afresh) must not change behaviour."""
    live = live_timers(spec, include_invariants=False)[spec.initial.name]
    for i in sorted(live):
        if (run[absent] >> i) & 1:
            tm = spec.timers[i]
            raise r.fail(StructureError, f"timer runs while the person is absent and is read in "
                         f"the initial state {spec.initial.name!r}: releasing lost persons would "
                         f"change behaviour (make it run only while the presence input holds)",
                         tm.line, f"timer {tm.name!r}")
