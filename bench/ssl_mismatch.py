"""Sound source localization on an array that is not the one it assumes: microphone gains and
positions off by a little, as on a real board, and noise that reaches one microphone only.

Every room of the family (``--rooms``, default 221-260, held out: nothing is chosen here) is
rendered once per condition with the microphones moved from the Kinect preset's positions by
a Gaussian error of MM millimetres per coordinate and each channel's gain off by a Gaussian
error of DB decibels. The errors are one draw of unit normals per room, scaled by each
condition's DB and MM (so a condition's errors do not depend on the others listed). A third
field adds noise heard by one microphone (the room's seed picks which): ``tone``, a 1 kHz tone
20 dB above the channel's level throughout (a fan's whine), or ``knock``, 0.5 s of white noise
30 dB above it from 1 s on. The localizers assume the preset's positions and equal gains, as
``ioi ssl --array kinect7`` does. Scores as ``bench/validate_ssl.py --family``
(``ssl_scores.score_room``) for the default chain (adaptive NormMUSIC) and the learned method,
each as given and with ``--equalize running`` (eq. S0 of ``channels.py``), means +- sd over
the rooms, and each condition's paired change in recall from condition 0:0 of the same method
(when 0:0 is listed).

    python bench/ssl_mismatch.py [--rooms 221-260] [--conditions 0:0,1:1,3:3,0:0:tone] [--json]

(``--conditions`` lists DB:MM or DB:MM:tone / DB:MM:knock.) About 0.6 s a room and condition
on one core (rooms 321-360 at eight conditions: 3.1 min). In ``--json``, each figure is
[mean, sd, rooms] over the rooms that have it. Exit code 0, or 2 for bad options.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
from typing import cast

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # one core, as the real-time targets

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ssl_scores import score_room, seed_range  # noqa: E402
from validate_ssl import BAND, BLOCK, FS, NFFT  # noqa: E402

from ioi_fsm.cli import strict_json  # noqa: E402
from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.detection import SUBSPACE, SourceDetector  # noqa: E402
from ioi_fsm.perception.audio.learned import DoaNet, TalkerDetector  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer  # noqa: E402
from ioi_fsm.perception.audio.wav import locate_signal  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

METHODS = ("ioi ssl (adaptive)", "ioi ssl --method learned", "ioi ssl --equalize running",
           "ioi ssl --method learned --equalize running", "ioi ssl --faulty-mics keep",
           "ioi ssl --method learned --faulty-mics keep")
KEYS = ("recall", "recall_interfered", "silent_false", "error_deg", "left_out")
LOCAL = ("tone", "knock", "dead", "floor", "hiss")


def mismatch(seed: int, gain_db: float, pos_mm: float, n_mics: int) -> tuple[np.ndarray, np.ndarray]:
    """Room ``seed``'s errors at DB and MM: position offsets (M, 3) in metres and gains (M,)."""
    rng = np.random.default_rng([seed, 13])
    z_pos, z_gain = rng.standard_normal((n_mics, 3)), rng.standard_normal(n_mics)
    return pos_mm * 1e-3 * z_pos, 10.0 ** (gain_db * z_gain / 20.0)


def local_noise(x: np.ndarray, seed: int, kind: str) -> np.ndarray:
    """``x`` (channels, samples) with the noise or fault ``kind`` (``LOCAL``) on one microphone."""
    if not kind:
        return x
    y: np.ndarray = x.copy()
    mic, level = seed % x.shape[0], float(x[seed % x.shape[0]].std())
    noise = np.random.default_rng([seed, 17]).standard_normal
    if kind == "tone":
        t = np.arange(x.shape[1]) / FS
        y[mic] += math.sqrt(2.0) * level * 10 ** (20 / 20) * np.sin(2 * np.pi * 1000.3 * t)
    elif kind == "knock":
        a, b = FS, FS + FS // 2
        y[mic, a:b] += noise(b - a) * level * 10 ** (30 / 20)
    elif kind == "dead":       # a broken wire: digital zeros
        y[mic] = 0.0
    elif kind == "floor":      # a dead capsule: its amplifier's noise alone, 40 dB below the channel
        y[mic] = noise(x.shape[1]) * level * 10 ** (-40 / 20)
    else:                      # "hiss": a failing part, white noise 20 dB above the channel
        y[mic] += noise(x.shape[1]) * level * 10 ** (20 / 20)
    return y


def room_scores(seed: int, conditions: list[tuple[float, float, str]], net: DoaNet
                ) -> list[dict[str, dict[str, float]]]:
    """Per condition, each method's ``score_room`` figures for room ``seed``."""
    arr = PRESETS["kinect7"]
    scene = draw_room(seed)
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    out = []
    rendered: dict[float, tuple[np.ndarray, list[np.ndarray]]] = {}   # per position error: rendered once
    for gain_db, pos_mm, local in conditions:
        offsets, gains = mismatch(seed, gain_db, pos_mm, len(arr.positions))
        if pos_mm not in rendered:
            x0, dry0, _kind = render_room(scene, arr.xyz + offsets, fs=FS)
            rendered[pos_mm] = (x0, dry0)
        x, dry = rendered[pos_mm]
        x = local_noise(x * gains[:, None], seed, local)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active = active_blocks(dry, starts, size)
        audible = active_blocks(dry, starts, size, above=0.05)
        row = {}
        for name in METHODS:
            eq = "running" if "--equalize running" in name else "none"
            faulty = "keep" if "--faulty-mics keep" in name else "drop"
            if "learned" not in name:
                loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="normmusic", sources=SUBSPACE,
                                equalize=eq, faulty=faulty)
                found = locate_signal(x, FS, loc, SourceDetector())
            else:
                loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="learned", sources=SUBSPACE, net=net,
                                equalize=eq, faulty=faulty)
                found = locate_signal(x, FS, loc, TalkerDetector.for_net(net))
            row[name] = score_room(scene, active, audible, [[s["azimuth_deg"] for s in sounds]
                                                            for _t, sounds in found])
            # eq. C1's verdicts (channels.py): microphones left out (or, keeping them, found failed)
            row[name]["left_out"] = float(sum(e.action in ("left out", "kept") for e in loc.channel_events
                                              if e.because != "another is back"))
        out.append(row)
    return out


