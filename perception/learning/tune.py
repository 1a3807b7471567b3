"""Tuning the perception settings and the spec's extension parameters on labelled traces
(``ioi tune``), by k-fold cross-validation over whole traces.

Event-level scores add up over traces (true positives, false alarms, misses and the time
they span), so one run of a candidate setting over every trace gives its score on any set
of traces: the search on each fold's training traces and the held-out fold's score come
from the same cached runs. The search is coordinate descent over a grid
(:data:`DEFAULT_SPACE`, documented in docs/perception.md): from the start setting, each
dimension in turn takes the value that scores best with the others fixed (ties keep the
current value; a cue's gap goes jointly with its on-delay, over their product grid), until a
whole round changes nothing (at most ``rounds`` rounds). Nothing
is random: the same traces give the same settings.

``score`` may combine groups of traces: ``reduce=min`` over several groups (noise levels,
say) picks the setting whose worst group is best, as the shipped defaults were chosen.

**The guard.** A search on a few traces fits their noise: its score on them only rises, so
it cannot say whether the move from the start settings will hold on new traces. The
cross-validation can: each fold's search never saw the fold it is scored on. :func:`tune`
keeps the start settings unless the held-out folds' mean gain over them exceeds
``guard`` standard errors (:func:`adopts`; :data:`GUARD_SE`, chosen on training seeds by
``bench/tune_transfer.py``, docs/perception.md).
"""

from __future__ import annotations

import itertools
import math
import random
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

from ..errors import FrameError, SettingError, in_source
from ..evaluation.matching import evidence_time, match
from ..frontend.config import WORDS, PerceptionConfig
from ..frontend.settings_file import Settings

__all__ = ["Dimension", "DEFAULT_SPACE", "WORDS",
           "Objective", "Counts", "total", "Trace", "load_traces", "Evaluator",
           "search", "tune", "TuneReport", "fold_of", "GUARD_SE", "adopts", "check_guard"]


@dataclass(frozen=True)
class Dimension:
    """One tuned value: a perception setting or a spec parameter, and the grid it takes.
    ``only``: the search ends on one of ``values`` even when the start is none of them (a
    user's ``--grid``); otherwise the start stays a candidate, as coordinate descent keeps it."""
    name: str
    values: tuple[Any, ...]
    only: bool = False


# The search space of ``ioi tune`` (docs/perception.md says why each range): the eq. (1)
# and face decision, the debounce times, and the spec's extension parameters. The paper's
# own delta_t1 and delta_t2 are not tuned (add them with --grid).
DEFAULT_SPACE: tuple[Dimension, ...] = (
    Dimension("metric", ("dot", "cosine")),
    Dimension("delta_l_deg", (8.0, 10.0, 12.0, 15.0, 20.0, 25.0)),
    Dimension("yaw_max_deg", (10.0, 15.0, 20.0, 25.0, 30.0, 35.0)),
    Dimension("pitch_max_deg", (15.0, 20.0, 25.0, 30.0, 40.0)),
    Dimension("f_on", (0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0)),
    Dimension("f_off", (0.0, 0.15, 0.3, 0.5, 0.8)),
    Dimension("s_on", (0.0, 0.1, 0.15, 0.2, 0.3, 0.5)),
    Dimension("s_off", (0.2, 0.35, 0.5, 0.8, 1.2)),
    Dimension("f_gap", (0.0, 0.1, 0.2, 0.3, 0.4)),
    Dimension("s_gap", (0.0, 0.1, 0.2, 0.3, 0.4, 0.6)),
    Dimension("f_lead_on", (None, 0.2, 0.3, 0.4, 0.5, 0.6)),
    Dimension("f_lead_slack", (0.0, 0.1, 0.2, 0.3)),
    Dimension("h_off", (0.0, 0.25, 0.5, 1.0, 1.5)),
    Dimension("delta_v", (0.0, 0.25, 0.5, 1.0)),
    Dimension("delta_away", (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)),
    Dimension("delta_close", (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)),
    Dimension("pose_tau_s", (0.0, 0.1, 0.2, 0.3, 0.5)),
    Dimension("gaze_target", ("limits", "nearest")),
    Dimension("address_hold_s", (0.0, 0.5, 1.0, 1.5, 2.0)),
)
PERCEPTION = frozenset(f.name for f in fields(PerceptionConfig))


