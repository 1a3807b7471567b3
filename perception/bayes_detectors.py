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

from ioi_fsm import Event, FocusEvent, Program, Spec

from .bayes import DEFAULT_PARAMS, CueFilter, FilterParams, JointFilter, elapsed
from .cues import PerceptionConfig, is_frontal
from .detector import Detector, Hearing
from .trace import Person, Sound

__all__ = ["FilteredDetector", "JointDetector"]


class _FTrack:
    """One person's last position, three cue filters, and what their last step gave: the
    observation (``key``), the machine's input bits, and whether all three filters sit at
    a fixed point (``steady``: the same observation after the same dt changes nothing)."""
    __slots__ = ("pos", "h", "f", "s", "steady", "key", "dt", "bits")

    def __init__(self, params: FilterParams) -> None:
        self.pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        on, off = params.on, params.off
        self.h = CueFilter(params.cues["h"], on=on, off=off)
        self.f = CueFilter(params.cues["f"], on=on, off=off)
        self.s = CueFilter(params.cues["s"], on=on, off=off)
        self.steady = False
        self.key = -1
        self.dt: float | None = None
        self.bits = 0


class FilteredDetector(Detector):
    """Per-cue Bayes filters and hysteresis in front of the unchanged machine."""

    def __init__(self, spec: Spec | Program, *, params: FilterParams = DEFAULT_PARAMS,
                 config: PerceptionConfig | None = None, path_priority: Sequence[str] | None = None,
                 hearing: Hearing | None = None) -> None:
        super().__init__(spec, config=config, path_priority=path_priority, hearing=hearing)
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
        speaking = self._hear(t, tracks, persons, sounds)
        # every track's filters stepped at the last frame: one elapsed time for all of them
        dt = elapsed(t - self.t) if tracks else None
        frame: dict[str, int] = {}
        for p in persons:
            pid = p.id
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _FTrack(self.params)
                tdt = None
            else:
                tdt = dt
            tr.pos = p.position
            zs = pid in speaking
            key = 6 | zs if is_frontal(p, yaw_max, pitch_max) else 4 | zs  # h seen, f, s
            if tr.steady and key == tr.key and tdt == tr.dt:  # nothing changes: the evidence only
                h, f, s = tr.h, tr.f, tr.s
                h.log_evidence += h._flog
                f.log_evidence += f._flog
                s.log_evidence += s._flog
                bits = tr.bits
            else:
                bits = self._step(tr, tdt, key, bh, bf, bs)
            if bits:
                frame[pid] = bits | self._bit_e if end and pid in end else bits
        if len(tracks) > len(persons):
            here = {p.id for p in persons}
            gone = []
            for pid, tr in tracks.items():
                if pid in here:
                    continue
                # not detected: h observed off, no face observation (f only predicts)
                bits = self._step(tr, dt, int(pid in speaking), bh, bf, bs)
                if bits:
                    frame[pid] = bits
                elif tr.h.p < 0.05:              # surely gone: forget the track
                    gone.append(pid)
            for pid in gone:
                del tracks[pid]
        self.t = t
        return self.robot.step(t, frame)

    @staticmethod
    def _step(tr: _FTrack, dt: float | None, key: int, bh: int, bf: int, bs: int) -> int:
        """The three filters of a track on one observation (``key``: s 1, f 2, seen 4; a
        track not seen has no face observation); the machine's input bits (0: h off)."""
        seen = key >= 4
        h = tr.h.advance(dt, seen)
        f = tr.f.advance(dt, bool(key & 2) if seen else None)
        s = tr.s.advance(dt, bool(key & 1))
        tr.steady = tr.h._fixed and tr.f._fixed and tr.s._fixed
        tr.key, tr.dt = key, dt
        tr.bits = ((bh | bf if f else bh) | (bs if s else 0)) if h else 0
        return tr.bits


class JointDetector(Detector):
    """An intent HMM per person over the raw cues; IoI when P(initiating) crosses ``on``."""

    def __init__(self, spec: Spec | Program, *, params: FilterParams = DEFAULT_PARAMS,
                 config: PerceptionConfig | None = None, hearing: Hearing | None = None) -> None:
        super().__init__(spec, config=config, hearing=hearing)
        self.params = params
        self._jtracks: dict[str, _JTrack] = {}
        self.record: list[tuple[float, str, float]] | None = None  # a list: (t, id, score) per person-frame

    @property
    def tracks(self) -> Collection[str]:
        return self._jtracks.keys()

    def frame_scores(self) -> Mapping[str, float]:
        """P(initiating) of every person after the last frame."""
        return {pid: tr.filter.b2 for pid, tr in self._jtracks.items()}

    def process(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = ()) -> list[Event | FocusEvent]:
        """One validated frame. ``end`` is accepted like the other detectors' and has no
        effect: this detector has no machine, so no interaction to end."""
        del end
        yaw_max, pitch_max = self._consts[3:5]
        tracks = self._jtracks
        speaking = self._hear(t, tracks, persons, sounds)
        dt = elapsed(t - self.t) if tracks else None  # every filter stepped at the last frame
        rec = self.record
        out: list[Event | FocusEvent] = []
        for p in persons:
            pid = p.id
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _JTrack(self.params)
                tdt = None
            else:
                tdt = dt
            tr.pos = p.position
            tr.last_seen = t
            jf = tr.filter
            was = jf.out
            bits = 6 | (pid in speaking) if is_frontal(p, yaw_max, pitch_max) else 4 | (pid in speaking)
            if jf.advance(tdt, bits) and not was:
                out.append(tr.detection(pid, t, bits))
            if rec is not None:
                rec.append((t, pid, jf.b2))
        if len(tracks) > len(persons):
            here = {p.id for p in persons}
            gone = []
            for pid, tr in tracks.items():
                if pid not in here:
                    jf = tr.filter
                    was = jf.out
                    bits = int(pid in speaking)  # not seen: neither f nor h
                    if jf.advance(dt, bits) and not was:
                        out.append(tr.detection(pid, t, bits))
                    if jf.b0 > 0.999 and t - tr.last_seen > 5.0:
                        gone.append(pid)
                    elif rec is not None:
                        rec.append((t, pid, jf.b2))
            for pid in gone:
                del tracks[pid]
        self.t = t
        return out


class _JTrack:
    __slots__ = ("pos", "filter", "last_seen")

    def __init__(self, params: FilterParams) -> None:
        self.pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.filter = JointFilter(params.joint, on=params.joint_on, off=params.joint_off)
        self.last_seen = 0.0

    def detection(self, pid: str, t: float, bits: int) -> Event:
        """The Event of a detection by this track's filter at ``t`` (cues as bits: s 1, f 2, h 4)."""
        jf = self.filter
        s, f, h = bool(bits & 1), bool(bits & 2), bool(bits & 4)
        return Event(pid, t, "attending" if jf.b1 >= jf.b0 else "idle", "initiating",
                     "intent_posterior", "audio" if s else "vision", True,
                     MappingProxyType({"s": s, "f": f, "h": h}),
                     MappingProxyType({"p_initiating": jf.b2}))
