"""How the filtered detector's built-in parameters were chosen (issue 11, part 5), and what
the filters measure against the deterministic detector on held-out seeds.

1. **Count** the per-cue models (``learning.fit.count_cue``) against the cue truths of the
   home family's training traces (seeds 101-120, ``--train-episodes`` each, the four noise
   levels pooled): one set of models for every level, as a built-in set must be.
2. **Fit to the source**: ``ioi fit`` (``learning.fit.fit_traces``: counting, then
   calibration) on the training traces of each source: every family level, and the paper's
   room at its ``paper`` and ``high`` noise (``--preset paper`` settings there).
3. **Choose** the built-in decision (belief thresholds, hold times: ``learning.calibrate``)
   with the pooled models, by the tuner's coordinate descent on the pooled training
   traces, maximizing the *worst* level's margin over the deterministic detector with its
   defaults (F1 of the filtered minus F1 of the deterministic, ``reduce=min`` over the
   levels), from four starts: the previous built-in decision, the same with the face held
   0.8 s (the best face hold of a grid on the training traces), and the decisions fitted
   to the family's ``none`` and ``high`` levels in step 2. The best start wins.
4. **Report** on held-out seeds 1-20 (``--test-episodes`` per seed and source): mean +- sd
   over the seeds of F1 for the deterministic detector, the filtered detector with the
   previous built-in parameters, with the chosen ones, and with those fitted to the
   source; the margin over the deterministic detector, and on how many seeds the filter is
   within 0.01 of it or better.

    python bench/choose_filter_params.py [--json] [--train-episodes 2] [--test-episodes 3] [--jobs 2]

Nothing here reads the held-out seeds before step 4.
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm import Program  # noqa: E402
from ioi_fsm.perception.decisions.bayes_filter import CueModel  # noqa: E402
from ioi_fsm.perception.detectors.params import DEFAULT_PARAMS, FilterParams  # noqa: E402
from ioi_fsm.perception.frontend.config import PerceptionConfig  # noqa: E402
from ioi_fsm.perception.frontend.settings_file import PRESETS  # noqa: E402
from ioi_fsm.perception.learning.calibrate import FilterEvaluator, filter_space  # noqa: E402
from ioi_fsm.perception.learning.tune import Evaluator, Objective, Trace, search, total  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402

# Everything the runs import lazily, imported at the start: a long run uses the code it started with.
PRELOAD = ("detectors.detector", "detectors.joint", "learning.fit", "runner", "simulation.family",
           "simulation.family_render", "simulation.simulator")

FAMILY = ("none", "low", "mid", "high")
PAPER_ROOM = ("paper", "high")
TRAIN_SEEDS = tuple(range(101, 121))
TEST_SEEDS = tuple(range(1, 21))
F1 = Objective.parse("f1")

# The built-in parameters before issue 11's part 5 (set from the paper room's sensor model):
# the baseline the chosen ones replace.
PREVIOUS = FilterParams(
    cues={"h": CueModel(dwell_on=120.0, dwell_off=10.0, hit=0.97, false_alarm=0.01),
          "f": CueModel(dwell_on=3.0, dwell_off=8.0, hit=0.90, false_alarm=0.02),
          "s": CueModel(dwell_on=2.0, dwell_off=8.0, hit=0.85, false_alarm=0.01)},
    joint=DEFAULT_PARAMS.joint, source="previous built-in")


def source_traces(source: str, seeds: tuple[int, ...], episodes: int) -> list[list[Trace]]:
    """Per seed, its traces (in memory, with truths and cue truths) of ``source``
    ("home/<level>" or "paper/<level>")."""
    from ioi_fsm.perception.simulation.family import make_family
    from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_suite
    world, level = source.split("/")
    out = []
    for seed in seeds:
        eps = (make_family(seed, episodes=episodes, level=level) if world == "home"
               else make_suite(seed, sessions=episodes, sensors=NOISE_LEVELS[level]))
        group = []
        for ep in eps:
            frames = list(ep.frames())
            group.append(Trace(f"{source}/{ep.seed}", frames, list(ep.truths), ep.duration,
                               cue_truths=list(ep.cue_truths)))
        out.append(group)
    return out


def setup(source: str) -> tuple[Any, PerceptionConfig]:
    """(program, settings) of a source: the defaults, or the paper preset in the paper's room."""
    if source.startswith("paper/"):
        s = PRESETS["paper"]
        return Program(builtin_spec("ioi", params=dict(s.spec_params))), s.perception
    return Program(builtin_spec("ioi")), PerceptionConfig()


