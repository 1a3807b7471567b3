"""Atomic output: a file appears whole or not at all, and never replaces one of the inputs."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

__all__ = ["write_text_atomic", "same_file"]


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same existing file (links and relative paths resolved)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def write_text_atomic(path: str | Path, text: str, *, inputs: Iterable[str | Path] = ()) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, renamed over it
    once complete (an interrupted write leaves the old file, or none). A symbolic link is
    followed (the file it names is replaced, the link kept); a path that exists and is not a
    regular file (a device such as /dev/null, a named pipe) is written to as it is, never
    replaced. Refuses, before writing, a ``path`` that is one of ``inputs`` (ValueError
    naming it). OSError on failure (a full disk, a missing folder)."""
    target = Path(os.path.realpath(path))
    for src in inputs:
        if same_file(target, src):
            raise ValueError(f"{path} is also an input: an output never overwrites an input")
    if target.exists() and not target.is_file():
        with open(target, "w", encoding="utf-8") as fh:
            fh.write(text)
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        # the mode a plain write would give: the old file's, or 0666 less the umask (mkstemp's is 0600)
        if target.exists():
            mode = target.stat().st_mode & 0o7777
        else:
            mask = os.umask(0)
            os.umask(mask)
            mode = 0o666 & ~mask
        os.chmod(tmp, mode)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
