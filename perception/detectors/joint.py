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

from ..frontend.association import Hearing
from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueFactory, CueLayout, cue_layout
from ..frontend.front_end import FrontEnd, Pipeline
from ..frontend.tracks import Track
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


FIRED = 1 << 62  # in a decided value: the intent filter's detection switched on (with the raw bits)


class _IntentTrack(Track):
    """The intent filter of one track; its decision is ``raw | FIRED`` in the frame its
    detection switches on, 0 otherwise; the absence policy's thresholds."""
    __slots__ = ("filter", "forget_idle", "forget_after", "settled", "pid", "box")

    def __init__(self, pid: str, box: list[Any], params: FilterParams, bits: Mapping[str, int],
                 forget_idle: float, forget_after: float) -> None:
        super().__init__()
        self.pid, self.box = pid, box  # box[0]: the detector's record (or None); box[1]: fired tracks
        self.filter = JointFilter(params.joint, on=params.joint_on, off=params.joint_off, bits=bits)
        self.forget_idle, self.forget_after = forget_idle, forget_after
        self.settled = False  # the filter at a fixed point and no detection now: may be skipped

    def decide(self, t: float, dt: float | None, raw: int, seen: bool) -> int:
        jf = self.filter
        if self.repeats:
            self.flush()
        was = jf.out
        fired = jf.advance(dt, raw) and not was
        if fired:
            self.box[1][self.pid] = self  # for the event, even if the track is forgotten now
        rec = self.box[0]
        if rec is None:
            self.settled = jf._fixed and not fired
        elif seen or self.present(t):  # a track about to be forgotten is not scored
            rec.append((t, self.pid, jf.b2))
        return raw | FIRED if fired else 0

    def flush(self) -> None:
        """The evidence of the steps skipped at the fixed point, one step at a time."""
        jf, n, self.repeats = self.filter, self.repeats, 0
        for _ in range(n):
            jf.log_evidence += jf._flog

    def present(self, t: float) -> bool:
        return not (self.filter.b0 > self.forget_idle and t - self.last_seen > self.forget_after)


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
        box: list[Any] = [None, {}]  # the record and this frame's fired tracks, shared with the tracks
        self._box = box
        self.front = FrontEnd(layout, lambda pid: _IntentTrack(pid, box, params, observed, forget_idle,
                                                               forget_after))
        # process(t, persons, sounds, *, end=()): one validated frame (``end`` has no effect:
        # this detector has no machine, so no interaction to end)
        self.process: Pipeline = self.front.pipeline(self._after, timed=True, counts=True, always=False)

    @property
    def record(self) -> list[tuple[float, str, float]] | None:
        """A list to which every frame appends (t, id, P(initiating)) for every track it keeps
        (in view, then out of view), or None. Set it before the first frame."""
        rec: list[tuple[float, str, float]] | None = self._box[0]
        return rec

    @record.setter
    def record(self, value: list[tuple[float, str, float]] | None) -> None:
        self._box[0] = value
        for tr in self.front.tracks.values():
            tr.settled = False  # type: ignore[misc]

    def frame_scores(self) -> Mapping[str, float]:
        """P(initiating) of every person after the last frame."""
        return {pid: tr.filter.b2 for pid, tr in self.front.tracks.items()}  # type: ignore[attr-defined]

    def _after(self, t: float, fired: dict[str, int]) -> list[IntentDetection]:
        """The pipeline's last step, for a frame in which some detection switched on."""
        if not fired:
            return []
        tracks = self._box[1]
        out = [self._detection(pid, t, tracks[pid].filter, bits) for pid, bits in fired.items()]
        tracks.clear()
        return out

    def _detection(self, pid: str, t: float, jf: JointFilter, bits: int) -> IntentDetection:
        cues = MappingProxyType({n: bool(bits & b) for n, b in self._cue_bits})
        return IntentDetection(pid, t, "audio" if bits & self._audio else "vision", jf.b2,
                               "attending" if jf.b1 >= jf.b0 else "idle", cues)
