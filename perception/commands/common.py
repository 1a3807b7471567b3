"""What the perception commands share: option groups, option types, settings, progress,
and the text form of the scores."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from ioi_fsm.cli import UsageError, real, resolve_spec, spec_params, whole

__all__ = ["suite_options", "evaluation_options", "settings", "levels", "progress", "format_scores",
           "pct", "num", "spec_of", "source_paths", "load_plugins", "output_path", "real", "whole",
           "settings_option", "settings_file", "simulated_suite", "seed_list"]

NOISE_CHOICES = ("none", "paper", "high")


PLUGIN_GROUP = "ioi_fsm.plugins"
_loaded: list[str] = []


def load_plugins() -> list[str]:
    """Import the installed extensions once (entry points in the group ``ioi_fsm.plugins``,
    e.g. ``[project.entry-points."ioi_fsm.plugins"] csv = "mypkg.csv_frames"`` in their
    pyproject.toml): a module that registers a frame source or a cue. Their names."""
    if not _loaded:
        from importlib.metadata import entry_points

        from .. import importers  # noqa: F401 - the built-in importers register their formats
        for ep in entry_points(group=PLUGIN_GROUP):
            try:
                ep.load()
            except Exception as exc:  # the extension's own error: name it, no traceback
                raise UsageError(f"the extension {ep.name!r} ({ep.value}) failed to load: "
                                 f"{type(exc).__name__}: {exc}") from None
            _loaded.append(ep.name)
        _loaded.append("")  # loaded (even if none)
    return [n for n in _loaded if n]


def settings_file(args: argparse.Namespace) -> Any:
    """The ``--preset``'s values with the ``--settings`` file's over them
    (``frontend.settings_file.Settings``), or None when neither is given."""
    path, preset = getattr(args, "settings", None), getattr(args, "preset", None)
    if path is None and preset is None:
        return None
    from ..frontend.settings_file import PRESETS, Settings
    base = PRESETS[preset] if preset is not None else None
    return Settings.load(path, base=base) if path is not None else base


def spec_of(args: argparse.Namespace) -> Any:
    """The spec named by ``--spec`` with the parameters of the ``--preset`` (those the spec
    declares), of the ``--settings`` file and of ``--param``, each over the one before
    (extensions loaded first: a spec may name a cue that one registers)."""
    load_plugins()
    from ..frontend.settings_file import PRESETS, Settings
    params: dict[str, float] = {}
    preset = getattr(args, "preset", None)
    if preset is not None:
        declared = {p.name for p in resolve_spec(args.spec).parameters}
        params.update({k: v for k, v in PRESETS[preset].spec_params.items() if k in declared})
    path = getattr(args, "settings", None)
    if path is not None:
        loaded = Settings.load(path)
        _check_file_params(loaded, args.spec)
        params.update(loaded.spec_params)
    params.update(spec_params(getattr(args, "param", [])))
    return resolve_spec(args.spec, params)


def _check_file_params(settings: Any, spec_arg: Any) -> None:
    """The spec parameters of a settings file, each tried on the spec it will override (the
    spec loader's own checks), so that an error names the file's line, not the spec's."""
    from ioi_fsm.errors import SpecError

    from ..errors import SettingError
    declared = [p.name for p in resolve_spec(spec_arg).parameters]
    for name, value in settings.spec_params.items():
        line = settings.param_lines.get(name)
        if line is None:      # from the preset under the file, not the file
            continue
        if name not in declared:
            known = ", ".join(declared) or "none"
            raise SettingError(f"not a parameter of this spec (its parameters: {known}); perception "
                               "settings go under perception:",
                               source=settings.source, line=line, field=f"spec.{name}")
        try:
            resolve_spec(spec_arg, {name: value})
        except SpecError as exc:
            raise SettingError(exc.problem, source=settings.source, line=line, field=f"spec.{name}") from None


def output_path(option: str, path: str, *, folder: bool = False) -> None:
    """Refuse, before any work, an output the command could not write: a folder where a file
    is wanted (or a file where a folder is), or a file in a folder that does not exist."""
    from pathlib import Path

    if path == "-":
        raise UsageError(f"{option} -: this command writes a {'folder' if folder else 'file'}, not "
                         "standard output; give a name")
    p = Path(path)
    if folder and p.exists() and not p.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a folder")
    if not folder and p.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    if not folder and not p.parent.is_dir():
        raise UsageError(f"{option} {path}: the folder {p.parent} does not exist")


def option_files(args: argparse.Namespace) -> list[str]:
    """The files a command reads through its options (--spec when a file, --settings, --params)."""
    from pathlib import Path
    out = [getattr(args, k, None) for k in ("settings", "params")]
    spec = getattr(args, "spec", None)
    if isinstance(spec, str) and Path(spec).is_file():
        out.append(spec)
    return [p for p in out if p]


def refuse_inputs(option: str, output: str, inputs: Sequence[Any]) -> None:
    """Refuse, before any work, an output that is one of the inputs."""
    from ..io.atomic import same_file
    for p in inputs:
        if same_file(p, output):
            raise UsageError(f"{option} {output}: is one of the inputs; an output never overwrites an input")


MAX_SEEDS = 10_000   # a longer list of seeds is a typing mistake, not a study


def seed_list(text: str) -> list[int]:
    """An argparse type: seeds as ``A-B`` (inclusive) or ``A,B,C``; at least one, no repeats."""
    try:
        if "-" in text.strip("-"):
            lo, hi = (int(x) for x in text.split("-", 1))
            if hi - lo >= MAX_SEEDS:
                raise argparse.ArgumentTypeError(f"{text!r}: at most {MAX_SEEDS:,} seeds")
            out = list(range(lo, hi + 1))
        else:
            out = [int(x) for x in text.split(",")]
            if len(out) > MAX_SEEDS:
                raise argparse.ArgumentTypeError(f"{len(out):,} seeds: at most {MAX_SEEDS:,}")
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: seeds are A-B or A,B,C (whole numbers)") from None
    if not out or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: at least one seed, none repeated")
    return out


def level_list(text: str) -> list[Any]:
    """An argparse type: noise levels as numbers (see :func:`levels`) or as names (the home
    family's: letters only), not mixed, no repeats."""
    items = [item.strip() for item in text.split(",")]
    if items and all(item.isalpha() for item in items):
        if len(set(items)) != len(items):
            raise argparse.ArgumentTypeError(f"{text!r}: a level is repeated")
        return items
    return levels(text)


def levels(text: str) -> list[float]:
    """An argparse type: comma-separated noise levels, each a finite number from 0 to 100 (times
    the 'paper' setting), no repeats."""
    parse = real(low=0.0)
    out = [parse(item.strip()) for item in text.split(",")]
    if any(v > 100 for v in out):
        raise argparse.ArgumentTypeError(f"{text!r}: a noise level is at most 100 (times 'paper')")
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: a level is repeated")
    return out


def settings(items: Sequence[str], args: argparse.Namespace | None = None) -> Any:
    """The perception settings: the ``--settings`` file's (when ``args`` has one), then the
    ``--set NAME=VALUE`` items over them."""
    from ..errors import SettingError
    from ..frontend.config import PerceptionConfig
    file = settings_file(args) if args is not None else None
    base = file.perception if file is not None else PerceptionConfig()
    values: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise SettingError(f"{item!r}: expected NAME=VALUE, e.g. s_on=0.2", field="--set")
        values[name.strip()] = value.strip()
    cfg = base.with_values(values)
    command = f"ioi {args.command}" if args is not None and getattr(args, "command", None) else "ioi"
    for note in cfg.inert():
        print(f"{command}: note: {note}", file=sys.stderr)
    return cfg


def settings_option(p: argparse.ArgumentParser, *, overrides: bool = True) -> None:
    """``--preset NAME`` and ``--settings FILE``: perception settings and spec parameters
    (``overrides``: the command also takes --set and --param, which go over them)."""
    p.add_argument("--preset", choices=("default", "paper"), default=None,
                   help="start from named settings: default, or paper (eq. 1 as written and the "
                        "thresholds of the Table 1 reproduction; docs/perception.md)")
    p.add_argument("--settings", metavar="FILE",
                   help="perception settings and spec parameters from a YAML file (docs/perception.md), "
                        "over the preset" + ("; --set and --param override it" if overrides else ""))


def suite_options(p: argparse.ArgumentParser, *, sessions: bool = True, seed: int | None = 1,
                  family: bool = False) -> None:
    """The options that choose a simulated suite (docs/simulation.md); ``seed`` None: the
    command takes its own seed options; ``family``: ``--family`` chooses the world
    (the paper's living room or the home family), read with :func:`simulated_suite`."""
    if family:
        p.add_argument("--family", default="paper", choices=("paper", "home"),
                       help="paper: the paper's living room (default); home: a family of rooms, "
                            "people and behaviours, one world per session (docs/simulation.md)")
        p.add_argument("--noise", default=None, choices=("none", "low", "mid", "paper", "high"),
                       help="sensor noise level: none, paper or high in the paper's room (default "
                            "paper); none, low, mid or high in the home family (default mid)")
        p.add_argument("--sessions", type=whole(1), default=10, help="sessions (default 10)")
        p.add_argument("--per-type", type=whole(1), default=None,
                       help="the paper's room: scenes of each type per session (default 2)")
        p.add_argument("--seed", type=int, default=seed, help=f"simulation seed (default {seed})")
        return
    if sessions:
        p.add_argument("--sessions", type=whole(1), default=10, help="sessions (default 10)")
    p.add_argument("--per-type", type=whole(1), default=2,
                   help="scenes of each type per session (default 2)")
    if seed is not None:
        p.add_argument("--seed", type=int, default=seed, help=f"simulation seed (default {seed})")
    p.add_argument("--noise", default="paper", choices=NOISE_CHOICES,
                   help="sensor noise level (default paper)")


def simulated_suite(args: argparse.Namespace) -> tuple[list[Any], str]:
    """The sessions (or family episodes) that :func:`suite_options` with ``family`` chose, and
    the noise level's name; a level or option the world does not have is a UsageError."""
    if args.family == "home":
        from ..simulation.family import NOISE, make_family
        level = args.noise or "mid"
        if level not in NOISE:
            raise UsageError(f"--noise {level}: the home family's levels are {', '.join(NOISE)}")
        if args.per_type is not None:
            raise UsageError("--per-type is an option of the paper's room (--family paper); the home "
                             "family draws each session's scenes")
        return make_family(args.seed, episodes=args.sessions, level=level), level
    from ..simulation.simulator import NOISE_LEVELS, make_suite
    level = args.noise or "paper"
    if level not in NOISE_LEVELS:
        raise UsageError(f"--noise {level}: the paper's room has the levels {', '.join(NOISE_LEVELS)} "
                         "(low and mid are the home family's: --family home)")
    return make_suite(args.seed, sessions=args.sessions, per_type=args.per_type or 2,
                      sensors=NOISE_LEVELS[level]), level


def evaluation_options(p: argparse.ArgumentParser) -> None:
    """The options of the commands that evaluate detectors on frame sources."""
    p.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    p.add_argument("--format", default=None, metavar="NAME",
                   help="the sources' format (default: by file suffix; ioi-trace for .jsonl)")
    p.add_argument("--tolerance", type=real(low=0.0), default=1.0,
                   help="a detection up to this long after an interval's end still matches (s)")
    p.add_argument("--skip-bad-lines", action="store_true",
                   help="skip malformed lines (the count is reported) instead of stopping")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. s_on=0.3, f_lead_on=off (docs/perception.md)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter")
    settings_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def source_paths(items: Sequence[str], fmt: str | None) -> list[Any]:
    """The files the arguments stand for (``io.sources.source_paths``; extensions loaded first)."""
    from ..io.sources import source_paths as paths
    load_plugins()
    return paths(items, format=fmt)


def progress(enabled: bool) -> Callable[[str], None]:
    """A one-line progress display on standard error (a terminal only); "" clears it."""
    def show(text: str) -> None:
        if enabled:
            sys.stderr.write("\r" + text[:79].ljust(79) + ("\r" if not text else ""))
            sys.stderr.flush()
    return show


def pct(v: float | None) -> str:
    return "   n/a  " if v is None else f"{100 * v:6.2f} %"


def num(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.2f}{unit}"


def format_scores(scores: Any, *, title: str = "") -> str:
    j = scores.to_json()
    lines = [title] if title else []
    lines += [
        f"  precision  {pct(j['precision'])}    TP {j['tp']}   FP {j['fp']}   FN {j['fn']}",
        f"  recall     {pct(j['recall'])}    latency from interval start: median "
        f"{num(j['latency_median_s'], ' s')}, p90 {num(j['latency_p90_s'], ' s')}",
        f"  F-measure  {pct(j['f1'])}    false alarms per hour: {num(j['false_alarms_per_hour'])}",
        "  frame-level AUROC: " + (num(j["frame_auroc"]) if j["frame_auroc"] is not None
                                   else "n/a (this detector exposes no per-frame score)"),
        "  recall by kind: " + (", ".join(f"{k} {100 * v:.0f} %" for k, v in j["recall_by_kind"].items())
                                or "n/a"),
        f"  {j['traces']} trace(s), {j['frames']} frames, {j['person_frames']} person-frames, "
        f"{j['duration_s'] / 60:.1f} min" + (f"; skipped {j['skipped_lines']} bad line(s)"
                                             if j["skipped_lines"] else ""),
    ]
    return "\n".join(lines)
