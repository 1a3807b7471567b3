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

import itertools
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence

from .. import expr as ex
from ..errors import GuardError, LivelockError, OverlapError, StructureError, excerpt
from .bitsets import GuardSets, lowest
from .model import Analysis, Spec, Transition
from .regions import live_timers, region_values, runs_mask, timer_constants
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
    """Every proof by enumeration, over sets of input valuations (:mod:`.bitsets`).

    Each timer valuation (one region value per timer, :mod:`.regions`) decides every
    comparison, so the guards become sets of input valuations; a timer that does not run
    for a valuation can only be 0 there. A failure is reported at the first input
    valuation (then timer valuation) where it occurs, recomputed with the guards' closures.
    """
    consts = timer_constants(spec)
    regions = {t.name: region_values(consts[t.name]) for t in spec.timers}
    _check_size(spec, regions)
    run = runs_mask(spec)
    n = len(spec.inputs)
    sets = GuardSets([t.guard for t in spec.transitions] + [t.runs_while for t in spec.timers], n)
    n_tr = len(spec.transitions)
    runs = [sets.of(n_tr + i, ()) for i in range(len(spec.timers))]
    guards = [ex.compile_values(t.guard) for t in spec.transitions]
    out: dict[str, list[Transition]] = {s.name: [] for s in spec.states}
    for t in spec.transitions:
        out[t.source].append(t)
    ever_true = [False] * n_tr
    stay_put: dict[str, list[str]] = {}
    stay_counts: dict[str, tuple[int, int]] = {}

    for s in spec.states:
        trs = out[s.name]
        used = sorted({a.index for t in trs for a in ex.atoms(t.guard)})
        records: list[tuple[tuple[float, ...], int, int]] = []  # (used timers' values, valid, stay)
        total = staying = 0
        first: tuple[int, list[float]] | None = None
        for vals, valid in _timer_points(spec, used, regions, runs, sets.all):
            enabled = overlap = 0
            for t in trs:
                g = sets.of(t.index, vals) & valid
                if g:
                    ever_true[t.index] = True
                overlap |= enabled & g
                enabled |= g
            if overlap and (first is None or lowest(overlap) < first[0]):
                first = (lowest(overlap), vals)
            stay = valid & ~enabled
            total += valid.bit_count()
            staying += stay.bit_count()
            records.append((tuple(vals[i] for i in used), valid, stay))
        if first is not None:
            bits, vals = first
            a, b = [t for t in trs if guards[t.index](bits, vals)][:2]
            raise OverlapError(
                f"transitions {a.name!r} (line {a.line}) and {b.name!r} (line {b.line}) "
                f"are both enabled when {_bits_text(spec, bits)}"
                + (f", {_vals_text(spec, vals, used)}" if used else "")
                + ": guards from one state must be mutually exclusive",
                source=spec.source, line=b.line, where=f"state {s.name!r}")
        stay_counts[s.name] = (staying, total)
        stay_put[s.name] = _describe_stays(spec, records, used, regions, run)

    for t in spec.transitions:
        if not ever_true[t.index]:
            raise GuardError(f"guard {excerpt(t.guard_text)} can never be true", source=spec.source,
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
        first = None
        for vals, valid in _timer_points(spec, all_timers, regions, runs, sets.all):
            loops, ends = _chains(s.name, init, valid, vals, out, sets, resets)
            bad = loops
            for depth, end, where in ends:
                max_chain = max(max_chain, depth)
                if pres is not None and s.name != init and end != init:
                    bad |= where & (1 << absent)
            if bad and (first is None or lowest(bad) < first[0]):
                first = (lowest(bad), vals)
        if first is None:
            continue
        bits, vals = first
        chain = _chain(spec, s.name, bits, vals, out, guards, resets)
        if chain is None:
            raise LivelockError(
                f"a step can loop forever starting here when {_bits_text(spec, bits)}, "
                f"{_vals_text(spec, vals, all_timers)}: transitions within one step "
                f"must not revisit a state (entering {init!r} ends a step)",
                source=spec.source, line=s.line, where=f"state {s.name!r}")
        raise StructureError(
            f"when the person is lost ({_bits_text(spec, bits)}"
            + (f", {_vals_text(spec, vals, all_timers)}" if all_timers else "")
            + f") this state does not return to {init!r} in one step, so a lost "
            f"person could never be released", source=spec.source, line=s.line,
            where=f"state {s.name!r}")
    if pres is not None:
        _check_release(spec, r, run, absent)
    return Analysis(max_chain, stay_put, stay_counts, regions)


# The proofs enumerate every valuation of the timers' regions (per state, of the timers its
# guards read; for the step chains, of every timer a guard reads), each over all input
# valuations at once. Their work, in units of one valuation over 1,024 input valuations, is
# bounded so that loading ends in about a second or is refused with a message (issue 12).
MAX_ANALYSIS_WORK = 400_000


def _check_size(spec: Spec, regions: Mapping[str, tuple[float, ...]]) -> None:
    def points(timers: Iterable[int]) -> int:
        return math.prod(len(regions[spec.timers[i].name]) for i in timers)
    per_state = sum(points({a.index for t in spec.transitions_from(s.name) for a in ex.atoms(t.guard)})
                    for s in spec.states)
    every = sorted({a.index for t in spec.transitions for a in ex.atoms(t.guard)})
    chains = len(spec.states) * points(every)
    width = max(1, (1 << len(spec.inputs)) >> 10)
    work = (per_state + chains) * width
    if work > MAX_ANALYSIS_WORK:
        sizes = ", ".join(f"{spec.timers[i].name}: {len(regions[spec.timers[i].name])}" for i in every)
        raise StructureError(
            f"the load-time proofs would enumerate {points(every):,} valuations of the timers' regions "
            f"(regions per timer: {sizes}) over {1 << len(spec.inputs):,} input valuations, past "
            f"the limit ({work:,} units of work, at most {MAX_ANALYSIS_WORK:,}: "
            "ioi_fsm.spec.analysis.MAX_ANALYSIS_WORK); fewer distinct constants per timer, fewer "
            "timers or fewer inputs lower it", source=spec.source, line=1)


def _timer_points(spec: Spec, timers: Sequence[int], regions: Mapping[str, tuple[float, ...]],
                  runs: Sequence[int], every: int) -> Iterator[tuple[list[float], int]]:
    """Each valuation of ``timers`` (one region value each, the others 0), in product
    order, with the input valuations it is possible in (a timer above 0 must run)."""
    base = [0.0] * len(spec.timers)
    for combo in itertools.product(*(regions[spec.timers[i].name] for i in timers)):
        valid = every
        vals = list(base)
        for i, v in zip(timers, combo):
            if v != 0.0:
                valid &= runs[i]
                vals[i] = v
        if valid:
            yield vals, valid


def _chains(start: str, init: str, valid: int, vals: list[float], out: Mapping[str, list[Transition]],
            sets: GuardSets, resets: Mapping[str, list[int]]
            ) -> tuple[int, list[tuple[int, str, int]]]:
    """The steps from ``start`` for every input valuation in ``valid`` at once: the
    valuations whose step would revisit a state, and (length, end state, valuations) of
    the others."""
    loops = 0
    ends: list[tuple[int, str, int]] = []
    todo = [(start, vals, valid, frozenset({start}), 0)]
    while todo:
        state, v, here, seen, depth = todo.pop()
        for t in out[state]:
            took = here & sets.of(t.index, v)
            if not took:
                continue
            here &= ~took
            if t.target == init:
                ends.append((depth + 1, init, took))
            elif t.target in seen:
                loops |= took
            else:
                v2 = list(v)
                for i in resets[t.target]:
                    v2[i] = 0.0
                todo.append((t.target, v2, took, seen | {t.target}, depth + 1))
        if here:
            ends.append((depth, state, here))
    return loops, ends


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
