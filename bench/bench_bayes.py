"""Benchmark: the cost of the probabilistic detectors.

Measures, on the documented simulated suite (10 sessions, seed 1, noise 'paper'), in one run:
  * what the per-cue filters add per person-frame: filtered_detector's process against
    Detector.process on the same frames, already read (CPU time, best of 5);
  * the comparison of all three detectors (ioi compare: deterministic, filtered, joint, on
    each trace read once) against the deterministic detector alone (ioi eval): CPU time
    ratio, the two run alternately five times each, the best of each.
Targets: at most 2 us added per person-frame; the comparison within 3x the deterministic one.
Usage: python bench/bench_bayes.py [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from ioi_fsm import Program, load_spec
from ioi_fsm.perception.detectors.detector import Detector, filtered_detector
from ioi_fsm.perception.detectors.joint import JointDetector
from ioi_fsm.perception.evaluation.evaluate import compare_files, evaluate_files
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.simulation.simulator import make_suite, write_suite

ROOT = Path(__file__).resolve().parent.parent


def cpu(f, runs: int = 5) -> float:
    best = float("inf")
    for _ in range(runs):
        t0 = time.process_time()
        f()
        best = min(best, time.process_time() - t0)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    say = (lambda *a: None) if args.json else print
    spec = load_spec(ROOT / "spec" / "ioi.yaml")
    program = Program(spec)
    with tempfile.TemporaryDirectory(prefix="ioi-bench-") as tmp:
        paths = write_suite(tmp, make_suite(1, sessions=10), noise="paper")
        frames = [list(TraceReader(p)) for p in paths]
        pf = sum(len(ps) for fr in frames for _t, ps, _s in fr)

        def run(make):
            def go():
                for fr in frames:
                    d = make()
                    for t, ps, ss in fr:
                        d.process(t, ps, ss)
            return go
        det = cpu(run(lambda: Detector(program)))
        filt = cpu(run(lambda: filtered_detector(program)))
        joint = cpu(run(lambda: JointDetector(program)))
        added = (filt - det) / pf * 1e6
        say(f"suite: {len(paths)} traces, {pf} person-frames")
        say(f"per person-frame, frames already read: deterministic {det / pf * 1e6:.3f} us, "
            f"filtered {filt / pf * 1e6:.3f} us, joint {joint / pf * 1e6:.3f} us")
        say(f"the per-cue filters add {added:.3f} us per person-frame (target <= 2 us)")
        # side by side: the two alternate, so that a change in the machine's load between
        # them cannot skew the ratio; the best of each
        alone = three = float("inf")
        for _ in range(5):
            alone = min(alone, cpu(lambda: evaluate_files(paths, lambda: Detector(program)), runs=1))
            three = min(three, cpu(lambda: compare_files(paths, spec), runs=1))
        ratio = three / alone
        say(f"evaluation from the files: deterministic alone {alone:.3f} s CPU, all three "
            f"(ioi compare) {three:.3f} s CPU: {ratio:.2f}x (target <= 3x)")
    ok = added <= 2.0 and ratio <= 3.0
    say("targets: " + ("met" if ok else "MISSED"))
    if args.json:
        print(json.dumps({"person_frames": pf, "added_us_per_person_frame": added,
                          "deterministic_us": det / pf * 1e6, "filtered_us": filt / pf * 1e6,
                          "joint_us": joint / pf * 1e6,
                          "deterministic_s": alone, "compare_s": three, "ratio": ratio, "met": ok}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
