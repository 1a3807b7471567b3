"""The cost of eq. C1 (a failed microphone, ``perception/audio/channels.py``) per block of
``ioi ssl``'s defaults (Kinect array, 16 kHz, 16 frames of nfft 512): the microphones' power per
250 Hz group from the block's STFT frames, and the watch's verdict, beside the block's whole
NormMUSIC spectrum (C1 included); best of 7 repeats, one core.

    python bench/bench_channel_watch.py [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import timeit
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.channels import (  # noqa: E402
    EQ_GROUP,  # noqa: E402
    ChannelWatch,
    group_power,
)
from ioi_fsm.perception.audio.localizer import Localizer, stft_block  # noqa: E402
from ioi_fsm.perception.simulation.plane_waves import plane_waves  # noqa: E402

BLOCK_S = 16 * 256 / 16000     # a block's new audio at the defaults


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    arr = PRESETS["kinect7"]
    x = plane_waves(arr, [(30.0, 1.0), (-100.0, 0.5)], 4352, seed=1)
    loc = Localizer(arr, method="normmusic", sources=3)
    spec = stft_block(x, loc.nfft)[:, :, loc.bins]          # the band's STFT frames (B, M, F)
    naive = np.add.reduceat((np.abs(spec) ** 2).sum(axis=0), np.arange(0, spec.shape[2], EQ_GROUP), axis=1)
    if not np.allclose(group_power(spec, EQ_GROUP), naive, rtol=1e-12):
        print("the group power differs from the naive sum", file=sys.stderr)
        return 1
    watch = ChannelWatch(len(arr.positions), min_kept=4)
    power = group_power(spec, EQ_GROUP)
    us = {}
    for name, f in (("group_power", lambda: group_power(spec, EQ_GROUP)),
                    ("verdict", lambda: watch.observe(power)), ("spectrum", lambda: loc.spectrum(x))):
        us[name] = min(timeit.repeat(f, number=300, repeat=7)) / 300 * 1e6
    c1 = us["group_power"] + us["verdict"]
    out = {"us_per_block": {k: round(v, 1) for k, v in us.items()},
           "c1_share_of_spectrum": round(c1 / us["spectrum"], 4),
           "c1_real_time_factor": round(c1 * 1e-6 / BLOCK_S, 6)}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"eq. C1 per block: {us['group_power']:.1f} us (group power) + {us['verdict']:.1f} us "
              f"(verdict) = {c1:.1f} us; the block's spectrum {us['spectrum'] / 1000:.2f} ms "
              f"(C1 {100 * c1 / us['spectrum']:.1f} %); C1's real-time factor {c1 * 1e-6 / BLOCK_S:.5f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
