"""The ``EventSink`` seam: where a detector's events go (an event log, the console; later a
ROS publisher). A sink is told when a source begins and ends, and gets every frame's events."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, Protocol

from .events import EventLog

__all__ = ["EventSink", "EventLogSink"]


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
