"""``ioi compare``: the deterministic, filtered and joint detectors side by side."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from ioi_fsm.cli import UsageError, print_json

from .common import (
    evaluation_options,
    level_list,
    output_path,
    pct,
    progress,
    seed_list,
    settings,
    source_paths,
    spec_of,
    whole,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    c = sub.add_parser("compare", help="deterministic vs filtered vs joint detectors, side by side",
                       description="Evaluate the deterministic (debounced), the filtered (per-cue "
                       "Bayes filters) and the joint (intent HMM) detectors on the same traces, "
                       "or with --sweep on simulated suites across noise levels (docs/bayes.md).")
    c.add_argument("traces", nargs="*", metavar="TRACE", help="ioi-trace files or folders")
    evaluation_options(c)
    c.add_argument("--params", metavar="FILE", help="filter parameters from 'ioi fit' (default: built in)")
    c.add_argument("--sweep", action="store_true", help="simulate and compare across noise levels")
    c.add_argument("--levels", metavar="K,K,...", type=level_list,
                   help="noise levels for --sweep: in the paper's room, times its 'paper' setting "
                        "(default 0,0.5,...,3); in the home family, names (default none,low,mid,high)")
    c.add_argument("--family", choices=("paper", "home"), default="paper",
                   help="with --sweep: the paper's room (default) or the home family (docs/simulation.md)")
    c.add_argument("--sessions", type=whole(1), default=10, help="sessions per level with --sweep")
    c.add_argument("--seed", type=int, default=1, help="suite seed with --sweep (default 1)")
    c.add_argument("--seeds", type=seed_list, default=None, metavar="A-B|A,B,...",
                   help="with --sweep: one suite per seed and level, and the mean +- sd over the seeds")
    c.add_argument("--plots", metavar="DIR", help="with --sweep: write PNG plots to DIR")
    c.set_defaults(func=run)


def _params(path: str | None) -> Any:
    from ..detectors.params import DEFAULT_PARAMS, FilterParams
    return FilterParams.load(path) if path else DEFAULT_PARAMS


def _table(rows: Sequence[dict[str, Any]]) -> str:
    out = [f"{'detector':15}{'precision':>11}{'recall':>10}{'F':>9}{'TP':>5}{'FP':>5}{'FN':>5}"
           f"{'latency med/p90 (s)':>22}{'FA/h':>8}{'AUROC':>8}"]
    for r in rows:
        lat = (f"{r['latency_median_s']:.2f} / {r['latency_p90_s']:.2f}"
               if r["latency_median_s"] is not None else "n/a")
        au = f"{r['frame_auroc']:.3f}" if r["frame_auroc"] is not None else "n/a"
        fa = f"{r['false_alarms_per_hour']:.1f}" if r["false_alarms_per_hour"] is not None else "n/a"
        out.append(f"{r['detector']:15}{pct(r['precision']):>11}{pct(r['recall']):>10}"
                   f"{pct(r['f1']):>9}{r['tp']:>5}{r['fp']:>5}{r['fn']:>5}{lat:>22}{fa:>8}{au:>8}")
    if any(r["detector"] == "joint" for r in rows):
        out.append(JOINT_NOTE)
    return "\n".join(out)


JOINT_NOTE = ("(joint: a frame-level score of intent, judged by its AUROC; its events are that score "
              "crossing a fixed threshold, a baseline rather than a detector: docs/bayes.md)")


def run(args: argparse.Namespace) -> int:
    from ..evaluation.evaluate import SWEEP_LEVELS, compare_files, sweep

    spec = spec_of(args)
    cfg = settings(args.set, args)
    if args.plots:
        output_path("--plots", args.plots, folder=True)
    if not args.sweep and (args.plots or args.levels or args.sessions != 10 or args.seed != 1
                           or args.seeds or args.family != "paper"):
        raise UsageError("--plots, --levels, --family, --sessions, --seed and --seeds go with --sweep")
    params = _params(args.params)
    if args.sweep and (args.seeds is not None or args.family == "home"):
        return _sweep_seeds(args, spec, cfg, params)
    if args.sweep:
        chosen = _numeric_levels(args.levels) or list(SWEEP_LEVELS)
        show = progress(sys.stderr.isatty() and not args.json)
        rows = sweep(spec, levels=chosen, seed=args.seed, sessions=args.sessions, params=params,
                     cfg=cfg, tolerance=args.tolerance,
                     on_level=lambda k: show(f"noise level {k:g} ({chosen.index(k) + 1}/{len(chosen)})"))
        show("")
        written: list[str] = []
        if args.plots:
            from ..plots import plot_sweep, plot_timeline
            written = plot_sweep(rows, args.plots)
            written.append(plot_timeline(spec, params, cfg, args.plots, noise=2.5, seed=args.seed))
        if args.json:
            print_json({"sweep": rows, "plots": written})
            return 0
        for k in chosen:
            print(f"noise level {k:g} x 'paper':")
            print("  " + _table([r for r in rows if r["noise"] == k]).replace("\n", "\n  "))
        for p in written:
            print(f"wrote {p}")
        return 0
    if not args.traces:
        raise UsageError("give TRACE files or folders, or --sweep")
    rows = compare_files(source_paths(args.traces, args.format), spec, params=params, cfg=cfg,
                         tolerance=args.tolerance, skip_bad_lines=args.skip_bad_lines, format=args.format)
    if args.json:
        print_json({"detectors": rows})
    else:
        print(_table(rows))
        note = _debounce_note(cfg, rows)
        if note:
            print(note)
        if rows and rows[0].get("skipped_lines"):
            print(f"skipped {rows[0]['skipped_lines']} bad line(s)")
    return 0


def _debounce_note(cfg: Any, rows: Sequence[dict[str, Any]]) -> str:
    """A line saying which of the given debounce settings the filtered detector does not use
    (its belief thresholds and holds decide instead), or "" when none differs from the defaults."""
    from dataclasses import fields

    from ..frontend.config import PerceptionConfig
    default = PerceptionConfig()
    names = [f.name for f in fields(PerceptionConfig)
             if f.name.endswith(("_on", "_off", "_gap")) and getattr(cfg, f.name) != getattr(default, f.name)]
    if not names or not any(r["detector"] == "filtered" for r in rows):
        return ""
    return (f"(filtered: its belief thresholds and holds decide the cues, so {', '.join(names)} "
            "apply to the deterministic detector only: docs/bayes.md)")


def _sweep_seeds(args: argparse.Namespace, spec: Any, cfg: Any, params: Any) -> int:
    """--sweep with --seeds (or --family home): mean +- sd over seeds at every level."""
    from ..evaluation.sweep_seeds import sweep_seeds
    if args.plots:
        raise UsageError("--plots draws the one-seed sweep of the paper's room; leave out --seeds "
                         "and --family home")
    if args.family == "home":
        from ..simulation.family import NOISE
        chosen: list[Any] = list(args.levels) if args.levels else list(NOISE)
        bad = [v for v in chosen if v not in NOISE]
        if bad:
            raise UsageError(f"--levels {','.join(map(str, chosen))}: the home family's levels are "
                             f"{', '.join(NOISE)}")
    else:
        from ..evaluation.evaluate import SWEEP_LEVELS
        chosen = _numeric_levels(args.levels) or list(SWEEP_LEVELS)
    seeds = args.seeds or [args.seed]
    show = progress(sys.stderr.isatty() and not args.json)
    rows = sweep_seeds(spec, family=args.family, levels=chosen, seeds=seeds, sessions=args.sessions,
                       params=params, cfg=cfg, tolerance=args.tolerance,
                       on_step=lambda lv, s: show(f"level {lv}, seed {s}"))
    show("")
    if args.json:
        print_json({"family": args.family, "seeds": seeds, "sweep": rows})
        return 0
    print(f"{args.family} {'family' if args.family == 'home' else 'room'}: {len(seeds)} seed(s), "
          f"{args.sessions} sessions each; mean +- sd over the seeds")
    for lv in chosen:
        print(f"noise level {lv}{'' if args.family == 'home' else ' x paper'}:")
        for r in (r for r in rows if r["noise"] == lv):
            extra = (f"; within 0.01 of deterministic or better on {r['seeds_within_0.01']}/"
                     f"{r['seeds']} seeds" if r["detector"] == "filtered" else "")
            print(f"  {r['detector']:13} F {_ms(r, 'f1')}  P {_ms(r, 'precision')}  "
                  f"R {_ms(r, 'recall')}{extra}")
    return 0


def _ms(r: dict[str, Any], key: str) -> str:
    m, sd = r[key], r[key + "_sd"]
    if m is None:
        return "  n/a        "
    return f"{m:.3f} +- {sd:.3f}" if sd is not None else f"{m:.3f}"


def _numeric_levels(chosen: list[Any] | None) -> list[float] | None:
    """The paper room's levels (numbers); names are the home family's: a usage error here."""
    if chosen and any(isinstance(v, str) for v in chosen):
        raise UsageError(f"--levels {','.join(chosen)}: names are the home family's levels (--family "
                         "home); the paper's room takes numbers, times its 'paper' setting")
    return chosen
