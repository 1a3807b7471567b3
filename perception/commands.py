"""The perception commands of ``ioi``: simulate, eval, paper-table and the main job (demo).

Called by :mod:`ioi_fsm.cli`, which imports this module only when one of them runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ioi_fsm import Event, FocusEvent, Program, Spec

from .cues import PerceptionConfig
from .detector import Detector
from .evaluate import Detection, Scores, evaluate_files, label_frames, match
from .simulator import NOISE_LEVELS, SCENE_TYPES, make_session, make_suite, write_suite
from .trace import EventLog, TraceError, TraceReader

__all__ = ["cmd_simulate", "cmd_eval", "cmd_paper_table", "cmd_main_job", "PAPER_TABLE"]

# Table 1 of Yun et al.: (precision, recall, F-measure) in percent
PAPER_TABLE = {"AV-IoI": (82.35, 70.0, 75.68), "Full-IoI": (86.36, 95.0, 90.48)}


def _config(items: Sequence[str]) -> PerceptionConfig:
    values: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE, e.g. s_on=0.2")
        values[name.strip()] = value.strip()
    return PerceptionConfig().with_values(values)


def _trace_paths(items: Sequence[str]) -> list[Path]:
    paths: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.jsonl"))
            if not found:
                raise TraceError("no *.jsonl traces in this folder", source=str(p))
            paths += found
        else:
            paths.append(p)
    return paths


def _pct(v: float | None) -> str:
    return "   n/a  " if v is None else f"{100 * v:6.2f} %"


def _num(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.2f}{unit}"


def format_scores(scores: Scores, *, title: str = "") -> str:
    j = scores.to_json()
    lines = [title] if title else []
    lines += [
        f"  precision  {_pct(j['precision'])}    TP {j['tp']}   FP {j['fp']}   FN {j['fn']}",
        f"  recall     {_pct(j['recall'])}    latency from interval start: median "
        f"{_num(j['latency_median_s'], ' s')}, p90 {_num(j['latency_p90_s'], ' s')}",
        f"  F-measure  {_pct(j['f1'])}    false alarms per hour: {_num(j['false_alarms_per_hour'])}",
        "  frame-level AUROC: " + (_num(j["frame_auroc"]) if j["frame_auroc"] is not None
                                   else "n/a (this detector exposes no per-frame score)"),
        "  recall by kind: " + (", ".join(f"{k} {100 * v:.0f} %" for k, v in j["recall_by_kind"].items())
                                or "n/a"),
        f"  {j['traces']} trace(s), {j['frames']} frames, {j['person_frames']} person-frames, "
        f"{j['duration_s'] / 60:.1f} min" + (f"; skipped {j['skipped_lines']} bad line(s)"
                                             if j["skipped_lines"] else ""),
    ]
    return "\n".join(lines)


def _progress(enabled: bool) -> Callable[[str], None]:
    """A one-line progress display on standard error (a terminal only); "" clears it."""
    def show(text: str) -> None:
        if enabled:
            sys.stderr.write("\r" + text[:79].ljust(79) + ("\r" if not text else ""))
            sys.stderr.flush()
    return show


# --------------------------------------------------------------------------- simulate

def cmd_simulate(args: argparse.Namespace) -> int:
    sensors = NOISE_LEVELS[args.noise]
    suite = make_suite(args.seed, sessions=args.sessions, per_type=args.per_type, sensors=sensors)
    paths = write_suite(args.output, suite, noise=args.noise)
    kinds_audio: set[str] = set()
    if args.audio:  # what the robot's Kinect array hears, one WAV per session
        from .acoustics import render_session, write_wav
        from .ssl import PRESETS
        show = _progress(sys.stderr.isatty() and not args.json)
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


def cmd_merge(args: argparse.Namespace) -> int:
    from .trace import merge_sounds
    n, with_sounds = merge_sounds(args.vision, args.sounds, args.output)
    print(f"wrote {args.output}: {n} frames, {with_sounds} with sounds from {args.sounds}",
          file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- eval

def cmd_eval(args: argparse.Namespace, spec: Spec) -> int:
    cfg = _config(args.set)
    program = Program(spec)
    paths = _trace_paths(args.traces)
    show = _progress(sys.stderr.isatty() and not args.json and len(paths) > 1)
    log = EventLog(args.events, spec=spec.name) if args.events else None

    def on_event(path: Path, t: float, events: list[Event | FocusEvent]) -> None:
        assert log is not None
        log.write(events)

    done = [0]

    def on_trace(path: Path, reader: Any, m: Any) -> None:
        done[0] += 1
        show(f"[{done[0]}/{len(paths)}] {path.name}: {len(m.tp)} TP, {len(m.fp)} FP, {len(m.fn)} FN")

    try:
        scores = evaluate_files(paths, lambda: Detector(program, config=cfg),
                                tolerance=args.tolerance, skip_bad_lines=args.skip_bad_lines,
                                on_trace=on_trace, on_event=on_event if log else None)
    finally:
        if log is not None:
            log.close()
        show("")
    if args.json:
        out = scores.to_json()
        out["spec"] = spec.name
        print(json.dumps(out))
    else:
        print(format_scores(scores, title=f"evaluation of spec {spec.name} ({spec.source}), "
                                          f"tolerance {args.tolerance:g} s:"))
    return 0


# --------------------------------------------------------------------------- paper table

def paper_table(*, seed: int = 1, sessions: int = 10, per_type: int = 2, noise: str = "paper",
                cfg: PerceptionConfig | None = None, tolerance: float = 1.0,
                specs: dict[str, Spec] | None = None) -> dict[str, Any]:
    """Both detectors on the same simulated suite, written to and read back from trace files."""
    from ioi_fsm import builtin_spec

    specs = specs or {"AV-IoI": builtin_spec("av_ioi"), "Full-IoI": builtin_spec("ioi")}
    cfg = cfg or PerceptionConfig()
    suite = make_suite(seed, sessions=sessions, per_type=per_type, sensors=NOISE_LEVELS[noise])
    rows = {}
    with tempfile.TemporaryDirectory(prefix="ioi-suite-") as tmp:
        paths = write_suite(tmp, suite, noise=noise)
        for name, spec in specs.items():
            program = Program(spec)
            scores = evaluate_files(paths, lambda p=program: Detector(p, config=cfg), tolerance=tolerance)
            rows[name] = scores.to_json()
    kinds: dict[str, int] = {}
    for s in suite:
        for _p, _a, _b, k in s.truths_true:
            kinds[k] = kinds.get(k, 0) + 1
    return {"suite": {"seed": seed, "sessions": sessions, "per_type": per_type, "noise": noise,
                      "truths": kinds, "minutes": round(sum(s.duration for s in suite) / 60, 1)},
            "rows": rows, "paper": {k: dict(zip(("precision", "recall", "f1"), v))
                                    for k, v in PAPER_TABLE.items()}}


def cmd_paper_table(args: argparse.Namespace) -> int:
    cfg = _config(args.set)
    res = paper_table(seed=args.seed, sessions=args.sessions, per_type=args.per_type,
                      noise=args.noise, cfg=cfg, tolerance=args.tolerance)
    if args.json:
        print(json.dumps(res))
        return 0
    su = res["suite"]
    print("Table 1. Performance comparison of the IoI detection algorithms")
    truths = ", ".join(f"{v} {k}" for k, v in sorted(su["truths"].items()))
    print(f"simulated suite: {su['sessions']} sessions, {su['minutes']} min, seed {su['seed']}, "
          f"noise '{su['noise']}'; ground truth {truths}")
    print()
    print(f"{'':10}{'this simulation':^36}   {'paper (Yun et al.)':^32}")
    print(f"{'':10}{'Precision':>11}{'Recall':>11}{'F-measure':>12}   "
          f"{'Precision':>11}{'Recall':>9}{'F-measure':>12}")
    for name, row in res["rows"].items():
        p, r, f = PAPER_TABLE[name]
        print(f"{name:10}{_pct(row['precision']):>11}{_pct(row['recall']):>11}{_pct(row['f1']):>12}   "
              f"{p:>9.2f} %{r:>7.0f} %{f:>10.2f} %")
    av, full = res["rows"]["AV-IoI"], res["rows"]["Full-IoI"]
    print()
    for name, row in (("AV-IoI", av), ("Full-IoI", full)):
        kinds = ", ".join(f"{k} {100 * v:.0f} %" for k, v in row["recall_by_kind"].items())
        print(f"{name} recall by kind: {kinds}; false alarms {row['fp']}")
    return 0


# --------------------------------------------------------------------------- the main job

def cmd_main_job(args: argparse.Namespace, spec: Spec) -> int:
    """Simulate a domestic scene, run the detector on it, print IoI events as they happen,
    and end with the evaluation."""
    session = make_session(args.seed, sensors=NOISE_LEVELS[args.noise], per_type=args.per_type)
    det = Detector(Program(spec))
    show = _progress(sys.stderr.isatty())
    print(f"IoI detection on a simulated living room: {len(session.scenes)} scenes, "
          f"{session.duration / 60:.1f} min at {session.sensors.rate_hz:g} Hz, two people, noise "
          f"'{args.noise}', seed {args.seed}; spec {spec.name} ({spec.source})")
    scenes = iter(session.scenes)
    next_scene = next(scenes, None)
    detections: list[Detection] = []
    person_frames = 0
    for t, persons, sounds in session.frames():
        person_frames += len(persons)
        while next_scene is not None and next_scene[1] <= t:
            show("")
            print(f"{t:7.1f} s  scene: {next_scene[0]}")
            next_scene = next(scenes, None)
        for e in det.process(t, persons, sounds):
            if isinstance(e, Event) and e.detected:
                detections.append(Detection(e.person, e.t, e.path))
                assert session.truths is not None
                hit = next((tr for tr in session.truths if tr.person == e.person
                            and tr.start <= e.t <= tr.end + args.tolerance), None)
                verdict = (f"inside a {hit.kind} interval from {hit.start:.1f} s" if hit
                           else "no ground-truth interval: a false alarm")
                show("")
                print(f"{t:7.1f} s  IoI  person {e.person} ({e.path} path) - {verdict}")
        if int(t * 10) % 50 == 0:
            show(f"  {t:6.1f} / {session.duration:.0f} s simulated")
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


# --------------------------------------------------------------------------- probabilistic

DETECTORS = ("deterministic", "filtered", "joint")
SWEEP_LEVELS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def _make(name: str, program: Program, params: Any, cfg: PerceptionConfig) -> Callable[..., Any]:
    """A maker of fresh detectors ``name``; ``make(hearing=h)`` shares an eq. (1) front end."""
    from .bayes_detectors import FilteredDetector, JointDetector
    if name == "deterministic":
        return lambda hearing=None: Detector(program, config=cfg, hearing=hearing)
    if name == "filtered":
        return lambda hearing=None: FilteredDetector(program, params=params, config=cfg, hearing=hearing)
    return lambda hearing=None: JointDetector(program, params=params, config=cfg, hearing=hearing)


def _params(path: str | None) -> Any:
    from .bayes import DEFAULT_PARAMS, FilterParams
    return FilterParams.load(path) if path else DEFAULT_PARAMS


def compare_files(paths: Sequence[Path], spec: Spec, *, params: Any = None,
                  cfg: PerceptionConfig | None = None, tolerance: float = 1.0,
                  skip_bad_lines: bool = False) -> list[dict[str, Any]]:
    """The three detectors on the same traces: one result per detector, as ``ioi eval --json``."""
    program, cfg = Program(spec), cfg or PerceptionConfig()
    params = params if params is not None else _params(None)
    makers = [_make(name, program, params, cfg) for name in DETECTORS]
    totals = [Scores() for _ in DETECTORS]
    for path in paths:  # each trace is read once and fed to the three detectors in step
        reader = TraceReader(path, skip_bad_lines=skip_bad_lines)
        first = makers[0]()  # the three share one eq. (1) front end: each frame associated once
        dets = [first] + [make(hearing=first.hearing) for make in makers[1:]]
        found: list[list[Detection]] = [[] for _ in dets]
        scored: list[tuple[float, str, float]] = []
        dets[2].record = scored  # the joint detector appends (t, person, score) per frame
        p0, p1, p2 = (d.process for d in dets)
        n = pf = 0
        for t, persons, sounds in reader:
            n += 1
            pf += len(persons)
            e0, e1, e2 = p0(t, persons, sounds), p1(t, persons, sounds), p2(t, persons, sounds)
            if e0 or e1 or e2:
                for k, events in enumerate((e0, e1, e2)):
                    found[k] += [Detection(e.person, e.t, e.path) for e in events
                                 if type(e) is Event and e.detected]
        for k, sc in enumerate(totals):
            sc.add(match(found[k], reader.truths, tolerance=tolerance))
            sc.frames += n
            sc.person_frames += pf
            sc.duration_s += reader.duration
            sc.traces += 1
            sc.skipped_lines += len(reader.skipped)
        fs, fl = label_frames(scored, reader.truths)
        totals[2].frame_scores += fs
        totals[2].frame_labels += fl
    return [{"detector": name, **sc.to_json()} for name, sc in zip(DETECTORS, totals)]


def _table(rows: Sequence[dict[str, Any]]) -> str:
    out = [f"{'detector':15}{'precision':>11}{'recall':>10}{'F':>9}{'TP':>5}{'FP':>5}{'FN':>5}"
           f"{'latency med/p90 (s)':>22}{'FA/h':>8}{'AUROC':>8}"]
    for r in rows:
        lat = (f"{r['latency_median_s']:.2f} / {r['latency_p90_s']:.2f}"
               if r["latency_median_s"] is not None else "n/a")
        au = f"{r['frame_auroc']:.3f}" if r["frame_auroc"] is not None else "n/a"
        fa = f"{r['false_alarms_per_hour']:.1f}" if r["false_alarms_per_hour"] is not None else "n/a"
        out.append(f"{r['detector']:15}{_pct(r['precision']):>11}{_pct(r['recall']):>10}"
                   f"{_pct(r['f1']):>9}{r['tp']:>5}{r['fp']:>5}{r['fn']:>5}{lat:>22}{fa:>8}{au:>8}")
    return "\n".join(out)


def sweep(spec: Spec, *, levels: Sequence[float] = SWEEP_LEVELS, seed: int = 1, sessions: int = 10,
          per_type: int = 2, params: Any = None, cfg: PerceptionConfig | None = None,
          tolerance: float = 1.0, on_level: Callable[[float], None] | None = None) -> list[dict[str, Any]]:
    """The three detectors on simulated suites at noise levels ``k`` times the 'paper' setting."""
    from .simulator import SensorModel
    program, cfg = Program(spec), cfg or PerceptionConfig()
    params = params if params is not None else _params(None)
    out = []
    with tempfile.TemporaryDirectory(prefix="ioi-sweep-") as tmp:
        for k in levels:
            if on_level is not None:
                on_level(k)
            folder = Path(tmp) / f"noise_{k:g}"
            paths = write_suite(folder, make_suite(seed, sessions=sessions, per_type=per_type,
                                                   sensors=SensorModel().scaled(k)), noise=f"paper x {k:g}")
            for name in DETECTORS:
                s = evaluate_files(paths, _make(name, program, params, cfg), tolerance=tolerance)
                out.append({"noise": k, "detector": name, **s.to_json()})
    return out


def cmd_compare(args: argparse.Namespace, spec: Spec) -> int:
    cfg = _config(args.set)
    params = _params(args.params)
    if args.sweep:
        levels = args.levels or list(SWEEP_LEVELS)  # parsed and checked by the command line
        show = _progress(sys.stderr.isatty() and not args.json)
        rows = sweep(spec, levels=levels, seed=args.seed, sessions=args.sessions, params=params,
                     cfg=cfg, tolerance=args.tolerance,
                     on_level=lambda k: show(f"noise level {k:g} ({levels.index(k) + 1}/{len(levels)})"))
        show("")
        written: list[str] = []
        if args.plots:
            from .plots import plot_sweep, plot_timeline
            written = plot_sweep(rows, args.plots)
            written.append(plot_timeline(spec, params, cfg, args.plots, noise=2.5, seed=args.seed))
        if args.json:
            print(json.dumps({"sweep": rows, "plots": written}))
            return 0
        for k in levels:
            print(f"noise level {k:g} x 'paper':")
            print("  " + _table([r for r in rows if r["noise"] == k]).replace("\n", "\n  "))
        for p in written:
            print(f"wrote {p}")
        return 0
    if not args.traces:
        raise ValueError("give TRACE files or folders, or --sweep")
    rows = compare_files(_trace_paths(args.traces), spec, params=params, cfg=cfg,
                         tolerance=args.tolerance, skip_bad_lines=args.skip_bad_lines)
    if args.json:
        print(json.dumps({"detectors": rows}))
    else:
        print(_table(rows))
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from .fit import fit_params
    params = fit_params(_trace_paths(args.traces), config=_config(args.set), starts=args.starts,
                        max_frames=args.max_frames)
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


# --------------------------------------------------------------------------- sound source localization

def cmd_ssl(args: argparse.Namespace) -> int:
    from .ssl import DEFAULT_THRESHOLD_DB, PRESETS, Localizer, MicArray, SourceTracker, locate_wav
    from .trace import TraceWriter

    array = PRESETS[args.array] if args.array in PRESETS else MicArray.load(args.array)
    lo, _, hi = args.band.partition(",")
    localizer = Localizer(array, fs=args.rate, nfft=args.nfft, band=(float(lo), float(hi)),
                          azimuth_step_deg=args.step, method=args.method, sources=args.sources)
    threshold = args.threshold_db if args.threshold_db is not None else DEFAULT_THRESHOLD_DB[args.method]
    tracker = SourceTracker(threshold_db=threshold, min_interval_deg=args.min_interval)
    show = _progress(sys.stderr.isatty())
    blocks = detected = 0
    meta = {"source": str(args.wav), "array": array.name, "method": args.method, "nfft": args.nfft,
            "band_hz": [float(lo), float(hi)], "threshold_db": threshold, "yaw_deg": args.yaw_deg}
    located = locate_wav(args.wav, localizer, tracker, block_frames=args.block_frames,
                         yaw_deg=args.yaw_deg)  # checks the file before anything is written
    out = sys.stdout if args.output in (None, "-") else args.output
    with TraceWriter(out, meta=meta) as w:
        for t, sounds in located:
            w.frame(t, [], sounds)
            blocks += 1
            detected += len(sounds)
            if blocks % 20 == 0:
                show(f"  {t:7.1f} s of audio, {detected} source detections")
    show("")
    if args.output not in (None, "-"):
        print(f"wrote {args.output}: {blocks} blocks, {detected} source detections "
              f"({args.method}, array {array.name})", file=sys.stderr)
    return 0
