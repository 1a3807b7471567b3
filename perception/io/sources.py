"""The ``FrameSource`` seam: anything that yields frames, registered by format name.

A source is an iterable of frames (``(t, persons, sounds)``, see ``frame``) with a ``name``
(for messages), ``meta`` (what the recording says of itself), and, complete once it has
been iterated, its ground truth (``truths``), the lines it skipped (``skipped``) and its
``duration``. ``ioi-trace`` files are the source built in; an importer of another format
(a rosbag, HARK or ODAS logs), a camera or a ROS subscriber is one class and one
:func:`register_source` call, and every command that reads frames (``ioi eval``,
``ioi compare``, ``ioi fit``) can then read it (``--format NAME``, or by file suffix).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import TraceError
from ..frame import Person, Sound, Truth
from .trace import TraceReader

__all__ = ["FrameSource", "SourceFormat", "SOURCES", "register_source", "open_source", "source_paths"]


class FrameSource(Protocol):
    """Frames in time order, and what the recording says about itself."""
    meta: dict[str, Any]
    truths: list[Truth]
    skipped: list[tuple[int, str]]   # (line or record number, problem), with skip_bad_lines

    @property
    def name(self) -> str: ...

    @property
    def duration(self) -> float: ...

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Sound]]]: ...


@dataclass(frozen=True)
class SourceFormat:
    """A registered format: ``open(path, skip_bad_lines=...)`` gives a FrameSource; a folder
    given on the command line stands for its files ending in one of ``suffixes``."""
    name: str
    open: Callable[..., FrameSource]
    suffixes: tuple[str, ...]
    doc: str = ""


SOURCES: dict[str, SourceFormat] = {}


def register_source(name: str, opener: Callable[..., FrameSource], *, suffixes: Sequence[str],
                    doc: str = "") -> None:
    """Register a frame-source format (the first registered for a suffix is its default)."""
    SOURCES[name] = SourceFormat(name, opener, tuple(suffixes), doc)


register_source("ioi-trace", TraceReader, suffixes=(".jsonl",), doc="ioi-trace v1 (JSON Lines)")


def _format_for(path: Path, fmt: str | None) -> SourceFormat:
    if fmt is not None:
        if fmt not in SOURCES:
            raise TraceError(f"unknown source format {fmt!r}; known: {', '.join(SOURCES)}",
                             source="command line", field="--format")
        return SOURCES[fmt]
    for sf in SOURCES.values():
        if path.name.endswith(sf.suffixes):
            return sf
    return SOURCES["ioi-trace"]  # what the tools have always read, whatever its name


def open_source(path: str | Path, *, format: str | None = None, skip_bad_lines: bool = False,
                **options: Any) -> FrameSource:
    """The FrameSource of ``path``: of ``format``, or the format its suffix is registered for
    (ioi-trace otherwise)."""
    p = Path(path)
    return _format_for(p, format).open(p, skip_bad_lines=skip_bad_lines, **options)


def source_paths(items: Sequence[str | Path], *, format: str | None = None) -> list[Path]:
    """Files from command-line arguments: a folder stands for its files with a registered
    suffix (of ``format`` when given), sorted; a folder with none is an error."""
    paths: list[Path] = []
    formats: Mapping[str, SourceFormat] = SOURCES if format is None else {format: _format_for(Path(), format)}
    suffixes = tuple(s for sf in formats.values() for s in sf.suffixes)
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.name.endswith(suffixes))
            if not found:
                raise TraceError(f"no {' or '.join('*' + s for s in suffixes)} files in this folder",
                                 source=str(p))
            paths += found
        else:
            paths.append(p)
    return paths
