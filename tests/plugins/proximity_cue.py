"""A made-up cue, ``n``: the person stands within ``NEAR_M`` metres of the robot. One module,
one registration; a spec that names the input ``n`` gets it from the detectors."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from ioi_fsm.perception.frame import Person
from ioi_fsm.perception.frontend.cues import register_cue

NEAR_M = 2.0


class Near:
    kind: ClassVar[Literal["person"]] = "person"
    absent: ClassVar[Literal["off", "unobserved"]] = "unobserved"
    debounce: ClassVar[tuple[float, float]] = (0.0, 0.3)

    def __init__(self, config: Any, **_: Any) -> None:
        pass

    def __call__(self, p: Person) -> bool:
        x, y, _z = p.position
        return math.hypot(x, y) <= NEAR_M


register_cue("n", Near)
