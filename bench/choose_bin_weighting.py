"""How NormMUSIC's bin weighting was chosen (eq. S4' of ``perception/audio/localizer.py``), on
the training rooms of the room family only.

Renders rooms 101-140 (``--train`` 101-120 and ``--check`` 121-140, never the reported 1-20)
and, for flat bins (eq. S4) and the SNR weighting with caps of 20, 30 and 50 dB, computes
each block's pseudo-spectrum once (the localizer of ``ioi ssl`` otherwise: onset-weighted,
K = 3), chooses the adaptive detector's constants on the ``--train`` rooms by
``bench/tune_ssl_detector.py``'s rule (its default grid: the largest recall among the sets
with a source near a silent person in at most 5 % of blocks), and scores those constants on
every room. The choice: the largest mean recall over all the rooms (both sets, so that a
form is not chosen on the rooms its constants were fitted to alone). Two other forms (the dB
less 5, the dB squared) were compared in a scratch script only (docs/ssl.md).

    python bench/choose_bin_weighting.py [--train 101-120] [--check 121-140] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tune_ssl_detector import GRID, evaluate, ranked  # noqa: E402
from validate_ssl import BAND, BLOCK, DEFAULT, FS, NFFT  # noqa: E402

from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.detection import SUBSPACE  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer  # noqa: E402
from ioi_fsm.perception.commands.common import seed_list  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

FORMS: dict[str, dict[str, object]] = {
    "flat": {"bin_weighting": "flat"},
    **{f"snr, cap {c} dB": {"bin_weighting": "snr", "snr_cap_db": float(c)} for c in (20, 30, 50)}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=seed_list, default=list(range(101, 121)),
                    help="rooms the detector's constants are chosen on (default 101-120)")
    ap.add_argument("--check", type=seed_list, default=list(range(121, 141)),
                    help="further training rooms, scored with those constants (default 121-140)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    arr = PRESETS["kinect7"]
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    locs = {name: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE,
                            **kw) for name, kw in FORMS.items()}  # type: ignore[arg-type]
    data: dict[str, dict[int, tuple]] = {name: {} for name in FORMS}  # type: ignore[type-arg]
    for seed in list(dict.fromkeys(args.train + args.check)):
        scene = draw_room(seed)
        x, dry, _ = render_room(scene, arr.xyz, fs=FS)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active, audible = active_blocks(dry, starts, size), active_blocks(dry, starts, size, above=0.05)
        times = [(s + size / 2) / FS for s in starts]
        for name, loc in locs.items():
            spectra = [loc.spectrum(x[:, s:s + size]) for s in starts]
            data[name][seed] = (scene, active, audible, times, spectra)
        print(f"room {seed} done", file=sys.stderr, flush=True)
    keys = list(GRID)
    summary = {}
    for name, loc in locs.items():
        ok = ranked(loc, [data[name][s] for s in args.train])
        if not ok:
            summary[name] = None
            continue
        params, on_train = ok[0]
        on_check = evaluate(params, loc, [data[name][s] for s in args.check])
        n_t, n_c = len(args.train), len(args.check)
        summary[name] = {"constants": {k: getattr(params, k) for k in keys},
                         "train": on_train, "check": on_check,
                         "recall_all": (n_t * on_train["recall"] + n_c * on_check["recall"]) / (n_t + n_c)}
    chosen = max((n for n in summary if summary[n] is not None),
                 key=lambda n: summary[n]["recall_all"])  # type: ignore[index]
    if args.json:
        print(json.dumps({"train": [args.train[0], args.train[-1]], "check": [args.check[0], args.check[-1]],
                          "forms": summary, "choice": chosen}))
        return 0
    print(f"rooms {args.train[0]}-{args.train[-1]} (constants chosen there) and "
          f"{args.check[0]}-{args.check[-1]}: mean recall, silent-person rate")
    for name, m in summary.items():
        if m is None:
            print(f"  {name:16} no constants meet the 5 % silent-person bound")
            continue
        c = ", ".join(f"{k}={v:g}" for k, v in m["constants"].items())
        tr, ck = m["train"], m["check"]
        print(f"  {name:16} train {100 * tr['recall']:.1f} % ({100 * tr['silent_false']:.1f} %), "
              f"check {100 * ck['recall']:.1f} % ({100 * ck['silent_false']:.1f} %), "
              f"all {100 * m['recall_all']:.3f} %  [{c}]")
    print(f"choice: {chosen}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
