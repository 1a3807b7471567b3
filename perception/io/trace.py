"""The ``ioi-trace`` v1 format (JSON Lines): the streaming reader and writer.

Format (a public interface; docs/trace-format.md has the full text):

* line 1, header: ``{"format": "ioi-trace", "version": 1}`` plus an optional ``"meta"`` object;
* frame lines: ``{"t": seconds, "persons": [...], "sounds": [...]}``, ``t`` non-decreasing;
  a person ``{"id": str, "position": [x, y, z]}`` with optional ``"frontal": bool`` and/or
  ``"yaw_deg"``, ``"pitch_deg"`` (no face keys, or null: no face seen); a sound
  ``{"azimuth_deg": deg}`` with optional ``"elevation_deg"``, ``"power"``, or
  ``{"direction": [x, y, z]}``; missing ``persons``/``sounds`` mean nobody / silence;
* ground-truth lines anywhere: ``{"truth": {"person": id, "start": s, "end": s,
  "kind": "speak_and_look" | "look"}}``, and cue-truth lines: ``{"cue": {"person": id,
  "input": name, "start": s, "end": s}}`` (the spec input truly holds then);
* unknown keys are ignored; blank lines are skipped.

Coordinates: metres, robot frame, robot at the origin, x forward, y left, z up (REP-103).
A malformed line stops reading with a :class:`TraceError` naming the file, the line
and the problem; with ``skip_bad_lines=True`` it is skipped and counted instead.
Nothing is read whole: frames are yielded one line at a time.
"""


from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgspec

from ..errors import FrameError, OutputError, TraceError
from ..frame import TRUTH_KINDS, AnyFrame, CueTruth, Line, Person, Sound, Truth, check_frame, check_rest

__all__ = ["TraceReader", "TraceWriter", "LineWriter", "FORMAT", "VERSION", "HEADER_TEXT"]

FORMAT, VERSION = "ioi-trace", 1
MAX_LINE_BYTES = 1 << 22   # 4 MiB: a frame of a hundred people is a few kB
HEADER_TEXT = '{"format": "ioi-trace", "version": 1}'


class _Header(msgspec.Struct):
    format: str
    version: int
    meta: dict[str, Any] = {}
    trailer: bool = False   # the writer ends the trace with an end record


_decode_line = msgspec.json.Decoder(Line).decode
_decode_header = msgspec.json.Decoder(_Header).decode


