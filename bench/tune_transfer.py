"""Issue 11's tuning target: after ``ioi tune`` on half of a set of traces from one source,
the F1 on the other half, against the defaults' F1 on that half.

For each seed (default 1-20) and each source, a set of traces is simulated and split in
two by trace; the tuner (5-fold cross-validation inside the training half, the default
grid, F1) runs on one half, and both the tuned settings and the defaults are scored on
the other. Sources: the paper's room at its 'paper' and at its 'high' noise (sources unlike
the family the defaults were chosen on) and the home family at 'mid' (like it).

    python bench/tune_transfer.py [--seeds 1-20] [--traces 8] [--json]

Printed: mean +- sd over the seeds of the held-out F1, tuned and default, and their
difference; the seeds on which tuning did at least as well.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm.perception.learning.tune import Evaluator, Objective, Trace, total, tune  # noqa: E402
from ioi_fsm.perception.simulation.family import make_family  # noqa: E402
from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_suite  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402

SOURCES = ("paper", "paper-high", "home")


def _traces(source: str, seed: int, n: int) -> list[Trace]:
    sessions: list[Any]
    if source == "home":
        sessions = make_family(seed + 500, episodes=n, level="mid")
    else:
        sessions = make_suite(seed + 500, sessions=n, sensors=NOISE_LEVELS["high" if source == "paper-high"
                                                                           else "paper"])
    out = []
    for s in sessions:
        frames = list(s.frames())
        out.append(Trace(str(s.seed), frames, list(s.truths or []), s.duration))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-20")
    ap.add_argument("--traces", type=int, default=8, help="traces per seed and source (half for tuning)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    lo, hi = (int(x) for x in args.seeds.split("-"))
    f1 = Objective.parse("f1")
    make = lambda p: builtin_spec("ioi", params=p)  # noqa: E731
    t0 = time.time()
    out: dict[str, Any] = {}
    for source in SOURCES:
        tuned, default = [], []
        for seed in range(lo, hi + 1):
            traces = _traces(source, seed, args.traces)
            half = len(traces) // 2
            train, test = traces[:half], traces[half:]
            rep = tune(Evaluator(train, make), f1, folds=min(5, half))
            ev = Evaluator(test, make)
            idx = range(len(test))
            tuned.append(f1(total(ev.counts(rep.chosen), idx)))
            default.append(f1(total(ev.counts({}), idx)))
            print(f"[{time.time() - t0:5.0f} s] {source} seed {seed}: tuned {tuned[-1]:.3f}, "
                  f"defaults {default[-1]:.3f}", file=sys.stderr, flush=True)
        diff = [a - b for a, b in zip(tuned, default)]
        out[source] = {"tuned": {"mean": statistics.fmean(tuned), "sd": statistics.stdev(tuned)},
                       "defaults": {"mean": statistics.fmean(default), "sd": statistics.stdev(default)},
                       "difference": {"mean": statistics.fmean(diff), "sd": statistics.stdev(diff)},
                       "seeds_at_least_as_good": sum(d >= 0 for d in diff), "seeds": len(diff)}
    if args.json:
        print(json.dumps(out))
    else:
        for source, r in out.items():
            print(f"{source}: held-out F1 tuned {r['tuned']['mean']:.3f} +- {r['tuned']['sd']:.3f}, defaults "
                  f"{r['defaults']['mean']:.3f} +- {r['defaults']['sd']:.3f}; difference "
                  f"{r['difference']['mean']:+.3f} +- {r['difference']['sd']:.3f}; tuned at least as good on "
                  f"{r['seeds_at_least_as_good']}/{r['seeds']} seeds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
