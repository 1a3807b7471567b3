"""The errors perception raises: each says where (file and line, field, or the frame's time
and person) and what.

All derive from :class:`PerceptionError`, itself an :class:`ioi_fsm.IoIError` (so the command
line reports it as a usage error, exit 2) and a :class:`ValueError` (what a bad value given
to a function has always been).
"""

from __future__ import annotations

from ioi_fsm.errors import IoIError

__all__ = ["PerceptionError", "TraceError", "OutputError", "FrameError", "SettingError", "ParamsError",
           "AudioError", "in_source", "read_small_text"]


class PerceptionError(IoIError, ValueError):
    """A problem with perception's input; ``source``, ``line``, ``field``, ``t``, ``person`` say
    where (each None when it does not apply) and ``problem`` what."""

    def __init__(self, problem: str, *, source: str | None = None, line: int | None = None,
                 field: str | None = None, t: float | None = None, person: str | None = None) -> None:
        self.problem, self.source, self.line, self.field = problem, source, line, field
        self.t, self.person = t, person
        where = [] if source is None else [source if line is None else f"{source}:{line}"]
        if t is not None:
            where.append(f"t={t!r}")
        if person is not None:
            where.append(f"person {person!r}")
        if field is not None:
            where.append(field)
        super().__init__(": ".join([" ".join(where[:2]), *where[2:], problem] if where else [problem]))


class TraceError(PerceptionError):
    """A trace or event-log file is malformed, cannot be read, or cannot be written."""

    def __init__(self, problem: str, *, source: str = "<trace>", line: int | None = None,
                 field: str | None = None) -> None:
        super().__init__(problem, source=source, line=line, field=field)


class OutputError(TraceError):
    """Writing an output failed (a full disk, a vanished folder): the command line's exit 4."""
    exit_code = 4


class FrameError(PerceptionError):
    """A frame given to a detector or a writer is not a valid frame (nothing has changed)."""


class SettingError(PerceptionError):
    """A perception setting or option has a bad value (``field`` names it)."""


class ParamsError(PerceptionError):
    """A filter-parameters file (``ioi fit``'s output) is malformed."""


class AudioError(PerceptionError):
    """A WAV or microphone-array file cannot be used."""


def in_source(exc: PerceptionError, source: str) -> PerceptionError:
    """``exc`` again, naming ``source`` (the file a frame came from) when it named none."""
    if exc.source is not None:
        return exc
    return type(exc)(exc.problem, source=source, line=exc.line, field=exc.field, t=exc.t, person=exc.person)



def read_small_text(path: str, *, limit: int, error: type[PerceptionError], field: str | None = None,
                    what: str = "file") -> str:
    """The UTF-8 text of a small input file (a settings, array or interval file), read at most
    ``limit`` bytes: a longer one (``/dev/zero``, a wrong file) is an ``error`` naming it
    rather than all the memory there is. A leading byte-order mark is dropped."""
    import os
    import stat
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode):         # reading it would wait for a writer
            raise error(f"cannot read the {what}: a pipe or socket, not a regular file", source=str(path),
                        field=field)
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read the {what}: {exc.strerror or exc}", source=str(path),
                    field=field) from None
    if len(data) > limit:
        raise error(f"longer than {limit:,} bytes: not a {what}", source=str(path), field=field)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte {exc.start}): not a {what}", source=str(path),
                    field=field) from None
