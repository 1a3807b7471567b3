"""A copy of a function with its own code object, for per-instance hot loops.

CPython (3.11 and later) specializes each bytecode instruction of a code object for the
types and functions it meets. Detectors of several kinds that step through one shared code
object in lockstep (``ioi compare``: debouncers, Bayes filters, an intent filter) would keep
undoing each other's specializations; a pipeline built with its own copy of the code stays
specialized for its own kind. Nothing is compiled or read: the copy is of our own code.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["own_code"]

F = TypeVar("F", bound=Callable[..., Any])


def own_code(fn: F) -> F:
    """``fn`` with a private copy of its code (same globals, defaults and closure)."""
    f: Any = fn  # a Python function
    copy = types.FunctionType(f.__code__.replace(), f.__globals__, f.__name__, f.__defaults__, f.__closure__)
    copy.__kwdefaults__ = f.__kwdefaults__
    result: F = copy  # type: ignore[assignment]
    return result
