"""Readable descriptions of when a state stays put (``Analysis.stay_put``).

Load-time analysis collects, per state, the input valuations and timer regions in
which no transition is enabled; these functions merge them into input cubes (their
prime implicants, :func:`.bitsets.primes`) and timer ranges such as ``s=0 f=1 h=1 and t2 < 2``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from .bitsets import lowest, primes
from .model import Spec


def _describe_stays(spec: Spec, records: Sequence[tuple[tuple[float, ...], int, int]],
                    used: Sequence[int], regions: Mapping[str, tuple[float, ...]],
                    run: Sequence[int]) -> list[str]:
    """Readable lines: input cubes, with the timer regions in which the state stays.

    ``records`` holds, per valuation of the ``used`` timers, the sets of input valuations
    in which it is possible and in which the state stays (:mod:`.bitsets`). Input
    valuations that stay in the same timer regions are grouped (by refining a partition
    with each record), and each group is written as its prime implicants.
    """
    n = len(spec.inputs)
    blocks = [0]
    for _, _, stay in records:
        blocks[0] |= stay
    if not blocks[0]:
        return []
    for _, valid, stay in records:
        blocks = [part for b in blocks for part in (b & stay, b & valid & ~stay, b & ~valid) if part]
    patterns: dict[object, int] = {}
    for block in sorted(blocks, key=lowest):
        bits = lowest(block)
        got = [combo for combo, _, stay in records if (stay >> bits) & 1]
        possible = [regions[spec.timers[i].name] if (run[bits] >> i) & 1 else (0.0,) for i in used]
        if len(got) == math.prod(len(p) for p in possible):
            key: object = "always"
        else:
            key = (tuple(sorted(got)), tuple(possible))
        patterns[key] = patterns.get(key, 0) | block
    lines = []
    for key, bitset in patterns.items():
        for cube in primes(bitset, n):
            conds = " ".join(f"{i.name}={(cube[1] >> i.index) & 1}" for i in spec.inputs
                             if not (cube[0] >> i.index) & 1) or "any inputs"
            if key == "always":
                lines.append(conds)
            else:
                assert isinstance(key, tuple)
                lines.append(f"{conds} and {_timer_text(spec, key[0], key[1], used)}")
    return lines


def _timer_text(spec: Spec, tuples: tuple[tuple[float, ...], ...],
                possible: tuple[tuple[float, ...], ...], used: Sequence[int]) -> str:
    per = [sorted({t[k] for t in tuples}) for k in range(len(used))]
    keep = [k for k in range(len(used)) if len(per[k]) != len(possible[k])]
    if len(tuples) == math.prod(len(p) for p in per):
        parts = [_ranges(spec.timers[used[k]].name, per[k], possible[k]) for k in keep]
        return " and ".join(parts) if parts else "any timers"
    return " or ".join("(" + ", ".join(f"{spec.timers[used[k]].name}~{t[k]:g}" for k in keep)
                       + ")" for t in sorted(set(tuple(t[k] for k in range(len(used)))
                                                     for t in tuples)))


def _ranges(name: str, chosen: Sequence[float], reps: Sequence[float]) -> str:
    """Text for a union of regions; reps alternate point, open interval, ..., point, beyond."""
    pts = reps[0::2]  # 0, c1, c2, ..., last (reps[-1] is the region beyond the last point)
    idx = sorted(reps.index(v) for v in chosen)
    runs: list[list[int]] = []
    for i in idx:
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    parts = []
    last = len(reps) - 1
    for run_ in runs:
        lo, hi = run_[0], run_[-1]
        # lower bound: none from 0; "c <=" from a point; "c <" from an open interval
        low = "" if lo == 0 else f"{pts[lo // 2]:g} {'<=' if lo % 2 == 0 else '<'} "
        # upper bound: none to infinity; "<= c" to a point; "< next c" to an open interval
        high = "" if hi == last else (f" <= {pts[hi // 2]:g}" if hi % 2 == 0
                                      else f" < {pts[hi // 2 + 1]:g}")
        if lo == hi and lo % 2 == 0 and lo != last:
            parts.append(f"{name} == {pts[lo // 2]:g}")
        elif low and not high:
            parts.append(f"{name} {'>=' if lo % 2 == 0 else '>'} {pts[lo // 2]:g}")
        else:
            parts.append(f"{low}{name}{high}" if low or high else f"any {name}")
    return parts[0] if len(parts) == 1 else "(" + " or ".join(parts) + ")"
