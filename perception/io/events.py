"""The ``ioi-events`` v1 log (JSON Lines): a header, then one line per transition or focus change."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from .trace import LineWriter

__all__ = ["EventLog"]


class EventLog(LineWriter):
    """JSON Lines log of the decisions: a header, then one line per event: a transition, a focus
    change, or an event type's own ``event_kind`` (the joint detector's ``intent``)."""

    def __init__(self, target: str | Path | IO[str], *, spec: str, source: str = "") -> None:
        super().__init__(target, {"format": "ioi-events", "version": 1, "spec": spec, "trace": source})

    def write(self, events: Iterable[Any]) -> None:
        for e in events:
            rec = e.to_json()
            kind = getattr(e, "event_kind", None) or ("focus" if "focus" in rec else "transition")
            self._line({"event": kind, **rec})

