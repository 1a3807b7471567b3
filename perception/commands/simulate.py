"""``ioi simulate``: write a simulated suite of ioi-trace files (and, with --audio, WAVs)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ioi_fsm.cli import UsageError, print_json

from .common import output_path, progress, simulated_suite, suite_options

__all__ = ["register"]


def register(sub: Any) -> None:
    m = sub.add_parser("simulate", help="write a simulated suite of ioi-trace files",
                       description="Simulate the paper's experiment, or with --family home a family "
                       "of rooms, people and behaviours (docs/simulation.md), and write one ioi-trace "
                       "file per session, with ground truth, plus suite.json.")
    m.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    suite_options(m, family=True)
    m.add_argument("--audio", action="store_true",
                   help="also render what the robot's Kinect array hears, one WAV per session, in a "
                        "room drawn from the room family (RT60 0.2-0.9 s, SNR 0-30 dB; docs/ssl.md; "
                        "needs pyroomacoustics)")
    m.add_argument("--json", action="store_true", help="print a JSON summary")
    m.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..simulation.simulator import SCENE_TYPES, write_suite

    output_path("-o", args.output, folder=True)
    if args.audio:  # checked before anything is written
        import importlib.util
        if importlib.util.find_spec("pyroomacoustics") is None:
            raise UsageError("--audio needs pyroomacoustics: pip install 'ioi-fsm[audio]'")
    suite, level = simulated_suite(args)
    _drop_audio(Path(args.output))   # an earlier run's audio would pair with these traces
    paths = write_suite(args.output, suite, noise=level)
    kinds_audio: set[str] = set()
    rooms: list[dict[str, Any]] = []
    if args.audio:  # what the robot's Kinect array hears, one WAV per session
        from ..audio.arrays import PRESETS
        from ..simulation.rooms import write_wav
        from ..simulation.session_audio import render_session
        show = progress(sys.stderr.isatty() and not args.json)
        try:
            for i, (session, path) in enumerate(zip(suite, paths)):
                show(f"rendering audio {i + 1}/{len(paths)}")
                x, room = render_session(session, PRESETS["kinect7"].xyz)
                kinds_audio.update(k for k in room["speech"].split(", ") if k != "none")
                rooms.append({"session": path.stem, **room})
                write_wav(path.with_suffix(".wav"), x)
            from ..io.atomic import write_text_atomic
            write_text_atomic(Path(args.output) / "audio.json", json.dumps(
                {"array": "kinect7", "rate_hz": 16000, "rooms": rooms}, indent=2) + "\n")
        except BaseException:   # interrupted or failed: the traces stay, with no audio at all
            _drop_audio(Path(args.output))
            raise
        finally:
            show("")
    kinds: dict[str, int] = {}
    for s in suite:
        for _p, _a, _b, k in s.truths_true:
            kinds[k] = kinds.get(k, 0) + 1
    scenes: dict[str, int] = {}
    for s in suite:
        for k, *_ in s.scenes:
            scenes[k] = scenes.get(k, 0) + 1
    summary = {"folder": str(args.output), "family": args.family, "sessions": len(paths), "noise": level,
               "seed": args.seed, "duration_s": round(sum(s.duration for s in suite), 1),
               "scenes": scenes, "truths": kinds, "audio": sorted(kinds_audio) if args.audio else None}
    if args.audio:
        summary["rooms"] = rooms
    if args.family == "paper":
        summary["scenes_per_type"] = (args.per_type or 2) * len(suite)      # in all the sessions
        summary["scenes_per_type_per_session"] = args.per_type or 2
    if args.json:
        print_json(summary)
    else:
        truths = ", ".join(f"{v} {k}" for k, v in sorted(kinds.items()))
        if args.family == "paper":
            print(f"wrote {_traces(len(paths))} to {args.output} ({summary['duration_s'] / 60:.1f} min, "
                  f"noise {level}, seed {args.seed}); each scene type "
                  f"({', '.join(SCENE_TYPES)}) {summary['scenes_per_type_per_session']} times per session, "
                  f"{summary['scenes_per_type']} in all; ground truth: " + truths)
        else:
            print(f"wrote {_traces(len(paths))} of the home family to {args.output} "
                  f"({summary['duration_s'] / 60:.1f} min, noise {level}, seed {args.seed}); scenes: "
                  + ", ".join(f"{v} {k}" for k, v in sorted(scenes.items())) + "; ground truth: " + truths)
        if args.audio:
            rt = [r["rt60_s"] for r in rooms]
            print(f"and one 7-channel WAV per session (Kinect array, 16 kHz, speech: "
                  f"{', '.join(sorted(kinds_audio)) or 'none'}; RT60 {min(rt):.2f}-{max(rt):.2f} s; "
                  f"each room in audio.json)")
    return 0


def _drop_audio(folder: Path) -> None:
    """Remove the audio of a simulated suite (``session_NN.wav``, ``audio.json``) from ``folder``."""
    if not folder.is_dir():
        return
    for old in folder.glob("session_*.wav"):
        if old.name[8:-4].isdigit():
            old.unlink(missing_ok=True)
    (folder / "audio.json").unlink(missing_ok=True)


def _traces(n: int) -> str:
    return f"{n} trace{'' if n == 1 else 's'}"
