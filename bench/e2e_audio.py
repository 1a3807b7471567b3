"""End to end from waveforms to IoI events: the simulated sessions heard in rooms of the room
family, localized by ``ioi ssl`` (its defaults: the adaptive detector and silero's speech
probability where it is installed), merged into the vision traces, and run through the
deterministic detector, with eq. (1) taking every sound or only those at least
``min_speech_prob`` likely speech.

Per session seed (one session each): ``ioi simulate --audio``'s rendering
(``simulation.session_audio``), ``ioi ssl`` on the WAV (the command itself), ``ioi merge``,
then the detector on the merged trace and, for reference, on the simulator's own sensor-model
sounds. Prints, per setting, F1, precision, recall, audio-path (speak_and_look) recall and
false alarms per hour as mean +- sd over the seeds, and how often a TV's or a radio's sound
went to a person by eq. (1) (the sounds found within 8 deg of a playing interferer and more
than 10 deg from every talking person: the share given to a person when eq. (1) takes every
sound and with the default ``min_speech_prob``, the share with speech_prob >= 0.5).

Choosing the default of ``min_speech_prob``: run on training seeds (101-120) and take the
best mean F1 over both families; report held-out seeds (1-20).

    python bench/e2e_audio.py --family paper --seeds 1-20 [--ssl-method learned] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from ioi_fsm import Program, builtin_spec
from ioi_fsm.cli import main as ioi_main
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.commands.common import seed_list
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.evaluation.evaluate import evaluate_files
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.io.merge import merge_sounds
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.simulation.rooms import write_wav
from ioi_fsm.perception.simulation.session_audio import render_session
from ioi_fsm.perception.simulation.simulator import write_suite

SETTINGS = (0.0, 0.3, 0.5, 0.7, 0.9)


def _session(family: str, seed: int) -> Any:
    if family == "home":
        from ioi_fsm.perception.simulation.family import make_family
        return make_family(seed, episodes=1, level="mid")[0]
    from ioi_fsm.perception.simulation.simulator import NOISE_LEVELS, make_suite
    return make_suite(seed, sessions=1, per_type=1, sensors=NOISE_LEVELS["paper"])[0]


def _bearing(p: Any) -> float:
    return math.degrees(math.atan2(p[1], p[0]))


def _gap(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _interferers(session: Any) -> list[tuple[str, float, float, float]]:
    """(kind, bearing, start, end) of each radio or TV while it plays."""
    if hasattr(session, "radio"):
        from ioi_fsm.perception.simulation.simulator import RADIO
        return [("radio", _bearing(RADIO), a, b) for a, b in session.radio]
    return [(s.kind, _bearing(s.place), a, b) for s in session.world.sources for a, b in s.on]


def _talking(session: Any, t: float) -> list[float]:
    segments = session.segments if hasattr(session, "segments") else session.segs
    out = []
    for segs in segments.values():
        for seg in segs:
            if seg.speaking and seg.t0 <= t < seg.t1 + 0.3:
                out.append(_bearing(getattr(seg, "place0", None) or seg.pos0))
    return out


def one(family: str, seed: int, tmp: Path, method: str = "normmusic") -> dict[str, Any]:
    session = _session(family, seed)
    folder = tmp / f"{family}{seed}"
    (path,) = write_suite(folder, [session])
    x, room = render_session(session, PRESETS["kinect7"].xyz)
    wav = path.with_suffix(".wav")
    write_wav(wav, x)
    sounds, merged = folder / "sounds.jsonl", folder / "merged.jsonl"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = ioi_main(["ssl", str(wav), "--method", method, "-o", str(sounds)])
    if code != 0:
        raise SystemExit(f"ioi ssl failed on {wav} (exit {code}): {err.getvalue().strip()}")
    merge_sounds(path, sounds, merged)
    program = Program(builtin_spec("ioi"))
    row: dict[str, Any] = {"seed": seed, "rt60_s": room["rt60_s"], "snr_db": room["snr_db"],
                           "fan": room["fan"] is not None}
    base = PerceptionConfig()
    everything = PerceptionConfig(min_speech_prob=0.0)
    for m in SETTINGS:
        cfg = PerceptionConfig(min_speech_prob=m)
        scores = evaluate_files([merged], lambda cfg=cfg: Detector(program, config=cfg))
        row[f"waveforms/{m}"] = scores.to_json()
    row["sensor model"] = evaluate_files([path], lambda: Detector(program, config=base)).to_json()
    # how often an interferer's sound goes to a person (the default detector)
    noise = _interferers(session)
    det = Detector(program, config=everything)
    counts = {k: {"n": 0, "to_person": 0, "to_person_default": 0, "speech": 0} for k in ("radio", "tv")}
    for frame in TraceReader(merged):
        t, persons, snds = frame[0], frame[1], frame[2]
        det.process(t, persons, snds, given=frame[3] if len(frame) > 3 else None)
        if not snds:
            continue
        talk = _talking(session, t)
        for s, a in zip(snds, det.last_associations):
            if s.azimuth_deg is None or any(_gap(s.azimuth_deg, az) <= 10.0 for az in talk):
                continue
            near = [k for k, az, a0, b0 in noise if a0 <= t < b0 and _gap(s.azimuth_deg, az) <= 8.0]
            if near:
                c = counts[near[0]]
                c["n"] += 1
                c["to_person"] += a.person is not None
                c["to_person_default"] += a.person is not None and (
                    s.speech_prob is None or s.speech_prob >= base.min_speech_prob)
                c["speech"] += (s.speech_prob or 0.0) >= 0.5
    row["interferer_sounds"] = counts
    return row


def _ms(values: list[float]) -> str:
    if not values:
        return "n/a"
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.3f} +- {sd:.3f}"


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in [f"waveforms/{m}" for m in SETTINGS] + ["sensor model"]:
        vals = [r[key] for r in rows]
        # a session with no ground truth or no detection has no F1 / precision / recall: left out
        out[key] = {
            "f1": [v["f1"] for v in vals if v["f1"] is not None],
            "precision": [v["precision"] for v in vals if v["precision"] is not None],
            "recall": [v["recall"] for v in vals if v["recall"] is not None],
            "av_recall": [v["recall_by_kind"]["speak_and_look"] for v in vals
                          if "speak_and_look" in v["recall_by_kind"]],
            "fa_per_h": [v["false_alarms_per_hour"] or 0.0 for v in vals]}
    out["interferer_sounds"] = {}
    for kind in ("radio", "tv"):
        n = sum(r["interferer_sounds"][kind]["n"] for r in rows)
        out["interferer_sounds"][kind] = {
            "n": n, **{k: sum(r["interferer_sounds"][kind][k] for r in rows) / n if n else None
                       for k in ("to_person", "to_person_default", "speech")}}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", choices=("paper", "home"), default="paper")
    ap.add_argument("--seeds", type=seed_list, default=list(range(1, 21)))
    ap.add_argument("--ssl-method", choices=("normmusic", "learned"), default="normmusic",
                    help="ioi ssl's --method (default normmusic, its default)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, seed in enumerate(args.seeds):
            print(f"  seed {seed} ({i + 1}/{len(args.seeds)})", file=sys.stderr, flush=True)
            rows.append(one(args.family, seed, Path(tmp), args.ssl_method))
    s = summarize(rows)
    if args.json:
        print(json.dumps({"family": args.family, "seeds": args.seeds, "ssl_method": args.ssl_method,
                          "summary": s, "rows": rows}, indent=1))
        return 0
    seeds = ",".join(str(x) for x in args.seeds) if len(args.seeds) < 6 else \
        f"{args.seeds[0]}..{args.seeds[-1]} ({len(args.seeds)} seeds)"
    print(f"end to end from waveforms, {args.family} family, seeds {seeds}, mean +- sd over sessions "
          "(a session without a figure, e.g. no detection for a precision, is left out of its mean)")
    print("| sounds | F1 | precision | recall | audio-path recall | false alarms / h |")
    print("|---|---|---|---|---|---|")
    for key, v in s.items():
        if key == "interferer_sounds":
            continue
        name = key if key == "sensor model" else f"waveforms, min_speech_prob {key.split('/')[1]}"
        print(f"| {name} | {_ms(v['f1'])} | {_ms(v['precision'])} | {_ms(v['recall'])} | "
              f"{_ms(v['av_recall'])} | {_ms(v['fa_per_h'])} |")
    for kind, it in s["interferer_sounds"].items():
        if it["n"]:
            print(f"{kind} sounds (within 8 deg of one playing, > 10 deg from every talker): {it['n']}; "
                  f"given to a person by eq. (1): {100 * it['to_person']:.1f} % taking every sound, "
                  f"{100 * it['to_person_default']:.1f} % with the default min_speech_prob "
                  f"({PerceptionConfig().min_speech_prob}); speech_prob >= 0.5: {100 * it['speech']:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
