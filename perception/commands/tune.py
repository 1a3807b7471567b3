"""``ioi tune``: learn the perception settings and the spec's extension parameters from
labelled traces, by k-fold cross-validation over whole traces; write a settings file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ioi_fsm.cli import UsageError, print_json

from .common import (
    evaluation_options,
    option_files,
    output_path,
    progress,
    refuse_inputs,
    settings,
    source_paths,
    spec_of,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    t = sub.add_parser("tune", help="learn perception settings and spec parameters from labelled traces",
                       description="Search the perception settings (eq. 1, the frontal face, debouncing) "
                       "and the spec's extension parameters that score best on labelled traces, by "
                       "k-fold cross-validation over whole traces; print the held-out folds' scores "
                       "beside the starting settings' and write the settings found on all traces as a "
                       "settings file (for --settings), unless the held-out folds say they do no better "
                       "than the starting ones (--guard). docs/perception.md, 'Tuning'.")
    t.add_argument("traces", nargs="+", metavar="TRACE", help="labelled traces (files or folders)")
    t.add_argument("-o", "--output", required=True, metavar="FILE", help="the settings file to write")
    evaluation_options(t)
    t.add_argument("--objective", default="f1",
                   help="f1 (default), f<beta> (e.g. f0.5 favours precision, f2 recall), or recall@N: "
                        "the recall at no more than N false alarms per hour")
    t.add_argument("--folds", type=int, default=None,
                   help="cross-validation folds over whole traces (default 5, or as many as there are "
                        "traces when fewer; 0: none)")
    t.add_argument("--seed", type=int, default=0, help="the seed of the traces' assignment to folds")
    t.add_argument("--rounds", type=int, default=3, help="rounds of coordinate descent (default 3)")
    t.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="search NAME (a perception setting or a spec parameter) over these values "
                        "instead of its default grid, or add it: the settings found take one of them "
                        "(the guard may still keep the starting settings, and says so)")
    t.add_argument("--skip", action="append", default=[], metavar="NAME",
                   help="do not tune NAME (keep its starting value)")
    t.add_argument("--guard", default=None, metavar="SE",
                   help="keep the starting settings unless the held-out folds' mean gain over them "
                        "exceeds SE standard errors (default 1; 0: any positive gain); "
                        "off: write the settings found whatever the folds say")
    t.add_argument("--engine", choices=("auto", "batch", "online"), default="auto",
                   help="batch: the compiled evaluation (needs numba; the same detections as online), "
                        "online: the Runner; auto (default): batch where it can")
    t.set_defaults(func=run)


def _space(args: argparse.Namespace) -> tuple[Any, ...]:
    from ..frontend.config import OFF, OPTIONAL
    from ..learning.tune import DEFAULT_SPACE, PERCEPTION, WORDS, Dimension
    dims = {d.name: d for d in DEFAULT_SPACE}
    for item in args.grid:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise UsageError(f"--grid {item!r}: expected NAME=V1,V2,... e.g. delta_t1=2,2.5,3")
        parts = [v.strip() for v in values.split(",") if v.strip()]
        if name in WORDS:
            bad = [v for v in parts if v not in WORDS[name]]
            if bad:
                raise UsageError(f"--grid {item!r}: {name} is {' or '.join(WORDS[name])}, not {bad[0]!r}")
            dims[name] = Dimension(name, tuple(parts), only=True)
            continue
        try:
            nums = tuple(None if name in OPTIONAL and v.lower() in OFF else float(v) for v in parts)
        except ValueError:
            raise UsageError(f"--grid {item!r}: the values must be numbers"
                             + (" (or off)" if name in OPTIONAL else "")) from None
        if name not in PERCEPTION and not name.isidentifier():
            raise UsageError(f"--grid {item!r}: {name!r} is not a setting or parameter name")
        if name == "delta_l":
            raise UsageError("--grid delta_l: eq. (1)'s angle is tuned as the perception setting "
                             "delta_l_deg (which takes precedence over the spec's delta_l)")
        dims[name] = Dimension(name, nums, only=True)
    gridded = {item.partition("=")[0].strip() for item in args.grid}
    for name in dict.fromkeys(args.skip):
        if name in gridded:
            raise UsageError(f"--skip {name}: it also has a --grid; give one or the other")
        if name not in dims:
            raise UsageError(f"--skip {name}: not a tuned name; tuned: {', '.join(dims)}")
        del dims[name]
    return tuple(dims.values())


def run(args: argparse.Namespace) -> int:
    from ioi_fsm.cli import resolve_spec

    from ..io.atomic import write_text_atomic
    from ..learning.tune import GUARD_SE, Evaluator, Objective, check_guard, load_traces, total, tune

    objective = Objective.parse(args.objective)
    guard = check_guard(_guard(args.guard, GUARD_SE))
    if args.folds is not None and args.folds < 0:
        raise UsageError(f"--folds {args.folds}: 0 (no cross-validation) or 2 or more")
    if args.rounds < 1:
        raise UsageError(f"--rounds {args.rounds}: at least 1")
    space = _space(args)
    output_path("-o", args.output)
    spec = spec_of(args)  # checks --spec, --preset, --settings and --param before any work
    cfg = settings(args.set, args)
    paths = source_paths(args.traces, args.format)
    refuse_inputs("-o", args.output, [*paths, *option_files(args)])
    declared = {q.name for q in spec.parameters}
    for item in args.grid:
        name = item.partition("=")[0].strip()
        if name not in declared and not hasattr(cfg, name):
            raise UsageError(f"--grid {name}: neither a perception setting nor a parameter of spec "
                             f"{spec.name} (its parameters: {', '.join(sorted(declared))})")
    _check_values(space, cfg, spec, args.spec)   # every grid value, before the traces are read
    show = progress(sys.stderr.isatty() and not args.json)
    show(f"reading {len(paths)} trace(s)")
    traces = load_traces(paths, format=args.format, skip_bad_lines=args.skip_bad_lines)
    implied = args.folds is None
    if args.folds is None:   # the default: 5, or fewer for fewer traces (none for one)
        args.folds = min(5, len(traces)) if len(traces) >= 2 else 0
    if args.folds == 0 and args.guard is not None and guard is not None:
        raise UsageError(f"--guard {args.guard}: the guard judges by the cross-validation, and there is "
                         + ("none over one trace" if implied else "none with --folds 0")
                         + " (--guard off, or more traces)")
    if not any(tr.truths for tr in traces):
        raise UsageError("no trace has ground truth: ioi tune learns from labelled traces "
                         "(truth lines, docs/trace-format.md)")
    from ..frontend.settings_file import Settings
    fixed = {q.name: q.value for q in spec.parameters}   # with --preset, --settings and --param
    base = Settings(cfg, {}, None)
    source_spec = args.spec

    def make_spec(params: dict[str, float]) -> Any:
        return resolve_spec(source_spec, {**fixed, **params})

    ev = Evaluator(traces, make_spec, base=base, tolerance=args.tolerance, engine=args.engine)
    rep = tune(ev, objective, folds=args.folds, seed=args.seed, space=space, rounds=args.rounds,
               guard=guard, progress=lambda m: show(f"[{ev.runs} runs] {m}"))
    show("")
    comment = (f"written by ioi tune ({objective.label}, {args.folds}-fold cross-validation) on "
               f"{len(traces)} trace(s) with spec {spec.name}")
    try:
        write_text_atomic(args.output, rep.settings.to_text(comment=comment, full=True), inputs=paths)
    except (OSError, ValueError) as exc:
        raise UsageError(f"-o {args.output}: cannot write: {getattr(exc, 'strerror', None) or exc}") from None
    everything = total(ev.counts(rep.chosen), range(len(traces))).metrics()
    out = {"objective": objective.label, "folds": rep.folds, "held_out": rep.summary(),
           "chosen": rep.chosen, "found": rep.found, "adopted": rep.adopted,
           "guard": {"se": guard, "reason": rep.reason},
           "all_traces": everything, "output": str(args.output),
           "runs": rep.evaluations, "person_frames": rep.person_frames,
           "cpu_seconds": round(rep.seconds, 2), "traces": len(traces), "spec": spec.name,
           "engine": "batch" if ev.uses_batch else "online"}
    if args.json:
        print_json(out, default=float)
        return 0
    print(f"ioi tune: {len(traces)} trace(s), spec {spec.name}, objective {objective.label}")
    if rep.folds:
        print(f"held-out folds ({args.folds}-fold cross-validation over whole traces):")
        print(f"  {'fold':>4}  {'traces':>6}  {'tuned':>8}  {'start':>8}")
        over = False
        for f in rep.folds:
            cells = []
            for side in ("tuned", "start"):
                x = f[side]["objective"]
                if objective.kind == "recall" and x is not None and x < 0:   # over the budget
                    over = True
                    cells.append(f"{-x:6.1f}/h")
                else:
                    cells.append(_v(x))
            print(f"  {f['fold']:>4}  {len(f['traces']):>6}  {cells[0]}  {cells[1]}")
        if over:
            print(f"  (N/h: over the budget of {objective.budget:g} false alarms per hour, with N of them;"
                  " the objective's mean counts such a fold as -N)")
        s = rep.summary()
        for key in ("objective", "f1", "precision", "recall"):
            print(f"  {key:>9}: tuned {_ms(s['tuned'][key])}, start {_ms(s['start'][key])}")
    else:
        print(f"no cross-validation ({'one trace' if implied else '--folds 0'}): the settings found are "
              "written unjudged, and the scores below are on the traces tuned on")
    if rep.adopted:
        print(f"adopted the settings found ({rep.reason})")
    else:
        moved = ", ".join(f"{k}={_word(v)}" for k, v in rep.found.items() if rep.chosen.get(k) != v)
        print(f"kept the starting settings: {rep.reason} ("
              + (f"--guard off writes the settings found: {moved})" if moved
                 else "the search on all traces found no change either)"))
    m = everything
    print(f"on all traces with the settings written: F1 {_v(m['f1'])}, precision {_v(m['precision'])}, "
          f"recall {_v(m['recall'])}")
    print(f"wrote {Path(args.output)}; the searched values: "
          + ", ".join(f"{k}={_word(v)}" for k, v in rep.chosen.items()))
    print(f"({rep.evaluations} settings run, {rep.person_frames:,} person-frames in "
          f"{rep.seconds:.1f} CPU s, {'batch' if ev.uses_batch else 'online'} engine)")
    return 0


def _word(v: Any) -> str:
    """A value as a settings file or --set writes it (None: off)."""
    return "off" if v is None else str(v)


def _check_values(space: Any, cfg: Any, spec: Any, source_spec: Any) -> None:
    """Every value of the search space as a setting or a parameter (a UsageError naming --grid
    and the value, before any trace is read)."""
    from ioi_fsm.cli import resolve_spec
    from ioi_fsm.errors import SpecError

    from ..errors import SettingError
    from ..learning.tune import PERCEPTION
    fixed = {q.name: q.value for q in spec.parameters}
    for d in space:
        if d.name not in PERCEPTION and d.name not in fixed:
            continue   # a parameter this spec does not have: not searched
        for v in d.values:
            try:
                if d.name in PERCEPTION:
                    cfg.with_values({d.name: "off" if v is None else v})
                else:
                    resolve_spec(source_spec, {**fixed, d.name: float(v)})
            except (SettingError, SpecError, UsageError, ValueError) as exc:
                why = getattr(exc, "problem", None) or exc
                raise UsageError(f"--grid {d.name}={_word(v)}: {why}") from None


def _guard(text: str | None, default: float) -> float | None:
    """--guard as given: a number (its range checked by ``learning.tune.check_guard``), or off."""
    if text is None:
        return default
    if text.strip().lower() == "off":
        return None
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"--guard {text!r}: a number of standard errors (0 or more), or off") from None


def _v(x: Any) -> str:
    return "     n/a" if x is None else f"{x:8.3f}"


def _ms(s: dict[str, Any]) -> str:
    if s["mean"] is None:
        return "n/a"
    return f"{s['mean']:.3f}" + (f" +- {s['sd']:.3f}" if s["sd"] is not None else "")
