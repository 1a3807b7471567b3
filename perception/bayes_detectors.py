"""The probabilistic detectors, on the same frames as :class:`~.detector.Detector`.

* :class:`FilteredDetector`: the deterministic detector with its debouncers replaced by
  per-cue Bayes filters (``bayes.CueFilter``) and their hysteresis decision layer; the
  decisions feed the same, unchanged machine, so the core's proved invariants still hold.
* :class:`JointDetector`: one intent HMM per person (``bayes.JointFilter``) over the raw
  cues; it detects an IoI when P(initiating) crosses its threshold, and exposes that
  probability per frame (``frame_scores``) for the frame-level AUROC.

Both follow the detector's per-frame contract: validated frames in, time from ``t``, eq.
(1) for the sounds (shared code), identical online and offline.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from types import MappingProxyType
from typing import Any

from ioi_fsm import Event, FocusEvent, Program, Spec

from .bayes import DEFAULT_PARAMS, CueFilter, FilterParams, JointFilter
from .cues import PerceptionConfig, is_frontal
from .detector import Detector
from .trace import Person, Sound

__all__ = ["FilteredDetector", "JointDetector"]


class _FTrack:
    __slots__ = ("pos", "h", "f", "s")

    def __init__(self, params: FilterParams) -> None:
        self.pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        on, off = params.on, params.off
        self.h = CueFilter(params.cues["h"], on=on, off=off)
        self.f = CueFilter(params.cues["f"], on=on, off=off)
        self.s = CueFilter(params.cues["s"], on=on, off=off)


class FilteredDetector(Detector):
    """Per-cue Bayes filters and hysteresis in front of the unchanged machine."""

    def __init__(self, spec: Spec | Program, *, params: FilterParams = DEFAULT_PARAMS,
                 config: PerceptionConfig | None = None, path_priority: Sequence[str] | None = None) -> None:
        super().__init__(spec, config=config, path_priority=path_priority)
        self.params = params
        self._ftracks: dict[str, _FTrack] = {}

    @property
    def tracks(self) -> Collection[str]:
        return self._ftracks.keys()

    def beliefs(self) -> dict[str, tuple[float, float, float]]:
        """P(s), P(f), P(h) of every track after the last frame."""
        return {pid: (tr.s.p, tr.f.p, tr.h.p) for pid, tr in self._ftracks.items()}

    def process(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = ()) -> list[Event | FocusEvent]:
        bs, bf, bh, yaw_max, pitch_max = self._consts[:5]
        tracks = self._ftracks
        speaking = self._hear(tracks, persons, sounds)
        frame: dict[str, int] = {}
        seen = set()
        for p in persons:
            pid = p.id
            seen.add(pid)
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _FTrack(self.params)
            tr.pos = p.position
            h = tr.h.step(t, True)
            f = tr.f.step(t, is_frontal(p, yaw_max, pitch_max))
            s = tr.s.step(t, pid in speaking)
            if h:
                bits = (bh | bf if f else bh) | (bs if s else 0)
                frame[pid] = bits | self._bit_e if end and pid in end else bits
        if len(tracks) > len(seen):
            gone = []
            for pid, tr in tracks.items():
                if pid in seen:
                    continue
                h = tr.h.step(t, False)          # not detected: an observation of h
                f = tr.f.step(t, None)           # no face evidence: predict only
                s = tr.s.step(t, pid in speaking)
                if h:
                    frame[pid] = (bh | bf if f else bh) | (bs if s else 0)
                elif tr.h.p < 0.05:              # surely gone: forget the track
                    gone.append(pid)
            for pid in gone:
                del tracks[pid]
        self.t = t
        return self.robot.step(t, frame)


class JointDetector(Detector):
    """An intent HMM per person over the raw cues; IoI when P(initiating) crosses ``on``."""

    def __init__(self, spec: Spec | Program, *, params: FilterParams = DEFAULT_PARAMS,
                 config: PerceptionConfig | None = None) -> None:
        super().__init__(spec, config=config)
        self.params = params
        self._jtracks: dict[str, _JTrack] = {}
        self.record: list[tuple[float, str, float]] | None = None  # if a list: (t, id, score) per frame

    @property
    def tracks(self) -> Collection[str]:
        return self._jtracks.keys()

    def frame_scores(self) -> Mapping[str, float]:
        """P(initiating) of every person after the last frame."""
        return {pid: tr.score for pid, tr in self._jtracks.items()}

    def process(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = ()) -> list[Event | FocusEvent]:
        """One validated frame. ``end`` is accepted like the other detectors' and has no
        effect: this detector has no machine, so no interaction to end."""
        del end
        yaw_max, pitch_max = self._consts[3:5]
        tracks = self._jtracks
        speaking = self._hear(tracks, persons, sounds)
        out: list[Event | FocusEvent] = []
        seen = set()
        for p in persons:
            pid = p.id
            seen.add(pid)
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _JTrack(self.params)
            tr.pos = p.position
            tr.observe(t, pid in speaking, is_frontal(p, yaw_max, pitch_max), True, pid, out)
        if len(tracks) > len(seen):
            gone = []
            for pid, tr in tracks.items():
                if pid not in seen:
                    tr.observe(t, pid in speaking, False, False, pid, out)
                    if tr.filter.b0 > 0.999 and t - tr.last_seen > 5.0:
                        gone.append(pid)
            for pid in gone:
                del tracks[pid]
        if self.record is not None:
            self.record += [(t, pid, tr.score) for pid, tr in tracks.items()]
        self.t = t
        return out


class _JTrack:
    __slots__ = ("pos", "filter", "score", "last_seen")

    def __init__(self, params: FilterParams) -> None:
        self.pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.filter = JointFilter(params.joint, on=params.joint_on, off=params.joint_off)
        self.score = 0.0
        self.last_seen = 0.0

    def observe(self, t: float, s: bool, f: bool, h: bool, pid: str, out: list[Any]) -> None:
        """One frame for this person; a detection (an Event) is appended to ``out``."""
        jf = self.filter
        was = jf.out
        self.score, now = jf.step(t, s, f, h)
        if h:
            self.last_seen = t
        if now and not was:
            out.append(Event(pid, t, "attending" if jf.b1 >= jf.b0 else "idle", "initiating",
                             "intent_posterior", "audio" if s else "vision", True,
                             MappingProxyType({"s": s, "f": f, "h": h}),
                             MappingProxyType({"p_initiating": self.score})))
