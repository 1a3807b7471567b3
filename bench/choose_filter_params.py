"""How the filtered detector's built-in parameters were chosen (issue 11, part 5), and what
the filters measure against the deterministic detector on held-out seeds.

1. **Count** the per-cue models (``learning.fit.count_cue``) against the cue truths of the
   training traces of both worlds (seeds 101-120, ``--train-episodes`` each): the home
   family's four noise levels through the default front end, the paper's room at ``none``,
   ``paper`` and ``high`` noise through ``--preset paper``'s, all pooled: one set of models
   for every level and both front ends, as a built-in set must be.
2. **Fit to the source**: ``ioi fit`` (``learning.fit.fit_traces``: counting, then
   calibration) on the training traces of each source: every family level, and the paper's
   room at its ``paper`` and ``high`` noise (``--preset paper`` settings there).
3. **Choose** the built-in decision (belief thresholds, hold times: ``learning.calibrate``)
   with the pooled models, by the tuner's coordinate descent on the training traces of both
   worlds (the family's four levels with the defaults, the paper's room at ``none``,
   ``paper`` and ``high`` noise with ``--preset paper``), maximizing the *worst slack* to
   issue 11's targets: the filtered detector's F1 minus the deterministic detector's must be
   >= +0.05 at the high levels (the family's ``high``, the paper room's ``high``) and >= -0.01
   at the others; the score is ``min`` over the seven sources of (margin - required). Starts:
   the built-in decision before part 5, the decision of the 2026-12-16 built-in set, the
   2026-12-21 one (chosen on the family alone, which collapsed in the paper room at high
   noise), the decision fitted to the family's ``high`` level in step 2, and the shipped
   decision (``DEFAULT_PARAMS``'s, added 2026-12-23: a run after a change of the
   deterministic defaults must be able to keep it). The best start wins.
4. **Report** on held-out seeds 1-20 (``--test-episodes`` per seed and source): mean +- sd
   over the seeds of F1 for the deterministic detector, the filtered detector with the
   previous built-in parameters, with the chosen ones, and with those fitted to the
   source; the margin over the deterministic detector, and on how many seeds the filter is
   within 0.01 of it or better.

    python bench/choose_filter_params.py [--json] [--train-episodes 2] [--test-episodes 3] [--jobs 2]
    python bench/choose_filter_params.py --report-only [--json]

``--report-only``: step 4 alone, for the shipped built-in parameters (``DEFAULT_PARAMS``)
against the deterministic detector with the current defaults (after the defaults change,
say); nothing is chosen or fitted.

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
PAPER_ROOM = ("none", "paper", "high")
HIGH = ("home/high", "paper/high")        # where the filter must win by REQUIRED_HIGH
REQUIRED_HIGH, REQUIRED_OTHER = 0.05, -0.01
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

# The decisions of the built-in sets of 2026-12-16 (cue models counted through the front end of
# then) and of 2026-12-21 (chosen on the home family alone): starts of the search.
DECISION_1216 = {"on": 0.5, "off": 0.1, "f_hold_on": 0.8, "f_hold_off": 1.0, "s_hold_on": 0.0,
                 "s_hold_off": 2.0, "h_hold_off": 2.0}
DECISION_1221 = {"on": 0.6, "off": 0.4, "f_hold_on": 1.0, "f_hold_off": 1.0, "s_hold_on": 0.1,
                 "s_hold_off": 2.0, "h_hold_off": 2.0}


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


def f1_counts(params: FilterParams | None, flat: list[Trace], source: str) -> list[Any]:
    """Per-trace counts of the filtered detector with ``params`` (None: the deterministic one)
    with the source's settings."""
    program, cfg = setup(source)
    if params is None:
        base = PRESETS["paper"] if source.startswith("paper/") else None
        ev: Any = Evaluator(flat, lambda p: builtin_spec("ioi", params=p), base=base, engine="online")
        return list(ev.counts({}))
    return list(FilterEvaluator(flat, program, params, config=cfg).counts({}))


def f1_per_seed(params: FilterParams | None, groups: list[list[Trace]], source: str) -> list[float]:
    """F1 per seed of the filtered detector with ``params`` (None: the deterministic one)."""
    parts = f1_counts(params, [tr for g in groups for tr in g], source)
    out, k = [], 0
    for g in groups:
        out.append(F1(total(parts, range(k, k + len(g)))))
        k += len(g)
    return out