@dataclass
class Counts:
    """What one setting did on some traces: event counts, detection latencies, time.
    ``audio_lags``: the audio path's true detections' latencies from their evidence
    (``evaluation.matching.evidence_time``), where the traces have cue truths."""
    tp: int = 0
    fp: int = 0
    fn: int = 0
    duration_s: float = 0.0
    latencies: list[float] = field(default_factory=list)
    audio_lags: list[float] = field(default_factory=list)

    @classmethod
    def of(cls, matching: Any, duration_s: float, cue_truths: Sequence[Any] = ()) -> Counts:
        """The counts of one trace's matching (``evaluation.matching.match``), with its cue
        truths (if any) for the audio path's latencies from the evidence."""
        lags = []
        if cue_truths:
            for d, t in matching.tp:
                if d.path == "audio":
                    e = evidence_time(cue_truths, t.person, t.start, t.end)
                    if e is not None:
                        lags.append(d.t - e)
        return cls(len(matching.tp), len(matching.fp), len(matching.fn), duration_s,
                   [d.t - t.start for d, t in matching.tp], lags)

    def __add__(self, other: Counts) -> Counts:
        return Counts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn,
                      self.duration_s + other.duration_s, self.latencies + other.latencies,
                      self.audio_lags + other.audio_lags)

    def metrics(self) -> dict[str, float | None]:
        p = self.tp / (self.tp + self.fp) if self.tp + self.fp else None
        r = self.tp / (self.tp + self.fn) if self.tp + self.fn else None
        f1 = 2 * self.tp / (2 * self.tp + self.fp + self.fn) if self.tp + self.fp + self.fn else None
        return {"precision": p, "recall": r, "f1": f1, "tp": self.tp, "fp": self.fp, "fn": self.fn,
                "false_alarms_per_hour": self.fp / (self.duration_s / 3600) if self.duration_s else None,
                "latency_median_s": statistics.median(self.latencies) if self.latencies else None}


def total(parts: Sequence[Counts], idx: Sequence[int]) -> Counts:
    out = Counts()
    for i in idx:
        out = out + parts[i]
    return out


@dataclass(frozen=True)
class Objective:
    """What the tuner maximizes: ``f1``; ``f<beta>`` (F-beta, e.g. ``f0.5`` favours precision);
    ``recall@N``: the recall at no more than N false alarms per hour (a setting over the
    budget scores below every setting within it)."""
    kind: str
    beta: float = 1.0
    budget: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Objective:
        t = text.strip().lower()
        try:
            if t.startswith("recall@"):
                budget = float(t[7:])
                if math.isfinite(budget) and budget >= 0:
                    return cls("recall", budget=budget)
            elif t.startswith("f"):
                beta = float(t[1:])
                if math.isfinite(beta) and beta > 0:
                    return cls("fbeta", beta=beta)
        except ValueError:
            pass
        raise SettingError(f"{text!r}: an objective is f1, f<beta> (e.g. f0.5, f2) or recall@N "
                           "(N false alarms per hour)", field="--objective")

    @property
    def label(self) -> str:
        if self.kind == "recall":
            return f"recall at <= {self.budget:g} false alarms per hour"
        return "F1" if self.beta == 1 else f"F{self.beta:g}"

    def __call__(self, c: Counts) -> float:
        if self.kind == "recall":
            hours = c.duration_s / 3600
            fa = c.fp / hours if hours else 0.0
            if fa > self.budget:
                return -fa   # infeasible: fewer false alarms first
            return c.tp / (c.tp + c.fn) if c.tp + c.fn else 0.0
        b2 = self.beta * self.beta
        den = (1 + b2) * c.tp + b2 * c.fn + c.fp
        return (1 + b2) * c.tp / den if den else 0.0


