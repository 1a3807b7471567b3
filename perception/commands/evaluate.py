"""``ioi eval``: the detector on frame sources, matched to their ground truth."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ioi_fsm.cli import UsageError, print_json

from .common import (
    evaluation_options,
    format_scores,
    option_files,
    progress,
    refuse_inputs,
    settings,
    source_paths,
    spec_of,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    e = sub.add_parser("eval", help="evaluate IoI detection on frame sources (ioi-trace files...)",
                       description="Run the detector on traces and match its IoI detections to "
                       "the ground truth (event level): precision, recall, F-measure, latency, "
                       "false alarms per hour. A folder stands for all its files of a registered format "
                       "(*.jsonl for ioi-trace).")
    e.add_argument("traces", nargs="+", metavar="TRACE", help="ioi-trace files or folders")
    evaluation_options(e)
    e.add_argument("--events", metavar="FILE", help="also write the decisions as JSON lines")
    e.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ioi_fsm import Program

    from ..detectors.detector import Detector
    from ..evaluation.evaluate import evaluate_files
    from ..io.sinks import EventLogSink

    spec = spec_of(args)
    cfg = settings(args.set, args)
    program = Program(spec)
    paths = source_paths(args.traces, args.format)
    show = progress(sys.stderr.isatty() and not args.json and len(paths) > 1)
    if args.events == "-":      # standard output carries the report
        raise UsageError("--events -: ioi eval prints its report on standard output; give a file name")
    if args.events:
        refuse_inputs("--events", args.events, [*paths, *option_files(args)])
    sinks = [EventLogSink(args.events, spec=spec.name)] if args.events else []
    done = [0]

    def on_trace(name: str, source: Any, m: Any) -> None:
        done[0] += 1
        show(f"[{done[0]}/{len(paths)}] {Path(name).name}: {len(m.tp)} TP, {len(m.fp)} FP, {len(m.fn)} FN")

    try:
        scores = evaluate_files(paths, lambda: Detector(program, config=cfg), tolerance=args.tolerance,
                                skip_bad_lines=args.skip_bad_lines, format=args.format, sinks=sinks,
                                on_trace=on_trace)
    except BaseException:
        for sink in sinks:   # an incomplete log is not left behind
            sink.abort()
        raise
    finally:
        show("")
    for sink in sinks:
        sink.close()
    if args.json:
        out = scores.to_json()
        out["spec"] = spec.name
        print_json(out)
    else:
        print(format_scores(scores, title=f"evaluation of spec {spec.name} ({spec.source}), "
                                          f"tolerance {args.tolerance:g} s:"))
    return 0