def _fit_source(source: str, episodes: int, seeds: tuple[int, ...]) -> FilterParams:
    return fitted(source, [t for g in source_traces(source, seeds, episodes) for t in g])


def pooled_models(train: dict[str, list[Trace]]) -> FilterParams:
    """The cue models counted over the traces of every source, each through its own front end
    (``raw_cues`` with the source's settings and spec), pooled in one count."""
    from ioi_fsm.perception.frontend.cues import cue_layout
    from ioi_fsm.perception.learning.fit import count_cue, raw_cues
    tracks: dict[str, Any] = {}
    truths: list[Any] = []
    layouts = []
    for src, traces in train.items():
        program, cfg = setup(src)
        layouts.append(cue_layout(program.spec, program.input_names, cfg))
        for i, trace in enumerate(traces):
            for pid, tr in raw_cues(trace, config=cfg, spec=program.spec).items():
                tracks[f"{src}:{i}:{pid}"] = tr
            truths += [replace(c, person=f"{src}:{i}:{c.person}") for c in trace.cue_truths]
    layout = layouts[0]
    assert all(lay.decided == layout.decided for lay in layouts), "the worlds' front ends decide other cues"
    cues = {cue: count_cue(tracks, truths, cue,
                           unobserved=bool(layout.bits[cue] & layout.unobserved_absent))[0]
            for cue in layout.decided}
    return replace(DEFAULT_PARAMS, cues=cues, source="counted over both worlds' training traces", notes={})


def decision_of(params: FilterParams) -> dict[str, Any]:
    out: dict[str, Any] = {"on": params.on, "off": params.off}
    for cue in ("h", "f", "s"):
        on, off = params.hold.get(cue, (0.0, 0.0))
        if cue != "h":
            out[f"{cue}_hold_on"] = on
        out[f"{cue}_hold_off"] = off
    return out


class _Joined:
    """Several FilterEvaluators (one per world: its program and settings) as one: the
    per-trace counts of a decision, in the order of the evaluators."""

    def __init__(self, parts: list[FilterEvaluator]) -> None:
        self.parts = parts
        self.cues = parts[0].cues

    def knows(self, name: str) -> bool:
        return all(p.knows(name) for p in self.parts)

    def base_value(self, name: str) -> Any:
        return self.parts[0].base_value(name)

    def valid(self, decision: dict[str, Any]) -> bool:
        return all(p.valid(decision) for p in self.parts)

    def counts(self, decision: dict[str, Any]) -> list[Any]:
        return [c for p in self.parts for c in p.counts(decision)]


def training_sources() -> list[str]:
    return [f"home/{lv}" for lv in FAMILY] + [f"paper/{lv}" for lv in PAPER_ROOM]