@dataclass
class Trace:
    """A labelled recording, held in memory: its frames, ground truth and length."""
    name: str
    frames: list[Any]
    truths: list[Any]
    duration: float
    skipped: list[tuple[int, str]] = field(default_factory=list)
    cue_truths: list[Any] = field(default_factory=list)

    def __iter__(self) -> Any:
        return iter(self.frames)


def load_traces(paths: Sequence[Any], *, format: str | None = None, skip_bad_lines: bool = False
                ) -> list[Trace]:
    """Every source read whole (validated, as ``ioi eval`` reads it), in the order given."""
    from ..io.sources import open_source
    out = []
    for path in paths:
        src = open_source(path, format=format, skip_bad_lines=skip_bad_lines)
        frames = list(src)
        out.append(Trace(str(path), frames, list(src.truths), src.duration, list(src.skipped),
                         list(getattr(src, "cue_truths", []))))
    return out


class Evaluator:
    """Runs of the deterministic detector, one per setting, cached: ``counts(config)`` is the
    list of per-trace Counts of the setting ``config`` (name -> value) over the base settings.

    ``engine``: "batch" (``evaluation.batch``: compiled, the same detections), "online" (the
    ``Runner`` and ``Detector``), or "auto": batch when numba is installed and the spec's cues
    are the shipped ones."""

    def __init__(self, traces: Sequence[Trace], make_spec: Callable[[dict[str, float]], Any], *,
                 base: Settings | None = None, tolerance: float = 1.0, engine: str = "auto") -> None:
        if engine not in ("auto", "batch", "online"):
            raise SettingError(f"{engine!r}: the engine is auto, batch or online", field="--engine")
        self.engine = engine
        self._packed: list[Any] | None = None
        self._tables: dict[int, Any] = {}
        self.traces = list(traces)
        self.make_spec = make_spec
        self.base = base or Settings()
        self.tolerance = tolerance
        self._programs: dict[tuple[tuple[str, float], ...], Any] = {}
        self._cache: dict[tuple[tuple[str, Any], ...], list[Counts]] = {}
        self.runs = 0
        self.person_frames = 0
        self.seconds = 0.0
        self.spec_params = {q.name for q in make_spec(dict(self.base.spec_params)).parameters}

    def settings(self, config: Mapping[str, Any]) -> Settings:
        perception = {k: str(v) for k, v in config.items() if k in PERCEPTION}
        params = {k: float(v) for k, v in config.items() if k not in PERCEPTION}
        return self.base.with_values(perception, params)

    def counts(self, config: Mapping[str, Any]) -> list[Counts]:
        key = tuple(sorted(config.items()))
        got = self._cache.get(key)
        if got is not None:
            return got
        found_all = self.detections(config)          # its CPU time counted there
        started = time.process_time()
        out = [Counts.of(match(found, tr.truths, tolerance=self.tolerance), tr.duration, tr.cue_truths)
               for tr, found in zip(self.traces, found_all)]
        self.seconds += time.process_time() - started
        self.runs += 1
        self._cache[key] = out
        return out

    def detections(self, config: Mapping[str, Any], indices: Sequence[int] | None = None) -> list[list[Any]]:
        """The detections of the setting ``config`` on each trace (those of ``indices``, default
        all), by this evaluator's engine (the batch path's are the online detector's)."""
        from ioi_fsm import Program

        from ..detectors.detector import Detector
        from ..runner import Runner
        s = self.settings(config)
        pkey = tuple(sorted(s.spec_params.items()))
        program = self._programs.get(pkey)
        if program is None:
            program = self._programs[pkey] = Program(self.make_spec(dict(s.spec_params)))
        started = time.process_time()
        runner = Runner()
        batch = self._batch(program, s.perception)
        out = []
        for k in range(len(self.traces)) if indices is None else indices:
            tr = self.traces[k]
            try:
                if batch is not None:
                    packed, detect, layout, tabs = batch
                    found = detect(packed[k], program, layout, tabs)
                    self.person_frames += packed[k].person_frames
                else:
                    result = runner.run(tr, [Detector(program, config=s.perception)])  # type: ignore[arg-type]
                    found = result.detections[0]
                    self.person_frames += result.person_frames
            except FrameError as exc:
                raise in_source(exc, tr.name) from None
            out.append(found)
        self.seconds += time.process_time() - started   # person_frames and seconds go together
        return out

    def _batch(self, program: Any, config: PerceptionConfig) -> Any:
        """(packed traces, detect, layout, tables) for the batch path, or None for online."""
        if self.engine == "online":
            return None
        from ..evaluation import batch
        from ..frontend.cues import cue_layout
        layout = cue_layout(program.spec, program.input_names, config)
        if not (batch.available() and batch.supports(layout)):
            if self.engine == "batch":
                raise SettingError("the batch engine needs numba (pip install 'ioi-fsm[tune]') and the "
                                   "shipped cues (h, f, s, e)", field="--engine")
            return None
        if self._packed is None:
            self._packed = [batch.pack(tr.frames) for tr in self.traces]
        tabs = self._tables.get(id(program))
        if tabs is None:
            tabs = self._tables[id(program)] = batch.tables(program)
        return self._packed, batch.detect, layout, tabs

    @property
    def uses_batch(self) -> bool:
        return self._packed is not None

    def knows(self, name: str) -> bool:
        """Whether ``name`` is a value this evaluator can vary (a setting or a spec parameter)."""
        return name in PERCEPTION or name in self.spec_params

    def base_value(self, name: str) -> Any:
        return _base_value(self, name)

    def valid(self, config: Mapping[str, Any]) -> bool:
        return True


