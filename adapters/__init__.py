"""Adapters: the IoI machine embedded in other runtimes (installed as ``ioi_fsm.adapters``).

Each adapter imports its runtime lazily, so importing this package needs nothing
beyond the core. Available: :mod:`ioi_fsm.adapters.transitions_machine`.
"""

__all__: list[str] = []
