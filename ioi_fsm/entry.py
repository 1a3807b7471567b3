"""The ``ioi`` console command: ``ioi_fsm.cli.run`` behind a guard for a Ctrl-C that comes
while the command's modules are still loading (before ``cli.main`` can catch it)."""

from __future__ import annotations

import sys

__all__ = ["run"]


def run() -> None:
    try:
        from .cli import run as cli_run
    except KeyboardInterrupt:
        print("\nioi: interrupted", file=sys.stderr)
        sys.exit(130)
    cli_run()