def fitted(source: str, traces: list[Trace], calibrate: bool = True) -> FilterParams:
    """What ``ioi fit`` gives on these traces (``fit_traces``, the in-memory ``fit_params``)."""
    from ioi_fsm.perception.learning.fit import fit_traces
    program, cfg = setup(source)
    return fit_traces(traces, program=program, config=cfg, calibrate=calibrate)


def f1_per_seed(params: FilterParams | None, groups: list[list[Trace]], source: str) -> list[float]:
    """F1 per seed of the filtered detector with ``params`` (None: the deterministic one)."""
    program, cfg = setup(source)
    flat = [tr for g in groups for tr in g]
    if params is None:
        base = PRESETS["paper"] if source.startswith("paper/") else None
        ev: Any = Evaluator(flat, lambda p: builtin_spec("ioi", params=p), base=base, engine="online")
        parts = ev.counts({})
    else:
        parts = FilterEvaluator(flat, program, params, config=cfg).counts({})
    out, k = [], 0
    for g in groups:
        out.append(F1(total(parts, range(k, k + len(g)))))
        k += len(g)
    return out


def _fit_source(source: str, episodes: int, seeds: tuple[int, ...]) -> FilterParams:
    return fitted(source, [t for g in source_traces(source, seeds, episodes) for t in g])


def decision_of(params: FilterParams) -> dict[str, Any]:
    out: dict[str, Any] = {"on": params.on, "off": params.off}
    for cue in ("h", "f", "s"):
        on, off = params.hold.get(cue, (0.0, 0.0))
        if cue != "h":
            out[f"{cue}_hold_on"] = on
        out[f"{cue}_hold_off"] = off
    return out


