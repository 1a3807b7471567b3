"""Choose the adaptive source detector's defaults on the training rooms of the room family.

Renders rooms ``--seeds`` (default 101-120, never the reported 1-20), computes each block's
NormMUSIC pseudo-spectrum once (the localizer of ``ioi ssl`` with its defaults), then scores
every parameter set of a small grid with ``bench/validate_ssl.py``'s per-room figures. The
choice: the largest mean recall (speaker within 10 deg in its speech blocks) among the sets
whose mean share of blocks with a source near a silent person only is at most 5 % (the
issue's target), ties broken by precision. Prints the ten best and the choice. ``--grid
wide`` scores a grid around and beyond the choice (the defaults sat at the first grids'
edges): the check that a wider one would not have chosen otherwise. ``--subspaces 2,3,4``
adds the localizer's signal subspace dimension K (MUSIC's ``sources``, eq. S2-S3) to the
grid: each block's pseudo-spectrum is computed once per K (the default grid, 2,3,4, is the one
the defaults were chosen on; ``--subspaces 2`` gives the choice of 2026-12-16).

    python bench/tune_ssl_detector.py [--seeds 101-120] [--grid default|wide] [--subspaces 2,3,4] [--json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ssl_scores import score_room  # noqa: E402
from validate_ssl import BAND, BLOCK, DEFAULT, FS, NFFT  # noqa: E402

from ioi_fsm.perception.audio.arrays import PRESETS  # noqa: E402
from ioi_fsm.perception.audio.detection import SUBSPACE, DetectorParams, SourceDetector  # noqa: E402
from ioi_fsm.perception.audio.localizer import Localizer  # noqa: E402
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room  # noqa: E402

# the grid the bin weighting was chosen on (2026-12-23, bench/choose_bin_weighting.py); the miss
# ratio 0.1 was added with the frequency smoothing, whose choice had 0.3 at this grid's edge and
# whose wider grid then found 0.1 better on the training rooms
GRID_BEFORE_SMOOTHING = {"e0_db": (-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0), "slope": (1.0, 2.0, 4.0, 8.0),
                         "miss": (0.3, 0.6), "candidates": (2, 3, 4, 5), "tau_up_s": (2.0, 8.0)}
GRID_BEFORE_FOLLOW = {"e0_db": (-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0), "slope": (1.0, 2.0, 4.0, 8.0),
                      "miss": (0.1, 0.3, 0.6), "candidates": (2, 3, 4, 5), "tau_up_s": (2.0, 8.0)}
# with a source that reads its own direction when no candidate is near it (``follow_db``, None:
# off; 2026-12-24, fourth session)
GRID = {**GRID_BEFORE_FOLLOW, "follow_db": (None, 1.0, 2.0, 3.0)}
# the check that the choice is not at the grid's edge: around it, further out (``--grid wide``)
# (around the 2026-12-24 choice with the frequency smoothing: the miss ratio 0.1 at the default
# grid's low edge, the time constant 8 s at its high one)
WIDE = {"e0_db": (-1.0, 0.0, 1.0), "slope": (1.0, 1.5, 2.0, 3.0, 4.0), "miss": (0.03, 0.1, 0.3),
        "candidates": (3, 4, 5, 6), "tau_up_s": (2.0, 4.0, 8.0, 16.0), "follow_db": (2.0, 3.0, 4.0, 6.0)}


def spectra(seeds: list[int], forms: dict) -> tuple[dict, dict]:  # type: ignore[type-arg]
    """Per localizer form (``Localizer`` keyword arguments over ``ioi ssl``'s localizer, K =
    ``SUBSPACE`` unless given) and room: (scene, talking and audible speakers per block, block
    times, pseudo-spectra), each room rendered once. Returns the localizers and that data."""
    arr = PRESETS["kinect7"]
    locs = {name: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, **{"sources": SUBSPACE, **kw})
            for name, kw in forms.items()}
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    data: dict = {name: {} for name in forms}  # type: ignore[type-arg]
    for seed in list(dict.fromkeys(seeds)):
        scene = draw_room(seed)
        x, dry, _ = render_room(scene, arr.xyz, fs=FS)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active, audible = active_blocks(dry, starts, size), active_blocks(dry, starts, size, above=0.05)
        times = [(s + size / 2) / FS for s in starts]
        for name, loc in locs.items():
            data[name][seed] = (scene, active, audible, times,
                                [loc.spectrum(x[:, s:s + size]) for s in starts])
        print(f"room {seed} done", file=sys.stderr, flush=True)
    return locs, data


def rooms(seeds: list[int], subspaces: tuple[int, ...] = (2,)):  # type: ignore[no-untyped-def]
    """The localizer, and per K of ``subspaces`` and room: (scene, talking and audible
    speakers per block, block times, pseudo-spectra)."""
    locs, data = spectra(seeds, {k: {"sources": k} for k in subspaces})
    return locs[subspaces[0]], {k: [data[k][s] for s in seeds] for k in subspaces}


def evaluate(params: DetectorParams, loc: Localizer, data) -> dict[str, float]:  # type: ignore[no-untyped-def]
    rows = []
    for scene, active, audible, times, spectra in data:
        det = SourceDetector(params)
        found = [[s["azimuth_deg"] for s in det.observe(t, sp, loc)] for t, sp in zip(times, spectra)]
        rows.append(score_room(scene, active, audible, found))
    out = {}
    for key in ("recall", "recall_interfered", "precision", "silent_false"):
        vals = [r[key] for r in rows if not math.isnan(r[key])]
        out[key] = statistics.fmean(vals) if vals else math.nan
    return out


def ranked(loc: Localizer, data, grid: dict | None = None  # type: ignore[no-untyped-def,type-arg]
           ) -> list[tuple[DetectorParams, dict[str, float]]]:
    """The grid's parameter sets that put a source near a silent person in at most 5 % of
    blocks, best first (the largest recall; ties by precision): the rule of the defaults."""
    grid = GRID if grid is None else grid
    keys = list(grid)
    sets = (replace(DetectorParams(), **dict(zip(keys, c))) for c in itertools.product(*grid.values()))
    scored = [(p, evaluate(p, loc, data)) for p in sets]
    return sorted((r for r in scored if r[1]["silent_false"] <= 0.05),
                  key=lambda r: (-r[1]["recall"], -r[1]["precision"]))


def choose_form(forms: dict[str, dict], train: list[int], check: list[int], *,  # type: ignore[type-arg]
                grid: dict | None = None,  # type: ignore[type-arg]
                silent_check: bool = False) -> dict[str, dict | None]:  # type: ignore[type-arg]
    """For each localizer form (``Localizer`` keyword arguments over ``ioi ssl``'s localizer):
    the detector's constants chosen on the ``train`` rooms by ``ranked``, their figures there
    and on the ``check`` rooms, and ``recall_all``, the mean recall over both sets (so that a
    form is not judged on the rooms its constants were fitted to alone), on ``grid`` (default
    ``GRID``). ``silent_check``: a
    form whose silent-person rate on the ``check`` rooms is over 5 % is marked not eligible.
    None for a form none of whose sets meets the bound on the ``train`` rooms."""
    locs, data = spectra(train + check, forms)
    summary: dict[str, dict | None] = {}  # type: ignore[type-arg]
    for name, loc in locs.items():
        ok = ranked(loc, [data[name][s] for s in train], grid)
        if not ok:
            summary[name] = None
            continue
        params, on_train = ok[0]
        on_check = evaluate(params, loc, [data[name][s] for s in check])
        n_t, n_c = len(train), len(check)
        summary[name] = {"constants": {k: getattr(params, k) for k in (grid or GRID)},
                         "train": on_train, "check": on_check,
                         "recall_all": (n_t * on_train["recall"] + n_c * on_check["recall"]) / (n_t + n_c),
                         "eligible": not silent_check or on_check["silent_false"] <= 0.05}
    return summary


def forms_main(doc: str, forms: dict[str, dict], *, grid: dict | None = None,  # type: ignore[type-arg]
               silent_check: bool = False) -> int:
    """A form-choosing script's command line (``--train``, ``--check``, ``--json``): ``choose_form``,
    then the eligible form with the largest mean recall over both sets; 1 if there is none."""
    from ioi_fsm.perception.commands.common import seed_list
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--train", type=seed_list, default=list(range(101, 121)),
                    help="rooms the detector's constants are chosen on (default 101-120)")
    ap.add_argument("--check", type=seed_list, default=list(range(121, 141)),
                    help="further training rooms, scored with those constants (default 121-140)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    summary = choose_form(forms, args.train, args.check, grid=grid, silent_check=silent_check)
    eligible = [n for n, m in summary.items() if m is not None and m["eligible"]]
    chosen = max(eligible, key=lambda n: summary[n]["recall_all"]) if eligible else None  # type: ignore[index]
    if args.json:
        print(json.dumps({"train": [args.train[0], args.train[-1]], "check": [args.check[0], args.check[-1]],
                          "forms": summary, "choice": chosen}))
    else:
        print_forms(summary, args.train, args.check, chosen)
    return 0 if chosen is not None else 1


def print_forms(summary: dict[str, dict | None], train: list[int], check: list[int],  # type: ignore[type-arg]
                chosen: str | None) -> None:
    """``choose_form``'s table, one line per form, and the choice."""
    print(f"rooms {train[0]}-{train[-1]} (constants chosen there) and "
          f"{check[0]}-{check[-1]}: mean recall (silent-person rate)")
    for name, m in summary.items():
        if m is None:
            print(f"  {name:16} no constants meet the 5 % silent-person bound")
            continue
        c = ", ".join(f"{k}={_shown(v)}" for k, v in m["constants"].items())
        tr, ck = m["train"], m["check"]
        print(f"  {name:16} train {100 * tr['recall']:.1f} % ({100 * tr['silent_false']:.1f} %), "
              f"check {100 * ck['recall']:.1f} % ({100 * ck['silent_false']:.1f} %), "
              f"all {100 * m['recall_all']:.3f} %{'' if m['eligible'] else ' (not eligible)'}  [{c}]")
    print(f"choice: {chosen}")


def _shown(v: object) -> str:
    return "off" if v is None else f"{v:g}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="101-120", help="the training rooms, FIRST-LAST (default 101-120)")
    ap.add_argument("--grid", choices=("default", "wide"), default="default",
                    help="the grid the defaults were chosen on, or a wider one around the choice")
    ap.add_argument("--subspaces", default="2,3,4",
                    help="the localizer's signal subspace dimensions K to try, comma-separated (default "
                    "2,3,4: the grid the defaults were chosen on)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    try:
        lo, hi = (int(v) for v in args.seeds.split("-"))
    except ValueError:
        ap.error(f"--seeds: FIRST-LAST, two whole numbers, got {args.seeds!r}")
    if hi < lo:
        ap.error(f"--seeds: {args.seeds} holds no room (FIRST must not be above LAST)")
    try:
        subspaces = tuple(dict.fromkeys(int(v) for v in args.subspaces.split(",")))
    except ValueError:
        ap.error(f"--subspaces: whole numbers separated by commas, got {args.subspaces!r}")
    m = len(PRESETS["kinect7"].positions)
    if not all(1 <= k < m for k in subspaces):
        ap.error(f"--subspaces: each between 1 and {m - 1} (the array has {m} microphones), "
                 f"got {args.subspaces}")
    loc, data = rooms(list(range(lo, hi + 1)), subspaces)
    grid = WIDE if args.grid == "wide" else GRID
    keys = list(grid)
    tried = len(subspaces) * math.prod(len(v) for v in grid.values())
    ok = sorted(((k, p, m) for k in subspaces for p, m in ranked(loc, data[k], grid)),
                key=lambda r: (-r[2]["recall"], -r[2]["precision"]))
    best = ok[0] if ok else None
    if args.json:
        chosen = (None if best is None
                  else {"subspace": best[0]} | {k: getattr(best[1], k) for k in keys} | best[2])
        print(json.dumps({"seeds": args.seeds, "tried": tried, "best": chosen}))
    else:
        print(f"training rooms {args.seeds}: {tried} parameter sets, {len(ok)} with silent <= 5 %")
        for k, params, m in ok[:10]:
            print(f"  K={k} " + " ".join(f"{n}={_shown(getattr(params, n))}" for n in keys)
                  + f": recall {100 * m['recall']:.1f} %, radio/TV {100 * m['recall_interfered']:.1f} %, "
                  f"precision {100 * m['precision']:.1f} %, silent {100 * m['silent_false']:.1f} %")
        for k in subspaces:   # the best of each K, for the trade-off
            own = [r for r in ok if r[0] == k]
            if own:
                m = own[0][2]
                print(f"best with K={k}: recall {100 * m['recall']:.1f} %, "
                      f"precision {100 * m['precision']:.1f} %, silent {100 * m['silent_false']:.1f} %")
        if best is not None:
            print(f"choice: K={best[0]}, " + ", ".join(f"{n}={_shown(getattr(best[1], n))}" for n in keys))
    return 0 if best is not None else 1


if __name__ == "__main__":
    sys.exit(main())
