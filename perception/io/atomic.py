"""Outputs written whole or not at all: the core's :mod:`ioi_fsm.atomic`, under the name the
perception tools have always imported it by."""

from ioi_fsm.atomic import AtomicOutput, same_file, write_text_atomic

__all__ = ["write_text_atomic", "same_file", "AtomicOutput"]