def _applicable(space: Sequence[Dimension], ev: Any) -> list[Dimension]:
    return [d for d in space if ev.knows(d.name)]


def search(ev: Any, groups: Sequence[Sequence[int]], objective: Objective, *,
           space: Sequence[Dimension] = DEFAULT_SPACE, start: Mapping[str, Any] | None = None,
           rounds: int = 3, reduce: Callable[[list[float]], float] = min,
           progress: Callable[[str], None] | None = None) -> tuple[dict[str, Any], float]:
    """Coordinate descent (see the module's text) on the traces ``groups`` (lists of trace
    indices; the score is ``reduce`` over the groups' objectives). Returns (setting, score).
    ``ev``: an :class:`Evaluator`, or anything with its ``counts``, ``knows``, ``base_value``
    and ``valid`` (a candidate it calls invalid is not tried)."""
    dims = _applicable(space, ev)
    current: dict[str, Any] = dict(start or {})
    for d in dims:
        if d.name not in current:
            current[d.name] = ev.base_value(d.name)

    def score(cfg: Mapping[str, Any]) -> float:
        parts = ev.counts(cfg)
        return reduce([objective(total(parts, g)) for g in groups])

    for d in dims:   # a user's grid: its best value replaces a start outside it
        if d.only and current[d.name] not in d.values:
            tried = [({**current, d.name: v}) for v in d.values]
            tried = [c for c in tried if ev.valid(c)]
            if tried:
                current = max(tried, key=score)   # the first of equal scores
    best = score(current)
    for r in range(rounds):
        changed = False
        for coord in _coordinates(dims):
            for values in itertools.product(*(d.values for d in coord)):
                cand = {**current, **{d.name: v for d, v in zip(coord, values)}}
                if cand == current or not ev.valid(cand):
                    continue
                s = score(cand)
                if s > best + 1e-12:
                    best, current, changed = s, cand, True
            if progress is not None:
                progress(f"round {r + 1}: {', '.join(d.name for d in coord)} = "
                         f"{', '.join(str(current[d.name]) for d in coord)} ({objective.label} {best:.3f})")
        if not changed:
            break
    return current, best


