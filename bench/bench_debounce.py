"""Benchmark: what the online debouncer's rules cost per person-frame (docs/performance.md).

Times the deterministic detector on the same frames, read beforehand, alternately and side
by side, with the shipped settings and with each debounce rule taken out or put in:

- ``defaults``: the shipped settings;
- ``no gaps``: the same with ``f_gap = s_gap = 0``;
- ``without face-leads-speech``: the same with ``f_lead_on`` off (or with 0.4 s, if the
  defaults have it off).

    python bench/bench_debounce.py [--sessions 10] [--rounds 5] [--json]

Printed: the median over rounds of microseconds of CPU per person-frame, and each variant's
ratio to the defaults. The frames: ``ioi simulate``'s paper room, seed 1, noise 'paper'.
(Until 2317b8f the debouncer had a separate path for gap-free settings; this script at that
commit measured what it saved: docs/performance.md.)
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm import Program, load_spec  # noqa: E402
from ioi_fsm.perception.detectors.detector import Detector  # noqa: E402
from ioi_fsm.perception.frontend.config import PerceptionConfig  # noqa: E402
from ioi_fsm.perception.simulation.simulator import make_suite  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    program = Program(load_spec(ROOT / "spec" / "ioi.yaml"))
    sessions = [list(s.frames()) for s in make_suite(1, sessions=args.sessions)]
    pf = sum(len(persons) for frames in sessions for _, persons, _ in frames)
    base = PerceptionConfig()
    lead = (("without face-leads-speech", "off") if base.f_lead_on is not None
            else ("face-leads-speech 0.4 s", 0.4))
    variants = {"defaults": base, "no gaps": base.with_values({"f_gap": 0.0, "s_gap": 0.0}),
                lead[0]: base.with_values({"f_lead_on": lead[1]})}
    cpu: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(args.rounds):
        for name, cfg in variants.items():
            t0 = time.process_time()
            for frames in sessions:
                det = Detector(program, config=cfg)
                for t, persons, sounds in frames:
                    det.process(t, persons, sounds)
            cpu[name].append(time.process_time() - t0)
    us = {k: statistics.median(v) / pf * 1e6 for k, v in cpu.items()}
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "person_frames": pf, "rounds": args.rounds, "us_per_person_frame": us,
           "ratio_to_defaults": {k: v / us["defaults"] for k, v in us.items()},
           "f_lead_on": {k: v.f_lead_on for k, v in variants.items()}}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{pf:,} person-frames, {args.rounds} rounds, medians:")
        for k, v in us.items():
            print(f"  {k:>25}: {v:.3f} us per person-frame ({v / us['defaults']:.3f}x the defaults)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
