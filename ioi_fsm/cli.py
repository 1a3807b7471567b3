"""``ioi``: the one command-line entry point.

Exit codes: 0 success; 1 the check ran and found a problem (an invariant is
violated); 2 bad usage or a spec that does not load (the message says where);
3 a program the command needs is not installed (e.g. Graphviz for SVG/PNG).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .diagram import FORMATS, ToolMissingError
from .engine import Event
from .errors import IoIError, SpecError
from .robot import FocusEvent
from .spec import BUILTIN_SPECS, Spec, builtin_spec, load_spec

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MISSING_TOOL = 0, 1, 2, 3


def resolve_spec(arg: str, params: dict[str, float] | None = None) -> Spec:
    """A spec file path, or the name of a built-in spec when no such file exists."""
    if not Path(arg).exists() and arg in BUILTIN_SPECS:
        return builtin_spec(arg, params=params)
    return load_spec(arg, params=params)


def _params(items: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise SpecError(f"--param {item!r}: expected NAME=VALUE, e.g. delta_t1=2.5",
                            source="command line")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise SpecError(f"--param {item!r}: {value!r} is not a number",
                            source="command line") from None
    return out


class UsageError(Exception):
    """A command-line problem that is not about a spec (exit code 2)."""


def _integer(low: int) -> Any:
    """An argparse type: a whole number >= ``low`` (a bad value is a usage error naming it)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{text!r}: must be at least {low}")
        return v
    return parse


