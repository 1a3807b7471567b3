"""IoI: initiation-of-interaction detection as a formally specified state machine.

The core of Yun et al.'s framework: a declarative spec (``spec/*.yaml``) of the
paper's four-state model (with the extensions of docs/model.md), validated when
loaded, compiled into a fast deterministic engine, and model-checked against the
invariants the spec declares.

>>> from ioi_fsm import builtin_spec, Machine
>>> spec = builtin_spec("ioi")
>>> m = Machine(spec, person="alice")
>>> [e.target for e in m.step(0.0, {"s": True, "f": True, "h": True})]
['vocal_attention', 'visual_attention', 'ioi']
>>> m.state
'ioi'
"""

from typing import TYPE_CHECKING

# The names below load on first use (PEP 562), so that ``import ioi_fsm`` costs nothing and
# the ``ioi`` command can catch a Ctrl-C while its modules load (ioi_fsm.entry).
_WHERE = {
    "Event": "engine", "Machine": "engine", "MachineState": "engine", "Observation": "engine",
    "Program": "engine", "advance": "engine",
    "EngineError": "errors", "GuardError": "errors", "IoIError": "errors", "LivelockError": "errors",
    "ObservationError": "errors", "OverlapError": "errors", "SnapshotError": "errors",
    "SpecError": "errors", "SpecFormatError": "errors", "StructureError": "errors",
    "TimeWentBackwards": "errors",
    "Monitor": "monitor", "FocusEvent": "robot", "Robot": "robot",
    "Spec": "spec", "builtin_spec": "spec", "load_spec": "spec", "parse_spec": "spec",
    "Report": "verify", "verify": "verify",
}

if TYPE_CHECKING:   # what a type checker and a reader see: the same names, from the same modules
    from .engine import Event, Machine, MachineState, Observation, Program, advance
    from .errors import (
        EngineError,
        GuardError,
        IoIError,
        LivelockError,
        ObservationError,
        OverlapError,
        SnapshotError,
        SpecError,
        SpecFormatError,
        StructureError,
        TimeWentBackwards,
    )
    from .monitor import Monitor
    from .robot import FocusEvent, Robot
    from .spec import Spec, builtin_spec, load_spec, parse_spec
    from .verify import Report, verify


def __getattr__(name: str) -> object:
    """The public name ``name`` from its module, imported on first use."""
    if name in _WHERE:
        import importlib
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


__version__ = "0.1.0"

__all__ = [
    "Spec", "load_spec", "parse_spec", "builtin_spec",
    "Program", "Machine", "MachineState", "Event", "Observation", "advance",
    "Robot", "FocusEvent",
    "verify", "Report", "Monitor",
    "IoIError", "SpecError", "SpecFormatError", "GuardError", "StructureError", "OverlapError",
    "LivelockError", "EngineError", "TimeWentBackwards", "ObservationError", "SnapshotError",
    "__version__",
]
