"""Benchmark: ``ioi eval`` throughput on the simulated suite, in person-frames per CPU second.

Writes the documented suite (``ioi simulate``'s defaults: 10 sessions, seed 1, noise
'paper') to a temporary folder, then times the evaluation of all its traces with
spec/ioi.yaml (read, validate, localize, debounce, step the machines, match) with
``time.process_time`` (CPU time of this process), several runs, and prints the minimum
and the median, and the same for the whole command ``ioi eval FOLDER --json``
(including process start and imports). Target: at least 500,000 person-frames per second
of CPU. Usage: python bench/bench_eval.py [--sessions N] [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ioi_fsm import Program, load_spec
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.evaluation.evaluate import evaluate_files
from ioi_fsm.perception.simulation.simulator import make_suite, write_suite

ROOT = Path(__file__).resolve().parent.parent
TARGET = 500_000


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sessions", type=int, default=10)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    say = (lambda *a: None) if args.json else print
    program = Program(load_spec(ROOT / "spec" / "ioi.yaml"))
    with tempfile.TemporaryDirectory(prefix="ioi-bench-") as tmp:
        paths = write_suite(tmp, make_suite(1, sessions=args.sessions), noise="paper")
        size = sum(p.stat().st_size for p in paths)
        cpu = []
        for _ in range(args.runs):
            t0 = time.process_time()
            scores = evaluate_files(paths, lambda: Detector(program))
            cpu.append(time.process_time() - t0)
        pf = scores.person_frames
        rates = sorted(pf / c for c in cpu)
        say(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
        say(f"suite: {len(paths)} traces, {scores.frames} frames, {pf} person-frames, "
            f"{size / 1e6:.1f} MB, {scores.duration_s / 60:.1f} min of simulated time")
        say(f"in-process evaluation, {args.runs} runs: best {rates[-1]:,.0f}, median "
            f"{statistics.median(rates):,.0f} person-frames per CPU second")
        exe = Path(sys.executable).parent / "ioi"
        cmd_cpu = []
        for _ in range(3):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([str(exe), "eval", tmp, "--json"], check=True, capture_output=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cmd_cpu.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        cmd_rate = pf / min(cmd_cpu)
        say(f"whole command 'ioi eval FOLDER --json' (start-up and imports included): "
            f"{cmd_rate:,.0f} person-frames per CPU second (best of 3, {min(cmd_cpu):.2f} s CPU)")
    met = statistics.median(rates) >= TARGET
    say(f"target >= {TARGET:,} person-frames per CPU second (median, in process): "
        f"{'met' if met else 'MISSED'}")
    if args.json:
        print(json.dumps({"person_frames": pf, "frames": scores.frames, "traces": len(paths),
                          "best_pf_per_cpu_s": rates[-1], "median_pf_per_cpu_s": statistics.median(rates),
                          "command_pf_per_cpu_s": cmd_rate, "target": TARGET, "met": met}))
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
