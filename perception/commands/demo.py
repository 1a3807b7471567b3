"""``ioi demo``: the main job (a simulated living room through the detector) or, with
--scripted, a scripted scene through the machine alone."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ioi_fsm import Event, FocusEvent
from ioi_fsm.cli import print_json

from .common import format_scores, progress, real, settings, settings_option, spec_of, suite_options

__all__ = ["register"]


def register(sub: Any) -> None:
    d = sub.add_parser("demo", help="the main job: a simulated living room through the detector",
                       description="Simulate a domestic scene (two people, a radio; the paper's "
                       "situations), run the IoI detector on it, print IoI events as they happen "
                       "and end with the evaluation. --scripted runs a short scripted scene "
                       "through the machine alone instead.")
    d.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    suite_options(d, sessions=False, seed=7)
    d.add_argument("--tolerance", type=real(low=0.0), default=1.0, help="matching tolerance, s (default 1)")
    settings_option(d, overrides=False)
    d.add_argument("--scripted", action="store_true",
                   help="the scripted two-person scene through the machine, without perception")
    d.add_argument("--json", action="store_true", help="with --scripted: JSON lines")
    d.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.scripted:
        return scripted(args)
    return main_job(args, spec_of(args))


def main_job(args: argparse.Namespace, spec: Any) -> int:
    """Simulate a domestic scene, run the detector on it, print IoI events as they happen,
    and end with the evaluation."""
    from ..detectors.detector import Detector
    from ..evaluation.matching import Scores, match
    from ..io.sinks import ConsoleSink
    from ..runner import Runner
    from ..simulation.simulator import NOISE_LEVELS, SessionSource, make_session

    session = make_session(args.seed, sensors=NOISE_LEVELS[args.noise], per_type=args.per_type)
    show = progress(sys.stderr.isatty())
    print(f"IoI detection on a simulated living room: {len(session.scenes)} scenes, "
          f"{session.duration / 60:.1f} min at {session.sensors.rate_hz:g} Hz, two people, noise "
          f"'{args.noise}', seed {args.seed}; spec {spec.name} ({spec.source})")
    scenes = iter(session.scenes)
    next_scene = [next(scenes, None)]

    def announce(t: float, _persons: Any, _sounds: Any) -> None:  # before each frame
        while next_scene[0] is not None and next_scene[0][1] <= t:
            show("")
            print(f"{t:7.1f} s  scene: {next_scene[0][0]}")
            next_scene[0] = next(scenes, None)

    def tick(t: float, _events: Any) -> None:  # after each frame
        if int(t * 10) % 50 == 0:
            show(f"  {t:6.1f} / {session.duration:.0f} s simulated")

    def verdict(e: Any) -> str:  # the truths so far are filled in as the frames are rendered
        hit = next((tr for tr in session.truths or [] if tr.person == e.person
                    and tr.start <= e.t <= tr.end + args.tolerance), None)
        return (f"inside a {hit.kind} interval from {hit.start:.1f} s" if hit
                else "no ground-truth interval: a false alarm")

    runner = Runner(sinks=[ConsoleSink(describe=verdict, before=lambda: show(""))],
                    before_frame=announce, after_frame=tick)
    result = runner.run(SessionSource(session), [Detector(spec, config=settings([], args))])
    detections, person_frames = result.detections[0], result.person_frames
    show("")
    assert session.truths is not None
    scores = Scores()
    scores.add(match(detections, session.truths, tolerance=args.tolerance))
    scores.duration_s = session.duration
    scores.traces = 1
    scores.frames = int(session.duration * session.sensors.rate_hz)
    scores.person_frames = person_frames
    print()
    print(format_scores(scores, title=f"evaluation (tolerance {args.tolerance:g} s):"))
    print("\nthe whole paper-style comparison: ioi paper-table   (AV-IoI against Full-IoI)")
    return 0


def scripted(args: argparse.Namespace) -> int:
    from ioi_fsm.demo import Scene, run_demo

    spec = spec_of(args)

    def emit(t: float, scene: Scene | None, ev: Event | FocusEvent | None) -> None:
        if args.json:
            if scene is not None:
                rec: dict[str, Any] = {"t": t, "scene": scene.note}
            elif isinstance(ev, Event):
                rec = {"event": "transition", **ev.to_json()}
            else:
                assert ev is not None
                rec = {"event": "focus", **ev.to_json()}
            print_json(rec)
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
        print_json({"summary": {"detections": [e.to_json() for e in detections]}})
    else:
        print(f"\n{len(detections)} IoI detection(s):")
        for e in detections:
            print(f"  t = {e.t:5.1f} s  {e.person:<6} {e.path} path")
    return 0
