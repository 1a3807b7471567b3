"""Several people: one machine per tracked person, and the robot-level view.

Per-frame contract (``Robot.step(t, frame)``):

1. ``frame`` maps each person seen in this frame to their observation. A person
   the robot knows but who is missing from the frame is stepped as *absent*
   (inputs at their defaults, the presence input false).
2. Every machine is stepped at ``t``, in the order of the person ids (so the
   result never depends on the order of the mapping).
3. A person who is absent and back in the initial state is released: their
   machine is dropped. The loader proved that a lost person returns to the
   initial state in one step and that a fresh machine would behave exactly like
   the released one, so memory stays proportional to the people in view.
4. Arbitration: the robot attends to one person at a time, the *focus*. It is
   kept by its holder while they stay in the goal state (IoI). When it is free,
   it goes to the person in the goal state who entered it first; ties within
   one step go to the better path (``path_priority``, default the order in which
   paths first appear in the spec: audio before vision), then to the person
   tracked longest, then to the smallest id. Changes come out as
   :class:`FocusEvent`.

The robot-level state is the paper's single robot state: the goal state when
someone holds the focus, else the most advanced state of any person (states
rank in the order the spec lists them), else the initial state.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .engine import Event, Machine, Observation, Program, _finite_time, check_time
from .errors import ObservationError, SnapshotError, excerpt
from .spec import Spec

__all__ = ["Robot", "FocusEvent"]


@dataclass(frozen=True, slots=True)
class FocusEvent:
    """The person the robot attends to changed (``person`` None: nobody)."""
    t: float
    person: str | None
    previous: str | None
    path: str | None

    def to_json(self) -> dict[str, Any]:
        return {"t": self.t, "focus": self.person, "previous": self.previous, "path": self.path}


class Robot:
    """Machines for every person in view, released when they are gone."""

    def __init__(self, program: Program | Spec, *, path_priority: Sequence[str] | None = None) -> None:
        if isinstance(program, Spec):
            program = Program(program)
        self.program = program
        if path_priority is None:
            path_priority = []
            for p in program.tr_path:
                if p is not None and p not in path_priority:
                    path_priority.append(p)
        self.path_priority = tuple(path_priority)
        self._rank = {p: i for i, p in enumerate(self.path_priority)}
        self.t = float("-inf")
        self._machines: dict[str, Machine] = {}
        self._pairs: list[tuple[str, Machine]] = []  # sorted(self._machines.items()), kept up to date
        self._first_seen: dict[str, float] = {}
        self._entered: dict[str, tuple[float, str | None]] = {}  # in goal: (time, path)
        self.focus: str | None = None
        # The quiet shortcut: the last frame (a copy, when all its values are bit masks) and the
        # earliest quiet time of the machines after it; the same frame again before then
        # would take every machine's own quiet path (the engine's), fire nothing and release
        # nobody, so it is skipped; the machines' times are brought up to date when read.
        self._last: dict[str, Observation] | None = None
        self._quiet = float("-inf")
        self._lag = False

    # ----------------------------------------------------------------- views

    @property
    def persons(self) -> Mapping[str, str]:
        """Current state of every person held (in view, or lost this very frame)."""
        return {pid: m.state for pid, m in sorted(self._machines.items())}

    def machine(self, person: str) -> Machine:
        if self._lag:
            self._sync()
        return self._machines[person]

    def _sync(self) -> None:
        """Bring every machine's time up to the robot's (after quiet steps it skipped)."""
        for m in self._machines.values():
            m.t = self.t
        self._lag = False

    def __len__(self) -> int:
        return len(self._machines)

    @property
    def state(self) -> str:
        p = self.program
        if self.focus is not None:
            return p.states[p.goal]
        mode = max((m.mode for m in self._machines.values()), default=p.initial)
        return p.states[mode]

    # ----------------------------------------------------------------- stepping

    def _checked(self, frame: Mapping[str, Observation]) -> dict[str, int]:
        """Every observation of a frame encoded (an ObservationError naming the person, before
        anything changes)."""
        out = {}
        for pid, o in frame.items():
            try:
                out[pid] = self.program.encode(o)
            except ObservationError as exc:
                raise ObservationError(f"person {pid!r}: {exc}") from None
        return out

    def step(self, t: float, frame: Mapping[str, Observation]) -> list[Event | FocusEvent]:
        """Step every known and every newly seen person at time ``t``. The whole frame is
        validated first: a bad observation of one person raises before any machine moves."""
        try:  # check_time(t, self.t), inlined on the hot path
            ok = t >= self.t and t - t == 0
        except TypeError:
            ok = False
        if not ok:
            check_time(t, self.t)
        if t < self._quiet and frame == self._last:
            self.t = t
            self._lag = True
            return []
        p = self.program
        n_bits = p.n_bits
        for o in frame.values():  # the whole frame is checked before any machine moves
            if type(o) is not int or not 0 <= o < n_bits:
                frame = self._checked(frame)
                break
        machines = self._machines
        absent = p.absent_bits
        out: list[Event | FocusEvent] = []
        gone: list[str] = []
        if frame.keys() == machines.keys():  # the usual frame: the same people as before
            for pid, m in self._pairs:
                events = m.step(t, frame[pid])
                if events:
                    out.extend(events)
                    self._note(pid, m, events, t)
        else:
            new = frame.keys() - machines.keys()
            bad = next((pid for pid in new if not isinstance(pid, str)), None)
            if bad is not None:
                raise TypeError(f"person ids must be strings, got {bad!r}")
            for pid in new:
                machines[pid] = Machine(p, person=pid, t=t)
                self._first_seen[pid] = t
            self._sort()
            initial = p.initial
            for pid, m in self._pairs:
                events = m.step(t, frame.get(pid, absent))
                if events:
                    out.extend(events)
                    self._note(pid, m, events, t)
                if m.mode == initial and pid not in frame:
                    gone.append(pid)
        self.t = t
        self._lag = False
        if gone:
            for pid in gone:
                del machines[pid]
                del self._first_seen[pid]
            self._sort()
        if self.focus is not None and self.focus not in self._entered:
            out.append(FocusEvent(t, None, self.focus, None))
            self.focus = None
        if self.focus is None and self._entered:
            winner = min(self._entered, key=self._priority)
            out.append(FocusEvent(t, winner, None, self._entered[winner][1]))
            self.focus = winner
        if all(type(v) is int for v in frame.values()):
            self._last = dict(frame)
            self._quiet = min((m.quiet for m in machines.values()), default=float("inf"))
        else:
            self._last, self._quiet = None, float("-inf")
        return out

    def _sort(self) -> None:
        self._pairs = [(pid, self._machines[pid]) for pid in sorted(self._machines)]

    def _note(self, pid: str, m: Machine, events: tuple[Event, ...], t: float) -> None:
        """Keep track of who is in the goal state, and since when, by which path."""
        was = pid in self._entered
        now = m.mode == self.program.goal
        if now and not was:
            ev = next(e for e in reversed(events) if e.detected)
            self._entered[pid] = (t, ev.path)
        elif was and not now:  # a step cannot leave and re-enter a state
            del self._entered[pid]

    def _priority(self, pid: str) -> tuple[float, int, float, str]:
        entered, path = self._entered[pid]
        return (entered, self._rank.get(path or "", len(self._rank)), self._first_seen[pid], pid)

    # ----------------------------------------------------------------- snapshots

    def snapshot(self) -> dict[str, Any]:
        if self._lag:
            self._sync()
        return {"format": "ioi-robot", "version": 1, "spec": self.program.spec.name,
                "digest": self.program.spec.digest,
                "t": None if self.t == float("-inf") else self.t, "focus": self.focus,
                "path_priority": list(self.path_priority),
                "persons": [{"machine": m.snapshot(), "first_seen": self._first_seen[pid],
                             "entered": list(self._entered[pid]) if pid in self._entered else None}
                            for pid, m in sorted(self._machines.items())]}

    @classmethod
    def restore(cls, program: Program, data: Mapping[str, Any]) -> Robot:
        try:
            if data.get("format") != "ioi-robot" or data.get("version") != 1:
                raise SnapshotError("not an ioi-robot v1 snapshot")
            prio = data["path_priority"]
            if not isinstance(prio, list) or not all(isinstance(x, str) for x in prio):
                raise SnapshotError(f"path_priority {prio!r} is not a list of path names")
            r = cls(program, path_priority=prio)
            t = data["t"]
            if t is not None and not _finite_time(t):
                raise SnapshotError(f"t {t!r} is not a finite time in seconds")
            r.t = float("-inf") if t is None else t
            for item in data["persons"]:
                m = Machine.restore(program, item["machine"])
                if not isinstance(m.person, str):
                    raise SnapshotError("a robot snapshot holds a machine without a person id")
                if m.person in r._machines:
                    raise SnapshotError(f"person {m.person!r} appears twice")
                if m.t > r.t:
                    raise SnapshotError(f"person {m.person!r} was stepped at t={m.t!r}, after the "
                                        f"robot's t={t!r}")
                seen, entered = item["first_seen"], item["entered"]
                in_goal = m.mode == program.goal
                if not _finite_time(seen) or seen > r.t:
                    raise SnapshotError(f"person {m.person!r}: first_seen {seen!r} is not a time at "
                                        f"or before t={t!r}")
                if entered is None and in_goal:
                    raise SnapshotError(f"person {m.person!r} is in the goal state without its "
                                        f"entry time (entered)")
                r._machines[m.person] = m
                r._first_seen[m.person] = seen
                if entered is not None:
                    if (not isinstance(entered, list) or len(entered) != 2 or not _finite_time(entered[0])
                            or entered[0] > r.t or not (entered[1] is None or isinstance(entered[1], str))):
                        raise SnapshotError(f"person {m.person!r}: entered {entered!r} is not "
                                            f"[time at or before t, path]")
                    if not in_goal:
                        raise SnapshotError(f"person {m.person!r} has an entry time but is not in the "
                                            f"goal state")
                    r._entered[m.person] = (entered[0], entered[1])
            r._sort()
            r.focus = data["focus"]
            if r.focus is not None and (not isinstance(r.focus, str) or r.focus not in r._entered):
                raise SnapshotError(f"focus {r.focus!r} is not a person in the goal state")
        except (KeyError, TypeError, IndexError, AttributeError) as exc:
            raise SnapshotError(f"malformed robot snapshot: {excerpt(repr(exc))}") from None
        return r
