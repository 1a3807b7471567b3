"""The spec's invariants checked at run time on a real machine (a property monitor): the step
invariants with the model checker's own code (:mod:`ioi_fsm.verify`), the bounded-response and
fresh-evidence ones over the timestamps a runtime gives."""

from __future__ import annotations

from typing import Any

from . import expr as ex
from .engine import Event, Machine, Program, _scale_expr
from .verify import _check_step

__all__ = ["Monitor"]


class Monitor:
    """The spec's invariants checked at run time on a real machine (a property monitor).

    ``on_enter``, ``while_in`` and ``from`` invariants are checked on every step,
    with the same code the model checker uses. The bounded-response invariants
    are proved for frames at period ``dt``; pass that ``dt`` to check them too:
    a gap between frames longer than ``dt`` then restarts the window, and half
    a frame of slack absorbs the rounding of float timestamps. Fresh-evidence invariants
    are checked in seconds (the timers measure time at any frame rate).
    """

    def __init__(self, program: Program, *, dt: float | None = None) -> None:
        self.program = program
        self.dt = dt
        self._comp: dict[str, Any] = {}
        for i in program.spec.invariants:
            for attr in ("requires", "when", "holding"):
                e = getattr(i, attr)
                if e is not None:
                    self._comp[i.name + "." + attr] = ex.compile_values(
                        _scale_expr(e, program.time_unit))
        self._since: dict[str, float | None] = {i.name: None for i in program.spec.invariants
                                                if i.kind in ("response", "fresh")}
        self._last_t: float | None = None

    def step(self, machine: Machine, t: float, obs: Any) -> tuple[tuple[Event, ...], list[str]]:
        """Step ``machine`` and return (events, descriptions of any violated invariant)."""
        p = self.program
        bits = p.encode(obs)
        before = p.values_at_step(t, machine.starts, bits)
        mode = machine.mode
        events = machine.step(t, bits)
        after = list(machine.timers().values())
        end_state = machine.state
        bad = []
        gap = self._last_t is not None and self.dt is not None and t - self._last_t > self.dt * (1 + 1e-9)
        self._last_t = t
        for i in p.spec.invariants:
            if i.kind == "fresh":  # in seconds: the timers measure time, whatever the frame rate
                assert i.within is not None
                since = self._since[i.name]
                held = self._comp[i.name + ".holding"](bits, before)
                if not held:
                    since = None
                elif since is not None and t - since < i.within - 1e-9 and (
                        end_state == i.reaches or any(e.target == i.reaches for e in events)):
                    bad.append(f"{i.name}: {i.text} held since {i.state} was left at t={since:g}, and "
                               f"{i.reaches} was entered at t={t:g}, before {i.within:g} s")
                    since = None
                if held and p.states[mode] == i.state and end_state != i.state:
                    since = t
                self._since[i.name] = since
            elif i.kind != "response":
                msg = _check_step(i, self._comp, p, mode, bits, events, before, after, end_state)
                if msg:
                    bad.append(f"{i.name}: {msg}")
            elif self.dt is not None:
                assert i.within is not None
                since = None if gap else self._since[i.name]
                if not self._comp[i.name + ".holding"](bits, before) or end_state == i.reaches:
                    since = None
                else:
                    if since is None:
                        since = t
                    # half a frame of slack: rounded float timestamps may cross a
                    # threshold one frame late; the model checker's proof is exact
                    if t - since >= i.within + 0.5 * self.dt:
                        bad.append(f"{i.name}: {i.text} held from t={since:g} to t={t:g} without "
                                   f"reaching {i.reaches}")
                self._since[i.name] = since
        return events, bad
