"""The ``Runner``: pumps a frame source through one or more detectors (in lockstep, each frame
read once) into event sinks, with hooks; what every command and the main job use.

Hooks (each optional): ``before_frame(t, persons, sounds)``, ``after_frame(t, events)`` (the
first detector's events), ``on_error(exc, t) -> bool`` (an exception from a detector at frame
``t``: True skips the frame and goes on, False re-raises; a detector that fails inside a frame
may have taken part of it: frames from a FrameSource are validated before they reach it).
Sinks get the first detector's events. A detector that scores frames, for the frame-level
AUROC, either has a ``record`` attribute (set to a list, to which it appends (t, person,
score) per person-frame: the joint detector) or a ``frame_scores()`` method (person -> score
after each frame).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .frame import Detection
from .io.sinks import EventSink
from .io.sources import FrameSource
from .specialize import own_code

__all__ = ["Runner", "RunResult"]


@dataclass
class RunResult:
    """What one source gave: each detector's IoI detections (and per-frame scores, or None)."""
    detections: list[list[Detection]]
    frames: int = 0
    person_frames: int = 0
    scored: list[list[tuple[float, str, float]] | None] = field(default_factory=list)


def _link(proc: Callable[..., Any], found: list[Detection], nxt: Callable[..., None] | None
          ) -> Callable[..., None]:
    """One follower detector in lockstep: step it, keep its detections, step the next. Each
    link has its own code (``specialize.own_code``), so every call site in it stays
    specialized for its one detector."""
    def step(t: float, persons: Any, sounds: Any, given: Any) -> None:
        ev = proc(t, persons, sounds) if given is None else proc(t, persons, sounds, given=given)
        if ev:
            found.extend([Detection(e.person, e.t, e.path) for e in ev if getattr(e, "detected", False)])
        if nxt is not None:
            nxt(t, persons, sounds, given)
    return own_code(step)


class Runner:
    """One source, detectors in lockstep, sinks and hooks."""

    def __init__(self, *, sinks: Sequence[EventSink] = (),
                 before_frame: Callable[[float, Any, Any], None] | None = None,
                 after_frame: Callable[[float, list[Any]], None] | None = None,
                 on_error: Callable[[Exception, float], bool] | None = None) -> None:
        self.sinks = list(sinks)
        self.before_frame, self.after_frame, self.on_error = before_frame, after_frame, on_error

    def run(self, source: FrameSource, detectors: Sequence[Any]) -> RunResult:
        """Every frame of ``source`` through ``detectors`` (fresh ones: they keep state)."""
        found: list[list[Detection]] = [[] for _ in detectors]
        scored: list[list[tuple[float, str, float]] | None] = []
        # detectors with frame_scores() but no record: asked after every frame
        scorers: list[tuple[Callable[[], Any], list[tuple[float, str, float]]]] = []
        for d in detectors:
            if hasattr(d, "record"):
                d.record = []
                scored.append(d.record)
            elif hasattr(d, "frame_scores"):
                into: list[tuple[float, str, float]] = []
                scored.append(into)
                scorers.append((d.frame_scores, into))
            else:
                scored.append(None)
        for sink in self.sinks:
            sink.begin(source)
        procs = [d.process for d in detectors]
        first = procs[0]
        rest = None  # the other detectors, chained: each step calls the next
        for k in range(len(procs) - 1, 0, -1):
            rest = _link(procs[k], found[k], rest)
        sinks, before, after, on_error = self.sinks, self.before_frame, self.after_frame, self.on_error
        hooked = before is not None or after is not None or on_error is not None
        n = pf = 0
        for frame in source:
            if len(frame) == 3:
                t, persons, sounds = frame
                given = None
            else:  # (t, persons, sounds, given): the application's inputs in this frame
                t, persons, sounds, given = frame
            n += 1
            pf += len(persons)
            if hooked:
                if before is not None:
                    before(t, persons, sounds)
                try:
                    events = (first(t, persons, sounds) if given is None
                              else first(t, persons, sounds, given=given))
                except Exception as exc:
                    if on_error is not None and on_error(exc, t):
                        continue
                    raise
                if after is not None:
                    after(t, events)
            elif given is None:
                events = first(t, persons, sounds)
            else:
                events = first(t, persons, sounds, given=given)
            if events:
                found[0] += [Detection(e.person, e.t, e.path) for e in events
                             if getattr(e, "detected", False)]
                for sink in sinks:
                    sink.write(t, events)
            if rest is not None:
                rest(t, persons, sounds, given)
            if scorers:
                for scores, into in scorers:
                    into.extend((t, pid, v) for pid, v in scores().items())
        for sink in sinks:
            sink.end(source)
        return RunResult(found, n, pf, scored)
