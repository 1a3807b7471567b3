"""The learned method's signed error on white-noise plane waves, beside NormMUSIC's.

For each elevation (default 0, 15 and 30 deg) and 16 azimuths (0, 23, ..., 345 deg), a
far-field white-noise source on the Kinect array at 20 dB SNR
(``ioi_fsm.perception.simulation.plane_waves``), cut into ``ioi ssl``'s blocks (16 STFT frames
of 512, one block every 4096 samples); the localizer's pseudo-spectrum of its second block (the
learned method reads the block before too) and the azimuth of its peak. Prints the signed
error (peak minus truth, deg, wrapped to [-180, 180)) per elevation: its circular mean (the
direction of the mean of the errors' unit vectors, so that +179 and -179 average to 180, not
0), its mean absolute value, and the smallest and largest. A constant error of one sign is a
turn the network learned; the rule of docs/ssl.md (seventh session) asks the mean at
elevation 0 to be within 3 deg.

    python bench/plane_wave_bias.py [--net FILE] [--elevations 0,15,30] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys

import numpy as np

from ioi_fsm.errors import IoIError
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.learned import DoaNet
from ioi_fsm.perception.audio.localizer import Localizer
from ioi_fsm.perception.simulation.plane_waves import plane_waves

AZIMUTHS = tuple(range(0, 360, 23))
BLOCK, HOP = 512 + 15 * 256, 16 * 256      # samples: ioi ssl's blocks (16 frames of 512) and their hop


def signed_errors(loc: Localizer, elevation: float) -> list[float]:
    """The signed error of ``loc``'s peak for each of ``AZIMUTHS`` at ``elevation`` (deg)."""
    arr = loc.array
    out = []
    for az in AZIMUTHS:
        x = plane_waves(arr, [(float(az), 1.0)], HOP + BLOCK, seed=az, elevation=elevation)
        loc.reset()
        loc.spectrum(x[:, :BLOCK])
        sp = loc.spectrum(x[:, HOP:HOP + BLOCK])
        peak = float(loc.azimuths[int(np.argmax(sp.max(axis=0)))])
        out.append((peak - az + 180.0) % 360.0 - 180.0)
    return out


def circular_mean(errors: list[float]) -> float:
    """The mean direction of angles in deg, in [-180, 180): +179 and -179 give 180, not 0."""
    r = np.radians(np.asarray(errors, dtype=float))
    m = math.degrees(math.atan2(float(np.sin(r).mean()), float(np.cos(r).mean())))
    return (m + 180.0) % 360.0 - 180.0


def _elevations(text: str) -> list[float]:
    try:
        if "_" in text:
            raise ValueError(text)
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected degrees separated by commas, "
                                         "e.g. 0,15,30") from None
    if not vals or not all(-90.0 < v < 90.0 for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r}: elevations are between -90 and 90 deg, both "
                                         "excluded (straight up or down has no azimuth)")
    if len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"{text!r}: an elevation is given twice")
    return vals


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--net", help="a network file (default: the one the package ships)")
    ap.add_argument("--elevations", type=_elevations, default=[0.0, 15.0, 30.0],
                    help="source elevations in deg, separated by commas (default 0,15,30)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    try:
        net = DoaNet.load(args.net)
        methods = {"learned": Localizer(PRESETS["kinect7"], method="learned", net=net),
                   "normmusic": Localizer(PRESETS["kinect7"], method="normmusic", sources=3)}
    except IoIError as exc:
        print(f"plane_wave_bias: {exc}", file=sys.stderr)
        return 2
    rows = []
    for el in args.elevations:
        for name, loc in methods.items():
            e = signed_errors(loc, el)
            rows.append({"method": name, "elevation_deg": el, "mean_deg": circular_mean(e),
                         "mean_abs_deg": statistics.fmean(abs(v) for v in e),
                         "min_deg": min(e), "max_deg": max(e), "errors_deg": e})
    if args.json:
        print(json.dumps({"net": net.meta.get("file"), "azimuths_deg": list(AZIMUTHS), "rows": rows}))
        return 0
    print(f"signed error of the peak over {len(AZIMUTHS)} azimuths (deg); network: {net.meta.get('file')}")
    print(f"{'method':10s} {'elevation':>9s} {'mean':>6s} {'|mean|':>6s} {'min':>6s} {'max':>6s}")
    for r in rows:
        print(f"{r['method']:10s} {r['elevation_deg']:9.1f} {r['mean_deg']:6.1f} {r['mean_abs_deg']:6.1f} "
              f"{r['min_deg']:6.1f} {r['max_deg']:6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
