"""Evaluating detectors on frame sources: one detector (``ioi eval``), several in lockstep on
the same frames (``ioi compare``), and across simulated noise levels (``ioi compare --sweep``)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import FrameError, SettingError, in_source
from ..io.sinks import EventSink
from ..io.sources import open_source
from ..runner import Runner, RunResult
from .matching import Scores, label_frames, match

__all__ = ["evaluate_files", "compare_files", "sweep", "DETECTORS", "SWEEP_LEVELS"]

DETECTORS = ("deterministic", "filtered", "joint")
SWEEP_LEVELS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def _add(scores: Scores, result: RunResult, k: int, source: Any, tolerance: float) -> Any:
    """Detector ``k``'s result on one source into ``scores``; the matching."""
    m = match(result.detections[k], source.truths, tolerance=tolerance)
    scored = result.scored[k]
    if scored is not None:
        fs, fl = label_frames(scored, source.truths)
        scores.frame_scores += fs
        scores.frame_labels += fl
    scores.add(m)
    scores.frames += result.frames
    scores.person_frames += result.person_frames
    scores.duration_s += source.duration
    scores.traces += 1
    scores.skipped_lines += len(source.skipped)
    return m


def run_files(paths: Sequence[str | Path], makers: Sequence[Callable[..., Any]], *, tolerance: float = 1.0,
              skip_bad_lines: bool = False, format: str | None = None, runner: Runner | None = None,
              on_source: Callable[[Any, list[Any]], None] | None = None) -> list[Scores]:
    """Fresh detectors (``makers[k]()``; the later ones share the first one's eq. (1) front end,
    ``make(hearing=...)``, when it has one) on each source in lockstep; totals per detector.
    ``on_source(source, matchings)`` is called after each source."""
    runner = runner or Runner()
    totals = [Scores() for _ in makers]
    for path in paths:
        source = open_source(path, format=format, skip_bad_lines=skip_bad_lines)
        first = makers[0]()
        shared = getattr(first, "hearing", None)
        dets = [first] + [make(hearing=shared) if shared is not None else make() for make in makers[1:]]
        try:
            result = runner.run(source, dets)
        except FrameError as exc:  # a frame the detector refuses (e.g. a given input it lacks): say where
            raise in_source(exc, str(path)) from None
        ms = [_add(sc, result, k, source, tolerance) for k, sc in enumerate(totals)]
        if on_source is not None:
            on_source(source, ms)
    return totals


def evaluate_files(paths: Sequence[str | Path], make_detector: Callable[[], Any], *, tolerance: float = 1.0,
                   skip_bad_lines: bool = False, format: str | None = None,
                   sinks: Sequence[EventSink] = (),
                   on_trace: Callable[[Any, Any, Any], None] | None = None) -> Scores:
    """One fresh detector per source; totals over all of them. ``on_trace(path, source,
    matching)`` is called after each source; ``sinks`` get every event."""
    cb = (lambda src, ms: on_trace(src.name, src, ms[0])) if on_trace is not None else None
    return run_files(paths, [make_detector], tolerance=tolerance, skip_bad_lines=skip_bad_lines,
                     format=format, runner=Runner(sinks=sinks), on_source=cb)[0]


def detector_maker(name: str, program: Any, params: Any, cfg: Any) -> Callable[..., Any]:
    """A maker of fresh detectors ``name`` (one of DETECTORS); ``make(hearing=h)`` shares an
    eq. (1) front end."""
    from ..detectors.detector import Detector, filtered_detector
    from ..detectors.joint import JointDetector
    if name == "deterministic":
        return lambda hearing=None: Detector(program, config=cfg, hearing=hearing)
    if name == "filtered":
        return lambda hearing=None: filtered_detector(program, params=params, config=cfg, hearing=hearing)
    if name == "joint":
        return lambda hearing=None: JointDetector(program, params=params, config=cfg, hearing=hearing)
    raise SettingError(f"unknown detector {name!r}; known: {', '.join(DETECTORS)}")


def compare_files(paths: Sequence[str | Path], spec: Any, *, params: Any = None, cfg: Any = None,
                  tolerance: float = 1.0, skip_bad_lines: bool = False, format: str | None = None
                  ) -> list[dict[str, Any]]:
    """The three detectors on the same sources, each read once: one result per detector, as
    ``ioi eval --json``."""
    from ioi_fsm import Program

    from ..detectors.params import DEFAULT_PARAMS
    from ..frontend.config import PerceptionConfig
    program, cfg = Program(spec), cfg or PerceptionConfig()
    params = params if params is not None else DEFAULT_PARAMS
    makers = [detector_maker(name, program, params, cfg) for name in DETECTORS]
    totals = run_files(paths, makers, tolerance=tolerance, skip_bad_lines=skip_bad_lines, format=format)
    return [{"detector": name, **sc.to_json()} for name, sc in zip(DETECTORS, totals)]


def sweep(spec: Any, *, levels: Sequence[float] = SWEEP_LEVELS, seed: int = 1, sessions: int = 10,
          per_type: int = 2, params: Any = None, cfg: Any = None, tolerance: float = 1.0,
          on_level: Callable[[float], None] | None = None) -> list[dict[str, Any]]:
    """The three detectors on simulated suites at noise levels ``k`` times the 'paper' setting."""
    from ioi_fsm import Program

    from ..detectors.params import DEFAULT_PARAMS
    from ..frontend.config import PerceptionConfig
    from ..simulation.simulator import SensorModel, make_suite, write_suite
    program, cfg = Program(spec), cfg or PerceptionConfig()
    params = params if params is not None else DEFAULT_PARAMS
    out = []
    with tempfile.TemporaryDirectory(prefix="ioi-sweep-") as tmp:
        for k in levels:
            if on_level is not None:
                on_level(k)
            folder = Path(tmp) / f"noise_{k:g}"
            paths = write_suite(folder, make_suite(seed, sessions=sessions, per_type=per_type,
                                                   sensors=SensorModel().scaled(k)), noise=f"paper x {k:g}")
            for name in DETECTORS:
                s = evaluate_files(paths, detector_maker(name, program, params, cfg), tolerance=tolerance)
                out.append({"noise": k, "detector": name, **s.to_json()})
    return out
