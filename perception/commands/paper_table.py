"""``ioi paper-table``: Table 1 of the paper (AV-IoI against Full-IoI) in simulation."""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import pct, real, settings, suite_options

__all__ = ["register"]


def register(sub: Any) -> None:
    t = sub.add_parser("paper-table", help="reproduce Table 1 (AV-IoI vs Full-IoI) in simulation",
                       description="Run AV-IoI (spec/av_ioi.yaml) and Full-IoI (spec/ioi.yaml) on "
                       "the same simulated suite and print the table in the paper's layout "
                       "beside the paper's figures.")
    suite_options(t)
    t.add_argument("--tolerance", type=real(low=0.0), default=1.0, help="matching tolerance, s")
    t.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. metric=cosine")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..evaluation.paper_table import PAPER_TABLE, paper_table

    cfg = settings(args.set)
    res = paper_table(seed=args.seed, sessions=args.sessions, per_type=args.per_type,
                      noise=args.noise, cfg=cfg, tolerance=args.tolerance)
    if args.json:
        print(json.dumps(res))
        return 0
    su = res["suite"]
    print("Table 1. Performance comparison of the IoI detection algorithms")
    truths = ", ".join(f"{v} {k}" for k, v in sorted(su["truths"].items()))
    print(f"simulated suite: {su['sessions']} sessions, {su['minutes']} min, seed {su['seed']}, "
          f"noise '{su['noise']}'; ground truth {truths}")
    print()
    print(f"{'':10}{'this simulation':^36}   {'paper (Yun et al.)':^32}")
    print(f"{'':10}{'Precision':>11}{'Recall':>11}{'F-measure':>12}   "
          f"{'Precision':>11}{'Recall':>9}{'F-measure':>12}")
    for name, row in res["rows"].items():
        p, r, f = PAPER_TABLE[name]
        print(f"{name:10}{pct(row['precision']):>11}{pct(row['recall']):>11}{pct(row['f1']):>12}   "
              f"{p:>9.2f} %{r:>7.0f} %{f:>10.2f} %")
    av, full = res["rows"]["AV-IoI"], res["rows"]["Full-IoI"]
    print()
    for name, row in (("AV-IoI", av), ("Full-IoI", full)):
        kinds = ", ".join(f"{k} {100 * v:.0f} %" for k, v in row["recall_by_kind"].items())
        print(f"{name} recall by kind: {kinds}; false alarms {row['fp']}")
    return 0
