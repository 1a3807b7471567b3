"""The detector: a frame of detections in, IoI decisions out.

Per-frame contract (``Detector.step(t, persons, sounds)``, the frame as in ``ioi-trace``):

1. the frame is validated (time non-decreasing, positions, faces, sounds);
2. every person seen updates their track's last position and raw face cue (``is_frontal``);
3. every sound is associated by eq. (1) with at most one person among the tracks in view
   (or within their dropout tolerance, at their last position); a sound associated with
   nobody (a radio, a TV) is recorded as rejected in ``last_associations`` and sets nobody's s;
4. each track's raw s, f, h go through its debouncers; a person missing from the frame has
   raw h false, and their f holds (no face evidence either way) while h's dropout tolerance
   runs; a track whose debounced h is off is dropped (the robot then releases the person);
5. the debounced inputs of every live track step the robot-level machine (``ioi_fsm.Robot``),
   whose events are returned.

Offline (``run`` over a trace) calls the same per-frame code, so online and offline
results are identical. No clock is read: the frame's ``t`` is the time.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from typing import Any

from ioi_fsm import Event, FocusEvent, Program, Robot, Spec

from .cues import Association, PerceptionConfig, debounce, localize
from .trace import Person, Sound, check_frame

__all__ = ["Detector", "Hearing", "associate"]


def _candidates(tracks: Mapping[str, Any], persons: Sequence[Person]
               ) -> tuple[list[tuple[str, float, float, float]], set[str]]:
    """The candidates of eq. (1) as (id, x, y, z): the people in view, then the tracks in a
    dropout at their last position (``tracks[id].pos``, in the order the tracks began:
    deterministic); and the ids in view."""
    where = [(p.id, *p.position) for p in persons]
    here = {w[0] for w in where}
    if not here.issuperset(tracks):
        where += [(pid, *tr.pos) for pid, tr in tracks.items() if pid not in here]
    return where, here


def associate(tracks: Mapping[str, Any], persons: Sequence[Person], sounds: Sequence[Sound],
              delta_l: float, metric: str) -> tuple[list[Association], set[str]]:
    """Eq. (1) for every sound, over the people in view and those still tracked in a dropout
    (at their last position, ``tracks[id].pos``): (associations, ids with speech)."""
    where, _ = _candidates(tracks, persons)
    found = [localize(where, s, delta_l, metric) for s in sounds]
    return found, {a.person for a in found if a.person is not None}


class Hearing:
    """Step 3 of the contract: eq. (1) for each frame's sounds, remembering the last frame.

    Detectors that run in lockstep on the same frames (as in ``ioi compare``) may share one
    (``Detector(..., hearing=h)``): a frame (the same ``t`` and the same lists, not changed
    while the detectors step through it) is then associated once for all of them whenever
    their candidates agree (no track in a dropout, or the same ones at the same places);
    otherwise it is associated anew. Either way the result is :func:`associate`'s."""

    __slots__ = ("delta_l", "metric", "_frame", "_here", "_where", "_result")

    def __init__(self, delta_l: float, metric: str) -> None:
        self.delta_l, self.metric = delta_l, metric
        self._frame: tuple[float, Sequence[Person], Sequence[Sound]] | None = None
        self._here: set[str] = set()
        self._where: list[tuple[str, float, float, float]] = []
        self._result: tuple[list[Association], set[str]] = ([], set())

    def __call__(self, t: float, tracks: Mapping[str, Any], persons: Sequence[Person],
                 sounds: Sequence[Sound]) -> tuple[list[Association], set[str]]:
        """(associations, ids with speech) for the sounds of the frame at ``t``."""
        frame = self._frame
        if frame is not None and frame[0] == t and frame[1] is persons and frame[2] is sounds:
            # the frame seen last: the answer holds when the candidates are the same
            if len(self._where) == len(persons) and self._here.issuperset(tracks):
                return self._result  # nobody in a dropout, for this detector or the last
            where, here = _candidates(tracks, persons)
            if where == self._where:
                return self._result
        else:
            where, here = _candidates(tracks, persons)
        found = [localize(where, s, self.delta_l, self.metric) for s in sounds]
        self._frame, self._here, self._where = (t, persons, sounds), here, where
        self._result = found, {a.person for a in found if a.person is not None}
        return self._result


class _Track:
    """One person's last position and debounced cues (output, and when the raw cue began
    to differ from it; see :func:`debounce`)."""
    __slots__ = ("pos", "h", "hs", "f", "fs", "s", "ss")

    def __init__(self) -> None:
        self.pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.h = self.f = self.s = False
        self.hs: float | None = None
        self.fs: float | None = None
        self.ss: float | None = None


