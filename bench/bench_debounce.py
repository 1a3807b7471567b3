"""Benchmark: what the online debouncer's plain fast path saves (docs/performance.md).

``decisions.debounce._DebouncedTrack`` has two per-frame paths: the plain hysteresis, taken
when no cue has a gap (the paper preset), and ``_decide_gaps`` (the shipped defaults, with
``f_gap`` and ``s_gap``), which gives the same decisions with every gap 0 (tested). This
times the deterministic detector on the same frames, read beforehand, alternately and side
by side, with:

- ``defaults``: the shipped settings (the gap path);
- ``no gaps, plain path``: the same with ``f_gap = s_gap = 0`` (the fast path);
- ``no gaps, gap path``: the same settings forced through ``_decide_gaps`` (what deleting
  the fast path would cost them).

    python bench/bench_debounce.py [--sessions 10] [--rounds 5] [--json]

Printed: the median over rounds of microseconds of CPU per person-frame, and the ratio of
the last two. The frames: ``ioi simulate``'s paper room, seed 1, noise 'paper'.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm import Program, load_spec  # noqa: E402
from ioi_fsm.perception.decisions.debounce import Debounced  # noqa: E402
from ioi_fsm.perception.detectors.detector import Detector  # noqa: E402
from ioi_fsm.perception.frontend.config import PerceptionConfig  # noqa: E402
from ioi_fsm.perception.simulation.simulator import make_suite  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class ForcedGaps(Debounced):
    """The debounce strategy with the gap path even when every gap is 0."""

    def bind(self, layout: Any, config: PerceptionConfig) -> Any:
        make = super().bind(layout, config)
        zeros = tuple(0.0 for _ in layout.decided)

        def track(pid: str) -> Any:
            tr = make(pid)
            if tr.gaps is None:
                tr.gaps = zeros
            return tr
        return track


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
    plain = base.with_values({"f_gap": 0.0, "s_gap": 0.0})
    variants = {"defaults": (base, None), "no gaps, plain path": (plain, None),
                "no gaps, gap path": (plain, ForcedGaps)}
    cpu: dict[str, list[float]] = {k: [] for k in variants}
    events: dict[str, int] = {}
    for _ in range(args.rounds):
        for name, (cfg, strategy) in variants.items():
            t0 = time.process_time()
            n = 0
            for frames in sessions:
                det = Detector(program, config=cfg, decision=strategy() if strategy else None)
                for t, persons, sounds in frames:
                    n += len(det.process(t, persons, sounds))
            cpu[name].append(time.process_time() - t0)
            events[name] = n
    us = {k: statistics.median(v) / pf * 1e6 for k, v in cpu.items()}
    ratio = us["no gaps, gap path"] / us["no gaps, plain path"]
    out = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
           "person_frames": pf, "rounds": args.rounds, "us_per_person_frame": us,
           "gap_over_plain": ratio, "events": events}
    if events["no gaps, gap path"] != events["no gaps, plain path"]:
        print("the two paths gave different outputs", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{pf:,} person-frames, {args.rounds} rounds, medians:")
        for k, v in us.items():
            print(f"  {k:>22}: {v:.3f} us per person-frame")
        print(f"  the gap path over the plain one at the same settings: {ratio:.3f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
