"""Online Bayes filtering of noisy detections: the per-cue HMM filter and its decision layer.

For each person and each cue (s, f, h), a two-state hidden Markov model
of the true cue x (0 or 1) behind the noisy detection z. The true cue switches as a
continuous-time Markov chain with expected dwell times ``dwell_on`` and ``dwell_off``
(rates a = 1/dwell_off for 0 -> 1 and b = 1/dwell_on for 1 -> 0), so frames may come at
any times; the detector reports z = 1 with probability ``hit`` when x = 1 and
``false_alarm`` when x = 0. The filter is causal (it never looks at later frames):

    predict:  p- = pi + (p - pi) exp(-(a + b) dt)         pi = a / (a + b)   (eq. P1)
    update:   c  = L1 p- + L0 (1 - p-)                    L_x = P(z | x)      (eq. P2)
              p  = L1 p- / c,   log_evidence += log c                          (eq. P3)

where p = P(x = 1 | z_1..t), and dt is the elapsed time rounded to whole nanoseconds
(``elapsed``: frames at a steady rate share one exp() and reach one fixed point; see
``CueFilter.advance``). A frame without an observation of the cue is a predict-only step.
A decision layer turns beliefs back into the inputs of the unchanged machine with
hysteresis: on when p >= ``on``, off when p <= ``off``, and then, per cue, a hold: the
decision switches on once the belief's verdict has been on for ``hold[cue][0]`` seconds and
off once it has been off for ``hold[cue][1]`` (zero: at once). The filter makes such times
robust: a missed detection lowers the belief without resetting what it has accumulated, as
it resets a debouncer on the raw detections. The machine downstream is unchanged, so the
formal guarantees of the core hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import FrameError, ParamsError
from ..frame import elapsed
from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueLayout
from ..frontend.tracks import TRACK_SLOTS, Track
from .debounce import debounce

__all__ = ["CueModel", "CueFilter", "BayesFiltered", "elapsed", "predict_belief", "update_belief",
           "FORGET_BELOW"]


@dataclass(frozen=True)
class CueModel:
    """A two-state HMM of one cue (times in seconds, probabilities per frame)."""
    dwell_on: float
    dwell_off: float
    hit: float
    false_alarm: float

    def __post_init__(self) -> None:
        if not (0 < self.dwell_on < math.inf and 0 < self.dwell_off < math.inf):
            raise ParamsError(f"dwell times must be finite and > 0, got {self.dwell_on}, {self.dwell_off}")
        if not (0 < self.hit < 1 and 0 < self.false_alarm < 1):
            raise ParamsError(f"hit and false_alarm must be in (0, 1), got {self.hit}, {self.false_alarm}")

    @property
    def prior(self) -> float:
        """The stationary P(x = 1): dwell_on / (dwell_on + dwell_off)."""
        return self.dwell_on / (self.dwell_on + self.dwell_off)

    @property
    def rate(self) -> float:
        """a + b, the speed at which the chain forgets its state."""
        return 1.0 / self.dwell_on + 1.0 / self.dwell_off


def predict_belief(p: float, dt: float, m: CueModel) -> float:
    """eq. P1: the belief after ``dt`` seconds with no observation."""
    pi = m.prior
    return pi + (p - pi) * math.exp(-m.rate * dt)


def update_belief(p: float, z: bool, m: CueModel) -> tuple[float, float]:
    """eqs. P2-P3: (posterior, evidence c) after observing z."""
    l1 = m.hit if z else 1.0 - m.hit                    # P(z | x = 1)
    l0 = m.false_alarm if z else 1.0 - m.false_alarm    # P(z | x = 0)
    c = l1 * p + l0 * (1.0 - p)                         # P(z | z_1..t-1)
    return l1 * p / c, c


class CueFilter:
    """One cue of one person: predict over the elapsed time, update with the detection."""

    __slots__ = ("m", "p", "t", "log_evidence", "out", "on", "off", "_decay", "_dt", "_pi",
                 "_fixed", "_fz", "_flog")

    def __init__(self, m: CueModel, *, on: float = 0.7, off: float = 0.3, p: float | None = None) -> None:
        self.m = m
        self.p = m.prior if p is None else p
        self.t: float | None = None  # the time of the last step() (advance() leaves it alone)
        self.log_evidence = 0.0
        self.on, self.off = on, off
        self.out = self.p >= on
        self._dt, self._decay, self._pi = -1.0, 1.0, m.prior
        self._fixed = False          # the last step left p exactly unchanged ...
        self._fz: bool | None = None  # ... with this observation ...
        self._flog = 0.0             # ... and this log evidence

    def step(self, t: float, z: bool | None) -> bool:
        """Advance to ``t`` (predict), then observe ``z`` (None: no observation); the decision."""
        last = self.t
        if last is not None and t < last:
            raise FrameError(f"time goes backwards: t = {t} after {last}", t=t)
        self.t = t
        return self.advance(None if last is None else elapsed(t - last), z)

    def advance(self, dt: float | None, z: bool | None) -> bool:
        """One step ``dt`` seconds after the last (rounded by :func:`elapsed`; None: the first
        step, no prediction), observing ``z``; the decision. For callers that keep the time
        themselves, as the detectors do: one ``elapsed`` per frame for all the filters.

        A step is a fixed function of (p, dt, z); when the last one mapped p exactly onto
        itself, the same dt and z map it onto itself again, so only the evidence is added."""
        if self._fixed and z is self._fz and dt == self._dt:
            self.log_evidence += self._flog
            return self.out
        p0 = p = self.p
        if dt is not None:
            if dt != self._dt:  # exp() once per distinct frame period
                self._dt, self._decay = dt, math.exp(-self.m.rate * dt)
            pi = self._pi
            p = pi + (p - pi) * self._decay                                # eq. P1
        log_c = 0.0
        if z is not None:
            m = self.m
            if z:
                l1, l0 = m.hit, m.false_alarm                              # eq. P2
            else:
                l1, l0 = 1.0 - m.hit, 1.0 - m.false_alarm
            c = l1 * p + l0 * (1.0 - p)
            p = l1 * p / c                                                 # eq. P3
            log_c = math.log(c)
            self.log_evidence += log_c
        self.p = p
        self._fixed, self._fz, self._flog = (p == p0 and dt is not None), z, log_c
        self.out = p > self.off if self.out else p >= self.on  # the decision's hysteresis
        return self.out


# A track out of view whose P(tracked) has fallen below this, with its decision off, is
# forgotten (it is then surely gone; its eq. (1) candidacy at the last position ends).
FORGET_BELOW = 0.05


class BayesFiltered:
    """The Bayes-filter strategy: one :class:`CueFilter` per decided cue, with the model
    ``params.cues[name]`` and the decision hysteresis ``params.on`` / ``params.off``. A cue
    with no observation (a face while out of view) is a predict-only step."""

    needs_dt = True
    counts = True  # a skipped (settled) step still adds its evidence, later (Track.flush)

    def __init__(self, params: Any) -> None:
        if not hasattr(params, "cues") or not hasattr(params, "on"):
            raise ParamsError(f"a FilterParams is expected (FilterParams.load(path) reads a file), "
                              f"got {type(params).__name__}", field="params")
        self.params = params  # a detectors.params.FilterParams

    def bind(self, layout: CueLayout, config: PerceptionConfig) -> Callable[[str], _FilteredTrack]:
        params = self.params
        missing = [n for n in layout.decided if n not in params.cues]
        if missing:
            raise ParamsError(f"the filter parameters ({params.source}) have no cue model for {missing} "
                              f"(the spec's cues are {list(layout.decided)}): fit them with 'ioi fit "
                              f"--spec SPEC' or add them to the parameters file", field="cues",
                              source=getattr(params, "path", None))
        models = tuple((layout.bits[n], params.cues[n]) for n in layout.decided)
        hold = getattr(params, "hold", {}) or {}
        unknown = sorted(n for n in hold if n not in layout.decided)
        if unknown:
            raise ParamsError(f"holds a cue the spec does not decide: no cue named {unknown[0]!r} (the "
                              f"spec's cues are {list(layout.decided)})", field="hold",
                              source=getattr(params, "path", None) or params.source)
        holds = tuple((layout.bits[n], float(hold[n][0]), float(hold[n][1]))
                      for n in layout.decided if n in hold and any(hold[n]))
        on, off, unobserved, presence = params.on, params.off, layout.unobserved_absent, layout.presence_bit
        return lambda _pid: _FilteredTrack(models, on, off, unobserved, presence, holds)


class _FilteredTrack(Track):
    """The filters of one track (presence first), and what its last step gave: the observation
    (``key``), the elapsed time, the beliefs' verdicts (``verdict``), the decided bits, and
    whether every filter sits at a fixed point (``steady``: the same observation after the
    same dt changes nothing); with holds, the held bits (``held``) and, for each cue whose
    verdict differs from them, since when (``since``)."""

    __slots__ = TRACK_SLOTS + ("filters", "unobserved", "presence", "steady", "key", "dt", "bits", "settled",
                               "holds", "verdict", "held", "pending", "since", "mask")

    def __init__(self, models: tuple[tuple[int, CueModel], ...], on: float, off: float, unobserved: int,
                 presence: int, holds: tuple[tuple[int, float, float], ...] = ()) -> None:
        super().__init__()
        self.filters = tuple((bit, CueFilter(m, on=on, off=off)) for bit, m in models)
        self.unobserved, self.presence = unobserved, presence
        self.steady, self.key, self.bits, self.verdict = False, -1, 0, 0
        self.dt: float | None = None
        self.settled = False  # steady, nothing held pending: the front end may skip the same step (exact)
        self.holds = holds
        self.mask = sum(bit for bit, _on, _off in holds)   # the cues with a hold
        self.held = self.pending = 0
        self.since: list[float | None] = [None] * len(holds)

    def decide(self, dt: float | None, obs: int, t: float, seen: bool) -> int:
        if self.repeats:
            self.flush()
        if self.steady and obs == self.key and dt == self.dt:  # a fixed point: the evidence only
            for _bit, f in self.filters:
                f.log_evidence += f._flog
            if not self.pending:
                return self.bits
            out = self.verdict
        else:
            skip = 0 if seen else self.unobserved
            out = 0
            steady = True
            for bit, f in self.filters:
                if f.advance(dt, None if bit & skip else bool(obs & bit)):
                    out |= bit
                steady = steady and f._fixed
            self.steady = steady
            self.key, self.dt, self.verdict = obs, dt, out
        if self.holds:
            out = self._hold(out, t)
        self.settled = self.steady and not self.pending
        self.bits = out if out & self.presence else 0
        return self.bits

    def _hold(self, verdict: int, t: float) -> int:
        """The held bits: each cue with a hold is the verdict through ``debounce.debounce``
        (it follows the verdict once that has differed from it for the hold's on or off time)."""
        held, mask = self.held, self.mask
        if not self.pending and (verdict & mask) == held:   # nothing differs: nothing to time
            return verdict
        since = self.since
        pending = 0
        for i, (bit, on, off) in enumerate(self.holds):
            out, since[i] = debounce(bool(held & bit), since[i], bool(verdict & bit), t, on, off)
            held = held | bit if out else held & ~bit
            if since[i] is not None:
                pending |= bit
        self.held, self.pending = held, pending
        return (verdict & ~mask) | held

    def flush(self) -> None:
        """The evidence of the steps skipped at the fixed point, added one step at a time (the
        same sums as stepping)."""
        n, self.repeats = self.repeats, 0
        for _bit, f in self.filters:
            flog = f._flog
            for _ in range(n):
                f.log_evidence += flog

    def present(self, t: float) -> bool:
        h = self.filters[0][1]
        return h.out or h.p >= FORGET_BELOW or bool(self.held & self.presence)

    @property
    def beliefs(self) -> dict[int, float]:
        """P(cue) of each decided cue, by its bit."""
        return {bit: f.p for bit, f in self.filters}

