"""``ioi simulate``: write a simulated suite of ioi-trace files (and, with --audio, WAVs)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ioi_fsm.cli import UsageError

from .common import output_path, progress, suite_options

__all__ = ["register"]


def register(sub: Any) -> None:
    m = sub.add_parser("simulate", help="write a simulated suite of ioi-trace files",
                       description="Simulate the paper's experiment (docs/simulation.md) and "
                       "write one ioi-trace file per session, with ground truth, plus suite.json.")
    m.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    suite_options(m)
    m.add_argument("--audio", action="store_true",
                   help="also render what the robot's array hears (one WAV per session; needs "
                        "pyroomacoustics)")
    m.add_argument("--json", action="store_true", help="print a JSON summary")
    m.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..simulation.simulator import NOISE_LEVELS, SCENE_TYPES, make_suite, write_suite

    output_path("-o", args.output, folder=True)
    if args.audio:  # checked before anything is written
        import importlib.util
        if importlib.util.find_spec("pyroomacoustics") is None:
            raise UsageError("--audio needs pyroomacoustics: pip install 'ioi-fsm[audio]'")
    sensors = NOISE_LEVELS[args.noise]
    suite = make_suite(args.seed, sessions=args.sessions, per_type=args.per_type, sensors=sensors)
    paths = write_suite(args.output, suite, noise=args.noise)
    kinds_audio: set[str] = set()
    if args.audio:  # what the robot's Kinect array hears, one WAV per session
        from ..audio.arrays import PRESETS
        from ..simulation.rooms import render_session, write_wav
        show = progress(sys.stderr.isatty() and not args.json)
        for i, (session, path) in enumerate(zip(suite, paths)):
            show(f"rendering audio {i + 1}/{len(paths)}")
            x, kind = render_session(session, PRESETS["kinect7"].xyz, seed=session.seed)
            kinds_audio.add(kind)
            write_wav(path.with_suffix(".wav"), x)
        show("")
    kinds: dict[str, int] = {}
    for s in suite:
        for _p, _a, _b, k in s.truths_true:
            kinds[k] = kinds.get(k, 0) + 1
    summary = {"folder": str(args.output), "sessions": len(paths), "noise": args.noise,
               "seed": args.seed, "duration_s": round(sum(s.duration for s in suite), 1),
               "scenes_per_type": args.per_type * len(suite), "truths": kinds,
               "audio": sorted(kinds_audio) if args.audio else None}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {len(paths)} traces to {args.output} ({summary['duration_s'] / 60:.1f} min, "
              f"noise {args.noise}, seed {args.seed}); each scene type "
              f"({', '.join(SCENE_TYPES)}) {summary['scenes_per_type']} times; ground truth: "
              + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))
        if args.audio:
            print(f"and one 7-channel WAV per session (Kinect array, 16 kHz, speech: "
                  f"{', '.join(sorted(kinds_audio))})")
    return 0
