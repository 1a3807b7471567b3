"""Atomic output: a file appears whole or not at all, and never replaces one of the inputs."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import weakref
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["write_text_atomic", "same_file", "AtomicOutput"]


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name the same existing file (links and relative paths resolved)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _unlink(path: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


@contextlib.contextmanager
def _interrupts_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered on exit) where the platform allows it."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class AtomicOutput:
    """A text (or, with ``binary``, a bytes) file written through a temporary file in the same
    folder and renamed over ``path`` by :meth:`commit` (an interrupted or failed write leaves
    the old file, or none: :meth:`abort`, or leaving the ``with`` block by an exception,
    removes the temporary file).
    A symbolic link is followed (the file it names is replaced, the link kept); a path that
    exists and is not a regular file (a device such as /dev/null or /dev/stdout, a named pipe)
    is written to as it is, never replaced. The new file gets the mode a plain write would
    give it: the old file's, or 0666 less the umask. OSError on failure (a full disk, a
    missing folder), with the path as its ``filename``."""

    def __init__(self, path: str | Path, *, binary: bool = False) -> None:
        self.path = Path(path)
        self._tmp: str | None = None
        self.fh: Any
        if self.path.exists() and not self.path.is_file():
            self.fh = (open(self.path, "wb") if binary  # noqa: SIM115 - closed by commit/abort
                       else open(self.path, "w", encoding="utf-8"))  # noqa: SIM115
            return
        target = Path(os.path.realpath(path))
        self._target = target
        with _interrupts_held():   # a Ctrl-C between creating the file and noting it would leave it
            fd, self._tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            # dropped when this output is garbage without a commit: a Ctrl-C can come between a
            # writer's construction and the ``with`` block that would abort it
            self._finalizer = weakref.finalize(self, _unlink, self._tmp)
        try:
            if target.exists():
                mode = target.stat().st_mode & 0o7777
            else:
                mask = os.umask(0)
                os.umask(mask)
                mode = 0o666 & ~mask
            os.chmod(self._tmp, mode)
            self.fh = os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8")
        except BaseException:
            os.close(fd)
            self._remove()
            raise

    @property
    def direct(self) -> bool:
        """Written as it is (a device or a named pipe), not through a temporary file."""
        return self._tmp is None

    def commit(self) -> None:
        """Flush, sync and rename into place (the file appears whole)."""
        try:
            self.fh.flush()
            if self._tmp is not None:
                os.fsync(self.fh.fileno())
            self.fh.close()
            if self._tmp is not None:
                os.replace(self._tmp, self._target)
                self._finalizer.detach()
                self._tmp = None
        except OSError as exc:
            self.abort()
            if exc.filename is None:
                exc.filename = str(self.path)
            raise

    def abort(self) -> None:
        """Drop what was written (the old file, if any, is left as it was)."""
        with contextlib.suppress(OSError):
            self.fh.close()
        self._remove()

    def _remove(self) -> None:
        if self._tmp is not None:
            _unlink(self._tmp)
            self._finalizer.detach()
            self._tmp = None

    def __enter__(self) -> AtomicOutput:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def write_text_atomic(path: str | Path, text: str, *, inputs: Iterable[str | Path] = ()) -> None:
    """Write ``text`` to ``path`` whole or not at all (:class:`AtomicOutput`). Refuses, before
    writing, a ``path`` that is one of ``inputs`` (ValueError naming it). OSError on failure
    (a full disk, a missing folder)."""
    for src in inputs:
        if same_file(path, src):
            raise ValueError(f"{path} is also an input: an output never overwrites an input")
    with AtomicOutput(path) as out:
        try:
            out.fh.write(text)
        except OSError as exc:
            if exc.filename is None:
                exc.filename = str(path)
            raise
