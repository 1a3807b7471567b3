"""``ioi fit``: learn the probabilistic detectors' parameters from frame sources."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ioi_fsm.cli import print_json

from .common import (
    option_files,
    output_path,
    progress,
    refuse_inputs,
    settings,
    settings_option,
    source_paths,
    spec_of,
    whole,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    f = sub.add_parser("fit", help="learn the probabilistic detectors' parameters from traces",
                       description="Fit the per-cue HMMs by counting the detections against the "
                       "traces' cue truths ('cue' lines: when each cue truly held), or by EM "
                       "(Baum-Welch, several starts) on the raw detections for a cue the traces do not "
                       "label; count the joint intent model against the ground truth; with ground "
                       "truth, choose the filtered detector's decision (thresholds, hold times) and "
                       "the joint detector's threshold on the same traces. Writes a YAML file for "
                       "'ioi compare --params' (docs/bayes.md).")
    f.add_argument("traces", nargs="+", metavar="TRACE", help="ioi-trace files or folders")
    f.add_argument("-o", "--output", required=True, metavar="FILE", help="parameters file to write")
    f.add_argument("--starts", type=whole(1), default=4, help="EM starts per cue (default 4)")
    f.add_argument("--max-frames", type=whole(100), default=60_000, help="frames per cue for EM")
    f.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting (docs/perception.md)")
    f.add_argument("--objective", default="f1", metavar="NAME",
                   help="what the decision's calibration maximizes: f1 (default), f<beta>, recall@N")
    f.add_argument("--no-calibrate", action="store_true",
                   help="keep the built-in decision (thresholds, holds) and joint threshold")
    f.add_argument("--skip-bad-lines", action="store_true",
                   help="skip malformed lines (the count is reported) instead of stopping")
    f.add_argument("--json", action="store_true", help="print the parameters as JSON")
    settings_option(f)
    f.add_argument("--spec", default="ioi",
                   help="the spec whose detector the joint model's threshold is calibrated for (default ioi)")
    f.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter")
    f.add_argument("--format", default=None, metavar="NAME",
                   help="the sources' format (default: by file suffix; ioi-trace for .jsonl)")
    f.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..learning.fit import fit_params
    from ..learning.tune import Objective
    output_path("-o", args.output)
    Objective.parse(args.objective)  # a bad objective is refused before any work
    paths = source_paths(args.traces, args.format)
    refuse_inputs("-o", args.output, [*paths, *option_files(args)])
    show = progress(sys.stderr.isatty() and not args.json)
    params = fit_params(paths, config=settings(args.set, args), starts=args.starts,
                        max_frames=args.max_frames, spec=spec_of(args), format=args.format,
                        calibrate=not args.no_calibrate, objective=args.objective,
                        skip_bad_lines=args.skip_bad_lines, progress=lambda m: show(f"decision: {m}"))
    show("")
    for w in params.notes.get("warnings", []):
        print(f"ioi fit: warning: {w}", file=sys.stderr)
    if params.notes.get("skipped_lines"):
        print(f"ioi fit: skipped {params.notes['skipped_lines']} bad line(s)", file=sys.stderr)
    params.save(args.output)
    if args.json:
        print_json(params.to_dict())
    else:
        for cue, m in params.cues.items():
            print(f"{cue}: dwell on {m.dwell_on:.2f} s, off {m.dwell_off:.2f} s, hit {m.hit:.3f}, "
                  f"false alarm {m.false_alarm:.4f}")
        for cue in params.cues:
            print(f"  {cue}: {params.notes.get(f'{cue}_fitted')}")
        hold = ", ".join(f"{c} on {a:g} s / off {b:g} s" for c, (a, b) in params.hold.items()) or "none"
        print(f"decision: on at P >= {params.on:g}, off at P <= {params.off:g}; holds: {hold}")
        print(f"  {params.notes.get('decision', '')}")
        print(f"joint: {params.notes.get('joint')}")
        print(f"wrote {args.output}")
    return 0
