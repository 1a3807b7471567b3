"""The part of a robot node that does not depend on the middleware (issue 15): messages in,
frames to the detector in time order, events out.

A ROS 1 or ROS 2 node (or any other runtime) hands every message it receives to a
:class:`NodeCore` with the message's own stamp: ``persons(stamp, persons)`` (one perception
frame), ``sounds(stamp, sounds)`` and ``given(stamp, name, ids)`` (the application's inputs,
such as ``e``). Decisions use these stamps only, never the computer's clock:

* **reordering**: a frame is held until a message stamped ``reorder_s`` later has arrived
  (or :meth:`NodeCore.flush`), so that sounds and frames that arrive out of order are put
  together in order; a message stamped before the last frame handed on is *late*: dropped and
  counted;
* **sounds** go to the frame they precede by at most ``sound_hold_s`` (the newest of them;
  an onset only once, as ``ioi merge`` does);
* **bounded**: at most ``max_pending`` frames wait; beyond, the oldest is handed on at once
  (counted as ``forced``);
* **time jumps**: a frame stamped more than ``jump_s`` before the last one (a bag replayed in
  a loop) resets the detector (a fresh one from ``make_detector``), and says so (``resets``);
* **malformed** messages (what ``frame.check_frame`` refuses) are counted and passed to
  ``on_error``, never raised.

A frame may carry its own sounds (``persons(stamp, persons, sounds)``: a ROS4HRI voice is
placed with the persons); then the sound messages are not consulted for it.

``on_events(t, events)`` gets each frame's events; ``on_frame(t, events)`` is called after
every frame (a node that publishes a state per frame). ``clock`` (a callable in seconds; the
runtime's) is used only to measure how long a frame took from its arrival to its events
(``diagnostics()["latency_ms"]``). No threads: the runtime calls in from its own.
"""

from __future__ import annotations

import bisect
import statistics
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ioi_fsm.perception.errors import FrameError
from ioi_fsm.perception.frame import Person, Sound, check_frame

__all__ = ["NodeCore", "NodeSettings"]


