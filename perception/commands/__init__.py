"""The perception commands of ``ioi``: each module registers its own subcommand and options.

``ioi_fsm.cli`` calls :func:`register` when it builds its parser (by module name, so the core
imports nothing of perception); the modules import what they run (numpy, msgspec, ...) only
when their command runs, so ``ioi --help`` and ``ioi demo --scripted`` need no extra.
Adding a command is one module with ``register(sub)`` and one entry in ``MODULES``.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["register", "MODULES"]

MODULES = ("demo", "simulate", "evaluate", "paper_table", "compare", "fit", "tune", "ssl", "merge",
           "perceive", "run", "import_")


def register(sub: Any) -> None:
    """Add every perception subcommand to the ``ioi`` subparsers ``sub``."""
    for name in MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
