"""What every importer shares: the FrameSource attributes (``io.sources``), the time span
seen so far, and how a malformed record is reported (or skipped and counted)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import TraceError
from ..frame import Truth

__all__ = ["ImportedSource"]


class ImportedSource:
    """A file of another format read as frames: ``meta`` says the format; ``truths`` stays
    empty (other systems record no ground truth); ``skipped`` lists the records left out
    with ``skip_bad_lines``."""
    record = "record"      # what the format calls one unit (message, object, frame)

    def __init__(self, path: str | Path, *, skip_bad_lines: bool, meta: dict[str, Any]) -> None:
        self.path = Path(path)
        self.skip_bad_lines = skip_bad_lines
        self.meta: dict[str, Any] = meta
        self.truths: list[Truth] = []
        self.skipped: list[tuple[int, str]] = []
        self._span: list[float] = []

    @property
    def name(self) -> str:
        return str(self.path)

    @property
    def duration(self) -> float:
        return self._span[-1] - self._span[0] if self._span else 0.0

    def notes(self) -> list[str]:
        """What the import left out or changed, with counts (after it has been read)."""
        return []

    def _open_text(self) -> Any:
        """The file, open as UTF-8 text (a TraceError naming it when it cannot be opened)."""
        try:
            return open(self.path, encoding="utf-8")  # noqa: SIM115 - the caller closes it
        except OSError as exc:
            raise TraceError(f"cannot open: {exc.strerror or exc}", source=self.name) from None

    def _seen(self, t: float) -> None:
        """A frame at ``t`` was given out."""
        if not self._span:
            self._span.append(t)
        self._span[1:] = [t]

    def _bad(self, n: int, why: str) -> None:
        """Record ``n`` is malformed: a TraceError, or (``skip_bad_lines``) counted."""
        if not self.skip_bad_lines:
            raise TraceError(f"{self.record} {n}: {why}", source=self.name)
        self.skipped.append((n, why))