def _coordinates(dims: Sequence[Dimension]) -> list[tuple[Dimension, ...]]:
    """The coordinates of the descent: each dimension alone, except that a cue's gap
    (``<cue>_gap``) is searched jointly with its on-delay (``<cue>_on``) when both are in the
    space: a gap only matters with an on-delay long enough to bridge, so neither pays off
    alone where the two together can (one coordinate over their product grid)."""
    by_name = {d.name: d for d in dims}
    out: list[tuple[Dimension, ...]] = []
    for d in dims:
        partner = by_name.get(d.name[:-len("_gap")] + "_on") if d.name.endswith("_gap") else None
        out.append((partner, d) if partner is not None else (d,))
    return out


def _base_value(ev: Evaluator, name: str) -> Any:
    if name in PERCEPTION:
        v = getattr(ev.base.perception, name)
        if v is None and name == "delta_l_deg":   # the spec's delta_l (else 15)
            spec = ev.make_spec(dict(ev.base.spec_params))
            return spec.param("delta_l") if "delta_l" in {q.name for q in spec.parameters} else 15.0
        return v
    if name in ev.base.spec_params:
        return ev.base.spec_params[name]
    return ev.make_spec(dict(ev.base.spec_params)).param(name)


def fold_of(n: int, k: int, seed: int = 0) -> list[int]:
    """The fold of each of ``n`` traces: a seeded shuffle dealt round-robin into ``k`` folds."""
    order = list(range(n))
    random.Random(seed).shuffle(order)
    folds = [0] * n
    for pos, i in enumerate(order):
        folds[i] = pos % k
    return folds


GUARD_SE = 1.0
"""The default guard of :func:`tune`: adopt the settings found only if the held-out folds'
mean gain over the start settings exceeds this many standard errors of it (0: a positive
mean gain). Chosen on training seeds by ``bench/tune_transfer.py``'s rule (0.5 until
2026-12-24, when the rule was run again with the defaults of that day)."""


def check_guard(guard: float | None) -> float | None:
    """``guard`` if it is a guard (None, or a finite number of standard errors >= 0), else a
    SettingError naming --guard."""
    if guard is not None and not (isinstance(guard, int | float) and math.isfinite(guard) and guard >= 0):
        raise SettingError(f"{guard!r}: a number of standard errors, 0 or more (or off)", field="--guard")
    return guard


def adopts(folds: Sequence[Mapping[str, Any]], guard: float | None) -> tuple[bool, str]:
    """Whether :func:`tune` returns the settings found (True) or the start settings, by the
    held-out folds (``TuneReport.folds``): the gain of a fold is its tuned objective minus its
    start objective (folds with nothing to score left out); adopted when ``guard`` is None, or
    when there are no folds to judge by, or when the mean gain exceeds ``guard`` standard
    errors of the mean (sd / sqrt(n)). Returns (adopted, the reason in words)."""
    if guard is None:
        return True, "no guard"
    if not folds:
        return True, "no cross-validation to judge by"
    gains = [f["tuned"]["objective"] - f["start"]["objective"] for f in folds
             if f["tuned"]["objective"] is not None and f["start"]["objective"] is not None]
    if not gains:
        return False, "no held-out fold had anything to score"
    mean = statistics.fmean(gains)
    se = statistics.stdev(gains) / math.sqrt(len(gains)) if len(gains) > 1 else math.inf
    if math.isinf(se) and guard > 0:
        return False, f"one scored fold (gain {mean:+.3f}) cannot give a standard error"
    bar = 0.0 if guard == 0 else guard * se
    ok = mean > bar + 1e-12
    words = (f"held-out gain over the start settings {mean:+.3f} (se {se:.3f}, {len(gains)} folds) "
             f"{'exceeds' if ok else 'does not exceed'} {guard:g} se")
    return ok, words