class Detector:
    """Detections to IoI events for one robot, with the machine of ``spec``."""

    def __init__(self, spec: Spec | Program, *, config: PerceptionConfig | None = None,
                 path_priority: Sequence[str] | None = None, hearing: Hearing | None = None) -> None:
        program = spec if isinstance(spec, Program) else Program(spec)
        names = program.input_names
        missing = [n for n in ("s", "f", "h") if n not in names]
        if missing:
            raise ValueError(f"spec {program.spec.name!r} lacks the input(s) {missing}; the "
                             f"detector feeds s (speech), f (frontal face) and h (tracked)")
        cfg = config or PerceptionConfig()
        if cfg.delta_l_deg is None:
            params = {p.name: p.value for p in program.spec.parameters}
            cfg = cfg.with_values({"delta_l_deg": params.get("delta_l", 15.0)})
        self.config = cfg
        assert cfg.delta_l_deg is not None
        if hearing is None:
            hearing = Hearing(cfg.delta_l_deg, cfg.metric)
        elif (hearing.delta_l, hearing.metric) != (cfg.delta_l_deg, cfg.metric):
            raise ValueError(f"hearing: delta_l {hearing.delta_l} deg and metric {hearing.metric!r} "
                             f"differ from this detector's {cfg.delta_l_deg} deg and {cfg.metric!r}")
        self.hearing = hearing
        self.program = program
        self.robot = Robot(program, path_priority=path_priority)
        self._bit_e = 1 << names.index("e") if "e" in names else 0
        # everything the per-frame code reads, in one tuple (one load per frame)
        self._consts = (1 << names.index("s"), 1 << names.index("f"), 1 << names.index("h"),
                        cfg.yaw_max_deg, cfg.pitch_max_deg, cfg.h_on, cfg.h_off, cfg.f_on,
                        cfg.f_off, cfg.s_on, cfg.s_off, cfg.delta_l_deg, cfg.metric)
        self._tracks: dict[str, _Track] = {}
        self.t = -math.inf
        self.last_associations: list[Association] = []

    @property
    def tracks(self) -> Collection[str]:
        return self._tracks.keys()

    def step(self, t: float, persons: Sequence[Mapping[str, Any] | Person] = (),
             sounds: Sequence[Mapping[str, Any] | Sound] = (), *, end: Collection[str] = ()
             ) -> list[Event | FocusEvent]:
        """One frame, persons and sounds as in ``ioi-trace`` (dicts, or Person/Sound values).

        It is validated first (a ValueError names the problem, and nothing changes).
        ``end``: ids whose interaction the application ends in this frame (the spec's input e).
        """
        t, ps, ss = check_frame({"t": t, "persons": list(persons), "sounds": list(sounds)}, self.t)
        return self.process(t, ps, ss, end=end)

    def process(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound], *,
                end: Collection[str] = ()) -> list[Event | FocusEvent]:
        """One frame already validated (by :func:`check_frame`, or read by a TraceReader)."""
        tracks = self._tracks
        (bs, bf, bh, yaw_max, pitch_max, h_on, h_off, f_on, f_off, s_on, s_off, _delta_l,
         _metric) = self._consts
        speaking = self._hear(t, tracks, persons, sounds)
        frame: dict[str, int] = {}
        e_bit = self._bit_e if end else 0
        for p in persons:
            pid = p.id
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _Track()
            tr.pos = p.position
            # each debouncer steps only when its raw cue differs from its output or a change
            # is pending (otherwise debounce() would return its inputs unchanged)
            if not tr.h or tr.hs is not None:
                tr.h, tr.hs = debounce(tr.h, tr.hs, True, t, h_on, h_off)
                if not tr.h:
                    continue
            # is_frontal(p, yaw_max, pitch_max), inlined on the hot path
            raw_f = p.frontal
            if raw_f is None:
                yaw = p.yaw_deg
                if yaw is None:
                    raw_f = False
                else:
                    pitch = p.pitch_deg
                    raw_f = -yaw_max <= yaw <= yaw_max and (pitch is None or -pitch_max <= pitch <= pitch_max)
            if raw_f is not tr.f or tr.fs is not None:
                tr.f, tr.fs = debounce(tr.f, tr.fs, raw_f, t, f_on, f_off)
            raw_s = pid in speaking
            if raw_s is not tr.s or tr.ss is not None:
                tr.s, tr.ss = debounce(tr.s, tr.ss, raw_s, t, s_on, s_off)
            bits = (bh | bf if tr.f else bh) | (bs if tr.s else 0)
            if e_bit and pid in end:
                bits |= e_bit
            frame[pid] = bits
        if len(tracks) > len(frame):  # tracks not seen in this frame (or not yet confirmed)
            here = {p.id for p in persons}
            gone = []
            for pid, tr in tracks.items():
                if pid in here:
                    continue
                tr.h, tr.hs = debounce(tr.h, tr.hs, False, t, h_on, h_off)
                if not tr.h:
                    gone.append(pid)
                    continue
                # not observed at all: no face evidence either way, so f holds while the
                # track's own dropout tolerance (h_off) runs
                tr.s, tr.ss = debounce(tr.s, tr.ss, pid in speaking, t, s_on, s_off)
                frame[pid] = (bh | bf if tr.f else bh) | (bs if tr.s else 0)
            for pid in gone:
                del tracks[pid]
        self.t = t
        return self.robot.step(t, frame)

    def _hear(self, t: float, tracks: Mapping[str, Any], persons: Sequence[Person],
              sounds: Sequence[Sound]) -> set[str] | tuple[()]:
        """Step 3 of the contract: associate the frame's sounds (eq. 1); the ids with speech."""
        if sounds:
            self.last_associations, speaking = self.hearing(t, tracks, persons, sounds)
            return speaking
        if self.last_associations:
            self.last_associations = []
        return ()

    def run(self, frames: Iterable[tuple[float, Sequence[Person], Sequence[Sound]]]
            ) -> Iterator[tuple[float, list[Event | FocusEvent]]]:
        """Offline: (t, events) for every frame of a validated stream (e.g. a TraceReader)."""
        for t, persons, sounds in frames:
            yield t, self.process(t, persons, sounds)
