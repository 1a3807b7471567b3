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

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import FrameError, TraceError
from ..frame import AnyFrame, Truth, check_frame, frame_given
from .trace import TraceReader

__all__ = ["FrameSource", "SourceFormat", "SOURCES", "register_source", "open_source", "source_paths",
           "CheckedSource"]


class FrameSource(Protocol):
    """Frames in time order, and what the recording says about itself."""
    meta: dict[str, Any]
    truths: list[Truth]
    skipped: list[tuple[int, str]]   # (line or record number, problem), with skip_bad_lines

    @property
    def name(self) -> str: ...

    @property
    def duration(self) -> float: ...

    def __iter__(self) -> Iterator[AnyFrame]:
        """(t, persons, sounds) per frame, or (t, persons, sounds, given) where the
        application gave inputs (``frame.AnyFrame``)."""
        ...


@dataclass(frozen=True)
class SourceFormat:
    """A registered format: ``open(path, skip_bad_lines=...)`` gives a FrameSource; a folder
    given on the command line stands for its files ending in one of ``suffixes``. Unless the
    format says its frames are ``validated`` (as the ioi-trace reader does, in C), every frame
    is checked as ``frame.check_frame`` checks a frame given to a detector."""
    name: str
    open: Callable[..., FrameSource]
    suffixes: tuple[str, ...]
    doc: str = ""
    validated: bool = False
    folder: Callable[[Path], bool] | None = None   # a folder that is one recording (a ROS 2 bag)


SOURCES: dict[str, SourceFormat] = {}


def register_source(name: str, opener: Callable[..., FrameSource], *, suffixes: Sequence[str],
                    doc: str = "", validated: bool = False,
                    folder: Callable[[Path], bool] | None = None) -> None:
    """Register a frame-source format (the first registered for a suffix is its default);
    ``validated``: its frames are already valid Person/Sound values in time order; ``folder``
    says whether a folder is itself one recording of the format (a ROS 2 bag is a folder)."""
    SOURCES[name] = SourceFormat(name, opener, tuple(suffixes), doc, validated, folder)


register_source("ioi-trace", TraceReader, suffixes=(".jsonl",), doc="ioi-trace v1 (JSON Lines)",
                validated=True)


class CheckedSource:
    """A FrameSource whose every frame is validated (``frame.check_frame``) as it is read: a
    malformed frame, or a failure to read, is a TraceError naming the source and the frame."""

    def __init__(self, source: FrameSource) -> None:
        self.source = source

    def __getattr__(self, name: str) -> Any:  # meta, truths, skipped, duration, ...
        return getattr(self.source, name)

    @property
    def name(self) -> str:
        return self.source.name

    def __iter__(self) -> Iterator[AnyFrame]:
        prev = -math.inf
        k = 0
        where = self.source.name
        try:
            for k, item in enumerate(self.source, start=1):
                if not (isinstance(item, tuple) and len(item) in (3, 4)):
                    raise TraceError(f"frame {k}: a frame is (t, persons, sounds) or (t, persons, sounds, "
                                     f"given), got {item!r:.80}", source=where)
                t, persons, sounds = item[0], item[1], item[2]
                rec = {"t": t, "persons": persons, "sounds": sounds}
                if len(item) == 4:
                    rec["given"] = item[3]
                try:
                    t, ps, ss = check_frame(rec, prev)
                    given = frame_given(rec)
                except FrameError as exc:
                    raise TraceError(f"frame {k} (t={t!r}): {exc.problem}", source=where) from None
                prev = t
                if given is None:
                    yield t, ps, ss
                else:
                    yield t, ps, ss, given
        except OSError as exc:
            raise TraceError(f"cannot read after frame {k}: {exc.strerror or exc}", source=where) from None


def _format_for(path: Path, fmt: str | None) -> SourceFormat:
    if fmt is not None:
        if fmt not in SOURCES:
            raise TraceError(f"unknown source format {fmt!r}; known: {', '.join(SOURCES)}",
                             source="command line", field="--format")
        return SOURCES[fmt]
    for sf in SOURCES.values():
        if path.name.endswith(sf.suffixes) or (sf.folder is not None and path.is_dir() and sf.folder(path)):
            return sf
    return SOURCES["ioi-trace"]  # what the tools have always read, whatever its name


def open_source(path: str | Path, *, format: str | None = None, skip_bad_lines: bool = False,
                **options: Any) -> FrameSource:
    """The FrameSource of ``path``: of ``format``, or the format its suffix is registered for
    (ioi-trace otherwise)."""
    p = Path(path)
    fmt = _format_for(p, format)
    try:
        source = fmt.open(p, skip_bad_lines=skip_bad_lines, **options)
    except OSError as exc:
        raise TraceError(f"cannot open: {exc.strerror or exc}", source=str(p)) from None
    return source if fmt.validated else CheckedSource(source)


def source_paths(items: Sequence[str | Path], *, format: str | None = None) -> list[Path]:
    """Files from command-line arguments: a folder stands for its files with a registered
    suffix (of ``format`` when given), sorted; a folder with none is an error."""
    paths: list[Path] = []
    formats: Mapping[str, SourceFormat] = SOURCES if format is None else {format: _format_for(Path(), format)}
    suffixes = tuple(s for sf in formats.values() for s in sf.suffixes)
    for item in items:
        p = Path(item)
        if p.is_dir() and any(sf.folder is not None and sf.folder(p) for sf in formats.values()):
            paths.append(p)     # a folder that is one recording
        elif p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.name.endswith(suffixes))
            if not found:
                raise TraceError(f"no {' or '.join('*' + s for s in suffixes)} files in this folder",
                                 source=str(p))
            paths += found
        else:
            paths.append(p)
    return paths
