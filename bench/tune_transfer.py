"""Issue 11's tuning target: after ``ioi tune`` on half of a set of traces from one source,
the F1 on the other half, against the defaults' F1 on that half.

For each seed (default 1-20) and each source, a set of traces is simulated and split in
two by trace; the tuner (5-fold cross-validation inside the training half, the default
grid, F1) runs on one half, and both the tuned settings and the defaults are scored on
the other. Sources: the paper's room at its 'paper' and at its 'high' noise (sources unlike
the family the defaults were chosen on) and the home family at 'mid' (like it).

    python bench/tune_transfer.py [--seeds 1-20] [--traces 8] [--json]

Printed: mean +- sd over the seeds of the held-out F1, tuned and default, and their
difference; the seeds on which tuning did at least as well; for each guard of ``--guards``
(``learning.tune.adopts``: the tuner keeps the defaults unless its own cross-validation's
held-out gain exceeds that many standard errors; ``off``: no guard) from the same runs. The
shipped guard (``GUARD_SE``) was chosen with ``--seeds 101-120`` (training seeds; the traces
are the simulators' seeds + 500, apart from the family seeds the defaults were chosen on) and
is reported on 1-20.

    python bench/tune_transfer.py --seeds 101-120 --traces 20 --guards off,0,0.5,1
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

from ioi_fsm.perception.learning.tune import GUARD_SE, Evaluator, Objective, Trace, adopts, total, tune  # noqa: E402
from ioi_fsm.perception.simulation.family import make_family  # noqa: E402
from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_suite  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402

SOURCES = ("paper", "paper-high", "home")
TARGETS = {"paper": 0.0, "paper-high": 0.03, "home": 0.0}   # tuned - defaults, issue 11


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
    ap.add_argument("--guards", default=None,
                    help=f"comma-separated guards to report (numbers of standard errors, or off; "
                         f"default: the shipped {GUARD_SE:g})")
    args = ap.parse_args()
    lo, hi = (int(x) for x in args.seeds.split("-"))
    guards: list[float | None] = ([None if g.strip() == "off" else float(g) for g in args.guards.split(",")]
                                  if args.guards else [GUARD_SE])
    f1 = Objective.parse("f1")
    make = lambda p: builtin_spec("ioi", params=p)  # noqa: E731
    t0 = time.time()
    out: dict[str, Any] = {}
    for source in SOURCES:
        found, default, per_seed = [], [], []
        kept: dict[str, list[bool]] = {_label(g): [] for g in guards}
        for seed in range(lo, hi + 1):
            traces = _traces(source, seed, args.traces)
            half = len(traces) // 2
            train, test = traces[:half], traces[half:]
            rep = tune(Evaluator(train, make), f1, folds=min(5, half), guard=None)
            ev = Evaluator(test, make)
            idx = range(len(test))
            found.append(f1(total(ev.counts(rep.found), idx)))
            default.append(f1(total(ev.counts({}), idx)))
            for g in guards:
                kept[_label(g)].append(adopts(rep.folds, g)[0])
            per_seed.append({"seed": seed, "found": found[-1], "defaults": default[-1],
                             "fold_gains": [f["tuned"]["objective"] - f["start"]["objective"]
                                            for f in rep.folds if f["tuned"]["objective"] is not None
                                            and f["start"]["objective"] is not None]})
            print(f"[{time.time() - t0:5.0f} s] {source} seed {seed}: found {found[-1]:.3f}, "
                  f"defaults {default[-1]:.3f}, adopted by guard "
                  + ", ".join(f"{k}: {'yes' if v[-1] else 'no'}" for k, v in kept.items()),
                  file=sys.stderr, flush=True)
        out[source] = {"defaults": _ms(default), "guards": {}, "per_seed": per_seed}
        for label, adopted in kept.items():
            tuned = [a if k else d for a, d, k in zip(found, default, adopted)]
            diff = [a - b for a, b in zip(tuned, default)]
            out[source]["guards"][label] = {
                "tuned": _ms(tuned), "difference": _ms(diff), "adopted": sum(adopted),
                "seeds_at_least_as_good": sum(d >= 0 for d in diff), "seeds": len(diff)}
    # the rule the guard is chosen by (on training seeds): the smallest worst shortfall from the
    # targets, tuned - defaults >= 0 on every source and >= +0.03 at the paper room's high noise
    shortfall = {label: max(max(TARGETS[src] - out[src]["guards"][label]["difference"]["mean"], 0.0)
                            for src in SOURCES) for label in kept}
    best = min(shortfall, key=lambda k: shortfall[k])   # the first of equal ones
    out["rule"] = {"worst_shortfall": shortfall, "choice": best}
    if args.json:
        print(json.dumps(out))
    else:
        for source in SOURCES:
            r = out[source]
            for label, g in r["guards"].items():
                t, d, df = g["tuned"], r["defaults"], g["difference"]
                print(f"{source}, guard {label}: held-out F1 tuned {t['mean']:.3f} +- {t['sd']:.3f}, "
                      f"defaults {d['mean']:.3f} +- {d['sd']:.3f}; difference {df['mean']:+.3f} +- "
                      f"{df['sd']:.3f}; tuned settings adopted on {g['adopted']}/{g['seeds']} seeds; "
                      f"at least as good on {g['seeds_at_least_as_good']}/{g['seeds']}")
        print("worst shortfall from the targets (tuned - defaults >= 0 on every source, >= +0.03 at "
              "paper-high): " + ", ".join(f"guard {k} {v:.4f}" for k, v in shortfall.items())
              + f"; the guard by that rule: {best}")
    return 0


def _label(g: float | None) -> str:
    return "off" if g is None else f"{g:g}"


def _ms(xs: list[float]) -> dict[str, float]:
    return {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0}


if __name__ == "__main__":
    raise SystemExit(main())
