"""The domain errors of the IoI core.

Every problem with a spec is a :class:`SpecError` that names the file, the
line and the state or transition concerned; every problem while running a
machine is an :class:`EngineError` that names the person and the times.
"""

from __future__ import annotations

__all__ = [
    "IoIError",
    "SpecError",
    "SpecFormatError",
    "GuardError",
    "StructureError",
    "OverlapError",
    "LivelockError",
    "EngineError",
    "TimeWentBackwards",
    "ObservationError",
    "SnapshotError",
    "excerpt",
]

EXCERPT_CHARS = 120


def excerpt(text: object, at: int | None = None) -> str:
    """``text`` quoted (``repr`` for a value that is not a string) for a message, cut to
    about 120 characters (around index ``at`` when given) with the length said, so that an
    80 KB guard does not become an 80 KB message."""
    if not isinstance(text, str):
        r = repr(text)
        return r if len(r) <= EXCERPT_CHARS else f"{r[:EXCERPT_CHARS]}... ({len(r):,} characters)"
    if len(text) <= EXCERPT_CHARS:
        return repr(text)
    half = EXCERPT_CHARS // 2
    lo = 0 if at is None else max(0, min(at - half, len(text) - EXCERPT_CHARS))
    hi = lo + EXCERPT_CHARS
    return (("..." if lo else "") + repr(text[lo:hi]) + ("..." if hi < len(text) else "")
            + f" ({len(text):,} characters)")


class IoIError(Exception):
    """Base of every error this package raises on purpose."""


class SpecError(IoIError):
    """A spec file is wrong; the message says where and what.

    Attributes ``source`` (file name), ``line`` (1-based, or None), ``where``
    (e.g. "state 'monitoring'" or "transition 'gaze_held'") and ``problem``.
    """

    def __init__(self, problem: str, *, source: str = "<spec>", line: int | None = None,
                 where: str = "") -> None:
        self.source = source
        self.line = line
        self.where = where
        self.problem = problem
        loc = source if line is None else f"{source}:{line}"
        prefix = f"{loc}: {where}: " if where else f"{loc}: "
        super().__init__(prefix + problem)


class SpecFormatError(SpecError):
    """Bad YAML, a missing or unknown key, or a value of the wrong type."""


class GuardError(SpecError):
    """A guard or expression is not in the safe expression language."""


class StructureError(SpecError):
    """The machine's shape is wrong: initial state, unknown target, unreachable or trap state."""


class OverlapError(SpecError):
    """Two transitions from one state can be enabled at once: order would decide."""


class LivelockError(SpecError):
    """A single step could take transitions forever."""


class EngineError(IoIError):
    """Running a machine went wrong."""


class TimeWentBackwards(EngineError):
    """A step was given a time earlier than the previous step's."""

    def __init__(self, *, person: str | None, previous: float, given: float) -> None:
        self.person = person
        self.previous = previous
        self.given = given
        who = f"person {person!r}: " if person is not None else ""
        super().__init__(f"{who}time went backwards: step at t={given!r} after t={previous!r}")


class ObservationError(EngineError):
    """An observation names an unknown input or has a value that is not a boolean."""


class SnapshotError(EngineError):
    """A snapshot does not fit the spec it is restored into."""


class VerifyLimitError(IoIError):
    """An exploration would pass the limit on the number of states it may visit."""
