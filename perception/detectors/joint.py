"""The joint detector: an intent HMM per person (``intent_model.JointFilter``) over the raw cues.

It shares the detectors' front end (eq. (1), the cue extractors, the track table) but has
no state machine: it detects an IoI when P(initiating) rises past its threshold and emits
an :class:`IntentDetection`, its own event type (not a transition of a spec's machine). It
exposes that probability per frame (``frame_scores``, and ``record``) for the frame-level
AUROC. Its absence policy: a track out of view is forgotten once P(idle) > ``forget_idle``
and it has been unseen for longer than ``forget_after`` seconds.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ioi_fsm import Program, Spec

from ..decisions.bayes_filter import elapsed
from ..frame import Person, Sound
from ..frontend.association import Association, Hearing
from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueFactory, CueLayout, cue_layout
from ..frontend.front_end import FrontEnd
from .intent_model import JointFilter
from .params import DEFAULT_PARAMS, FilterParams

__all__ = ["JointDetector", "IntentDetection"]


@dataclass(frozen=True)
class IntentDetection:
    """An IoI detected by the intent model: ``person`` at ``t``, with P(initiating), the
    intent it came from (``attending`` or ``idle``: the likelier of the two) and the raw cues
    of the frame. ``path``: audio when the person was heard, vision otherwise."""
    person: str
    t: float
    path: str
    p_initiating: float
    came_from: str
    cues: Mapping[str, bool] = field(default_factory=dict)
    detected: bool = True   # what the evaluation counts (like Event.detected)
    event_kind = "intent"   # the event log's "event" field

    def to_json(self) -> dict[str, Any]:
        return {"person": self.person, "t": self.t, "path": self.path, "detected": True,
                "p_initiating": self.p_initiating, "came_from": self.came_from, "cues": dict(self.cues)}


class _IntentTrack:
    """The intent filter of one track, and the absence policy's thresholds."""
    __slots__ = ("filter", "forget_idle", "forget_after", "started")

    def __init__(self, params: FilterParams, bits: Mapping[str, int], forget_idle: float,
                 forget_after: float) -> None:
        self.filter = JointFilter(params.joint, on=params.joint_on, off=params.joint_off, bits=bits)
        self.forget_idle, self.forget_after = forget_idle, forget_after
        self.started = False

    def advance(self, dt: float | None, bits: int) -> bool:
        """One frame (the first: no prediction); True when the detection state switches on."""
        jf = self.filter
        was = jf.out
        if not self.started:
            dt, self.started = None, True
        return jf.advance(dt, bits) and not was

    def present(self, t: float, last_seen: float) -> bool:
        return not (self.filter.b0 > self.forget_idle and t - last_seen > self.forget_after)


class JointDetector:
    """An intent HMM per person over the raw cues; IoI when P(initiating) crosses ``on``."""

    def __init__(self, spec: Spec | Program, *, params: FilterParams = DEFAULT_PARAMS,
                 config: PerceptionConfig | None = None, cues: Mapping[str, CueFactory] | None = None,
                 hearing: Hearing | None = None, forget_idle: float = 0.999, forget_after: float = 5.0
                 ) -> None:
        program = spec if isinstance(spec, Program) else Program(spec)
        layout = cue_layout(program.spec, program.input_names, config, cues=cues, hearing=hearing)
        self.layout: CueLayout = layout
        self.config = layout.config
        self.params = params
        observed = {n: layout.bits[n] for n in layout.decided}
        self._cue_bits = tuple((n, layout.bits[n]) for n in layout.decided)
        self._audio = sum(b for n, b in self._cue_bits if layout.extractors[n].kind == "frame")
        JointFilter(params.joint, bits=observed)  # the model must fit the cues: fail here, not per track
        self.front = FrontEnd(layout, lambda: _IntentTrack(params, observed, forget_idle, forget_after))
        self.t = -math.inf
        self.record: list[tuple[float, str, float]] | None = None  # a list: (t, id, score) per person-frame

    @property
    def tracks(self) -> Collection[str]:
        return self.front.tracks.keys()

    @property
    def last_associations(self) -> list[Association]:
        return self.front.last_associations

    @property
    def hearing(self) -> Hearing | None:
        speech = self.layout.extractor("frame")
        return speech.hearing if speech is not None else None

    def frame_scores(self) -> Mapping[str, float]:
        """P(initiating) of every person after the last frame."""
        return {pid: tr.state.filter.b2 for pid, tr in self.front.tracks.items()}

    def process(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = ()) -> list[IntentDetection]:
        """One validated frame. ``end`` is accepted like the other detectors' and has no
        effect: this detector has no machine, so no interaction to end."""
        del end
        front = self.front
        table = front.tracks
        dt = elapsed(t - self.t) if table else None  # every filter stepped at the last frame
        raw = front.observe(t, persons, sounds)
        rec = self.record
        out: list[IntentDetection] = []
        for pid, bits in raw.items():
            state = table[pid].state
            if state.advance(dt, bits):
                out.append(self._detection(pid, t, state.filter, bits))
            if rec is not None:
                rec.append((t, pid, state.filter.b2))
        if len(table) > len(raw):
            absent = front.out_of_view(raw)
            for pid, tr, bits in absent:
                if tr.state.advance(dt, bits):
                    out.append(self._detection(pid, t, tr.state.filter, bits))
            table.forget_absent([(pid, tr) for pid, tr, _ in absent], t)
            if rec is not None:
                rec += [(t, pid, tr.state.filter.b2) for pid, tr, _ in absent if pid in table]
        self.t = t
        return out

    def _detection(self, pid: str, t: float, jf: JointFilter, bits: int) -> IntentDetection:
        cues = MappingProxyType({n: bool(bits & b) for n, b in self._cue_bits})
        return IntentDetection(pid, t, "audio" if bits & self._audio else "vision", jf.b2,
                               "attending" if jf.b1 >= jf.b0 else "idle", cues)
