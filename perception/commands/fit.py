"""``ioi fit``: learn the probabilistic detectors' parameters from frame sources."""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import output_path, settings, settings_option, source_paths, spec_of, whole

__all__ = ["register"]


def register(sub: Any) -> None:
    f = sub.add_parser("fit", help="learn the probabilistic detectors' parameters from traces",
                       description="Fit the per-cue HMMs by EM (Baum-Welch, several starts) on the "
                       "raw detections, and the joint intent model by counting frames labelled "
                       "by the ground truth; write them to a YAML file for 'ioi compare --params'.")
    f.add_argument("traces", nargs="+", metavar="TRACE", help="ioi-trace files or folders")
    f.add_argument("-o", "--output", required=True, metavar="FILE", help="parameters file to write")
    f.add_argument("--starts", type=whole(1), default=4, help="EM starts per cue (default 4)")
    f.add_argument("--max-frames", type=whole(100), default=60_000, help="frames per cue for EM")
    f.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting (docs/perception.md)")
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
    output_path("-o", args.output)
    params = fit_params(source_paths(args.traces, args.format), config=settings(args.set, args),
                        starts=args.starts, max_frames=args.max_frames, spec=spec_of(args),
                        format=args.format)
    params.save(args.output)
    if args.json:
        print(json.dumps(params.to_dict()))
    else:
        for cue, m in params.cues.items():
            print(f"{cue}: dwell on {m.dwell_on:.2f} s, off {m.dwell_off:.2f} s, hit {m.hit:.3f}, "
                  f"false alarm {m.false_alarm:.4f}")
        print(f"joint: {params.notes.get('joint')}")
        print(f"wrote {args.output}")
    return 0