def _search_from(args: tuple[dict[str, Any], int, tuple[int, ...]]) -> tuple[dict[str, Any], float]:
    start, episodes, seeds = args
    sources = training_sources()
    train = {src: [t for g in source_traces(src, seeds, episodes) for t in g] for src in sources}
    models = pooled_models(train)
    groups, base, required, parts, k = [], [], [], {}, 0
    for src in sources:
        n = len(train[src])
        groups.append(list(range(k, k + n)))
        k += n
        required.append(REQUIRED_HIGH if src in HIGH else REQUIRED_OTHER)
        base.append(F1(total(f1_counts(None, train[src], src), range(n))))
    for world in ("home", "paper"):
        program, cfg = setup(f"{world}/mid")
        parts[world] = FilterEvaluator([t for src in sources if src.startswith(world + "/")
                                        for t in train[src]], program, models, config=cfg)
    ev = _Joined([parts["home"], parts["paper"]])
    return search(ev, groups, F1, space=filter_space(ev.cues), start=start, rounds=2,
                  reduce=lambda xs: min(x - b - r for x, b, r in zip(xs, base, required)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-episodes", type=int, default=2)
    ap.add_argument("--test-episodes", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--smoke", action="store_true", help="two seeds each way: a check that it runs")
    ap.add_argument("--report-only", action="store_true",
                    help="step 4 alone, for the shipped built-in parameters: nothing chosen or fitted")
    args = ap.parse_args()
    for opt in ("train_episodes", "test_episodes", "jobs"):
        if getattr(args, opt) < 1:
            ap.error(f"--{opt.replace('_', '-')}: at least 1, got {getattr(args, opt)}")
    for name in PRELOAD:
        importlib.import_module(f"ioi_fsm.perception.{name}")
    if args.smoke:
        global TRAIN_SEEDS, TEST_SEEDS
        TRAIN_SEEDS, TEST_SEEDS = (101, 102), (1, 2)
    t0 = time.time()

    def say(msg: str) -> None:
        print(f"[{time.time() - t0:6.0f} s] {msg}", file=sys.stderr, flush=True)

    sources = training_sources()
    if args.report_only:
        return _report_only(sources, args, say)
    # 1: pooled models; 2 (in parallel): ioi fit on each source's training traces
    models = pooled_models({src: [t for g in source_traces(src, TRAIN_SEEDS, args.train_episodes) for t in g]
                            for src in sources})
    say("pooled models: " + json.dumps({k: asdict(v) for k, v in models.cues.items()}))
    with ProcessPoolExecutor(args.jobs) as pool:
        own = dict(zip(sources, pool.map(_fit_source, sources, [args.train_episodes] * len(sources),
                                         [TRAIN_SEEDS] * len(sources))))
        say("fitted to each source: " + json.dumps({k: decision_of(v) for k, v in own.items()}))
        # 3: the built-in decision, searched from several starts
        starts = [decision_of(PREVIOUS), DECISION_1216, DECISION_1221, decision_of(own["home/high"]),
                  decision_of(DEFAULT_PARAMS)]
        found = list(pool.map(_search_from, [(s, args.train_episodes, TRAIN_SEEDS) for s in starts]))
    say("worst slack from each start (previous, 2026-12-16, 2026-12-21, fitted to the family's high, "
        "the shipped decision): "
        + ", ".join(f"{s:+.3f}" for _, s in found))
    decision, margin = max(found, key=lambda x: x[1])
    chosen = FilterEvaluator([], setup("home/mid")[0], models).params_for(decision)
    chosen = replace(chosen, joint=DEFAULT_PARAMS.joint, joint_on=DEFAULT_PARAMS.joint_on,
                     joint_off=DEFAULT_PARAMS.joint_off, notes={})
    say(f"chosen: {decision} (worst training slack {margin:+.3f})")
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
    out = {"chosen": chosen.to_dict(), "decision": decision, "train_slack": margin, "rows": rows,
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


def _report_only(sources: list[str], args: argparse.Namespace, say: Any) -> int:
    """Step 4 for DEFAULT_PARAMS alone."""
    rows: dict[str, Any] = {}
    for source in sources:
        test = source_traces(source, TEST_SEEDS, args.test_episodes)
        det = f1_per_seed(None, test, source)
        f = f1_per_seed(DEFAULT_PARAMS, test, source)
        d = [a - b for a, b in zip(f, det)]
        rows[source] = {"deterministic": _ms(det), "built_in": {
            **_ms(f), "margin": _ms(d), "seeds_within_0.01": sum(x >= -0.01 for x in d), "seeds": len(d)}}
        say(f"held out {source}: det {_ms(det)['mean']:.3f}, built-in {_ms(f)['mean']:.3f}")
    if args.json:
        print(json.dumps({"rows": rows, "test_seeds": [TEST_SEEDS[0], TEST_SEEDS[-1]],
                          "test_episodes": args.test_episodes}, indent=1))
    else:
        print("| source | deterministic | filtered, built in (margin, seeds within 0.01) |")
        print("|---|---|---|")
        for source, row in rows.items():
            r, dd = row["built_in"], row["deterministic"]
            print(f"| {source} | {dd['mean']:.3f} +- {dd['sd']:.3f} | {r['mean']:.3f} +- {r['sd']:.3f} "
                  f"({r['margin']['mean']:+.3f}, {r['seeds_within_0.01']}/{r['seeds']}) |")
    return 0


def _ms(xs: list[float]) -> dict[str, float]:
    return {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0}


if __name__ == "__main__":
    raise SystemExit(main())
