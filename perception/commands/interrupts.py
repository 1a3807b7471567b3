"""Ctrl-C in a live run (a sound card, a camera, a live stream): it ends the run between two
lines of its output, never inside one, so the trace written is whole (every frame line
counted by its end record, every line complete).

While a line is written the interrupt waits for the write to end; at any other moment it
raises ``KeyboardInterrupt`` at once, so a read that blocks on the device stops too. After
the run has been stopped, further Ctrl-C are ignored until the output is closed.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["WholeLines"]


class WholeLines:
    """A SIGINT handler for the duration of a ``with`` block (main thread only; elsewhere, a
    no-op: Python delivers signals to the main thread)."""

    def __init__(self) -> None:
        self._old: Any = None
        self._writing = False
        self._pending = False
        self._stopped = False

    def __enter__(self) -> WholeLines:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None

    def _handler(self, signum: int, frame: Any) -> None:
        if self._stopped:
            return                  # the run is ending: its output's end must not be cut short
        if self._writing:
            self._pending = True    # raised once the line is written
            return
        raise KeyboardInterrupt

    def stop(self) -> None:
        """The run has stopped: ignore Ctrl-C from now until the block ends."""
        self._stopped = True

    @contextmanager
    def writing(self) -> Iterator[None]:
        """Write one line (and its count) inside this: a Ctrl-C meanwhile is raised after it
        (not when the write itself fails: that error goes on as it is)."""
        self._writing = True
        try:
            yield
        finally:
            self._writing = False
        if self._pending:
            self._pending = False
            raise KeyboardInterrupt