def _stats(vals: list[float]) -> tuple[float, float, int]:
    v = [x for x in vals if not math.isnan(x)]
    return (statistics.fmean(v) if v else math.nan, statistics.stdev(v) if len(v) > 1 else math.nan, len(v))


def _rooms(text: str) -> range:
    return seed_range(text, what="rooms", example="221-260", most=2000)


def _conditions(text: str) -> list[tuple[float, float, str]]:
    out = []
    for part in text.split(","):
        fields = part.split(":")
        local = fields[2] if len(fields) == 3 else ""
        try:
            if len(fields) not in (2, 3) or local not in ("",) + LOCAL or "_" in part:
                raise ValueError(part)
            cond = (float(fields[0]) + 0.0, float(fields[1]) + 0.0, local)   # + 0.0: no -0
        except ValueError:
            cond = (math.nan, math.nan, "")
        if not all(math.isfinite(v) and 0.0 <= v <= 20.0 for v in cond[:2]):
            raise argparse.ArgumentTypeError(f"{part!r} in {text!r}: a condition is DB:MM, a gain error "
                                             "in dB and a position error in mm, each 0-20 (e.g. 1:1), "
                                             f"and optionally :{', :'.join(LOCAL)}")
        if cond in out:
            raise argparse.ArgumentTypeError(f"{part!r} in {text!r}: listed twice")
        out.append(cond)
    return out


def _cell(stat: object, *, scale: float = 100.0, unit: str = " %") -> str:
    """``mean +- sd`` of a [mean, sd, n] figure; ``n/a`` without rooms, no sd with one."""
    m, sd, n = cast(tuple[float, float, int], stat)
    if not n:
        return "n/a"
    return f"{scale * m:.1f}{unit}" if n < 2 else f"{scale * m:.1f} +- {scale * sd:.1f}{unit}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rooms", type=_rooms, default=_rooms("221-260"),
                    help="the family's rooms, FIRST-LAST (default 221-260)")
    ap.add_argument("--conditions", type=_conditions, default=_conditions("0:0,1:1,3:3"),
                    help="gain and position errors, DB:MM (optionally :tone, :knock, :dead, :floor or "
                    ":hiss) separated by commas (default 0:0,1:1,3:3)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    conditions: list[tuple[float, float, str]] = args.conditions
    net = DoaNet.load(None)
    per_room = []
    tty = sys.stderr.isatty()
    n_rooms = args.rooms.stop - args.rooms.start
    for i, seed in enumerate(args.rooms):
        if tty:
            sys.stderr.write(f"\rroom {seed} ({i + 1} of {n_rooms})".ljust(60))
            sys.stderr.flush()
        per_room.append(room_scores(seed, conditions, net))
    if tty:
        sys.stderr.write("\r" + " " * 60 + "\r")
    matched = conditions.index((0.0, 0.0, "")) if (0.0, 0.0, "") in conditions else None
    table = []
    for k, (db, mm, local) in enumerate(conditions):
        for name in METHODS:
            row: dict[str, object] = {"gain_db": db, "position_mm": mm, "local_noise": local or None,
                                      "method": name}
            for key in KEYS:
                row[key] = _stats([r[k][name][key] for r in per_room])
            if matched is not None and k != matched:
                d = [r[k][name]["recall"] - r[matched][name]["recall"] for r in per_room]
                row["recall_change"] = _stats(d)
            table.append(row)
    if args.json:
        print(json.dumps(strict_json({"rooms": [args.rooms.start, args.rooms.stop - 1],
                                      "conditions": conditions, "table": table})))
        return 0
    print(f"rooms {args.rooms.start}-{args.rooms.stop - 1}: means +- sd over the rooms; the localizers "
          "assume the Kinect preset; change: in recall from 0:0")
    head = ("condition", "method", "recall", "radio or TV", "silent", "error", "change", "mics out")
    rows = [head]
    for row in table:
        cond = f"{row['gain_db']:g} dB, {row['position_mm']:g} mm" + (
            f", {row['local_noise']}" if row["local_noise"] else "")
        change = row.get("recall_change")
        rows.append((cond, str(row["method"]), _cell(row["recall"]), _cell(row["recall_interfered"]),
                     _cell(row["silent_false"]), _cell(row["error_deg"], scale=1.0, unit=" deg"),
                     "" if change is None else _cell(change, unit=""),
                     _cell(row["left_out"], scale=1.0, unit="")))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    for r in rows:
        print("  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
