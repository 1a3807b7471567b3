"""The per-frame front end shared by every detector: track table, eq. (1), raw cues, decisions.

For each validated frame (``t``, persons, sounds) the pipeline that :meth:`FrontEnd.pipeline`
builds

1. computes the frame cues (speech: eq. (1) for every sound, over the people in view and
   the tracks out of view at their last position; not called in a silent frame);
2. updates the track table (a new id begins a track, made by the detector's decision
   strategy; a seen one takes its new position and time);
3. computes the raw cue bits of everyone in view (the presence bit always set) and has the
   track decide them (``decisions``; a new track decides its first frame with no elapsed
   time); a track at rest (``settled``) that sees the same raw bits again keeps its
   decision without a call;
4. does the same for the tracks out of view (presence off, the frame cues that name them,
   no person cue), then applies the table's absence policy;
5. sets the application-given inputs (e) of the people in view that the caller names, and
   hands ``(t, decided bits by id)`` to the detector's ``after`` (the robot's
   machines, or the intent detector's events), whose result it returns.

The pipeline is one closure with everything it reads bound once: it is the detector's
per-frame hot path, so it takes no attribute lookups it can avoid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from ..errors import FrameError
from ..frame import Person, Sound, elapsed
from ..specialize import own_code
from .association import Association
from .cues import CueLayout
from .gaze import GazeConditioner
from .tracks import Track, TrackTable

__all__ = ["FrontEnd", "Pipeline"]

# (t, persons, sounds, *, end=(), given=None) -> what ``after`` returns
Pipeline = Callable[..., Any]


def _given(end: Any, given: Any, bits: Mapping[str, int], t: float) -> list[tuple[int, Collection[str]]]:
    """(bit, ids) of the application-given inputs of a frame (``end`` is the input e), checked
    before the frame changes anything: a FrameError names what is wrong."""
    values = dict(given) if isinstance(given, Mapping) else None
    if given is not None and values is None:
        raise FrameError(f"must map input names to person ids, got {type(given).__name__}", t=t,
                         field="given")
    values = values or {}
    if end:
        values["e"] = end
    out = []
    for name, who in values.items():
        bit = bits.get(name)
        if bit is None:
            raise FrameError(f"the spec has no application-given input {name!r} (it has {sorted(bits)})",
                             t=t, field="end" if name == "e" and end else "given")
        if isinstance(who, str) or not isinstance(who, Collection) or \
                not all(isinstance(p, str) for p in who):
            raise FrameError(f"{name}: a collection of person ids (strings) is expected, got {who!r}", t=t,
                             field="end" if name == "e" and end else "given")
        out.append((bit, who))
    return out


def _bad_time(t: Any, last: float) -> None:
    """The error for a frame time that is not a finite number of seconds after the last one."""
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise FrameError(f"time must be a finite number of seconds, got {t!r}", field="t")
    if t < last:
        raise FrameError(f"time went backwards: t={t!r} after t={last!r}", t=t, field="t")


class FrontEnd:
    """The front end of one detector (its own track table) over a cue layout."""

    def __init__(self, layout: CueLayout, new_track: Callable[[str], Track]) -> None:
        self.layout = layout
        self.tracks = TrackTable()
        self.new_track = new_track
        self.t = -math.inf          # the time of the last frame
        self.heard = -math.inf      # the time of the last frame with sounds
        self._speech = layout.speech()
        # head poses smoothed and given to their nearest target before the face decision
        # (``gaze``), when the settings ask for it: the front end's own state, snapshotted
        faces = [x for _, x in layout.person if getattr(x, "pose", None) is not None]
        make = getattr(faces[0], "conditioner", None) if faces else None
        self.gaze: GazeConditioner | None = make() if make is not None else None

    @property
    def last_associations(self) -> list[Association]:
        """Where each sound of the last frame went (eq. 1)."""
        return self._speech.last_associations if self._speech is not None and self.heard == self.t else []

    def pipeline(self, after: Callable[[float, dict[str, int]], Any], *, timed: bool,
                 counts: bool = False, always: bool = True) -> Pipeline:
        """The per-frame function (see the module's text); ``timed``: the decisions use the
        elapsed time (computed once per frame, ``frame.elapsed``); ``counts``: a
        skipped decision is counted in the track's ``repeats``; ``always``: ``after`` is
        called for every frame (otherwise only when some decision is not 0, and an empty
        list is returned for the others)."""
        layout = self.layout
        tracks, new = self.tracks, self.new_track
        base = layout.presence_bit
        # A head-pose cue (the frontal face, in the shipped specs: an extractor with ``pose``
        # limits) is evaluated here, inline: a call per person-frame costs as much as the rest
        # of this loop (``tests/test_perception.py`` checks it against the extractor's own
        # __call__). Other person cues are called (bound __call__: faster than the instance).
        pose = [(bit, x.pose) for bit, x in layout.person if getattr(x, "pose", None) is not None]
        pose_bit, (yaw_max, pitch_max) = pose[0] if pose else (0, (0.0, 0.0))
        cond = self.gaze
        smooth = cond.smooth if cond is not None and cond.tau > 0 else None
        rules = cond is not None and cond.uses_targets
        targets_of = cond.targets if cond is not None else None
        toward = cond.toward if cond is not None else None
        held_back = cond.held_back if cond is not None and cond.hold > 0 else None
        person = tuple((bit, x.__call__) for bit, x in layout.person if bit != pose_bit)
        frame_cues = tuple((bit, x.__call__) for bit, x in layout.frame)
        silent = any(not getattr(x, "needs_sounds", False) for _, x in layout.frame)
        given_bits = dict(layout.given)
        forget = tracks.forget_absent
        front = self
        no_ids: tuple[tuple[int, Collection[str]], ...] = ()
        last_dt: list[float | None] = [None]

        def run(t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = (), given: Mapping[str, Collection[str]] | None = None) -> Any:
            values = _given(end, given, given_bits, t) if end or given else None  # checked first
            if cond is not None and not (type(t) in (float, int) and front.t <= t < math.inf):
                _bad_time(t, front.t)   # the conditioner keeps times: checked before it does
            if timed:
                dt = elapsed(t - front.t) if tracks else None
                same_dt = dt == last_dt[0]
                last_dt[0] = dt
            else:
                dt, same_dt = None, True
            if sounds:
                front.heard = t
            if sounds or silent:  # step 1
                fids: Any = []
                for bit, x in frame_cues:
                    ids = x(t, persons, sounds, tracks)
                    if ids:
                        fids.append((bit, ids))
            else:
                fids = no_ids
            out: dict[str, int] = {}
            positions = [q.position for q in persons] if rules and len(persons) > 1 else ()
            for k, p in enumerate(persons):  # steps 2-3
                pid = p.id
                tr = tracks.get(pid)
                if tr is None:  # a new track: its first decision has no elapsed time
                    tr = tracks[pid] = new(pid)
                    tdt = None
                else:
                    tdt = dt
                tr.pos = p.position
                bits = base
                if pose_bit:  # FrontalFace.__call__, inline
                    fr = p.frontal
                    if fr is None:
                        yaw = p.yaw_deg
                        if yaw is not None:
                            pitch = p.pitch_deg
                            if smooth is not None:  # gaze.GazeConditioner, when set
                                yaw, pitch = smooth(pid, t, yaw, pitch)
                            frontal = -yaw_max <= yaw <= yaw_max and (
                                pitch is None or -pitch_max <= pitch <= pitch_max)
                            # the rules (gaze.GazeConditioner): the hold sees every pose (it
                            # records where the head points), the nearest target only a frontal one
                            if rules and positions and (frontal or held_back is not None):
                                targets = targets_of(k, positions)  # type: ignore[misc]
                                held = held_back is not None and held_back(pid, t, yaw, targets)
                                frontal = frontal and not held and toward(yaw, targets)  # type: ignore[misc]
                            elif held_back is not None and held_back(pid, t, yaw, ()):
                                frontal = False
                            if frontal:
                                bits |= pose_bit
                    elif fr:
                        bits |= pose_bit
                if person:
                    for bit, x in person:
                        if x(p):
                            bits |= bit
                if fids:
                    for bit, ids in fids:
                        if pid in ids:
                            bits |= bit
                if bits == tr.raw and tr.settled and same_dt:  # the same decision again
                    d = tr.decided
                    if counts:
                        tr.repeats += 1
                else:
                    d = tr.decided = tr.decide(tdt, bits, t, True)
                    tr.raw = bits
                if d:
                    out[pid] = d
            if len(tracks) > len(persons):  # step 4: tracks out of view
                here = {p.id for p in persons}
                absent = [(pid, tr) for pid, tr in tracks.items() if pid not in here]
                for pid, tr in absent:
                    if tr.raw != -1:  # in view at the last frame: last seen then
                        tr.last_seen = front.t
                    bits = 0
                    for bit, ids in fids:
                        if pid in ids:
                            bits |= bit
                    d = tr.decide(dt, bits, t, False)
                    tr.raw = -1  # the next decision in view is made in full
                    if d:
                        out[pid] = d
                forget(absent, t)
            if values:  # step 5
                here = {p.id for p in persons}
                for gbit, who in values:
                    for pid in who:
                        if pid in out and pid in here:
                            out[pid] |= gbit
            result = after(t, out) if out or always else []
            front.t = t  # after ``after``: it may read the previous frame's time
            return result

        return own_code(run)  # specialized for this detector's kind (see ..specialize)
