"""Calibrating the filtered detector's decision on labelled traces (``ioi fit``).

The cue models say how the detections relate to each cue's true state; what the machine
should be given is a decision on top of the beliefs: the hysteresis thresholds ``on`` and
``off`` and, per cue, the hold times (``decisions.bayes_filter``). They trade recall for
precision and latency, so they are chosen for the event-level objective on labelled traces,
by the tuner's coordinate descent (``learning.tune.search``) over :func:`filter_space`, with
the cue models fixed. Runs are cached per candidate, as the tuner's are.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

from ..errors import FrameError, in_source
from ..evaluation.matching import match
from ..frontend.config import PerceptionConfig
from .tune import Counts, Dimension

__all__ = ["filter_space", "FilterEvaluator", "calibrate_filter", "calibrate_joint", "JOINT_GRID"]

THRESHOLDS = (Dimension("on", (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)),
              Dimension("off", (0.1, 0.2, 0.3, 0.4, 0.5)))
HOLD_ON = (0.0, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.5)
HOLD_OFF = (0.0, 0.2, 0.5, 1.0, 2.0)


def filter_space(cues: Sequence[str]) -> tuple[Dimension, ...]:
    """The decision's search space for the cues ``cues`` (the spec's decided inputs, the
    presence cue first): the thresholds, and each cue's hold times (``<cue>_hold_on`` and
    ``<cue>_hold_off``; the presence cue's hold off only: it is on at once when seen)."""
    dims = list(THRESHOLDS)
    for k, cue in enumerate(cues):
        if k:
            dims.append(Dimension(f"{cue}_hold_on", HOLD_ON))
        dims.append(Dimension(f"{cue}_hold_off", HOLD_OFF))
    return tuple(dims)


class FilterEvaluator:
    """Runs of the filtered detector (``program``, ``config``, the cue models of ``params``)
    over ``traces`` (``tune.Trace``), one per decision, cached: ``counts(decision)`` gives the
    per-trace Counts of the decision (name -> value, over ``params``' own)."""

    def __init__(self, traces: Sequence[Any], program: Any, params: Any, *,
                 config: PerceptionConfig | None = None, tolerance: float = 1.0) -> None:
        from ..frontend.cues import cue_layout
        self.traces = list(traces)
        self.program = program
        self.params = params
        self.config = config or PerceptionConfig()
        self.tolerance = tolerance
        self.cues = cue_layout(program.spec, program.input_names, self.config).decided
        self.names = {d.name for d in filter_space(self.cues)}
        self._cache: dict[tuple[tuple[str, Any], ...], list[Counts]] = {}
        self.runs = 0
        self.person_frames = 0
        self.seconds = 0.0

    def knows(self, name: str) -> bool:
        return name in self.names

    def base_value(self, name: str) -> Any:
        if name in ("on", "off"):
            return getattr(self.params, name)
        cue, _, which = name.rpartition("_hold_")
        return self.params.hold.get(cue, (0.0, 0.0))[0 if which == "on" else 1]

    def valid(self, decision: Mapping[str, Any]) -> bool:
        on = decision.get("on", self.params.on)
        off = decision.get("off", self.params.off)
        return bool(0 < off < on < 1)

    def params_for(self, decision: Mapping[str, Any]) -> Any:
        """The FilterParams of a decision (holds of zero are left out)."""
        hold = {}
        for cue in self.cues:
            on = float(decision.get(f"{cue}_hold_on", self.base_value(f"{cue}_hold_on")))
            off = float(decision.get(f"{cue}_hold_off", self.base_value(f"{cue}_hold_off")))
            if on or off:
                hold[cue] = (on, off)
        return replace(self.params, on=float(decision.get("on", self.params.on)),
                       off=float(decision.get("off", self.params.off)), hold=hold)

    def counts(self, decision: Mapping[str, Any]) -> list[Counts]:
        key = tuple(sorted(decision.items()))
        got = self._cache.get(key)
        if got is not None:
            return got
        from ..detectors.detector import filtered_detector
        from ..runner import Runner
        params = self.params_for(decision)
        started = time.process_time()
        runner = Runner()
        out = []
        for tr in self.traces:
            try:
                result = runner.run(tr, [filtered_detector(self.program, params=params, config=self.config)])
            except FrameError as exc:
                raise in_source(exc, tr.name) from None
            self.person_frames += result.person_frames
            m = match(result.detections[0], tr.truths, tolerance=self.tolerance)
            out.append(Counts.of(m, tr.duration))
        self.seconds += time.process_time() - started
        self.runs += 1
        self._cache[key] = out
        return out


def calibrate_filter(params: Any, traces: Sequence[Any], program: Any, *,
                     config: PerceptionConfig | None = None, objective: str = "f1",
                     progress: Callable[[str], None] | None = None) -> Any:
    """``params`` with the decision (thresholds, holds) that scores best on ``traces`` for the
    ``objective`` (``tune.Objective``), from ``params``' own."""
    from .tune import Objective, search, total
    goal = Objective.parse(objective)
    ev = FilterEvaluator(traces, program, params, config=config)
    start = {name: ev.base_value(name) for name in sorted(ev.names)}
    start_score = goal(total(ev.counts(start), range(len(traces))))
    best, score = search(ev, [list(range(len(traces)))], goal, space=filter_space(ev.cues), start=start,
                         rounds=2, progress=progress)
    out = ev.params_for(best)
    out.notes["decision"] = (f"calibrated on these traces ({goal.label}: {_said(goal, score)}; "
                             f"{_said(goal, start_score)} with the built-in decision)")
    return out


def _said(goal: Any, score: float) -> str:
    """An objective's value as a reader takes it (recall@N scores a setting over its budget by
    minus its false alarms per hour)."""
    if goal.kind == "recall" and score < 0:
        return f"over the budget, {-score:.1f} false alarms per hour"
    return f"{score:.4f}"


JOINT_GRID = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.97, 0.98)


def calibrate_joint(params: Any, traces: Sequence[Any], program: Any, *,
                    config: PerceptionConfig | None = None) -> Any:
    """``params`` with the joint detector's threshold (from JOINT_GRID) of the best F-measure on
    labelled traces."""
    from ..detectors.joint import JointDetector
    from ..runner import Runner
    from .tune import Objective
    f1 = Objective.parse("f1")
    best = (JOINT_GRID[0], -1.0)
    for on in JOINT_GRID:
        p = replace(params, joint_on=on, joint_off=min(0.3, round(on - 0.2, 4)))
        c = Counts()
        for tr in traces:
            res = Runner().run(tr, [JointDetector(program, params=p, config=config)])
            c = c + Counts.of(match(res.detections[0], tr.truths), tr.duration)
        score = f1(c)
        if score > best[1]:
            best = (on, score)
    params.notes["joint_threshold_f1_on_these_traces"] = round(best[1], 4)
    return replace(params, joint_on=best[0], joint_off=min(0.3, round(best[0] - 0.2, 4)))
