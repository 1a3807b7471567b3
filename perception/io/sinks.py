"""The ``EventSink`` seam: where a detector's events go (an event log, the console; later a
ROS publisher). A sink is told when a source begins and ends, and gets every frame's events."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, Protocol

from .events import EventLog

__all__ = ["EventSink", "EventLogSink", "ConsoleSink"]


class EventSink(Protocol):
    def begin(self, source: Any) -> None:
        """A source (a FrameSource) starts."""
        ...

    def write(self, t: float, events: Sequence[Any]) -> None:
        """The events of the frame at ``t`` (never empty)."""
        ...

    def end(self, source: Any) -> None:
        """The source has been read to its end."""
        ...

    def close(self) -> None:
        ...

    def abort(self) -> None:
        """The run failed before its end (what the sink wrote need not be kept)."""
        ...


class EventLogSink:
    """Every event, as ``ioi-events`` JSON Lines (one log for all the sources of a run)."""

    def __init__(self, target: str | Path | IO[str], *, spec: str, source: str = "") -> None:
        self.log = EventLog(target, spec=spec, source=source)

    def begin(self, source: Any) -> None:
        pass

    def write(self, t: float, events: Sequence[Any]) -> None:
        self.log.write(events)

    def end(self, source: Any) -> None:
        pass

    def close(self) -> None:
        self.log.close()

    def abort(self) -> None:
        """The run failed: drop the log (its file never appears)."""
        self.log.abort()


class ConsoleSink:
    """Each IoI detection as a line as it happens: ``  12.3 s  IoI  person p1 (vision path)``,
    with `` - `` and ``describe(event)`` when given (e.g. the ground truth's verdict);
    ``before`` is called before each line (to clear a progress display)."""

    def __init__(self, stream: IO[str] | None = None, *, describe: Any = None, before: Any = None) -> None:
        self.stream, self.describe, self.before = stream, describe, before

    def begin(self, source: Any) -> None:
        pass

    def write(self, t: float, events: Sequence[Any]) -> None:
        import sys
        out = self.stream if self.stream is not None else sys.stdout
        for e in events:
            if getattr(e, "detected", False):
                if self.before is not None:
                    self.before()
                extra = f" - {self.describe(e)}" if self.describe is not None else ""
                print(f"{t:7.1f} s  IoI  person {e.person} ({e.path} path){extra}", file=out)

    def end(self, source: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass
