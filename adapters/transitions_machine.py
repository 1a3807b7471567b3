"""The IoI spec as a ``transitions.Machine``, for users who already run that library.

The machine is built from the same spec file: one state per spec state, one
``tick`` transition per spec transition, with the spec's guard as the
transition's condition and the spec's timer restarts done in ``on_enter``
callbacks. Time is still injected: call :meth:`TransitionsIoI.step` with the
observation's timestamp (the adapter never uses ``transitions``' timeout
extension, which runs on ``threading.Timer`` and the wall clock).

One step triggers ``tick`` until no condition holds or the initial state is
entered, which is the core engine's step; a differential test checks that both
produce the same states and events on random observation streams.

Needs the optional dependency: ``pip install 'ioi-fsm[transitions]'``.
"""

from __future__ import annotations

import math
from typing import Any

from ioi_fsm import expr as ex
from ioi_fsm.engine import Event, Observation, Program, check_time
from ioi_fsm.spec import Spec

__all__ = ["TransitionsIoI"]


class TransitionsIoI:
    """One person's IoI machine running on the ``transitions`` library.

    ``self.machine`` is the ``transitions.Machine``; ``self.state`` its state.
    """

    def __init__(self, spec: Spec, *, person: str | None = None) -> None:
        try:
            from transitions import Machine as _TMachine
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("the transitions adapter needs the 'transitions' package: "
                              "pip install 'ioi-fsm[transitions]'") from exc
        self.spec = spec
        self.program = Program(spec)  # only for encoding observations
        self.person = person
        self.t = -math.inf
        self.bits = spec.absent_bits
        self._starts: list[float | None] = [None] * len(spec.timers)
        self._runs = [ex.compile_values(tm.runs_while) for tm in spec.timers]
        self._events: list[Event] = []
        self.state: str = spec.initial.name
        self.machine = _TMachine(model=self, states=[s.name for s in spec.states],
                                 initial=spec.initial.name, auto_transitions=False,
                                 ignore_invalid_triggers=True)
        for s in spec.states:
            resets = [tm.index for tm in spec.timers if s.name in tm.reset_on_enter]
            self.machine.get_state(s.name).add_callback("enter", self._resetter(resets))
        for tr in spec.transitions:
            self.machine.add_transition("tick", tr.source, tr.target,
                                        conditions=[self._condition(tr.guard)],
                                        before=[self._recorder(tr.name, tr.source, tr.target,
                                                               tr.path)])

    def _values(self) -> list[float]:
        return [0.0 if s is None else self.t - s for s in self._starts]

    def _condition(self, guard: ex.Expr) -> Any:
        f = ex.compile_values(guard)
        return lambda: f(self.bits, self._values())

    def _recorder(self, name: str, source: str, target: str, path: str | None) -> Any:
        goal = self.spec.goal.name
        timer_names = [tm.name for tm in self.spec.timers]

        def record() -> None:
            self._events.append(Event(self.person, self.t, source, target, name, path,
                                      target == goal, self.spec.decode(self.bits),
                                      dict(zip(timer_names, self._values()))))
        return record

    def _resetter(self, resets: list[int]) -> Any:
        def reset() -> None:
            for i in resets:
                self._starts[i] = self.t if self._runs[i](self.bits, ()) else None
        return reset

    def step(self, t: float, obs: Observation) -> tuple[Event, ...]:
        """One observation at time ``t``: update the timers, then tick to completion."""
        check_time(t, self.t, self.person)
        self.t = t
        self.bits = self.program.encode(obs)
        for i, run in enumerate(self._runs):
            if run(self.bits, ()):
                if self._starts[i] is None:
                    self._starts[i] = t
            else:
                self._starts[i] = None
        self._events = []
        initial = self.spec.initial.name
        for _ in range(len(self.spec.states)):
            if not self.tick() or self.state == initial:  # type: ignore[attr-defined]
                break
        return tuple(self._events)
