"""When the robot itself was speaking (``ioi ssl --robot-speech FILE``).

The paper's robot must not take its own voice for someone's speech. The application knows
when it speaks (its text-to-speech engine starts and stops); this is that input, for a
recording: a text file of intervals, one per line, ``START END`` or ``START,END`` in
seconds of the recording's time (as the blocks of ``ioi ssl`` are timed), ``#`` comments
and blank lines allowed. A block that overlaps an interval, or starts less than ``tail``
seconds after one ends (the room's reverberation), is muted (``wav.locate_blocks``). Live
applications pass their own ``muted(start_s, end_s)`` callable instead, or, from the command
line, write lines ``1`` and ``0`` as the robot starts and stops speaking to a pipe that ``ioi
ssl --robot-speaking PATH`` reads as they come (:class:`SpeakingLines`), each taking effect at
the stream's time when it is read (:class:`SpeakingState`).
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import AudioError, read_small_text

__all__ = ["SpeechIntervals", "SpeakingState", "SpeakingLines", "RobotMute", "MAX_INTERVALS"]

MAX_INTERVALS = 1_000_000
MAX_BYTES = 64 << 20          # a file of intervals longer than this is not one
_NUMBER = r"([-+]?[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?|\.[0-9]+(?:[eE][-+]?[0-9]+)?)"
_LINE = re.compile(_NUMBER + r"\s*(?:,|\s)\s*" + _NUMBER)


@dataclass(frozen=True)
class SpeechIntervals:
    """Sorted, non-overlapping (start, end) intervals in seconds, and the reverberation ``tail``."""
    starts: tuple[float, ...]
    ends: tuple[float, ...]
    tail: float = 0.3

    @classmethod
    def load(cls, path: str | Path, *, tail: float = 0.3) -> SpeechIntervals:
        """Read a file of intervals; an AudioError names the file and the line of a bad one."""
        text = read_small_text(str(path), limit=MAX_BYTES, error=AudioError, field="--robot-speech",
                               what="file of intervals")
        spans: list[tuple[float, float, int]] = []
        src, opt = str(path), "--robot-speech"
        for n, line in enumerate(text.splitlines(), start=1):
            body = line.split("#", 1)[0].strip()
            if not body:
                continue
            m = _LINE.fullmatch(body)
            if m is None:
                raise AudioError(f"expected START END or START,END (two numbers of seconds), got "
                                 f"{body[:80]!r}", source=src, line=n, field=opt)
            a, b = float(m.group(1)), float(m.group(2))
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a <= b):
                raise AudioError(f"an interval needs 0 <= START <= END (finite), got {a:g} {b:g}",
                                 source=src, line=n, field=opt)
            spans.append((a, b, n))
            if len(spans) > MAX_INTERVALS:
                raise AudioError(f"more than {MAX_INTERVALS:,} intervals", source=src, line=n, field=opt)
        spans.sort()
        merged: list[list[float]] = []
        for a, b, _n in spans:
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        return cls(tuple(m[0] for m in merged), tuple(m[1] for m in merged), tail)

    def __len__(self) -> int:
        return len(self.starts)

    def __call__(self, start: float, end: float) -> bool:
        """Whether the block [start, end) overlaps an interval extended by the tail."""
        i = bisect.bisect_left(self.ends, start - self.tail)   # the first interval not over by then
        return i < len(self.starts) and self.starts[i] < end


class SpeakingState:
    """The robot's own speech as it happens (live): ``update(t, speaking)`` at stream time
    ``t`` (seconds, the sound card's sample clock), and ``muted(start, end)`` for the blocks
    after it. A block is muted while the robot speaks, and until ``tail`` seconds after it
    stops (its voice's reverberation). Calls come in time order; time is a value passed in."""

    def __init__(self, *, tail: float = 0.3) -> None:
        self.tail = tail
        self.speaking = False
        self.stopped: float | None = None   # when it last stopped
        self.changes = 0

    def update(self, t: float, speaking: bool) -> None:
        if speaking != self.speaking:
            self.changes += 1
            if not speaking:
                self.stopped = t
        self.speaking = speaking

    def __call__(self, start: float, end: float) -> bool:
        return self.speaking or (self.stopped is not None and self.stopped > start - self.tail)


ON_WORDS, OFF_WORDS = ("1", "on", "start", "speaking"), ("0", "off", "stop", "quiet")


class SpeakingLines:
    """Lines ``1`` / ``0`` (or on/off, start/stop, speaking/quiet) read as they come, without
    waiting, from a named pipe, a file being written, or standard input (``-``): the robot
    starts and stops speaking (``ioi ssl --robot-speaking``). ``poll()`` returns the states of
    the lines read since the last call and what to tell the user (bad lines, by number; a read
    that failed). A line ends at a newline, or when its writer closes the pipe or stops at a
    file's end without one. A file is read from its start, and again from its start when it is
    rewritten shorter (``echo 1 > FILE``). A poll reads at most ``POLL_BYTES`` (a writer that
    never pauses cannot stall the localization) and a line longer than ``LINE_BYTES`` is
    dropped; after ``MAX_TOLD`` bad lines the rest are counted, not told. A live run never
    stops for this input: a read that fails is told once, and the input is no longer read."""

    POLL_BYTES, LINE_BYTES, MAX_TOLD = 1 << 16, 1 << 12, 10

    def __init__(self, path: str) -> None:
        import os
        import stat
        import sys
        self.path = path
        if path == "-" and (sys.stdin is None or _closed(0)):
            raise AudioError("standard input is closed", source=path, field="--robot-speaking")
        try:
            mode = os.stat(path).st_mode if path != "-" else os.fstat(0).st_mode
        except OSError as exc:
            raise AudioError(f"cannot open: {exc.strerror or exc}", source=path,
                             field="--robot-speaking") from None
        if stat.S_ISDIR(mode) or stat.S_ISSOCK(mode):
            what = "a directory" if stat.S_ISDIR(mode) else "a socket"
            raise AudioError(f"{what}, not a named pipe or a file of lines", source=path,
                             field="--robot-speaking")
        try:       # a pipe opened for reading without waiting for its writer (our own descriptor)
            self.fd = 0 if path == "-" else os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        except OSError as exc:
            raise AudioError(f"cannot open: {exc.strerror or exc}", source=path,
                             field="--robot-speaking") from None
        self.regular = stat.S_ISREG(mode)
        self._buf = b""
        self._at = 0          # a regular file's offset
        self.line = 0
        self.told = 0         # bad lines told; ``untold`` counts the rest
        self.untold = 0
        self.failed = False

    def poll(self) -> tuple[list[bool], list[str]]:
        import os
        import select
        lines: list[bytes] = []
        said: list[str] = []
        if self.failed:
            return [], []
        got = 0
        ended = False                     # the writer closed, or the file's end: a pending line ends
        try:
            if self.regular and os.fstat(self.fd).st_size < self._at:   # rewritten: from its start
                os.lseek(self.fd, 0, os.SEEK_SET)
                self._at, self._buf = 0, b""
            while got < self.POLL_BYTES:  # what is there now: select() says whether a read would wait
                if not select.select([self.fd], [], [], 0.0)[0]:
                    break
                chunk = os.read(self.fd, min(4096, self.POLL_BYTES - got))
                if not chunk:
                    ended = True
                    break
                got += len(chunk)
                self._at += len(chunk)
                self._buf += chunk
                *done, self._buf = self._buf.split(b"\n")
                lines += done
                if len(self._buf) > self.LINE_BYTES:     # no newline in sight: not a 1 / 0 line
                    self.line += 1
                    said.append(self._bad(self.line, "a line longer than 4 KiB"))
                    self._buf = b""
        except (OSError, ValueError) as exc:
            self.failed = True
            why = getattr(exc, "strerror", None) or exc
            said.append(f"--robot-speaking {self.path}: cannot read ({why}); it is no longer read, and "
                        "the robot's speech is taken to have stopped")
            return [False], [m for m in said if m]
        if ended and self._buf:
            lines.append(self._buf)
            self._buf = b""
        states = []
        for raw in lines:
            self.line += 1
            word = raw.split(b"#", 1)[0].strip().decode("utf-8", "replace").lstrip("\ufeff").strip().lower()
            if not word:
                continue
            if word in ON_WORDS or word in OFF_WORDS:
                states.append(word in ON_WORDS)
            else:
                said.append(self._bad(self.line, repr(word[:40])))
        return states, [m for m in said if m]

    def _bad(self, n: int, what: str) -> str:
        if self.told >= self.MAX_TOLD:
            self.untold += 1
            return ""
        self.told += 1
        more = "; further bad lines are counted, not told" if self.told == self.MAX_TOLD else ""
        return (f"--robot-speaking {self.path} line {n}: expected 1 or 0 (on/off, start/stop, "
                f"speaking/quiet), got {what}: ignored{more}")

    def close(self) -> None:
        import os
        if self.fd != 0:
            os.close(self.fd)


def _closed(fd: int) -> bool:
    import os
    try:
        os.fstat(fd)
    except OSError:
        return True
    return False


class RobotMute:
    """``muted(start_s, end_s)`` for ``wav.BlockLocator`` from ``ioi ssl`` / ``ioi run``'s
    options: a recording's intervals (``--robot-speech FILE``) or a live input's lines
    (``--robot-speaking PATH``, polled at each block's end), with the tail; it counts the blocks
    it mutes (``count``) and says what it reads in ``meta`` (the trace header's entry). ``warn``
    gets each message for the user (an empty file, a bad line)."""

    def __init__(self, *, intervals: str | Path | None = None, live: str | None = None,
                 tail: float | None = None, warn: Callable[[str], None]) -> None:
        tail = 0.3 if tail is None else tail
        self.lines: SpeakingLines | None = None
        self.count = 0
        self.warn = warn
        self.source: SpeechIntervals | SpeakingState
        if intervals is not None:
            self.source = SpeechIntervals.load(intervals, tail=tail)
            if not len(self.source):
                warn(f"--robot-speech {intervals}: no intervals in it, nothing is muted")
            self.key, self.meta = "robot_speech", {"file": str(intervals), "intervals": len(self.source),
                                                   "tail_s": tail}
        else:
            assert live is not None
            self.source, self.lines = SpeakingState(tail=tail), SpeakingLines(live)
            self.key, self.meta = "robot_speaking", {"path": live, "tail_s": tail}

    def __call__(self, start: float, end: float) -> bool:
        if self.lines is not None:             # the lines since the last block, at this block's end
            assert isinstance(self.source, SpeakingState)
            states, said = self.lines.poll()
            for s in states:
                self.source.update(end, s)
            for m in said:
                self.warn(m)
        hit = bool(self.source(start, end))
        self.count += hit
        return hit

    @property
    def changes(self) -> int | None:
        """The live input's changes of state so far (None for a recording's intervals)."""
        return self.source.changes if isinstance(self.source, SpeakingState) else None

    def close(self) -> None:
        if self.lines is not None:
            self.lines.close()
