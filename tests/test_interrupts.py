"""Ctrl-C in a live run ends it between two lines of its output, never inside one
(perception/commands/interrupts.py): a race the live test met once, an end record that
counted one frame fewer than the trace held."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from ioi_fsm.perception.commands.interrupts import WholeLines
from ioi_fsm.perception.io.trace import TraceReader, TraceWriter


def _ctrl_c() -> None:
    os.kill(os.getpid(), signal.SIGINT)


def test_a_ctrl_c_while_a_line_is_written_waits_for_the_line(tmp_path: Path) -> None:
    out = tmp_path / "t.jsonl"
    written = []
    with pytest.raises(KeyboardInterrupt), WholeLines() as guard, TraceWriter(out) as w:
        for k in range(5):
            with guard.writing():
                w.frame(float(k))
                if k == 2:
                    _ctrl_c()          # while the line is written (and before its count, as once)
                written.append(k)      # still inside: the interrupt waits for the block to end
    assert written == [0, 1, 2]
    assert not out.exists()            # a file input's Ctrl-C drops the output, as before


def test_a_ctrl_c_outside_a_write_stops_at_once_and_a_stopped_run_ignores_more(tmp_path: Path) -> None:
    out = tmp_path / "t.jsonl"
    with WholeLines() as guard, TraceWriter(out) as w:
        try:
            for k in range(5):
                with guard.writing():
                    w.frame(float(k))
                if k == 1:
                    _ctrl_c()          # a blocked read is interrupted at once
        except KeyboardInterrupt:
            guard.stop()
            _ctrl_c()                  # a second Ctrl-C while the trace ends: ignored
    frames = list(TraceReader(out))
    assert [f[0] for f in frames] == [0.0, 1.0]     # whole: the end record counts them
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_failed_write_is_not_hidden_by_a_pending_ctrl_c() -> None:
    with WholeLines() as guard, pytest.raises(ValueError), guard.writing():
        _ctrl_c()
        raise ValueError("the write failed")


def test_a_ctrl_c_while_the_command_loads_is_one_line_not_a_traceback() -> None:
    """The ``ioi`` entry (ioi_fsm.entry) catches a Ctrl-C that comes while ioi_fsm.cli and the
    commands' modules are still being imported, before cli.main can catch it."""
    import subprocess
    import sys
    import time
    code = ("import signal, sys, threading, time\n"
            "import ioi_fsm.entry\n"
            "sys.argv = ['ioi', '--help']\n"
            "real = __builtins__.__import__\n"
            "def slow(name, *a, **k):\n"       # a Ctrl-C arrives while ioi_fsm.cli is imported
            "    if name == 'ioi_fsm.cli' or name.endswith('.cli'):\n"
            "        import os; os.kill(os.getpid(), signal.SIGINT); time.sleep(0.2)\n"
            "    return real(name, *a, **k)\n"
            "__builtins__.__import__ = slow\n"
            "ioi_fsm.entry.run()\n")
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 60
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip() == "ioi: interrupted" and "Traceback" not in done.stderr
