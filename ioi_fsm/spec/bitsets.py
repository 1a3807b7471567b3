"""Sets of input valuations as Python integers, for load-time analysis at 16 inputs.

A spec with ``n`` inputs has ``2**n`` input valuations; a set of them is an integer
whose bit ``b`` is set when valuation ``b`` is in the set. A guard with its timer
comparisons decided (the timers' region values fixed) is then a handful of integer
``&``, ``|`` and ``^`` over 65,536-bit integers, instead of 65,536 calls of its
closure: this is what keeps loading a 16-input spec well under a second
(docs/reliability.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

from .. import expr as ex

__all__ = ["input_sets", "lowest", "GuardSets", "primes"]


@lru_cache(maxsize=32)
def input_sets(n: int) -> tuple[int, ...]:
    """``X[i]``: the set of valuations of ``n`` inputs in which input ``i`` is 1."""
    size = 1 << n
    out = []
    for i in range(n):
        w = 1 << i
        p, width = ((1 << w) - 1) << w, 2 * w  # one period: w zeros, then w ones
        while width < size:
            p |= p << width
            width *= 2
        out.append(p)
    return tuple(out)


def lowest(s: int) -> int:
    """The smallest valuation in a non-empty set."""
    return (s & -s).bit_length() - 1


class GuardSets:
    """Per guard and per truth of its timer comparisons, the set of valuations where it holds.

    The sets are cached by the comparisons' truth values, so that the many timer
    valuations that decide a guard's comparisons alike cost one evaluation.
    """

    def __init__(self, exprs: Sequence[ex.Expr], n_inputs: int) -> None:
        self.all = (1 << (1 << n_inputs)) - 1
        self.x = input_sets(n_inputs)
        self.exprs = tuple(exprs)
        self._atoms = [tuple(sorted(ex.atoms(e), key=lambda a: (a.index, a.op, a.value)))
                       for e in self.exprs]
        self._cache: dict[tuple[int, tuple[bool, ...]], int] = {}

    def of(self, k: int, vals: Sequence[float]) -> int:
        """The valuations in which expression ``k`` holds, with the timers at ``vals``."""
        atoms = self._atoms[k]
        truth = tuple(ex.compare(a.op, vals[a.index], a.value) for a in atoms)
        key = (k, truth)
        s = self._cache.get(key)
        if s is None:
            s = self._cache[key] = self._eval(self.exprs[k], dict(zip(atoms, truth)))
        return s

    def _eval(self, e: ex.Expr, truth: dict[ex.Cmp, bool]) -> int:
        if isinstance(e, ex.Const):
            return self.all if e.value else 0
        if isinstance(e, ex.Var):
            return self.x[e.index]
        if isinstance(e, ex.Cmp):
            return self.all if truth[e] else 0
        if isinstance(e, ex.And):
            s = self.all
            for i in e.items:
                s &= self._eval(i, truth)
            return s
        if isinstance(e, ex.Or):
            s = 0
            for i in e.items:
                s |= self._eval(i, truth)
            return s
        assert isinstance(e, ex.Not)
        return self.all ^ self._eval(e.item, truth)


def primes(f: int, n: int) -> list[tuple[int, int]]:
    """Every prime implicant of the set ``f`` of valuations of ``n`` inputs.

    A cube is ``(dont_care_mask, value)`` with the don't-care bits of ``value`` zero. The
    recursion splits on one input at a time (Shannon): with ``g = f0 & f1``, the primes of
    ``f`` are those of ``g`` and, for each prime ``p`` of ``f0`` (``f1``) that is not one of
    ``g``, ``not x and p`` (``x and p``). Cofactors are cached, and an input that ``f`` does
    not depend on costs one comparison, so the cost follows the function's structure, not
    ``2**n``. The result is the same set a Quine-McCluskey pass finds
    (``tests/test_spec_validation.py`` checks it against one).
    """
    size = 1 << n
    full_set = (1 << size) - 1
    x = input_sets(n)
    memo: dict[tuple[int, int], frozenset[tuple[int, int]]] = {}

    def rec(g: int, i: int) -> frozenset[tuple[int, int]]:
        # g does not depend on inputs below i; cubes are (care mask, value) over inputs >= i
        if g == 0:
            return frozenset()
        if g == full_set:
            return frozenset({(0, 0)})
        key = (g, i)
        hit = memo.get(key)
        if hit is not None:
            return hit
        w = 1 << i
        f0 = g & (full_set ^ x[i])
        f0 |= f0 << w
        f1 = g & x[i]
        f1 |= f1 >> w
        if f0 == f1:
            out = rec(f0, i + 1)
        else:
            both = rec(f0 & f1, i + 1)
            bit = 1 << i
            out = both | {(c | bit, v) for c, v in rec(f0, i + 1) - both} \
                | {(c | bit, v | bit) for c, v in rec(f1, i + 1) - both}
        memo[key] = out
        return out

    every = (1 << n) - 1
    cubes = [(every ^ c, v) for c, v in rec(f, 0)]
    return sorted(cubes, key=lambda c: (-bin(c[0]).count("1"), c[1]))
