"""Sound source localization on an array that is not the one it assumes: microphone gains and
positions off by a little, as on a real board.

Every room of the family (``--rooms``, default 221-260, held out: nothing is chosen here) is
rendered once per condition with the microphones moved from the Kinect preset's positions by
a Gaussian error of ``mm`` millimetres per coordinate and each channel's gain off by a
Gaussian error of ``dB`` decibels (the same room, speech and sensor noise; the errors drawn
per room and condition from a seeded generator). The localizers assume the preset's
positions and equal gains, as `ioi ssl --array kinect7` does. Scores as
``bench/validate_ssl.py --family`` (``ssl_scores.score_room``) for the default chain (adaptive
NormMUSIC) and the learned method, each as given and with ``--equalize running`` (eq. S0 of
``localizer.py``: the microphones' gains equalized over the stream), means +- sd over the
rooms, and each condition's paired change from the matched array.

    python bench/ssl_mismatch.py [--rooms 221-260] [--conditions 0:0,1:1,3:3] [--json]

(``--conditions`` lists DB:MM pairs.) About 5 s a room for the three default conditions on one
core. Exit code 0, or 2 for bad options.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # one core, as the real-time targets

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ssl_scores import score_room  # noqa: E402
from validate_ssl import BAND, BLOCK, FS, NFFT  # noqa: E402

from ioi_fsm.cli import strict_json  # noqa: E402
from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.detection import SUBSPACE, SourceDetector  # noqa: E402
from ioi_fsm.perception.audio.learned import DoaNet, TalkerDetector  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer  # noqa: E402
from ioi_fsm.perception.audio.wav import locate_signal  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

METHODS = ("ioi ssl (adaptive)", "ioi ssl --method learned", "ioi ssl --equalize running",
           "ioi ssl --method learned --equalize running")
KEYS = ("recall", "recall_interfered", "silent_false", "error_deg")


def mismatch(seed: int, k: int, gain_db: float, pos_mm: float, n_mics: int) -> tuple[np.ndarray, np.ndarray]:
    """Condition ``k``'s errors for room ``seed``: position offsets (M, 3) in metres and gains (M,)."""
    rng = np.random.default_rng([seed, k, 13])
    offsets = rng.normal(0.0, pos_mm * 1e-3, (n_mics, 3))
    gains = 10.0 ** (rng.normal(0.0, gain_db, n_mics) / 20.0)
    return offsets, gains


def room_scores(seed: int, conditions: list[tuple[float, float]], net: DoaNet
                ) -> list[dict[str, dict[str, float]]]:
    """Per condition, each method's ``score_room`` figures for room ``seed``."""
    arr = PRESETS["kinect7"]
    scene = draw_room(seed)
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    out = []
    for k, (gain_db, pos_mm) in enumerate(conditions):
        offsets, gains = mismatch(seed, k, gain_db, pos_mm, len(arr.positions))
        x, dry, _kind = render_room(scene, arr.xyz + offsets, fs=FS)
        x = x * gains[:, None]
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active = active_blocks(dry, starts, size)
        audible = active_blocks(dry, starts, size, above=0.05)
        row = {}
        for name in METHODS:
            eq = "running" if "--equalize running" in name else "none"
            if "learned" not in name:
                loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="normmusic", sources=SUBSPACE,
                                equalize=eq)
                found = locate_signal(x, FS, loc, SourceDetector())
            else:
                loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="learned", sources=SUBSPACE, net=net,
                                equalize=eq)
                found = locate_signal(x, FS, loc, TalkerDetector.for_net(net))
            row[name] = score_room(scene, active, audible, [[s["azimuth_deg"] for s in sounds]
                                                            for _t, sounds in found])
        out.append(row)
    return out


def _stats(vals: list[float]) -> tuple[float, float, int]:
    v = [x for x in vals if not math.isnan(x)]
    return (statistics.fmean(v) if v else math.nan, statistics.stdev(v) if len(v) > 1 else math.nan, len(v))


def _rooms(text: str) -> range:
    a, _, b = text.partition("-")
    try:
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected rooms FIRST-LAST, e.g. 221-260") from None
    if lo < 0 or hi < lo or hi - lo >= 2000:
        raise argparse.ArgumentTypeError(f"{text!r}: expected FIRST-LAST with 0 <= FIRST <= LAST, "
                                         "at most 2000 rooms")
    return range(lo, hi + 1)


def _conditions(text: str) -> list[tuple[float, float]]:
    out = []
    for part in text.split(","):
        db, sep, mm = part.partition(":")
        try:
            pair = (float(db), float(mm))
        except ValueError:
            pair = (math.nan, math.nan)
        if not sep or not all(math.isfinite(v) and 0.0 <= v <= 20.0 for v in pair):
            raise argparse.ArgumentTypeError(f"{part!r} in {text!r}: a condition is DB:MM, a gain error "
                                             "in dB and a position error in mm, each 0-20 (e.g. 1:1)")
        out.append(pair)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rooms", type=_rooms, default=_rooms("221-260"),
                    help="the family's rooms, FIRST-LAST (default 221-260)")
    ap.add_argument("--conditions", type=_conditions, default=_conditions("0:0,1:1,3:3"),
                    help="gain and position errors, DB:MM pairs separated by commas (default 0:0,1:1,3:3)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    conditions: list[tuple[float, float]] = args.conditions
    net = DoaNet.load(None)
    per_room = []
    tty = sys.stderr.isatty()
    for i, seed in enumerate(args.rooms):
        if tty:
            sys.stderr.write(f"\rroom {seed} ({i + 1} of {len(args.rooms)})".ljust(60))
            sys.stderr.flush()
        per_room.append(room_scores(seed, conditions, net))
    if tty:
        sys.stderr.write("\r" + " " * 60 + "\r")
    table = []
    for k, (db, mm) in enumerate(conditions):
        for name in METHODS:
            row: dict[str, object] = {"gain_db": db, "position_mm": mm, "method": name}
            for key in KEYS:
                row[key] = _stats([r[k][name][key] for r in per_room])
            if k:
                d = [r[k][name]["recall"] - r[0][name]["recall"] for r in per_room]
                row["recall_change"] = _stats(d)
            table.append(row)
    if args.json:
        print(json.dumps(strict_json({"rooms": [args.rooms.start, args.rooms.stop - 1],
                                      "conditions": conditions, "table": table})))
        return 0
    print(f"rooms {args.rooms.start}-{args.rooms.stop - 1}: means +- sd over the rooms; the localizers "
          "assume the Kinect preset")
    print(f"{'gain, position error':>21s}  {'method':43s} {'recall':>13s} {'radio or TV':>13s} "
          f"{'silent':>12s} {'error':>9s} {'recall change':>15s}")
    def pc(row: dict[str, object], key: str) -> str:
        m, s, _n = row[key]  # type: ignore[misc]
        return f"{100 * m:5.1f}+-{100 * s:4.1f} %"
    for row in table:
        change = row.get("recall_change")
        ch = "" if change is None else f"{100 * change[0]:+5.1f}+-{100 * change[1]:4.1f}"  # type: ignore[index]
        err_m = row["error_deg"][0]  # type: ignore[index]
        print(f"{row['gain_db']:>6.1f} dB, {row['position_mm']:>4.1f} mm  {row['method']:43s} "
              f"{pc(row, 'recall')} {pc(row, 'recall_interfered')} {pc(row, 'silent_false')} "
              f"{err_m:6.2f} deg {ch:>15s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
