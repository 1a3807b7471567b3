"""The joint detector: an intent HMM per person (``intent_model.JointFilter``) over the raw cues.

It shares the detectors' front end (eq. (1), the cue extractors, the track table) but has
no state machine: it detects an IoI when P(initiating) rises past its threshold and emits
an :class:`IntentDetection`, its own event type (not a transition of a spec's machine). It
exposes that probability per frame (``frame_scores``, and ``record``) for the frame-level
AUROC. Its absence policy: a track out of view is forgotten once P(idle) > ``forget_idle``
and it has been unseen for longer than ``forget_after`` seconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from ioi_fsm import Program, Spec

from ..errors import SettingError
from ..frontend.association import Hearing
from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueFactory, CueLayout, cue_layout
from ..frontend.front_end import FrontEnd, Pipeline
from ..frontend.tracks import TRACK_SLOTS, Track
from .base import FrontEndDetector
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


class _IntentTrack(JointFilter, Track):
    """A track that is its person's intent filter: its decision is the filter's detection state
    (``JointFilter.advance``, called by the front end directly); the absence policy's
    thresholds. A track whose detection is on is kept."""
    __slots__ = TRACK_SLOTS + ("forget_idle", "forget_after")

    def __init__(self, params: FilterParams, bits: Mapping[str, int], forget_idle: float,
                 forget_after: float) -> None:
        JointFilter.__init__(self, params.joint, on=params.joint_on, off=params.joint_off, bits=bits)
        Track.__init__(self)
        self.forget_idle, self.forget_after = forget_idle, forget_after

    decide = JointFilter.advance

    def flush(self) -> None:
        """The evidence of the steps the front end skipped at the fixed point."""
        n, self.repeats = self.repeats, 0
        self.repeat(n)

    def present(self, t: float) -> bool:
        return self.out or not (self.b0 > self.forget_idle and t - self.last_seen > self.forget_after)


class _RecordingIntentTrack(_IntentTrack):
    """The same, recording P(initiating) at every frame (so no step of it is skipped)."""
    __slots__ = ("pid", "record")

    def __init__(self, pid: str, record: list[tuple[float, str, float]], *args: Any) -> None:
        super().__init__(*args)
        self.pid, self.record = pid, record

    def decide(self, dt: float | None, bits: int, t: float = 0.0, seen: bool = True) -> bool:
        if self.repeats:
            self.flush()
        out = JointFilter.advance(self, dt, bits)
        self.settled = False
        if seen or self.present(t):  # a track about to be forgotten is not scored
            self.record.append((t, self.pid, self.b2))
        return out


class JointDetector(FrontEndDetector):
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
        args = (params, observed, forget_idle, forget_after)

        def new_track(pid: str) -> _IntentTrack:
            if self._record is None:
                return _IntentTrack(*args)
            return _RecordingIntentTrack(pid, self._record, *args)

        self._record: list[tuple[float, str, float]] | None = None
        self._on: dict[str, float] = {}  # person -> the last frame's time at which the detection was on
        self.front = FrontEnd(layout, new_track)
        # process(t, persons, sounds, *, end=()): one validated frame (``end`` has no effect:
        # this detector has no machine, so no interaction to end)
        self.process: Pipeline = self.front.pipeline(self._after, timed=True, counts=True, always=False)

    @property
    def record(self) -> list[tuple[float, str, float]] | None:
        """A list to which every frame appends (t, id, P(initiating)) for every track it keeps
        (in view, then out of view), or None. Set it before the first frame."""
        return self._record

    @record.setter
    def record(self, value: list[tuple[float, str, float]] | None) -> None:
        if self.front.tracks:
            raise SettingError("set the record before the first frame", field="record")
        self._record = value

    def frame_scores(self) -> Mapping[str, float]:
        """P(initiating) of every person after the last frame."""
        return {pid: tr.b2 for pid, tr in self.front.tracks.items()}  # type: ignore[attr-defined]

    def _after(self, t: float, on: dict[str, Any]) -> list[IntentDetection]:
        """The pipeline's last step, for a frame in which someone's detection is on: a
        detection for each whose was not on at the previous frame."""
        prev, last = self.front.t, self._on  # (the pipeline sets front.t after this)
        tracks = self.front.tracks
        out = [self._detection(pid, t, tracks[pid]) for pid in on if last.get(pid) != prev]
        self._on = dict.fromkeys(on, t)
        return out

    def _detection(self, pid: str, t: float, jf: Any) -> IntentDetection:
        bits = jf.last_bits
        cues = MappingProxyType({n: bool(bits & b) for n, b in self._cue_bits})
        return IntentDetection(pid, t, "audio" if bits & self._audio else "vision", jf.b2,
                               "attending" if jf.b1 >= jf.b0 else "idle", cues)