@dataclass(frozen=True)
class NodeSettings:
    reorder_s: float = 0.1        # how long a frame waits for later messages
    sound_hold_s: float = 0.3     # a sound belongs to the frame it precedes by at most this
    max_pending: int = 300        # frames waiting at most (10 s at 30 Hz)
    jump_s: float = 1.0           # a frame this far before the last one: the time jumped back

    def __post_init__(self) -> None:
        for name in ("reorder_s", "sound_hold_s", "jump_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 <= v < 1e6):
                raise ValueError(f"{name} must be a number of seconds >= 0, got {v!r}")
        if not (isinstance(self.max_pending, int) and self.max_pending >= 1):
            raise ValueError(f"max_pending must be a whole number >= 1, got {self.max_pending!r}")


@dataclass
class _Pending:
    t: float
    persons: list[Person]
    arrived: float | None
    sounds: list[Sound] | None = None
    given: dict[str, list[str]] = field(default_factory=dict)


def _frame_time(p: _Pending) -> float:
    return p.t


def _stamp(block: tuple[float, list[Sound]]) -> float:
    return block[0]


def _stamp3(item: tuple[float, str, list[str]]) -> float:
    return item[0]


class NodeCore:
    def __init__(self, make_detector: Callable[[], Any], *, settings: NodeSettings | None = None,
                 on_events: Callable[[float, list[Any]], None] | None = None,
                 on_error: Callable[[str], None] | None = None,
                 on_frame: Callable[[float, list[Any]], None] | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.make_detector = make_detector
        self.detector = make_detector()
        self.settings = settings or NodeSettings()
        self.on_events, self.on_error, self.on_frame, self.clock = on_events, on_error, on_frame, clock
        self._given_next: list[tuple[float, str, list[str]]] = []   # for a frame not yet received
        self._pending: list[_Pending] = []           # sorted by t
        self._sounds: list[tuple[float, list[Sound]]] = []   # sorted by stamp
        self._given_sound: Any = None
        self._latest = float("-inf")                 # the newest stamp seen on any input
        self._last_out: float | None = None          # the last frame handed on
        self._latency: deque[float] = deque(maxlen=1000)
        self.counts = {"persons": 0, "sounds": 0, "given": 0, "frames": 0, "late": 0, "malformed": 0,
                       "forced": 0, "resets": 0, "events": 0, "detector_errors": 0}

    # ------------------------------------------------------------------ inputs

    def persons(self, stamp: float, persons: Sequence[Any], sounds: Sequence[Any] | None = None, *,
                arrived: float | None = None) -> None:
        """One perception frame (``Person`` values, or mappings as in an ioi-trace), with its
        own ``sounds`` when the runtime places them (else the sound messages give them);
        ``arrived``: when the runtime received it, on ``clock`` (default: now)."""
        try:
            t, ps, ss = check_frame({"t": stamp, "persons": list(persons), "sounds": list(sounds or ())})
        except FrameError as exc:
            return self.malformed(f"persons at {stamp!r}: {exc}")
        if self._is_late(t):
            return None
        if self._last_out is not None and t < self._last_out - self.settings.jump_s:
            self._reset(t)
        self.counts["persons"] += 1
        if arrived is None and self.clock is not None:
            arrived = self.clock()
        pending = _Pending(t, list(ps), arrived,
                           sounds=None if sounds is None else list(ss))
        while self._given_next and self._given_next[0][0] <= t:
            _at, name, ids = self._given_next.pop(0)
            pending.given.setdefault(name, []).extend(ids)
        bisect.insort_right(self._pending, pending, key=_frame_time)
        self._advance(t)
        return None

    def sounds(self, stamp: float, sounds: Sequence[Any]) -> None:
        """The sound sources localized at ``stamp``."""
        try:
            t, _, ss = check_frame({"t": stamp, "sounds": list(sounds)})
        except FrameError as exc:
            return self.malformed(f"sounds at {stamp!r}: {exc}")
        if self._is_late(t):
            return None
        self.counts["sounds"] += 1
        bisect.insort_right(self._sounds, (t, list(ss)), key=_stamp)
        self._advance(t)
        return None

    def given(self, stamp: float, name: str, ids: Sequence[str]) -> None:
        """The application's input ``name`` (e.g. ``e``) for these persons, from ``stamp`` on:
        it goes with the first frame at or after it (waiting for one if none has come)."""
        if not isinstance(name, str) or not all(isinstance(i, str) for i in ids):
            return self.malformed(f"given at {stamp!r}: a name and person ids (strings)")
        if self._is_late(float(stamp)):
            return None
        self.counts["given"] += 1
        target = next((p for p in self._pending if p.t >= stamp), None)
        if target is None:
            if len(self._given_next) >= self.settings.max_pending:
                self.counts["forced"] += 1
                self._given_next.pop(0)
            bisect.insort_right(self._given_next, (float(stamp), name, list(ids)), key=_stamp3)
            return None
        target.given.setdefault(name, []).extend(ids)
        self._advance(float(stamp))
        return None

    def flush(self) -> None:
        """Hand on every waiting frame (at the end of a recording, or when inputs stop)."""
        while self._pending:
            self._emit(self._pending.pop(0))

    # ------------------------------------------------------------------ the flow

    def _is_late(self, t: float) -> bool:
        last = self._last_out
        if last is not None and last - self.settings.jump_s <= t < last:
            self.counts["late"] += 1
            return True
        return False

    def malformed(self, why: str) -> None:
        """Count a message the runtime could not read (and pass ``why`` to ``on_error``)."""
        self.counts["malformed"] += 1
        if self.on_error is not None:
            self.on_error(why)

    def _reset(self, t: float) -> None:
        """The stamps went back in time: everything waiting goes first, then a fresh detector."""
        self.flush()
        self.detector = self.make_detector()
        self._sounds.clear()
        self._given_next.clear()
        self._last_out = None
        self._latest = t
        self.counts["resets"] += 1
        if self.on_error is not None:
            self.on_error(f"time went back to {t:.3f}: the detector starts afresh")

    def _advance(self, t: float) -> None:
        self._latest = max(self._latest, t)
        s = self.settings
        while self._pending and (self._pending[0].t <= self._latest - s.reorder_s
                                 or len(self._pending) > s.max_pending):
            if self._pending[0].t > self._latest - s.reorder_s:
                self.counts["forced"] += 1
            self._emit(self._pending.pop(0))

    def _sounds_for(self, t: float) -> list[Sound]:
        """The newest sounds stamped in (t - hold, t]; their onsets only once."""
        i = bisect.bisect_right(self._sounds, t, key=_stamp) - 1
        chosen: list[Sound] = []
        if i >= 0 and t - self._sounds[i][0] <= self.settings.sound_hold_s:
            block = self._sounds[i]
            chosen = block[1]
            if self._given_sound is block:
                import msgspec
                chosen = [msgspec.structs.replace(x, onset=False) if x.onset else x for x in chosen]
            self._given_sound = block
        # what is older than the hold behind this frame can no longer be used
        hold = self.settings.sound_hold_s
        while self._sounds and self._sounds[0][0] < t - hold and self._sounds[0] is not self._given_sound:
            self._sounds.pop(0)
        return chosen

    def _emit(self, p: _Pending) -> None:
        sounds = self._sounds_for(p.t) if p.sounds is None else p.sounds
        try:
            events = (self.detector.process(p.t, p.persons, sounds, given=p.given) if p.given
                      else self.detector.process(p.t, p.persons, sounds))
        except Exception as exc:  # noqa: BLE001 - a runtime must go on: say so, start afresh
            self.counts["detector_errors"] += 1
            self.detector = self.make_detector()
            if self.on_error is not None:
                self.on_error(f"the detector failed at {p.t:.3f} ({type(exc).__name__}: {str(exc)[:120]}); "
                              "it starts afresh")
            events = []
        self._last_out = p.t
        self.counts["frames"] += 1
        self.counts["events"] += len(events)
        if self.clock is not None and p.arrived is not None:
            self._latency.append(1000.0 * (self.clock() - p.arrived))
        if events and self.on_events is not None:
            self.on_events(p.t, events)
        if self.on_frame is not None:
            self.on_frame(p.t, events)

    @property
    def last_frame(self) -> float | None:
        """The stamp of the last frame handed on (None: none yet)."""
        return self._last_out

    def resume(self, last_frame: float | None) -> None:
        """Go on after a restart (the detector restored from a snapshot): frames stamped
        before ``last_frame`` are late, as they were before the restart."""
        self._last_out = last_frame
        if last_frame is not None:
            self._latest = max(self._latest, last_frame)

    def diagnostics(self) -> dict[str, Any]:
        """Counts, what waits, and the latency from a frame's arrival to its events (ms)."""
        lat = sorted(self._latency)
        return {**self.counts, "pending": len(self._pending), "sound_messages_held": len(self._sounds),
                "latency_ms": None if not lat else {"median": statistics.median(lat),
                                                    "p99": lat[min(len(lat) - 1, int(0.99 * len(lat)))]}}
