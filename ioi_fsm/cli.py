"""``ioi``: the one command-line entry point.

Exit codes: 0 success; 1 the check ran and found a problem (an invariant is
violated); 2 bad usage or a spec that does not load (the message says where);
3 a program the command needs is not installed (e.g. Graphviz for SVG/PNG).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .diagram import FORMATS, ToolMissingError
from .errors import IoIError, SpecError
from .spec import BUILTIN_SPECS, Spec, builtin_spec, load_spec

__all__ = ["main", "run", "build_parser", "resolve_spec", "spec_params", "whole", "real", "UsageError",
           "COMMAND_MODULES"]

# Modules that add subcommands (each has register(subparsers)): perception's, by name
COMMAND_MODULES = ("ioi_fsm.perception.commands", "ioi_fsm.adapters.commands")

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MISSING_TOOL = 0, 1, 2, 3
EXIT_IO = 4              # reading or writing failed (a full disk, a vanished file)
EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT, as shells report it)


def resolve_spec(arg: str, params: dict[str, float] | None = None) -> Spec:
    """A spec file path, or the name of a built-in spec when no such file exists."""
    if not Path(arg).exists() and arg in BUILTIN_SPECS:
        return builtin_spec(arg, params=params)
    return load_spec(arg, params=params)


def spec_params(items: Sequence[str]) -> dict[str, float]:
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


def whole(low: int) -> Any:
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


def real(*, low: float | None = None, above: float | None = None) -> Any:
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


# --------------------------------------------------------------------------- verify

def _cmd_verify(args: argparse.Namespace) -> int:
    from .verify import format_report, verify

    code = EXIT_OK
    reports: list[dict[str, Any]] = []
    for n, path in enumerate(args.spec):
        if n and not args.json:
            print()
        spec = resolve_spec(path, spec_params(args.param))
        rep = verify(spec, dt=args.dt, with_paths=args.paths or args.json, max_states=args.max_states,
                     max_edges=args.max_edges)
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
        print_json(reports[0] if len(reports) == 1 else reports, indent=2)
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

    spec = resolve_spec(args.spec, spec_params(args.param))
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
        from .atomic import AtomicOutput, same_file
        path = Path(args.output)
        if Path(args.spec).exists() and same_file(path, args.spec):
            raise SpecError(f"-o {path}: is the spec it draws; an output never overwrites an input",
                            source="command line")
        data = out if isinstance(out, bytes) else out.encode("utf-8")
        try:
            with AtomicOutput(path, binary=True) as output:   # whole or not at all
                output.fh.write(data)
        except (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError) as exc:
            raise SpecError(f"cannot write {path}: {exc.strerror}", source="command line") from None
        except OSError as exc:   # a full disk: exit 4, naming the file
            exc.filename = exc.filename or str(path)
            raise
        print(f"wrote {path} ({fmt}, {len(data)} bytes)", file=sys.stderr)
    return EXIT_OK


# --------------------------------------------------------------------------- main

def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ioi", description="Initiation-of-interaction detection: "
                                 "a formally specified state machine and its tools.", allow_abbrev=False)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    v = sub.add_parser("verify", help="model-check a spec: prove its invariants, report coverage",
                       description="Exhaustively explore a spec at a fixed frame period and check "
                       "the invariants it declares. Exit 0 when all hold, 1 when one is violated "
                       "(the shortest counterexample is printed), 2 when the spec does not load.")
    v.add_argument("spec", nargs="+", help="spec file (or built-in name: ioi, av_ioi)")
    v.add_argument("--dt", type=real(above=0.0), default=0.1, help="frame period in seconds (default 0.1)")
    v.add_argument("--max-states", type=whole(1), default=200_000, metavar="N",
                   help="stop with an error past N states (default 200,000)")
    v.add_argument("--max-edges", type=whole(1), default=1_600_000, metavar="N",
                   help="stop with an error past N steps, a state with one input valuation "
                   "(default 1,600,000: about half a minute and 1.1 GB)")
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

    for module in COMMAND_MODULES:  # by name: the core never depends on what they need
        importlib.import_module(module).register(sub)
    for parser in sub.choices.values():   # one check for every file argument of every command
        # no abbreviated options: a command without --set would otherwise read it as --settings
        parser.allow_abbrev = False
        for action in parser._actions:
            if action.dest in PATH_ARGS and action.type is None:
                action.type = path_arg
    return ap


# the arguments that name files or folders (or a built-in spec or array)
PATH_ARGS = frozenset({"spec", "settings", "params", "events", "output", "traces", "wav", "array",
                       "vision", "sounds", "plots", "annotate", "depth", "intrinsics", "model", "file"})


def path_arg(text: str) -> str:
    """An argparse type for a file argument: anything but an empty name (which the operating
    system would read as the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    return text


def strict_json(obj: Any) -> Any:
    """``obj`` with every float that is not finite (an undefined rate, an infinite one) as None:
    the commands' JSON output is strict JSON, which has no NaN or Infinity."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json(v) for v in obj]
    return obj


def print_json(obj: Any, **options: Any) -> None:
    """Print ``obj`` as strict JSON (:func:`strict_json`)."""
    print(json.dumps(strict_json(obj), allow_nan=False, **options))


def main(argv: Sequence[str] | None = None) -> int:
    try:
        ap = build_parser()
        args = ap.parse_args(argv)
    except KeyboardInterrupt:   # while the commands' modules load
        print("\nioi: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    name = f"ioi {args.command}"
    try:
        code = int(args.func(args))
        sys.stdout.flush()   # a full disk behind stdout shows here, not at exit
        return code
    except ToolMissingError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_MISSING_TOOL
    except (IoIError, UsageError) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", EXIT_USAGE))   # 4 for an output that failed
    except ImportError as exc:  # a command whose install extra is missing
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. piped into head
        _quiet_stdout()
        return EXIT_OK
    except KeyboardInterrupt:
        print(f"\n{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:   # a read or write the command did not expect to fail
        where = exc.filename or ("standard output" if exc.errno == errno.ENOSPC else None)
        print(f"{name}: error: {where + ': ' if where else ''}{exc.strerror or exc}", file=sys.stderr)
        _quiet_stdout()
        return EXIT_IO
    except RecursionError:
        print(f"{name}: error: an input is nested too deeply to process (a guard, a YAML document or a "
              "JSON value)", file=sys.stderr)
        return EXIT_USAGE


def _quiet_stdout() -> None:
    """Stdout is gone (a closed pipe, a full disk): send what is left to /dev/null, so that the
    interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def run() -> None:
    """The ``ioi`` command: :func:`main`, then exit with its code. Once the command has
    returned, a Ctrl-C (a second press after a live run was stopped) has nothing left to stop:
    it is ignored while the interpreter shuts down, instead of printing "Exception ignored"
    from its threads and exit handlers."""
    code = main()
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    # ``python -m ioi_fsm.cli``: run the imported module's entry, so that the commands' errors
    # (raised as ioi_fsm.cli.UsageError) are the classes it catches, not copies in __main__
    from ioi_fsm.cli import run as _run
    _run()
