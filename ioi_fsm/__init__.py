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
