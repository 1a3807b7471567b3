"""The detector: a frame of detections in, IoI decisions out.

Per-frame contract (``Detector.step(t, persons, sounds)``, the frame as in ``ioi-trace``):

1. the frame is validated (time non-decreasing, positions, faces, sounds);
2. every person seen updates their track's last position and raw face cue (``is_frontal``);
3. every sound is associated by eq. (1) with at most one person among the tracks in view
   (or within their dropout tolerance, at their last position); a sound associated with
   nobody (a radio, a TV) is recorded as rejected in ``last_associations`` and sets nobody's s;
4. each track's raw s, f, h go through its debouncers; a track whose debounced h is off is
   dropped (the robot then releases the person);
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

from .cues import Association, Debounce, PerceptionConfig, localize
from .trace import check_frame

__all__ = ["Detector"]


class _Track:
    __slots__ = ("pos", "h", "f", "s")

    def __init__(self, cfg: PerceptionConfig) -> None:
        self.pos: list[float] = [0.0, 0.0, 0.0]  # last seen position
        self.h = Debounce(cfg.h_on, cfg.h_off)
        self.f = Debounce(cfg.f_on, cfg.f_off)
        self.s = Debounce(cfg.s_on, cfg.s_off)


class Detector:
    """Detections to IoI events for one robot, with the machine of ``spec``."""

    def __init__(self, spec: Spec | Program, *, config: PerceptionConfig | None = None,
                 path_priority: Sequence[str] | None = None) -> None:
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
        self.program = program
        self.robot = Robot(program, path_priority=path_priority)
        self._bit = {n: 1 << names.index(n) for n in ("s", "f", "h")}
        self._bit_e = 1 << names.index("e") if "e" in names else 0
        self._tracks: dict[str, _Track] = {}
        self.t = -math.inf
        self.last_associations: list[Association] = []

    @property
    def tracks(self) -> Collection[str]:
        return self._tracks.keys()

    def step(self, t: float, persons: Sequence[Mapping[str, Any]] = (),
             sounds: Sequence[Mapping[str, Any]] = (), *, end: Collection[str] = ()
             ) -> list[Event | FocusEvent]:
        """One frame (validated first; ValueError names the problem). ``end``: ids whose
        interaction the application ends in this frame (the spec's input e)."""
        t, ps, ss = check_frame({"t": t, "persons": list(persons), "sounds": list(sounds)}, self.t)
        return self.process(t, ps, ss, end=end)

    def process(self, t: float, persons: list[dict[str, Any]], sounds: list[dict[str, Any]], *,
                end: Collection[str] = ()) -> list[Event | FocusEvent]:
        """One frame already validated by :func:`check_frame` (the trace reader does that)."""
        cfg = self.config
        tracks = self._tracks
        speaking: set[str] | tuple[()] = ()
        if sounds:  # eq. (1) over everyone in view, and those in a dropout at their last position
            where = [(p["id"], *p["position"]) for p in persons]
            if len(tracks) > len(persons) or any(p["id"] not in tracks for p in persons):
                here = {p["id"] for p in persons}
                where += [(pid, *tr.pos) for pid, tr in tracks.items() if pid not in here]
            delta_l = cfg.delta_l_deg
            assert delta_l is not None
            self.last_associations = [localize(where, s, delta_l, cfg.metric) for s in sounds]
            speaking = {a.person for a in self.last_associations if a.person is not None}
        elif self.last_associations:
            self.last_associations = []
        bs, bf, bh = self._bit["s"], self._bit["f"], self._bit["h"]
        yaw_max, pitch_max = cfg.yaw_max_deg, cfg.pitch_max_deg
        frame: dict[str, int] = {}
        for p in persons:
            pid = p["id"]
            tr = tracks.get(pid)
            if tr is None:
                tr = tracks[pid] = _Track(cfg)
            tr.pos = p["position"]
            # each debouncer is updated only when its raw input differs from its output or a
            # change is pending (otherwise Debounce.update would return at once)
            d = tr.h
            if not d.out or d.since is not None:
                d.update(t, True)
                if not d.out:
                    continue
            # is_frontal(p, yaw_max, pitch_max), inlined on the hot path
            raw_f = p.get("frontal")
            if raw_f is None:
                yaw = p.get("yaw_deg")
                if yaw is None:
                    raw_f = False
                else:
                    pitch = p.get("pitch_deg")
                    raw_f = -yaw_max <= yaw <= yaw_max and (pitch is None or -pitch_max <= pitch <= pitch_max)
            d = tr.f
            if raw_f is not d.out or d.since is not None:
                d.update(t, raw_f)
            bits = bh | bf if d.out else bh
            d = tr.s
            raw_s = pid in speaking
            if raw_s is not d.out or d.since is not None:
                d.update(t, raw_s)
            if d.out:
                bits |= bs
            if end and pid in end:
                bits |= self._bit_e
            frame[pid] = bits
        if len(tracks) > len(frame):  # tracks not seen in this frame (or not yet confirmed)
            here = {p["id"] for p in persons}
            gone = []
            for pid, tr in tracks.items():
                if pid in here:
                    continue
                if not tr.h.update(t, False):
                    gone.append(pid)
                    continue
                bits = bh
                if tr.f.update(t, False):
                    bits |= bf
                if tr.s.update(t, pid in speaking):
                    bits |= bs
                frame[pid] = bits
            for pid in gone:
                del tracks[pid]
        self.t = t
        return self.robot.step(t, frame)

    def run(self, frames: Iterable[tuple[float, list[dict[str, Any]], list[dict[str, Any]]]]
            ) -> Iterator[tuple[float, list[Event | FocusEvent]]]:
        """Offline: (t, events) for every frame of a validated stream (e.g. a TraceReader)."""
        for t, persons, sounds in frames:
            yield t, self.process(t, persons, sounds)