@dataclass
class TuneReport:
    """What :func:`tune` found: ``settings`` (returned: the found ones if ``adopted``, else the
    start ones), ``chosen`` (the values of the searched names in ``settings``), ``found`` (the
    search's on all traces, whether adopted or not), the held-out ``folds`` and the guard's
    ``reason``."""
    settings: Settings
    chosen: dict[str, Any]
    score: float
    objective: Objective
    folds: list[dict[str, Any]]
    evaluations: int
    person_frames: int
    seconds: float
    found: dict[str, Any] = field(default_factory=dict)
    adopted: bool = True
    reason: str = "no guard"

    def summary(self) -> dict[str, Any]:
        """Mean and sd over the held-out folds, tuned beside the start settings."""
        out: dict[str, Any] = {}
        for who in ("tuned", "start"):
            vals: dict[str, Any] = {}
            for key in ("objective", "f1", "precision", "recall"):
                xs = [f[who][key] for f in self.folds if f[who][key] is not None]
                vals[key] = {"mean": statistics.fmean(xs) if xs else None,
                             "sd": statistics.stdev(xs) if len(xs) > 1 else None, "n": len(xs)}
            out[who] = vals
        return out


def tune(ev: Evaluator, objective: Objective, *, folds: int = 5, seed: int = 0,
         space: Sequence[Dimension] = DEFAULT_SPACE, rounds: int = 3, guard: float | None = GUARD_SE,
         progress: Callable[[str], None] | None = None) -> TuneReport:
    """Cross-validated tuning: for each of ``folds`` folds, search on the other folds' traces
    and score the held-out one (beside the base settings on the same fold); then the search
    on every trace gives the settings returned, if the guard (:func:`adopts`: the held-out
    gain over the start settings, in standard errors; None: always) lets them; else the
    start settings are returned. ``folds`` 0: no cross-validation (and no guard)."""
    check_guard(guard)
    n = len(ev.traces)
    if folds == 1 or folds > n:
        allowed = ("2 folds" if n == 2 else f"2 to {n} folds") if n >= 2 else "at least 2 traces"
        raise SettingError(f"{folds} folds: cross-validation over {n} trace(s) needs {allowed} "
                           "(--folds 0: none)", field="--folds")
    report: list[dict[str, Any]] = []
    assign = fold_of(n, folds, seed) if folds else []
    base_cfg = {d.name: ev.base_value(d.name) for d in _applicable(space, ev)}
    for k in range(folds):
        train = [i for i in range(n) if assign[i] != k]
        test = [i for i in range(n) if assign[i] == k]
        cfg, _ = search(ev, [train], objective, space=space, rounds=rounds,
                        progress=_prefixed(progress, f"fold {k + 1}/{folds}: "))
        row: dict[str, Any] = {"fold": k + 1, "traces": [ev.traces[i].name for i in test], "chosen": cfg}
        held = {who: total(ev.counts(c), test) for who, c in (("tuned", cfg), ("start", base_cfg))}
        # a fold with no truth where neither detects anything has nothing to score (left out of
        # the means, tuned and start alike); where one of them detects something there, the
        # other, which detects nothing where there is nothing, scores a perfect 1
        scored = any(h.tp + h.fp + h.fn > 0 for h in held.values())
        for who, h in held.items():
            value = (None if not scored else 1.0 if h.tp + h.fp + h.fn == 0 else objective(h))
            row[who] = {"objective": value, **h.metrics()}
        report.append(row)
    found, best = search(ev, [list(range(n))], objective, space=space, rounds=rounds,
                         progress=_prefixed(progress, "all traces: "))
    adopted, reason = adopts(report, guard)
    cfg = found if adopted else base_cfg
    if not adopted:
        best = objective(total(ev.counts(cfg), range(n)))
    settings = ev.settings(cfg)
    kept = {k: v for k, v in settings.spec_params.items() if k in cfg or k in ev.base.spec_params}
    settings = replace(settings, spec_params=kept, source=None)
    return TuneReport(settings, cfg, best, objective, report, ev.runs, ev.person_frames, ev.seconds,
                      found=found, adopted=adopted, reason=reason)


def _prefixed(progress: Callable[[str], None] | None, prefix: str) -> Callable[[str], None] | None:
    if progress is None:
        return None
    return lambda m: progress(prefix + m)
