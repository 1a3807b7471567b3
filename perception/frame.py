"""The frame contract: what one frame of perception holds, as typed values.

A frame is ``(t, persons, sounds)`` (a :class:`Frame`): the time in seconds, the tracked
people (:class:`Person`) and the localized sounds (:class:`Sound`), in the robot frame
(metres, robot at the origin, x forward, y left, z up: REP 103). Ground truth, where a
recording has it, is a list of :class:`Truth` intervals. Every source of frames (a trace
file, an importer, a camera, a ROS subscriber) produces these values, and every detector
consumes them; :func:`check_frame` validates a frame given as plain Python objects.

The values are msgspec structs, so a trace line is decoded and validated into them in C.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Annotated, Any, Literal, NamedTuple

from .errors import FrameError

try:
    import msgspec
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("ioi_fsm.perception needs msgspec: pip install 'ioi-fsm[perception]'") from exc

__all__ = ["Person", "Sound", "Truth", "CueTruth", "Frame", "AnyFrame", "Detection", "check_frame",
           "frame_given", "elapsed", "TRUTH_KINDS"]

TRUTH_KINDS = ("speak_and_look", "look")

# A finite number: JSON has no NaN or infinity, and out-of-range exponents are refused.
Fin = Annotated[float, msgspec.Meta(ge=-1.7e308, le=1.7e308)]
Prob = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Id = Annotated[str, msgspec.Meta(min_length=1)]



class Person(msgspec.Struct, gc=False):
    """A tracked person in one frame; no face fields (or null) means no face was seen."""
    id: Id
    position: tuple[Fin, Fin, Fin]
    frontal: bool | None = None
    yaw_deg: Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)] | None = None     # 0: facing the robot
    pitch_deg: Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)] | None = None


class Sound(msgspec.Struct, gc=False):
    """A sound source: a bearing (with an optional elevation) or a direction vector."""
    azimuth_deg: Fin | None = None
    elevation_deg: Fin | None = None
    power: Fin | None = None
    direction: tuple[Fin, Fin, Fin] | None = None
    source_id: int | str | None = None  # the sound localizer's id of the source (kept across blocks)
    onset: bool | None = None           # True on the first block of a source (``ioi ssl``)
    speech_prob: Prob | None = None     # how likely the source is speech (``ioi ssl --vad``)


class _TruthRecord(msgspec.Struct, gc=False):
    person: Id
    start: Fin
    end: Fin
    kind: Literal["speak_and_look", "look"]


class _CueRecord(msgspec.Struct, gc=False):
    person: Id
    input: Id
    start: Fin
    end: Fin


class _EndRecord(msgspec.Struct, gc=False):
    frames: Annotated[int, msgspec.Meta(ge=0)]
    truths: Annotated[int, msgspec.Meta(ge=0)] = 0
    cues: Annotated[int, msgspec.Meta(ge=0)] = 0


class Line(msgspec.Struct, gc=False):
    t: Fin | None = None
    persons: list[Person] | None = None
    sounds: list[Sound] | None = None
    truth: _TruthRecord | None = None
    cue: _CueRecord | None = None
    end: _EndRecord | None = None             # the last line of a trace written with a trailer
    given: dict[Id, list[Id]] | None = None   # the application's inputs: name -> person ids




@dataclass(frozen=True)
class Detection:
    """What a detector decided: an IoI of ``person`` at ``t`` by ``path`` (audio or vision)."""
    person: str | None
    t: float
    path: str | None


def elapsed(dt: float) -> float:
    """The time between two frames as the detectors use it: rounded to whole nanoseconds, so
    that frames at a steady rate (``t = k / 30``, whose float differences vary in the last
    bits) share one elapsed time (the filters' exp() and exact fixed points). A gap beyond
    1e9 s (32 years) is returned as it is: nanoseconds mean nothing there."""
    if dt >= 1e9:
        return dt
    return int(dt * 1e9 + 0.5) * 1e-9


class Frame(NamedTuple):
    """One frame: what a :class:`~ioi_fsm.perception.io.sources.FrameSource` yields (a plain
    ``(t, persons, sounds)`` tuple is accepted wherever a Frame is)."""
    t: float
    persons: list[Person]
    sounds: list[Sound]


# What a source yields for one frame: (t, persons, sounds), or (t, persons, sounds, given)
# where the application gave inputs in that frame (``given``: input name -> person ids).
AnyFrame = (tuple[float, list[Person], list[Sound]]
            | tuple[float, list[Person], list[Sound], dict[str, list[str]]])


@dataclass(frozen=True)
class Truth:
    """A ground-truth interval: ``person`` is initiating interaction from ``start`` to ``end``."""
    person: str
    start: float
    end: float
    kind: str
    line: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"truth": {"person": self.person, "start": self.start, "end": self.end,
                          "kind": self.kind}}


@dataclass(frozen=True)
class CueTruth:
    """A cue's true state: the spec input ``input`` (``s``, ``f``, ``h``) truly holds for
    ``person`` from ``start`` to ``end`` (inclusive), whatever its detector reported. A trace
    with cue truths for an input labels it for every person: outside the intervals it is
    false. ``ioi fit`` counts the detectors' errors against them."""
    person: str
    input: str
    start: float
    end: float
    line: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"cue": {"person": self.person, "input": self.input, "start": self.start, "end": self.end}}


