"""How the onset weighting's rise was chosen (eq. S1' of ``perception/audio/localizer.py``),
on the training rooms of the room family only.

Renders rooms ``--seeds`` (default 101-120, never the reported 1-20) and scores, per room,
the localizer's peaks told the true number of active sources in each block (the oracle row
of ``bench/validate_ssl.py --family``: recall of each talking speaker within 10 deg,
precision, and the blocks with a source near a silent person only), for the unweighted
covariance (eq. S1) and the onset weighting with a rise of 0.5, 1 and 1.5 (history 3
frames, cap 10, floor 1e-3, the module's round values). The choice: the largest mean recall;
the rise 1 is the default. (A variant that carried the three frames of history across blocks
was also tried, in a scratch script, and was no better there: 84.8 against 85.0 %.)

    python bench/choose_onset_weighting.py [--seeds 101-120] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ssl_scores import score_room  # noqa: E402
from validate_ssl import BAND, BLOCK, DEFAULT, FS, NFFT  # noqa: E402

from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer, onset_weights, peaks, stft_block  # noqa: E402
from ioi_fsm.perception.commands.common import seed_list  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

RISES = (0.5, 1.0, 1.5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=seed_list, default=list(range(101, 121)), help="rooms (default 101-120)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    arr = PRESETS["kinect7"]
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    variants: dict[str, float | None] = {"unweighted": None, **{f"rise {r:g}": r for r in RISES}}
    # flat bins, no frequency smoothing and elevation 0, as the weighting was chosen (2026-12-16,
    # before all three)
    locs = {name: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=2, bin_weighting="flat",
                            freq_window=1, freq_stride=1, weighting="none" if rise is None else "onset",
                            elevations_deg=(0.0,))
            for name, rise in variants.items()}
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in variants}
    for seed in args.seeds:
        scene = draw_room(seed)
        x, dry, _ = render_room(scene, arr.xyz, fs=FS)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active = active_blocks(dry, starts, size)
        audible = active_blocks(dry, starts, size, above=0.05)
        interferers = sum(s.kind in ("radio", "tv", "fan") for s in scene.sources)
        for name, rise in variants.items():
            loc = locs[name]
            found = []
            for start, act in zip(starts, active):
                k = sum(act) + interferers
                if k == 0:
                    found.append([])
                    continue
                spec = stft_block(x[:, start:start + size], NFFT)[:, :, loc.bins]
                xt = spec.transpose(2, 1, 0)
                weights = None if rise is None else onset_weights((np.abs(xt) ** 2).sum(axis=1), rise=rise)
                sp = loc.spectrum_stft(spec, weights=weights)
                found.append([p[0] for p in peaks(sp, loc.azimuths, k, elevations=loc.elevations)])
            rows[name].append(score_room(scene, active, audible, found))
        print(f"room {seed} done", file=sys.stderr, flush=True)
    summary = {}
    for name, rs in rows.items():
        summary[name] = {key: statistics.fmean([r[key] for r in rs if not math.isnan(r[key])])
                         for key in ("recall", "precision", "silent_false")}
    best = max((n for n in variants if variants[n] is not None), key=lambda n: summary[n]["recall"])
    if args.json:
        print(json.dumps({"seeds": [args.seeds[0], args.seeds[-1]], "summary": summary, "choice": best}))
    else:
        print(f"training rooms {args.seeds[0]}-{args.seeds[-1]}: the localizer's peaks, "
              "true number of sources")
        for name, m in summary.items():
            print(f"  {name:11} recall {100 * m['recall']:5.1f} %  precision {100 * m['precision']:5.1f} %  "
                  f"silent {100 * m['silent_false']:4.1f} %")
        print(f"choice: {best}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
