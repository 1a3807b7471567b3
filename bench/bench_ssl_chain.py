"""The cost of ``ioi ssl``'s chain on rooms of the room family: CPU time over audio time.

Renders held-out rooms of ``perception.simulation.room_family`` (seeds 1-4 by default), then
runs ``locate_signal`` (STFT, onset-weighted NormMUSIC with the detector's default K, the
adaptive detector) on each, without a speech judge and with silero's (where installed);
prints the best of ``--passes`` passes of each. Run it for two revisions side by side by
pointing PYTHONPATH at an earlier tree laid out as the package is (``bench/ab_revisions.py``'s
``layout``), alternating the two:

    python bench/bench_ssl_chain.py [--rooms 4] [--passes 3] [--sources K] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.detection import SourceDetector
from ioi_fsm.perception.audio.localizer import Localizer
from ioi_fsm.perception.audio.vad import make_vad, silero_available
from ioi_fsm.perception.audio.wav import locate_signal
from ioi_fsm.perception.simulation.room_family import draw_room, render_room

FS = 16000


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rooms", type=int, default=4, help="rooms 1..N of the family (default 4)")
    ap.add_argument("--passes", type=int, default=3, help="passes over the rooms; the best is kept")
    ap.add_argument("--sources", type=int, default=None,
                    help="the localizer's K (default: the detector's default for the array)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.rooms < 1 or args.passes < 1:
        ap.error("--rooms and --passes: at least 1")
    arr = PRESETS["kinect7"]
    if args.sources is None:
        try:   # revisions before the per-array default had one K for every array
            from ioi_fsm.perception.audio.detection import default_subspace
            k = default_subspace(len(arr.positions))
        except ImportError:
            k = 2
    else:
        k = args.sources
    xs = [render_room(draw_room(seed), arr.xyz, fs=FS)[0] for seed in range(1, args.rooms + 1)]
    audio = sum(x.shape[1] for x in xs) / FS
    loc = Localizer(arr, fs=FS, nfft=512, band=(300.0, 3500.0), method="normmusic", sources=k)
    out: dict[str, object] = {"rooms": args.rooms, "audio_s": round(audio, 1), "sources": k}
    for name in ("none", "silero") if silero_available() else ("none",):
        vad = make_vad(name, FS)
        best = float("inf")
        for _ in range(args.passes):
            t0 = time.process_time()
            for x in xs:
                for _t, _sounds in locate_signal(x, FS, loc, SourceDetector(), vad=vad):
                    pass
            best = min(best, (time.process_time() - t0) / audio)
        out[f"rtf_{name}"] = round(best, 4)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.rooms} rooms, {audio:.0f} s of audio, K = {k}: real-time factor of the chain "
              f"{out['rtf_none']}" + (f", with silero {out['rtf_silero']}" if "rtf_silero" in out else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