def _real(*, low: float | None = None, above: float | None = None) -> Any:
    """An argparse type: a finite number, >= ``low`` or > ``above`` when given."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r}: must be finite")
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"{text!r}: must be at least {low:g}")
        if above is not None and v <= above:
            raise argparse.ArgumentTypeError(f"{text!r}: must be greater than {above:g}")
        return v
    return parse


def _levels(text: str) -> list[float]:
    """An argparse type: comma-separated noise levels, each a finite number >= 0, no repeats."""
    parse = _real(low=0.0)
    levels = [parse(item.strip()) for item in text.split(",")]
    if len(set(levels)) != len(levels):
        raise argparse.ArgumentTypeError(f"{text!r}: a level is repeated")
    return levels


# --------------------------------------------------------------------------- verify

def _cmd_verify(args: argparse.Namespace) -> int:
    from .verify import format_report, verify

    code = EXIT_OK
    reports: list[dict[str, Any]] = []
    for n, path in enumerate(args.spec):
        if n and not args.json:
            print()
        spec = resolve_spec(path, _params(args.param))
        rep = verify(spec, dt=args.dt, with_paths=args.paths or args.json)
        if not rep.ok:
            code = EXIT_FAILED
        if args.json:
            data = rep.to_json()
            if not args.paths:
                data.pop("paths")
            assert spec.analysis is not None
            data["load_time"] = {"max_transitions_per_step": spec.analysis.max_chain,
                                 "stays_put": spec.analysis.stay_put}
            reports.append(data)
            continue
        print(_load_time_text(spec))
        print(format_report(rep))
        if args.paths:
            from .verify import format_steps
            print("shortest frame sequence firing each transition:")
            for name, steps in rep.paths.items():
                print(f"  {name} ({len(steps)} frames)")
                print("\n".join("    " + ln for ln in format_steps(rep, steps)))
    if args.json:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    return code


def _load_time_text(spec: Spec) -> str:
    a = spec.analysis
    assert a is not None
    lines = [f"spec {spec.name} ({spec.source}) loaded: {len(spec.states)} states, "
             f"{len(spec.transitions)} transitions, {len(spec.timers)} timers",
             "  guards from each state are mutually exclusive over every input valuation and "
             "timer region (proved by enumeration)",
             f"  a step takes at most {a.max_chain} transition(s); it never revisits a state",
             "  staying put is the only default; a state stays when:"]
    for s in spec.states:
        stay, total = a.stay_counts[s.name]
        rows = a.stay_put[s.name] or ["never (some transition is always enabled)"]
        lines.append(f"    {s.name} ({stay}/{total} valuations):")
        lines += [f"      {r}" for r in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------- diagram

def _cmd_diagram(args: argparse.Namespace) -> int:
    from . import diagram as dg
    from .scxml import to_scxml

    spec = resolve_spec(args.spec, _params(args.param))
    fmt = args.format
    if fmt == "scxml":
        out: str | bytes = to_scxml(spec)
    else:
        d = dg.diagram(spec, highlight=args.highlight)
        if fmt == "mermaid":
            out = dg.to_mermaid(d)
        elif fmt == "plantuml":
            out = dg.to_plantuml(d)
        elif fmt == "table":
            out = dg.to_table(d)
        elif fmt == "dot":
            out = dg.to_dot(d)
        else:
            if fmt == "png" and args.output in (None, "-") and sys.stdout.isatty():
                raise SpecError("--format png writes binary data: give -o FILE.png",
                                source="command line")
            out = dg.render_graphviz(dg.to_dot(d), fmt)
    if args.output in (None, "-"):
        if isinstance(out, bytes):
            sys.stdout.buffer.write(out)
        else:
            sys.stdout.write(out)
    else:
        path = Path(args.output)
        try:
            if isinstance(out, bytes):
                path.write_bytes(out)
            else:
                path.write_text(out, encoding="utf-8")
        except OSError as exc:
            raise SpecError(f"cannot write {path}: {exc.strerror}", source="command line") from None
        print(f"wrote {path} ({fmt}, {len(out)} bytes)", file=sys.stderr)
    return EXIT_OK


# --------------------------------------------------------------------------- demo

def _perception() -> Any:
    try:  # imported by name: the core itself never depends on perception
        commands = importlib.import_module("ioi_fsm.perception.commands")
    except ImportError as exc:
        raise UsageError(f"{exc}; the perception commands need the extra: "
                         "pip install 'ioi-fsm[perception]'") from None
    return commands


def _cmd_simulate(args: argparse.Namespace) -> int:
    return int(_perception().cmd_simulate(args))


def _cmd_eval(args: argparse.Namespace) -> int:
    return int(_perception().cmd_eval(args, resolve_spec(args.spec, _params(args.param))))


def _cmd_paper_table(args: argparse.Namespace) -> int:
    return int(_perception().cmd_paper_table(args))


def _cmd_compare(args: argparse.Namespace) -> int:
    return int(_perception().cmd_compare(args, resolve_spec(args.spec, _params(args.param))))


def _cmd_fit(args: argparse.Namespace) -> int:
    return int(_perception().cmd_fit(args))


def _cmd_ssl(args: argparse.Namespace) -> int:
    return int(_perception().cmd_ssl(args))


def _cmd_merge(args: argparse.Namespace) -> int:
    return int(_perception().cmd_merge(args))


def _cmd_demo(args: argparse.Namespace) -> int:
    if not args.scripted:
        return int(_perception().cmd_main_job(args, resolve_spec(args.spec)))
    return _scripted_demo(args)


def _scripted_demo(args: argparse.Namespace) -> int:
    from .demo import Scene, run_demo

    spec = resolve_spec(args.spec)

    def emit(t: float, scene: Scene | None, ev: Event | FocusEvent | None) -> None:
        if args.json:
            if scene is not None:
                rec: dict[str, Any] = {"t": t, "scene": scene.note}
            elif isinstance(ev, Event):
                rec = {"event": "transition", **ev.to_json()}
            else:
                assert ev is not None
                rec = {"event": "focus", **ev.to_json()}
            print(json.dumps(rec))
            return
        if scene is not None:
            print(f"\n{t:6.1f} s  -- {scene.note}")
        elif isinstance(ev, Event):
            tag = f"   IoI detected ({ev.path} path)" if ev.detected else ""
            print(f"{t:6.1f} s  {ev.person:<6} {ev.source} -> {ev.target} [{ev.transition}]{tag}")
        elif isinstance(ev, FocusEvent):
            who = ev.person if ev.person is not None else "nobody"
            print(f"{t:6.1f} s  robot attends to {who}")

    if not args.json:
        print(f"IoI demo: a scripted two-person scene through spec {spec.name} ({spec.source}), "
              "10 frames per second")
    detections = run_demo(spec, emit)
    if args.json:
        print(json.dumps({"summary": {"detections": [e.to_json() for e in detections]}}))
    else:
        print(f"\n{len(detections)} IoI detection(s):")
        for e in detections:
            print(f"  t = {e.t:5.1f} s  {e.person:<6} {e.path} path")
    return EXIT_OK


# --------------------------------------------------------------------------- main

def _suite_options(p: argparse.ArgumentParser, *, sessions: bool = True, seed: int = 1) -> None:
    """The options that choose a simulated suite (docs/simulation.md)."""
    if sessions:
        p.add_argument("--sessions", type=_integer(1), default=10, help="sessions (default 10)")
    p.add_argument("--per-type", type=_integer(1), default=2,
                   help="scenes of each type per session (default 2)")
    p.add_argument("--seed", type=int, default=seed, help=f"simulation seed (default {seed})")
    p.add_argument("--noise", default="paper", choices=("none", "paper", "high"),
                   help="sensor noise level (default paper)")


def _evaluation_options(p: argparse.ArgumentParser) -> None:
    """The options of the commands that evaluate detectors on traces."""
    p.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    p.add_argument("--tolerance", type=_real(low=0.0), default=1.0,
                   help="a detection up to this long after an interval's end still matches (s)")
    p.add_argument("--skip-bad-lines", action="store_true",
                   help="skip malformed lines (the count is reported) instead of stopping")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. metric=cosine, s_on=0.2 (docs/perception.md)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ioi", description="Initiation-of-interaction detection: "
                                 "a formally specified state machine and its tools.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    v = sub.add_parser("verify", help="model-check a spec: prove its invariants, report coverage",
                       description="Exhaustively explore a spec at a fixed frame period and check "
                       "the invariants it declares. Exit 0 when all hold, 1 when one is violated "
                       "(the shortest counterexample is printed), 2 when the spec does not load.")
    v.add_argument("spec", nargs="+", help="spec file (or built-in name: ioi, av_ioi)")
    v.add_argument("--dt", type=_real(above=0.0), default=0.1, help="frame period in seconds (default 0.1)")
    v.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter (repeatable)")
    v.add_argument("--paths", action="store_true",
                   help="print the shortest frame sequence that fires each transition")
    v.add_argument("--json", action="store_true", help="print one JSON object per spec")
    v.set_defaults(func=_cmd_verify)

    g = sub.add_parser("diagram", help="draw a spec's state diagram or export it",
                       description="Generate a state diagram or an interchange file from a spec "
                       "(no running machine involved). svg and png need Graphviz's dot program; "
                       "the other formats need nothing.")
    g.add_argument("spec", help="spec file (or built-in name: ioi, av_ioi)")
    g.add_argument("--format", "-f", choices=FORMATS, default="dot", help="output format (default dot)")
    g.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of standard output")
    g.add_argument("--highlight", metavar="STATE",
                   help="mark one state, e.g. the robot-level state of a running robot")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter (repeatable)")
    g.set_defaults(func=_cmd_diagram)

    d = sub.add_parser("demo", help="the main job: a simulated living room through the detector",
                       description="Simulate a domestic scene (two people, a radio; the paper's "
                       "situations), run the IoI detector on it, print IoI events as they happen "
                       "and end with the evaluation. --scripted runs a short scripted scene "
                       "through the machine alone instead.")
    d.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    _suite_options(d, sessions=False, seed=7)
    d.add_argument("--tolerance", type=_real(low=0.0), default=1.0, help="matching tolerance, s")
    d.add_argument("--scripted", action="store_true",
                   help="the scripted two-person scene through the machine, without perception")
    d.add_argument("--json", action="store_true", help="with --scripted: JSON lines")
    d.set_defaults(func=_cmd_demo)

    m = sub.add_parser("simulate", help="write a simulated suite of ioi-trace files",
                       description="Simulate the paper's experiment (docs/simulation.md) and "
                       "write one ioi-trace file per session, with ground truth, plus suite.json.")
    m.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    _suite_options(m)
    m.add_argument("--audio", action="store_true",
                   help="also render what the robot's array hears (one WAV per session; needs "
                        "pyroomacoustics)")
    m.add_argument("--json", action="store_true", help="print a JSON summary")
    m.set_defaults(func=_cmd_simulate)

    e = sub.add_parser("eval", help="evaluate IoI detection on ioi-trace files",
                       description="Run the detector on traces and match its IoI detections to "
                       "the ground truth (event level): precision, recall, F-measure, latency, "
                       "false alarms per hour. A folder stands for all its *.jsonl files.")
    e.add_argument("traces", nargs="+", metavar="TRACE", help="ioi-trace files or folders")
    _evaluation_options(e)
    e.add_argument("--events", metavar="FILE", help="also write the decisions as JSON lines")
    e.set_defaults(func=_cmd_eval)

    t = sub.add_parser("paper-table", help="reproduce Table 1 (AV-IoI vs Full-IoI) in simulation",
                       description="Run AV-IoI (spec/av_ioi.yaml) and Full-IoI (spec/ioi.yaml) on "
                       "the same simulated suite and print the table in the paper's layout "
                       "beside the paper's figures.")
    _suite_options(t)
    t.add_argument("--tolerance", type=_real(low=0.0), default=1.0, help="matching tolerance, s")
    t.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. metric=cosine")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_cmd_paper_table)

    c = sub.add_parser("compare", help="deterministic vs filtered vs joint detectors, side by side",
                       description="Evaluate the deterministic (debounced), the filtered (per-cue "
                       "Bayes filters) and the joint (intent HMM) detectors on the same traces, "
                       "or with --sweep on simulated suites across noise levels (docs/bayes.md).")
    c.add_argument("traces", nargs="*", metavar="TRACE", help="ioi-trace files or folders")
    _evaluation_options(c)
    c.add_argument("--params", metavar="FILE", help="filter parameters from 'ioi fit' (default: built in)")
    c.add_argument("--sweep", action="store_true", help="simulate and compare across noise levels")
    c.add_argument("--levels", metavar="K,K,...", type=_levels,
                   help="noise levels for --sweep, times the 'paper' setting (default 0,0.5,...,3)")
    c.add_argument("--sessions", type=_integer(1), default=10, help="sessions per level with --sweep")
    c.add_argument("--seed", type=int, default=1, help="suite seed with --sweep (default 1)")
    c.add_argument("--plots", metavar="DIR", help="with --sweep: write PNG plots to DIR")
    c.set_defaults(func=_cmd_compare)

    f = sub.add_parser("fit", help="learn the probabilistic detectors' parameters from traces",
                       description="Fit the per-cue HMMs by EM (Baum-Welch, several starts) on the "
                       "raw detections, and the joint intent model by counting frames labelled "
                       "by the ground truth; write them to a YAML file for 'ioi compare --params'.")
    f.add_argument("traces", nargs="+", metavar="TRACE", help="ioi-trace files or folders")
    f.add_argument("-o", "--output", required=True, metavar="FILE", help="parameters file to write")
    f.add_argument("--starts", type=_integer(1), default=4, help="EM starts per cue (default 4)")
    f.add_argument("--max-frames", type=_integer(100), default=60_000, help="frames per cue for EM")
    f.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting (docs/perception.md)")
    f.add_argument("--json", action="store_true", help="print the parameters as JSON")
    f.set_defaults(func=_cmd_fit)

    a = sub.add_parser("ssl", help="sound source localization from a multichannel WAV file",
                       description="Localize sound sources in a multichannel PCM WAV file (one "
                       "channel per microphone) with MUSIC, NormMUSIC or SRP-PHAT, track them, "
                       "and write an ioi-trace whose frames carry only sounds (t = each block's "
                       "centre time in the file), to merge with a vision trace (docs/ssl.md).")
    a.add_argument("wav", help="multichannel 16- or 32-bit PCM WAV file")
    a.add_argument("--array", default="kinect7",
                   help="kinect7, respeaker4, respeaker6, or an array file (JSON/YAML: mics in metres)")
    a.add_argument("--method", default="normmusic", choices=("music", "normmusic", "srp"),
                   help="localization method (default normmusic: the best in docs/ssl.md)")
    a.add_argument("--sources", type=_integer(1), default=2, help="sources to look for per block (default 2)")
    a.add_argument("--rate", type=_integer(1), default=16000,
                   help="the file's sample rate, Hz (default 16000)")
    a.add_argument("--nfft", type=_integer(8), default=512, help="STFT length (default 512)")
    a.add_argument("--block-frames", type=_integer(1), default=16, help="STFT frames per block (default 16)")
    a.add_argument("--band", default="300,3500", help="frequency band, Hz (default 300,3500)")
    a.add_argument("--step", type=_real(above=0.0), default=1.0,
                   help="azimuth grid step, degrees (default 1)")
    a.add_argument("--threshold-db", type=_real(), default=None,
                   help="peak prominence over the spectrum's median to count as a source "
                        "(default 3 for MUSIC, 1 for SRP)")
    a.add_argument("--min-interval", type=_real(low=0.0), default=20.0,
                   help="sources closer than this (degrees) are one (default 20)")
    a.add_argument("--yaw-deg", type=_real(), default=0.0,
                   help="the array's mounting yaw in the robot frame (degrees)")
    a.add_argument("-o", "--output", metavar="FILE", help="ioi-trace to write (default: standard output)")
    a.set_defaults(func=_cmd_ssl)

    g2 = sub.add_parser("merge", help="put the sounds of an 'ioi ssl' trace into a vision trace",
                        description="Write VISION with its sounds replaced by those of SOUNDS (a "
                        "sounds-only trace from 'ioi ssl'): each frame takes the sounds of the "
                        "audio block whose span contains its time. Ground truth is kept.")
    g2.add_argument("vision", help="ioi-trace with persons (and ground truth)")
    g2.add_argument("sounds", help="sounds-only ioi-trace from 'ioi ssl'")
    g2.add_argument("-o", "--output", required=True, metavar="FILE", help="merged ioi-trace")
    g2.set_defaults(func=_cmd_merge)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args))
    except ToolMissingError as exc:
        print(f"ioi {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_MISSING_TOOL
    except (IoIError, UsageError) as exc:
        print(f"ioi {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # a bad option value (e.g. --set metric=euclid)
        print(f"ioi {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. piped into head
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
