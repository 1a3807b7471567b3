"""The detector: a frame of detections in, IoI decisions out.

Per-frame contract (``Detector.step(t, persons, sounds)``, the frame as in ``ioi-trace``):

1. the frame is validated (time non-decreasing, positions, faces, sounds);
2. the front end (``frontend.front_end``) associates every sound by eq. (1) with at most
   one person among the tracks in view or out of view at their last position (a sound
   associated with nobody, a radio or a TV, is recorded as rejected in
   ``last_associations`` and sets nobody's s), updates the track table, and gives each
   person's raw cues (``frontend.cues``: s, f, h in the shipped specs);
3. the decision strategy (``decisions``: debouncing by default, or Bayes filters) turns each
   track's raw cues into the machine's inputs; a person out of view has presence off and
   no face observation; a track whose decision no longer holds it present is forgotten;
4. the decided inputs of every present track step the robot-level machine
   (``ioi_fsm.Robot``), whose events are returned.

Offline (``run`` over a trace) calls the same per-frame code, so online and offline
results are identical. No clock is read: the frame's ``t`` is the time.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

from ioi_fsm import Event, FocusEvent, Program, Robot, Spec

from ..decisions.base import DecisionStrategy
from ..decisions.bayes_filter import BayesFiltered
from ..decisions.debounce import Debounced
from ..frame import Person, Sound
from ..frontend.association import Hearing
from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueFactory, cue_layout
from ..frontend.front_end import FrontEnd, Pipeline
from .base import FrontEndDetector

__all__ = ["Detector", "filtered_detector"]


class Detector(FrontEndDetector):
    """Detections to IoI events for one robot, with the machine of ``spec``.

    ``decision``: the per-cue decision strategy (default :class:`~..decisions.debounce.Debounced`);
    ``cues``: extractors for spec inputs, overriding the registry (``frontend.cues``);
    ``hearing``: an eq. (1) front end shared with detectors that run in lockstep on the same
    frames (``ioi compare``)."""

    def __init__(self, spec: Spec | Program, *, config: PerceptionConfig | None = None,
                 decision: DecisionStrategy | None = None, cues: Mapping[str, CueFactory] | None = None,
                 path_priority: Sequence[str] | None = None, hearing: Hearing | None = None) -> None:
        program = spec if isinstance(spec, Program) else Program(spec)
        layout = cue_layout(program.spec, program.input_names, config, cues=cues, hearing=hearing)
        self.program = program
        self.layout = layout
        self.config = layout.config
        self.decision = decision or Debounced()
        self.front = FrontEnd(layout, self.decision.bind(layout, layout.config))
        self.robot = Robot(program, path_priority=path_priority)
        # process(t, persons, sounds, *, end=(), given=None): one frame already validated
        # (by check_frame, or read by a FrameSource); the front end's pipeline into the robot
        self.process: Pipeline = self.front.pipeline(self.robot.step, timed=self.decision.needs_dt,
                                                     counts=self.decision.counts)

    def decisions(self) -> dict[str, Any]:
        """Every track (with its decision state, ``decisions``; e.g. the Bayes filters' ``beliefs``)."""
        for tr in self.front.tracks.values():
            tr.flush()
        return dict(self.front.tracks)

    def step(self, t: float, persons: Sequence[Mapping[str, Any] | Person] = (),  # type: ignore[override]
             sounds: Sequence[Mapping[str, Any] | Sound] = (), *, end: Collection[str] = (),
             given: Mapping[str, Collection[str]] | None = None) -> list[Event | FocusEvent]:
        """One frame (see ``FrontEndDetector.step``). ``end``: ids whose interaction the
        application ends in this frame (the spec's input e); ``given``: the ids for which
        each application-given input holds."""
        return super().step(t, persons, sounds, end=end, given=given)


def filtered_detector(spec: Spec | Program, *, params: Any = None, **options: Any) -> Detector:
    """The detector with per-cue Bayes filters (``decisions.bayes_filter``) in front of the
    unchanged machine; ``params`` a FilterParams (default: the built-in ones)."""
    if params is None:
        from .params import DEFAULT_PARAMS
        params = DEFAULT_PARAMS
    return Detector(spec, decision=BayesFiltered(params), **options)
