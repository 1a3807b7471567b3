"""The joint intent model: one HMM per person over the interaction intent.

One HMM per person over the interaction intent I in {idle, attending,
initiating}, with s, f, h conditionally independent given I, and transitions from a rate
matrix Q (per second): P(dt) = expm(Q dt). The same predict / update:

    predict:  b- = P(dt)^T b                                                   (eq. J1)
    update:   c  = sum_i L_i b-_i,  b = L * b- / c,  L_i = prod_cue P(z_cue | I = i)  (eq. J2)

The per-frame probability P(I = initiating) is the detector's score (for frame-level
AUROC), and it detects an IoI when that probability rises past ``on`` (hysteresis down to
``off``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..errors import FrameError, ParamsError
from ..frame import elapsed

__all__ = ["STATES", "expm", "JointModel", "JointFilter", "DEFAULT_BITS"]

DEFAULT_BITS = {"s": 1, "f": 2, "h": 4}  # the shipped specs' encoding of the cues

STATES = ("idle", "attending", "initiating")


# A gap between frames longer than this is taken as this long: the chain has forgotten its
# state long before (its slowest rates are of the order of 1e-3 per second), and exp(Q dt)
# of a larger dt loses its precision in the squarings.
MAX_GAP_S = 1e6


def expm(q: Sequence[Sequence[float]], dt: float) -> list[list[float]]:
    """exp(Q dt) for a small generator matrix: scaling and squaring of a Taylor series."""
    n = len(q)
    a = [[q[i][j] * dt for j in range(n)] for i in range(n)]
    norm = max(sum(abs(x) for x in row) for row in a)
    k = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    a = [[x / 2 ** k for x in row] for row in a]
    result = [[float(i == j) for j in range(n)] for i in range(n)]
    term = [row[:] for row in result]
    for order in range(1, 16):
        term = [[sum(term[i][m] * a[m][j] for m in range(n)) / order for j in range(n)] for i in range(n)]
        result = [[result[i][j] + term[i][j] for j in range(n)] for i in range(n)]
    for _ in range(k):
        result = [[sum(result[i][m] * result[m][j] for m in range(n)) for j in range(n)] for i in range(n)]
    return result


@dataclass(frozen=True)
class JointModel:
    """Rates between intents (per second) and P(cue = 1 | intent), intents in STATES order."""
    rates: tuple[tuple[float, float, float], ...]       # rates[i][j], i != j
    emit: dict[str, tuple[float, float, float]]         # cue -> P(cue = 1 | intent)

    def generator(self) -> list[list[float]]:
        q = [[float(self.rates[i][j]) if i != j else 0.0 for j in range(3)] for i in range(3)]
        for i in range(3):
            q[i][i] = -sum(q[i][j] for j in range(3) if j != i)
        return q


class JointFilter:
    """The intent of one person: belief over STATES, score P(initiating), detection hysteresis."""

    __slots__ = ("model", "b0", "b1", "b2", "t", "log_evidence", "out", "on", "off", "_cache",
                 "_q", "_lik", "_dt", "_p", "_fixed", "last_bits", "_flog", "settled")

    def __init__(self, model: JointModel, *, on: float = 0.7, off: float = 0.3,
                 bits: Mapping[str, int] | None = None) -> None:
        self.model = model
        self.b0, self.b1, self.b2 = 0.9, 0.08, 0.02
        self.t: float | None = None
        self.log_evidence = 0.0
        self.on, self.off = on, off
        self.out = False
        self._cache: dict[float, tuple[float, ...]] = {}
        self._q = model.generator()
        self._dt = -1.0
        self._p: tuple[float, ...] = ()
        self._fixed, self.last_bits, self._flog = False, -1, 0.0  # see CueFilter: a fixed point
        self.settled = False  # = _fixed, for a front end that skips repeated steps (Track.settled)
        # likelihood of each valuation of the cues (bits: the cue's bit in an observation; the
        # spec's encoding, s 1, f 2, h 4 in the shipped specs) for each intent: eq. J2's product
        e = model.emit
        where = dict(bits or DEFAULT_BITS)
        unknown = [c for c in e if c not in where]
        if unknown:
            raise ParamsError(f"the intent model has emissions for {unknown}, which this detector "
                              f"does not observe (it observes {sorted(where)})", field="joint.emit")
        size = 1 << max(where[c] for c in e).bit_length()
        lik = []
        for v in range(size):
            row = []
            for i in range(3):
                x = 1.0
                for c, pc in e.items():
                    x *= pc[i] if v & where[c] else 1 - pc[i]
                row.append(x)
            lik.append(tuple(row))
        self._lik = lik

    def repeat(self, n: int) -> None:
        """The evidence of ``n`` more steps at the fixed point, added one at a time (the same
        sums as taking the steps)."""
        flog = self._flog
        for _ in range(n):
            self.log_evidence += flog

    @property
    def b(self) -> list[float]:
        return [self.b0, self.b1, self.b2]

    def step(self, t: float, bits: int) -> tuple[float, bool]:
        """(P(initiating), detection state) after the frame at ``t`` with the cues ``bits``."""
        last = self.t
        if last is not None and t < last:
            raise FrameError(f"time goes backwards: t = {t} after {last}", t=t)
        self.t = t
        self.advance(None if last is None else elapsed(t - last), bits)
        return self.b2, self.out

    def advance(self, dt: float | None, bits: int, t: float = 0.0, seen: bool = True) -> bool:
        """One step ``dt`` seconds after the last (rounded by :func:`elapsed`; None or 0: no
        prediction) with the cues as bits; the detection state. A step that
        maps the belief exactly onto itself, as CueFilter's, is skipped when repeated: only
        the evidence is added. (``t`` and ``seen`` are not used: the signature is a track's
        decision, ``frontend.tracks.Track.decide``, so that a track can be this filter.)"""
        if self._fixed and bits == self.last_bits and dt == self._dt:
            self.log_evidence += self._flog
            return self.out
        o0, o1, o2 = b0, b1, b2 = self.b0, self.b1, self.b2
        if dt:
            if dt != self._dt:
                p = self._cache.get(dt)
                if p is None:
                    if len(self._cache) >= 64:  # irregular frame times: keep the cache small
                        self._cache.clear()
                    m = expm(self._q, min(dt, MAX_GAP_S))
                    p = self._cache[dt] = tuple(m[i][j] for i in range(3) for j in range(3))
                self._dt, self._p = dt, p
            p = self._p
            b0, b1, b2 = (b0 * p[0] + b1 * p[3] + b2 * p[6],                    # eq. J1
                          b0 * p[1] + b1 * p[4] + b2 * p[7],
                          b0 * p[2] + b1 * p[5] + b2 * p[8])
        l0, l1, l2 = self._lik[bits]
        b0, b1, b2 = l0 * b0, l1 * b1, l2 * b2                                    # eq. J2
        c = b0 + b1 + b2
        b0, b1, b2 = b0 / c, b1 / c, b2 / c
        self.b0, self.b1, self.b2 = b0, b1, b2
        log_c = math.log(c)
        self.log_evidence += log_c
        self._fixed = self.settled = b0 == o0 and b1 == o1 and b2 == o2 and bool(dt)  # (_dt is dt)
        self.last_bits, self._flog = bits, log_c
        self.out = b2 > self.off if self.out else b2 >= self.on  # the detection's hysteresis
        return self.out