@dataclass
class TraceReader:
    """Iterate the frames of one trace; truths, meta and skipped-line counts fill in as it goes.

    ``for t, persons, sounds in TraceReader(path): ...`` reads one line at a time; persons
    and sounds come as :class:`Person` and :class:`Sound` values.
    """
    path: str | Path
    skip_bad_lines: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    truths: list[Truth] = field(default_factory=list)
    cue_truths: list[CueTruth] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)   # (line, problem)
    frames_read: int = 0
    _trailer: bool = field(default=False, repr=False)   # the header promises an end record
    first_t: float | None = None
    last_t: float | None = None

    def _bad(self, line: int, problem: str) -> None:
        if not self.skip_bad_lines:
            raise TraceError(problem, source=str(self.path), line=line)
        self.skipped.append((line, problem))

    def __iter__(self) -> Iterator[AnyFrame]:
        source = str(self.path)
        try:
            fh: IO[bytes] = open(self.path, "rb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise TraceError(f"cannot open: {exc.strerror}", source=source) from None
        empty: list[Any] = []
        with fh:
            prev = -math.inf
            n = frames = 0
            ended: int | None = None
            for raw in iter(functools.partial(fh.readline, MAX_LINE_BYTES + 1), b""):
                n += 1
                if len(raw) > MAX_LINE_BYTES:   # no line of a trace is this long: not a trace
                    raise TraceError(f"a line longer than {MAX_LINE_BYTES:,} bytes: not an ioi-trace (or a "
                                     "corrupt one); stopped reading", source=source, line=n)
                if n == 1:
                    self._header(raw, n)
                    continue
                try:
                    line = _decode_line(raw)
                except msgspec.ValidationError as exc:
                    self._bad(n, str(exc))
                    continue
                except msgspec.DecodeError as exc:
                    if not raw.strip():
                        continue  # blank lines are allowed
                    self._bad(n, f"bad JSON: {exc}")
                    continue
                t = line.t
                if ended is not None and (t is not None or line.end is not None):
                    self._bad(n, f"a frame after the end record (line {ended}): the trace was complete "
                                 "there (truth and cue lines may follow it)")
                    continue
                if t is None:
                    if line.end is not None:
                        ended = n
                        if line.end.frames != frames:
                            self._bad(n, f"the end record counts {line.end.frames} frames, the trace has "
                                         f"{frames}: frames are missing")
                        continue
                    self._truth(line, n)
                    continue
                if line.truth is not None or line.cue is not None or line.end is not None:
                    self._bad(n, "a frame line cannot carry a 'truth', a 'cue' or an 'end': give it a line "
                                 "of its own")
                    continue
                persons, sounds = line.persons or empty, line.sounds or empty
                # check_rest() only when it could find something (it is called rarely)
                if (t < prev or (len(persons) > 1 and (len(persons) > 2 or persons[0].id == persons[1].id))
                        or (sounds and (sounds[0].azimuth_deg is None or sounds[0].direction is not None
                                        or len(sounds) > 1 and any(x.azimuth_deg is None or x.direction
                                                                   is not None for x in sounds)))):
                    try:
                        check_rest(line, prev)
                    except ValueError as exc:
                        self._bad(n, str(exc))
                        continue
                if prev == -math.inf:
                    self.first_t = t
                prev = t
                frames += 1
                if line.given is None:
                    yield t, persons, sounds
                else:
                    yield t, persons, sounds, line.given
            self.frames_read = frames
            self.last_t = None if prev == -math.inf else prev
            if n == 0:
                raise TraceError(f"empty trace: the first line must be the header {HEADER_TEXT}",
                                 source=source, line=1)
            if self._trailer and ended is None:
                self._bad(n, "the trace ends without its end record: it was cut short (an interrupted "
                             "or failed write); its truths may be missing")

    def _truth(self, line: Line, n: int) -> None:
        tr, cue = line.truth, line.cue
        if tr is None and cue is None:
            self._bad(n, "missing 't' (a frame needs its time in seconds)")
        elif tr is not None and tr.end < tr.start:
            self._bad(n, f"truth: 'end' ({tr.end}) is before 'start' ({tr.start})")
        elif cue is not None and cue.end < cue.start:
            self._bad(n, f"cue: 'end' ({cue.end}) is before 'start' ({cue.start})")
        else:
            if tr is not None:
                self.truths.append(Truth(tr.person, tr.start, tr.end, tr.kind, n))
            if cue is not None:
                self.cue_truths.append(CueTruth(cue.person, cue.input, cue.start, cue.end, n))

    def _header(self, raw: bytes, n: int) -> None:
        source = str(self.path)
        try:
            head = _decode_header(raw)
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            raise TraceError(f"the first line must be the header {HEADER_TEXT} ({exc})",
                             source=source, line=n) from None
        if head.format != FORMAT:
            raise TraceError(f"the first line must be the header {HEADER_TEXT}, got format "
                             f"{head.format!r}", source=source, line=n)
        if head.version != VERSION:
            raise TraceError(f"unsupported ioi-trace version {head.version!r}; this reader "
                             f"knows {VERSION}", source=source, line=n)
        self.meta = head.meta
        self._trailer = head.trailer

    @property
    def name(self) -> str:
        return str(self.path)

    @property
    def duration(self) -> float:
        return 0.0 if self.first_t is None or self.last_t is None else self.last_t - self.first_t


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


class LineWriter:
    """A JSON Lines output: a file (written whole or not at all: ``io.atomic.AtomicOutput``; it
    appears at :meth:`close`, and leaving a ``with`` block by an exception, or :meth:`abort`,
    drops it) or a stream it was given. A failed write is a TraceError naming the output."""

    def __init__(self, target: str | Path | IO[str], header: Any = None) -> None:
        from .atomic import AtomicOutput
        self._out: AtomicOutput | None = None
        if isinstance(target, str) and target == "-":    # the convention: standard output
            target = sys.stdout
        if isinstance(target, str | Path):
            self._name = str(target)
            try:
                self._out = AtomicOutput(target)
            except OSError as exc:
                raise OutputError(f"cannot write: {exc.strerror or exc}", source=str(target)) from None
            self._fh: IO[str] = self._out.fh
        else:
            self._fh = target
            self._name = ("standard output" if target is sys.stdout
                          else str(getattr(target, "name", "the output stream")))
        if header is not None:
            self._start(header)

    @property
    def _streamed(self) -> bool:
        """A stream, or a path written as it is (``-o /dev/stdout``, a named pipe)."""
        return self._out is None or self._out.direct

    def _line(self, obj: Any) -> None:
        try:
            self._fh.write(_dumps(obj) + "\n")
        except OSError as exc:
            self.abort()
            if isinstance(exc, BrokenPipeError) and self._streamed:
                raise       # a stream's reader has gone (piped into head): the command ends quietly
            raise OutputError(f"cannot write: {exc.strerror or exc}", source=self._name) from None

    def _start(self, header: Any) -> None:
        """The first line, written by the constructor: if it fails or is interrupted (Ctrl-C),
        the temporary file goes too, for no ``with`` block owns the writer yet. Subclasses make
        their header before the file is opened, so nothing else happens in that window."""
        try:
            self._line(header)
        except BaseException:
            self.abort()
            raise

    def _finish(self) -> None:
        """What a complete output ends with (nothing here; a trace's end record)."""

    def close(self) -> None:
        """The output is complete: finish it and put the file in place."""
        self._finish()
        try:
            if self._out is not None:
                self._out.commit()
            else:
                self._fh.flush()
        except OSError as exc:
            if isinstance(exc, BrokenPipeError) and self._streamed:
                raise
            raise OutputError(f"cannot write: {exc.strerror or exc}", source=self._name) from None

    def abort(self) -> None:
        """The output is not complete: drop the file (a stream keeps what was written)."""
        if self._out is not None:
            self._out.abort()

    def __enter__(self) -> Any:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class TraceWriter(LineWriter):
    """Write an ``ioi-trace`` v1 file (or stream) one line at a time."""

    def __init__(self, target: str | Path | IO[str], *, meta: Mapping[str, Any] | None = None) -> None:
        header: dict[str, Any] = {"format": FORMAT, "version": VERSION, "trailer": True}
        if meta:
            header["meta"] = dict(meta)
        self._last = -math.inf
        self._counts = {"frames": 0, "truths": 0, "cues": 0}
        super().__init__(target, header)   # all made before the file: nothing to leave behind

    def _finish(self) -> None:
        """The end record: a reader tells a complete trace from a cut one by it."""
        self._line({"end": dict(self._counts)})

    def frame(self, t: float, persons: Sequence[Mapping[str, Any] | Person] = (),
              sounds: Sequence[Mapping[str, Any] | Sound] = (),
              given: Mapping[str, Sequence[str]] | None = None) -> None:
        """A frame line; ``given``: the application's inputs in this frame (``{"e": ["p1"]}``)."""
        rec: dict[str, Any] = {"t": t, "persons": [_plain(p) for p in persons]}
        if sounds:
            rec["sounds"] = [_plain(x) for x in sounds]
        if given:
            rec["given"] = {k: list(v) for k, v in given.items()}
        check_frame(rec, self._last)  # refuse to write what could not be read back
        self._last = t
        self._line(rec)
        self._counts["frames"] += 1

    def truth(self, truth: Truth) -> None:
        """A ground-truth line (refused, with nothing written, if it could not be read back)."""
        _check_interval(f"truth of {truth.person!r}", truth.start, truth.end, "truth")
        if truth.kind not in TRUTH_KINDS or not isinstance(truth.person, str) or not truth.person:
            raise FrameError(f"truth of {truth.person!r}: kind must be one of {list(TRUTH_KINDS)} and "
                             f"person a non-empty id, got kind {truth.kind!r}", field="truth")
        self._line(truth.to_json())
        self._counts["truths"] += 1

    def cue_truth(self, cue: CueTruth) -> None:
        """A cue-truth line (refused, with nothing written, if it could not be read back)."""
        _check_interval(f"cue truth of {cue.person!r}", cue.start, cue.end, "cue")
        if not (isinstance(cue.person, str) and cue.person and isinstance(cue.input, str) and cue.input):
            raise FrameError(f"cue truth: person and input must be non-empty names, got {cue.person!r} and "
                             f"{cue.input!r}", field="cue")
        self._line(cue.to_json())
        self._counts["cues"] += 1



def _check_interval(what: str, start: Any, end: Any, field: str) -> None:
    """An interval that can be read back: finite numbers (not booleans), start <= end."""
    def number(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
    if not (number(start) and number(end) and start <= end):
        raise FrameError(f"{what}: start and end must be finite with start <= end, got {start!r} and {end!r}",
                         field=field)


def _plain(obj: Any) -> dict[str, Any]:
    """A Person/Sound or a mapping, as the dict written to the file (unset optional fields left out)."""
    if isinstance(obj, msgspec.Struct):
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in msgspec.structs.asdict(obj).items() if v is not None}
    return dict(obj)

