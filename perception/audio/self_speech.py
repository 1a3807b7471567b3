"""When the robot itself was speaking (``ioi ssl --robot-speech FILE``).

The paper's robot must not take its own voice for someone's speech. The application knows
when it speaks (its text-to-speech engine starts and stops); this is that input, for a
recording: a text file of intervals, one per line, ``START END`` or ``START,END`` in
seconds of the recording's time (as the blocks of ``ioi ssl`` are timed), ``#`` comments
and blank lines allowed. A block that overlaps an interval, or starts less than ``tail``
seconds after one ends (the room's reverberation), is muted (``wav.locate_blocks``). Live
applications pass their own ``muted(start_s, end_s)`` callable instead.
"""

from __future__ import annotations

import bisect
import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import AudioError, read_small_text

__all__ = ["SpeechIntervals", "MAX_INTERVALS"]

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
