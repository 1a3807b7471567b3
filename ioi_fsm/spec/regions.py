"""The timer-region discretization: finitely many timer values that decide every guard.

A timer is only ever compared with constants, so between two consecutive constants
(and beyond the last) every guard has one truth value: one representative value per
point and per open interval covers all timer values. Load-time analysis and the model
checker (:mod:`ioi_fsm.verify`) enumerate these regions; the engine uses
:func:`runs_mask` to know which timers run for each input valuation.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping, Sequence

from .. import expr as ex
from .model import Spec

__all__ = ["timer_constants", "region_values", "runs_mask", "timer_valuations", "live_timers"]


def timer_constants(spec: Spec) -> dict[str, set[float]]:
    """Every constant each timer is compared with, in guards and invariants."""
    consts: dict[str, set[float]] = {t.name: set() for t in spec.timers}
    exprs: list[ex.Expr] = [t.guard for t in spec.transitions]
    for inv in spec.invariants:
        exprs += [e for e in (inv.requires, inv.when, inv.holding) if e is not None]
    for e in exprs:
        for a in ex.atoms(e):
            consts[a.timer].add(a.value)
    return consts


def region_values(constants: Iterable[float]) -> tuple[float, ...]:
    """One value from each region a timer's comparisons can tell apart (values are >= 0)."""
    pts = sorted({0.0, *(c for c in constants if c >= 0)})
    reps: list[float] = []
    for a, b in zip(pts, pts[1:]):
        reps += [a, (a + b) / 2]
    reps += [pts[-1], pts[-1] + 1.0]
    return tuple(reps)


def runs_mask(spec: Spec) -> list[int]:
    """For each input valuation, the bit mask of timers that run."""
    fs = [ex.compile_values(t.runs_while) for t in spec.timers]
    # the mask depends only on the inputs the timers' conditions read: compute it once per
    # valuation of those (a 16-input spec has 65,536 valuations, its conditions read few)
    read = sum(1 << i.index for i in spec.inputs
               if any(i.name in ex.inputs_of(t.runs_while) for t in spec.timers))
    cache: dict[int, int] = {}
    out = []
    for b in range(1 << len(spec.inputs)):
        key = b & read
        m = cache.get(key)
        if m is None:
            m = cache[key] = sum(1 << i for i, f in enumerate(fs) if f(b, ()))
        out.append(m)
    return out


def timer_valuations(spec: Spec, timers: Sequence[int], regions: Mapping[str, tuple[float, ...]],
                     running: int) -> Iterator[list[float]]:
    """Every consistent assignment of region values to the given timers (others 0)."""
    choices = []
    for i in timers:
        running_i = (running >> i) & 1
        choices.append(regions[spec.timers[i].name] if running_i else (0.0,))
    base = [0.0] * len(spec.timers)
    for combo in itertools.product(*choices):
        vals = list(base)
        for i, v in zip(timers, combo):
            vals[i] = v
        yield vals


def live_timers(spec: Spec, *, include_invariants: bool = True) -> dict[str, set[int]]:
    """Per state, the timers whose present value can still be read before they are reset."""
    reads: dict[str, set[int]] = {s.name: set() for s in spec.states}
    for t in spec.transitions:
        reads[t.source] |= {a.index for a in ex.atoms(t.guard)}
    if include_invariants:
        for inv in spec.invariants:
            if inv.kind in ("response", "fresh"):
                assert inv.holding is not None
                for s in reads:
                    reads[s] |= {a.index for a in ex.atoms(inv.holding)}
            elif inv.kind == "on_enter":
                assert inv.requires is not None
                for t in spec.transitions:
                    if t.target == inv.state:
                        reads[t.source] |= {a.index for a in ex.atoms(inv.requires)}
            else:
                e = inv.requires if inv.kind == "while_in" else inv.when
                assert e is not None and inv.state is not None
                reads[inv.state] |= {a.index for a in ex.atoms(e)}
                if inv.kind == "while_in":  # read after steps ending there: live in its sources
                    for t in spec.transitions:
                        if t.target == inv.state:
                            reads[t.source] |= {a.index for a in ex.atoms(e)}
    live = {s: set(v) for s, v in reads.items()}
    changed = True
    while changed:
        changed = False
        for t in spec.transitions:
            reset_here = {tm.index for tm in spec.timers if t.target in tm.reset_on_enter}
            add = (live[t.target] - reset_here) - live[t.source]
            if add:
                live[t.source] |= add
                changed = True
    return live
