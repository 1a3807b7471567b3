"""Online Bayes filtering of noisy detections: per-cue HMMs and a joint intent HMM.

Per-cue filter. For each person and each cue (s, f, h), a two-state hidden Markov model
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
hysteresis: on when p >= ``on``, off when p <= ``off``; so the formal guarantees of the
core hold downstream of the filter.

Joint filter. One HMM per person over the interaction intent I in {idle, attending,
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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CueModel", "CueFilter", "elapsed", "predict_belief", "update_belief", "JointModel",
           "JointFilter", "FilterParams", "expm", "DEFAULT_PARAMS"]


@dataclass(frozen=True)
class CueModel:
    """A two-state HMM of one cue (times in seconds, probabilities per frame)."""
    dwell_on: float
    dwell_off: float
    hit: float
    false_alarm: float

    def __post_init__(self) -> None:
        if not (self.dwell_on > 0 and self.dwell_off > 0):
            raise ValueError(f"dwell times must be > 0, got {self.dwell_on}, {self.dwell_off}")
        if not (0 < self.hit < 1 and 0 < self.false_alarm < 1):
            raise ValueError(f"hit and false_alarm must be in (0, 1), got {self.hit}, {self.false_alarm}")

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


def elapsed(dt: float) -> float:
    """An elapsed time rounded to whole nanoseconds: the ``dt`` the filters use, so that frames
    at a steady rate (``t = k / 30``, whose float differences vary in the last bits) share one
    exp() and let a steady cue reach an exact fixed point of its belief."""
    return int(dt * 1e9 + 0.5) * 1e-9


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
            raise ValueError(f"time goes backwards: t = {t} after {last}")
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
        if self.out:
            if p <= self.off:
                self.out = False
        elif p >= self.on:
            self.out = True
        return self.out


# --------------------------------------------------------------------------- joint model

STATES = ("idle", "attending", "initiating")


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
                 "_q", "_lik", "_dt", "_p", "_fixed", "_fbits", "_flog")

    def __init__(self, model: JointModel, *, on: float = 0.7, off: float = 0.3) -> None:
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
        self._fixed, self._fbits, self._flog = False, -1, 0.0  # see CueFilter: a fixed point
        # likelihood of each (s, f, h) valuation for each intent: eq. J2's product, precomputed
        e = model.emit
        self._lik = [tuple((e["s"][i] if bits & 1 else 1 - e["s"][i])
                           * (e["f"][i] if bits & 2 else 1 - e["f"][i])
                           * (e["h"][i] if bits & 4 else 1 - e["h"][i]) for i in range(3))
                     for bits in range(8)]

    @property
    def b(self) -> list[float]:
        return [self.b0, self.b1, self.b2]

    def step(self, t: float, s: bool, f: bool, h: bool) -> tuple[float, bool]:
        """(P(initiating), detection state) after the frame at ``t`` with cues s, f, h."""
        last = self.t
        if last is not None and t < last:
            raise ValueError(f"time goes backwards: t = {t} after {last}")
        self.t = t
        self.advance(None if last is None else elapsed(t - last), s | f << 1 | h << 2)
        return self.b2, self.out

    def advance(self, dt: float | None, bits: int) -> bool:
        """One step ``dt`` seconds after the last (rounded by :func:`elapsed`; None or 0: no
        prediction) with the cues as bits (s 1, f 2, h 4); the detection state. A step that
        maps the belief exactly onto itself, as CueFilter's, is skipped when repeated: only
        the evidence is added."""
        if self._fixed and bits == self._fbits and dt == self._dt:
            self.log_evidence += self._flog
            return self.out
        o0, o1, o2 = b0, b1, b2 = self.b0, self.b1, self.b2
        if dt:
            if dt != self._dt:
                p = self._cache.get(dt)
                if p is None:
                    if len(self._cache) >= 64:  # irregular frame times: keep the cache small
                        self._cache.clear()
                    m = expm(self._q, dt)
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
        self._fixed = b0 == o0 and b1 == o1 and b2 == o2 and bool(dt)  # (self._dt is dt now)
        self._fbits, self._flog = bits, log_c
        score = b2
        if self.out:
            if score <= self.off:
                self.out = False
        elif score >= self.on:
            self.out = True
        return self.out


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class FilterParams:
    """Everything the probabilistic detectors need; saved to and loaded from a YAML file."""
    cues: dict[str, CueModel]
    joint: JointModel
    on: float = 0.7          # per-cue decision layer: on at P >= on, off at P <= off
    off: float = 0.3
    joint_on: float = 0.97   # joint detector: IoI when P(initiating) >= joint_on ...
    joint_off: float = 0.3   # ... re-armed once it falls to joint_off
    source: str = "defaults"
    notes: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"format": "ioi-filter-params", "version": 1, "source": self.source,
                "thresholds": {"on": self.on, "off": self.off, "joint_on": self.joint_on,
                               "joint_off": self.joint_off},
                "cues": {k: asdict(v) for k, v in self.cues.items()},
                "joint": {"states": list(STATES),
                          "rates_per_s": [list(r) for r in self.joint.rates],
                          "emit": {k: list(v) for k, v in self.joint.emit.items()}},
                "notes": self.notes}

    def save(self, path: str | Path) -> None:
        import yaml
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> FilterParams:
        import yaml
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
            return cls.from_dict(data)
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not a valid ioi-filter-params file: {exc}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FilterParams:
        if data.get("format") != "ioi-filter-params" or data.get("version") != 1:
            raise ValueError("format must be ioi-filter-params, version 1")
        cues = {k: CueModel(**{f: float(v[f]) for f in ("dwell_on", "dwell_off", "hit", "false_alarm")})
                for k, v in data["cues"].items()}
        if set(cues) != {"s", "f", "h"}:
            raise ValueError("cues must be s, f and h")
        j = data["joint"]
        rates = tuple(tuple(float(x) for x in row) for row in j["rates_per_s"])
        emit = {k: tuple(float(x) for x in v) for k, v in j["emit"].items()}
        if len(rates) != 3 or any(len(r) != 3 for r in rates) or set(emit) != {"s", "f", "h"}:
            raise ValueError("joint: 3x3 rates and emissions for s, f, h expected")
        th = data.get("thresholds", {})
        return cls(cues, JointModel(rates, emit), float(th.get("on", 0.7)),  # type: ignore[arg-type]
                   float(th.get("off", 0.3)), float(th.get("joint_on", 0.97)),
                   float(th.get("joint_off", 0.3)), str(data.get("source", "")),
                   dict(data.get("notes", {})))


# The per-cue models were set from the simulator's sensor model at its 'paper' noise level
# (docs/bayes.md), before any evaluation; the joint model was counted (``count_joint``, as
# ``ioi fit`` does) on a training suite that the evaluations never use: ``ioi simulate
# --seed 2`` (10 sessions, 'paper' noise), rounded to 4 decimals (a test recounts it), and
# its thresholds calibrated there too (the best F-measure of ``ioi fit``'s grid).
DEFAULT_PARAMS = FilterParams(
    cues={
        "h": CueModel(dwell_on=120.0, dwell_off=10.0, hit=0.97, false_alarm=0.01),
        "f": CueModel(dwell_on=3.0, dwell_off=8.0, hit=0.90, false_alarm=0.02),
        "s": CueModel(dwell_on=2.0, dwell_off=8.0, hit=0.85, false_alarm=0.01),
    },
    joint=JointModel(
        rates=((0.0, 0.1307, 0.0139), (2.6307, 0.0, 0.0033), (0.116, 0.116, 0.0)),
        emit={"s": (0.046, 0.1978, 0.1148), "f": (0.0001, 0.9993, 0.8455),
              "h": (0.9385, 0.9993, 0.9733)}),
    source="built in: cue models from the sensor model; joint model counted on seed 2",
)
