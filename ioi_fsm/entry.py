"""The ``ioi`` console command: ``ioi_fsm.cli.run`` behind a guard for a Ctrl-C that comes
while the command's modules are still loading (before ``cli.main`` can catch it). A Ctrl-C
in the interpreter's own start-up, or while the package ``ioi_fsm`` itself is imported
(before this module runs), is beyond it."""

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


if __name__ == "__main__":  # pragma: no cover - python -m ioi_fsm.entry
    run()
