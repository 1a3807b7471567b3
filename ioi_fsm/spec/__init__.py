"""Loading and validating a machine spec (``spec/*.yaml``).

A spec is data: it is read with :func:`yaml.compose` under the safe loader
(nothing is constructed but plain scalars), guards go through
:mod:`ioi_fsm.expr`, and the whole machine is validated when it is loaded:

* one initial state and one goal state; every target known; no self-loops;
* every state reachable from the initial state and able to return to it (no trap);
* every guard satisfiable, and for each source state the guards mutually exclusive
  over every valuation of the inputs and every region of the timers, so the
  order of transitions never decides (staying put is the only default);
* a step always ends (no chain of transitions within one step revisits a state);
* a person who is lost returns to the initial state in one step, so the robot
  can release them.

The file format is described in ``docs/spec-format.md``. The modules, each importing
only from those listed before it:

* :mod:`~ioi_fsm.spec.model`: the value types (:class:`Spec`, :class:`Input`,
  :class:`Parameter`, :class:`Timer`, :class:`State`, :class:`Transition`,
  :class:`Invariant`, :class:`Analysis`) and the constants ``FORMAT``, ``VERSION``,
  ``INVARIANT_KINDS``;
* :mod:`~ioi_fsm.spec.yaml_source`: the YAML text as plain values that keep their line
  numbers, and the typed field reader that words every error as ``FILE:LINE: WHERE``
  (including how YAML 1.1 booleans such as ``off`` are read where a name is expected);
* :mod:`~ioi_fsm.spec.regions`: the timer-region discretization (:func:`timer_constants`,
  :func:`region_values`, :func:`runs_mask`, :func:`timer_valuations`,
  :func:`live_timers`), shared with the engine and the model checker;
* :mod:`~ioi_fsm.spec.stays`: the readable stay-put descriptions of ``Analysis.stay_put``;
* :mod:`~ioi_fsm.spec.analysis`: the load-time proofs (structure, exclusive and
  satisfiable guards, terminating steps, release of lost persons);
* :mod:`~ioi_fsm.spec.loader`: :func:`parse_spec`, :func:`load_spec`,
  :func:`builtin_spec` and ``BUILTIN_SPECS``.
"""

from __future__ import annotations

from .loader import BUILTIN_SPECS, builtin_spec, load_spec, parse_spec
from .model import (
    FORMAT,
    INVARIANT_KINDS,
    VERSION,
    Analysis,
    Input,
    Invariant,
    Parameter,
    Spec,
    State,
    Timer,
    Transition,
)
from .regions import live_timers, region_values, runs_mask, timer_constants, timer_valuations

__all__ = ["Spec", "Input", "Parameter", "Timer", "State", "Transition", "Invariant",
           "Analysis", "load_spec", "parse_spec", "builtin_spec", "BUILTIN_SPECS", "INVARIANT_KINDS",
           "FORMAT", "VERSION", "timer_constants", "region_values", "runs_mask", "timer_valuations",
           "live_timers"]
