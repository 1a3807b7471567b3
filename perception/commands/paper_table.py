"""``ioi paper-table``: Table 1 of the paper (AV-IoI against Full-IoI) in simulation."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from ioi_fsm.cli import print_json

from .common import progress, real, seed_list, settings, suite_options

__all__ = ["register"]


def register(sub: Any) -> None:
    t = sub.add_parser("paper-table", help="reproduce Table 1 (AV-IoI vs Full-IoI) in simulation",
                       description="Run AV-IoI (spec/av_ioi.yaml) and Full-IoI (spec/ioi.yaml) on "
                       "the same simulated suites, one per seed, and print the mean +- sd over the "
                       "seeds in the paper's layout beside the paper's figures.")
    suite_options(t, seed=None)
    t.add_argument("--seeds", type=seed_list, default=list(range(1, 21)), metavar="A-B|A,B,...",
                   help="the suites' seeds (default 1-20)")
    t.add_argument("--tolerance", type=real(low=0.0), default=1.0, help="matching tolerance, s (default 1)")
    t.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. metric=cosine")
    t.add_argument("--preset", choices=("paper", "default"), default="paper",
                   help="the perception settings to start from (default paper: the Table 1 "
                        "reproduction; docs/perception.md)")
    t.add_argument("--settings", metavar="FILE",
                   help="perception settings from a YAML file, over the preset (its spec parameters are "
                        "not used here: the table is of the two shipped specs); --set overrides it")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=run)


def _ms(spread: dict[str, Any], scale: float = 100.0, unit: str = " %", digits: int = 1) -> str:
    if spread["mean"] is None:
        return "n/a"
    return f"{scale * spread['mean']:.{digits}f} +- {scale * spread['sd']:.{digits}f}{unit}"


def run(args: argparse.Namespace) -> int:
    from ..evaluation.paper_table import PAPER_TABLE, paper_table

    cfg = settings(args.set, args)
    show = progress(sys.stderr.isatty() and not args.json)
    specs = None  # the paper preset's parameters (paper_table's default)
    if args.preset == "default":
        from ioi_fsm import builtin_spec
        specs = {"AV-IoI": builtin_spec("av_ioi"), "Full-IoI": builtin_spec("ioi")}
    res = paper_table(seeds=args.seeds, sessions=args.sessions, per_type=args.per_type,
                      noise=args.noise, cfg=cfg, tolerance=args.tolerance, specs=specs,
                      on_seed=lambda s: show(f"seed {s} ({args.seeds.index(s) + 1}/{len(args.seeds)})"))
    show("")
    if args.json:
        print_json(res)
        return 0
    su, summary = res["suite"], res["summary"]
    n = len(su["seeds"])
    first, last = su["seeds"][0], su["seeds"][-1]
    seeds = (f"{first}-{last}" if su["seeds"] == list(range(first, last + 1))
             else ",".join(map(str, su["seeds"])))
    print("Table 1. Performance comparison of the IoI detection algorithms")
    truths = ", ".join(f"{v} {k}" for k, v in sorted(su["truths"].items()))
    print(f"simulated suites: {n} seed(s) ({seeds}), each {su['sessions']} sessions; {su['minutes']} min "
          f"in all, noise '{su['noise']}'; ground truth {truths}")
    print(f"this simulation: mean +- sd over the {n} seed(s)")
    print()
    print(f"{'':10}{'Precision':>17}{'Recall':>17}{'F-measure':>17}   paper: P / R / F")
    for name in summary:
        p, r, f = PAPER_TABLE.get(name, (math.nan,) * 3)
        row = summary[name]
        print(f"{name:10}{_ms(row['precision']):>17}{_ms(row['recall']):>17}{_ms(row['f1']):>17}   "
              f"{p:.2f} / {r:.0f} / {f:.2f} %")
    print()
    for name, row in summary.items():
        kinds = ", ".join(f"{k[len('recall_'):]} {_ms(v, digits=0)}" for k, v in row.items()
                          if k.startswith("recall_"))
        print(f"{name} recall by kind: {kinds}; false alarms per seed {_ms(row['fp'], 1.0, '', 1)}")
    if {"AV-IoI", "Full-IoI"} <= set(summary):
        pairs = [(r["rows"]["Full-IoI"]["f1"], r["rows"]["AV-IoI"]["f1"]) for r in res["per_seed"]]
        defined = [(a, b) for a, b in pairs if a is not None and b is not None]
        better = sum(a > b for a, b in defined)
        undefined = f" (F-measure undefined on {len(pairs) - len(defined)}: no detection)" \
            if len(defined) < len(pairs) else ""
        print(f"Full-IoI's F-measure is above AV-IoI's on {better} of {n} seed(s){undefined}")
    return 0
