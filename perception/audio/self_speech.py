"""When the robot itself was speaking (``ioi ssl --robot-speech FILE``).

The paper's robot must not take its own voice for someone's speech. The application knows
when it speaks (its text-to-speech engine starts and stops); this is that input, for a
recording: a text file of intervals, one per line, ``START END`` or ``START,END`` in
seconds of the recording's time (as the blocks of ``ioi ssl`` are timed), ``#`` comments
and blank lines allowed. A block that overlaps an interval, or ends less than ``tail``
seconds after one (the room's reverberation), is muted (``wav.locate_blocks``). Live
applications pass their own ``muted(start_s, end_s)`` callable instead.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import AudioError

__all__ = ["SpeechIntervals", "MAX_INTERVALS"]

MAX_INTERVALS = 1_000_000


@dataclass(frozen=True)
class SpeechIntervals:
    """Sorted, non-overlapping (start, end) intervals in seconds, and the reverberation ``tail``."""
    starts: tuple[float, ...]
    ends: tuple[float, ...]
    tail: float = 0.3

    @classmethod
    def load(cls, path: str | Path, *, tail: float = 0.3) -> SpeechIntervals:
        """Read a file of intervals; an AudioError names the file and the line of a bad one."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise AudioError(f"cannot read it: {why}", source=str(path), field="--robot-speech") from None
        spans: list[tuple[float, float, int]] = []
        for n, line in enumerate(text.splitlines(), start=1):
            body = line.split("#", 1)[0].replace(",", " ").split()
            if not body:
                continue
            src = str(path)
            if len(body) != 2:
                raise AudioError(f"expected START END (two numbers of seconds), got {line.strip()[:80]!r}",
                                 source=src, line=n)
            try:
                a, b = float(body[0]), float(body[1])
            except ValueError:
                raise AudioError(f"not a number of seconds: {line.strip()[:80]!r}", source=src,
                                 line=n) from None
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a <= b):
                raise AudioError(f"an interval needs 0 <= START <= END (finite), got {a:g} {b:g}",
                                 source=src, line=n)
            spans.append((a, b, n))
            if len(spans) > MAX_INTERVALS:
                raise AudioError(f"more than {MAX_INTERVALS:,} intervals", source=src, line=n)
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