def check_rest(line: Line, previous_t: float) -> None:
    """What the typed decoder cannot say: time order, unique ids, a sound's direction."""
    t = line.t
    assert t is not None
    if t < previous_t:
        raise FrameError(f"time went backwards: t={t!r} after t={previous_t!r}")
    persons = line.persons
    if persons is not None and len(persons) > 1 and (
            persons[0].id == persons[1].id if len(persons) == 2
            else len({p.id for p in persons}) != len(persons)):
        seen: set[str] = set()
        for k, p in enumerate(persons):
            if p.id in seen:
                raise FrameError(f"persons[{k}]: id {p.id!r} appears twice in one frame")
            seen.add(p.id)
    if line.sounds:
        for k, snd in enumerate(line.sounds):
            if snd.azimuth_deg is None:
                d = snd.direction
                if d is None:
                    raise FrameError(f"sounds[{k}] needs 'azimuth_deg' or 'direction'")
                if not math.hypot(*d) >= 1e-9:
                    raise FrameError(f"sounds[{k}]: 'direction' must not be (nearly) all 0: its length is "
                                     f"{math.hypot(*d):.3g}")
            elif snd.direction is not None:
                raise FrameError(f"sounds[{k}]: give 'azimuth_deg' or 'direction', not both")


def check_frame(obj: Any, previous_t: float = -math.inf) -> tuple[float, list[Person], list[Sound]]:
    """Validate one frame given as Python objects (a dict as in the trace, or a mapping with
    Person/Sound values); return (t, persons, sounds) or raise FrameError naming the problem.
    A ``given`` entry (the application's inputs, such as ``{"e": ["p1"]}``) is validated
    too; :func:`frame_given` returns it."""
    try:
        line = msgspec.convert(obj, Line)
    except msgspec.ValidationError as exc:
        raise FrameError(_why(exc, obj)) from None
    if line.t is None:
        raise FrameError("missing 't' (a frame needs its time in seconds)")
    # msgspec passes Person and Sound instances through unchecked: their fields (a NaN
    # position, a yaw of 500 deg) get the same checks as a trace line's, here
    for field_name, items in (("persons", line.persons), ("sounds", line.sounds)):
        for k, item in enumerate(items or ()):
            if isinstance(item, Person | Sound):
                try:
                    msgspec.convert(msgspec.to_builtins(item, enc_hook=_plain_number), type(item))
                except msgspec.ValidationError as exc:
                    raise FrameError(f"{field_name}[{k}]: {_why(exc, item)}") from None
                except TypeError as exc:     # a value that is no number, string or list at all
                    raise FrameError(f"{field_name}[{k}]: {exc}") from None
    check_rest(line, previous_t)
    return line.t, line.persons or [], line.sounds or []


def _plain_number(x: Any) -> Any:
    """A numpy array or scalar as plain Python values (what msgspec checks); anything else is
    refused, by type."""
    tolist = getattr(x, "tolist", None)
    if tolist is None:
        raise TypeError(f"a value of type {type(x).__name__} is not a number, string or list")
    return tolist()


_AT = re.compile(r" - at `\$((?:\.\w+|\[\d+\])+)`$")
_STEP = re.compile(r"\.(\w+)|\[(\d+)\]")


def _why(exc: Exception, item: Any = None) -> str:
    """msgspec's message, with the bounds of ``Fin`` said as what they mean, and a NaN in
    ``item`` (what was checked: a frame's dict, or an object) said as a NaN rather than as the
    bound it fails."""
    why = str(exc)
    at = _AT.search(why) if item is not None else None
    if at is not None:
        value = item
        for name, index in _STEP.findall(at.group(1)):
            if name:
                value = value.get(name) if isinstance(value, dict) else getattr(value, name, None)
            elif not isinstance(value, str) and hasattr(value, "__len__") and int(index) < len(value):
                value = value[int(index)]
            else:
                value = None
        if not isinstance(value, str) and value is not None and value != value:   # NaN, of any kind
            return f"Expected a number, got NaN{at.group(0)}"
    for bound in ("`float` >= -1.7e+308", "`float` <= 1.7e+308"):
        why = why.replace(bound, "a finite number")
    return why


def frame_given(obj: Any) -> dict[str, list[str]] | None:
    """The validated ``given`` entry of a frame dict (None when it has none)."""
    given = obj.get("given") if isinstance(obj, dict) else None
    if given is None:
        return None
    try:
        out: dict[str, list[str]] = msgspec.convert(given, dict[Id, list[Id]])
    except msgspec.ValidationError as exc:
        raise FrameError(f"given: {exc} (it maps input names to lists of person ids)",
                         field="given") from None
    return out