def _search_from(args: tuple[dict[str, Any], int, tuple[int, ...]]) -> tuple[dict[str, Any], float]:
    start, episodes, seeds = args
    train = [source_traces(f"home/{lv}", seeds, episodes) for lv in FAMILY]
    flat = [t for lv in train for g in lv for t in g]
    sizes = [sum(len(g) for g in lv) for lv in train]
    groups, k = [], 0
    for n in sizes:
        groups.append(list(range(k, k + n)))
        k += n
    program, cfg = setup("home/mid")
    models = fitted("home/all", flat, calibrate=False)
    det = Evaluator(flat, lambda p: builtin_spec("ioi", params=p), engine="online").counts({})
    base = [F1(total(det, g)) for g in groups]
    ev = FilterEvaluator(flat, program, models, config=cfg)
    return search(ev, groups, F1, space=filter_space(ev.cues), start=start, rounds=2,
                  reduce=lambda xs: min(x - b for x, b in zip(xs, base)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-episodes", type=int, default=2)
    ap.add_argument("--test-episodes", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="two seeds each way: a check that it runs")
    args = ap.parse_args()
    for name in PRELOAD:
        importlib.import_module(f"ioi_fsm.perception.{name}")
    if args.smoke:
        global TRAIN_SEEDS, TEST_SEEDS
        TRAIN_SEEDS, TEST_SEEDS = (101, 102), (1, 2)
    t0 = time.time()

    def say(msg: str) -> None:
        print(f"[{time.time() - t0:6.0f} s] {msg}", file=sys.stderr, flush=True)

    # 1: pooled models; 2 (in parallel): ioi fit on each source's training traces
    pooled = [t for lv in FAMILY for g in source_traces(f"home/{lv}", TRAIN_SEEDS, args.train_episodes)
              for t in g]
    models = fitted("home/all", pooled, calibrate=False)
    say("pooled models: " + json.dumps({k: asdict(v) for k, v in models.cues.items()}))
    sources = [f"home/{lv}" for lv in FAMILY] + [f"paper/{lv}" for lv in PAPER_ROOM]
    with ProcessPoolExecutor(args.jobs) as pool:
        own = dict(zip(sources, pool.map(_fit_source, sources, [args.train_episodes] * len(sources),
                                         [TRAIN_SEEDS] * len(sources))))
        say("fitted to each source: " + json.dumps({k: decision_of(v) for k, v in own.items()}))
        # 3: the built-in decision, searched from several starts
        starts = [decision_of(PREVIOUS), {**decision_of(PREVIOUS), "f_hold_on": 0.8},
                  decision_of(own["home/none"]), decision_of(own["home/high"])]
        found = list(pool.map(_search_from, [(s, args.train_episodes, TRAIN_SEEDS) for s in starts]))
    say("worst-level margin from each start (previous, previous with f held 0.8 s, fitted to none, "
        "fitted to high): " + ", ".join(f"{s:+.3f}" for _, s in found))
    decision, margin = max(found, key=lambda x: x[1])
    chosen = FilterEvaluator([], setup("home/mid")[0], models).params_for(decision)
    chosen = replace(chosen, joint=DEFAULT_PARAMS.joint, joint_on=DEFAULT_PARAMS.joint_on,
                     joint_off=DEFAULT_PARAMS.joint_off, notes={})
    say(f"chosen: {decision} (worst-level training margin {margin:+.3f})")
    # 4: everything on held-out seeds
    rows: dict[str, Any] = {}
    for source in sources:
        test = source_traces(source, TEST_SEEDS, args.test_episodes)
        det = f1_per_seed(None, test, source)
        row: dict[str, Any] = {"deterministic": _ms(det)}
        scores = {}
        for name, params in (("previous", PREVIOUS), ("built_in", chosen), ("fitted", own[source])):
            f = scores[name] = f1_per_seed(params, test, source)
            d = [a - b for a, b in zip(f, det)]
            row[name] = {**_ms(f), "margin": _ms(d), "seeds_within_0.01": sum(x >= -0.01 for x in d),
                         "seeds": len(d)}
        row["fitted_minus_built_in"] = _ms([a - b for a, b in zip(scores["fitted"], scores["built_in"])])
        row["fitted_params"] = own[source].to_dict()
        rows[source] = row
        say(f"held out {source}: det {row['deterministic']['mean']:.3f}, previous "
            f"{row['previous']['mean']:.3f}, built-in {row['built_in']['mean']:.3f}, "
            f"fitted {row['fitted']['mean']:.3f}")
    out = {"chosen": chosen.to_dict(), "decision": decision, "train_margin": margin, "rows": rows,
           "train_seeds": [TRAIN_SEEDS[0], TRAIN_SEEDS[-1]], "test_seeds": [TEST_SEEDS[0], TEST_SEEDS[-1]],
           "train_episodes": args.train_episodes, "test_episodes": args.test_episodes,
           "seconds": round(time.time() - t0, 1)}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print("| source | deterministic | filtered, previous | filtered, built in | "
              "filtered, fitted to the source |")
        print("|---|---|---|---|---|")
        for source, row in rows.items():
            cells = [f"{row['deterministic']['mean']:.3f} +- {row['deterministic']['sd']:.3f}"]
            for name in ("previous", "built_in", "fitted"):
                r = row[name]
                cells.append(f"{r['mean']:.3f} +- {r['sd']:.3f} ({r['margin']['mean']:+.3f}, "
                             f"{r['seeds_within_0.01']}/{r['seeds']})")
            print(f"| {source} | " + " | ".join(cells) + " |")
        print("chosen:", json.dumps(out["chosen"]))
    return 0


def _ms(xs: list[float]) -> dict[str, float]:
    return {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0}


if __name__ == "__main__":
    raise SystemExit(main())
