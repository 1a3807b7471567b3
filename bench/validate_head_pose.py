"""Head-pose accuracy on rendered heads at known poses (issue 14's target: median error <= 3
deg in yaw and in pitch for heads within +-45 deg).

The heads (``perception/vision/head_render.py``) are scikit-image's astronaut photograph
(a real face) on a 3-D surface: ``model``, the face model's own shape (the seven pose
landmarks exactly ``FACE_MODEL``'s points), and ``photo``, the photograph's own shape
(MediaPipe's guess of its depth), a head the model does not fit exactly, as a real person's
does not. Per seed, ``--heads`` heads, each drawn at random:

* yaw and pitch off the line of sight to the camera: uniform in -60..60 deg (roll 0);
* distance 0.8-2.0 m; bearing -22..22 deg; elevation -15..15 deg from the camera (at 1.2 m,
  level): a seated or standing person within the view of a 640 x 480 camera, 60 deg wide.

Each is drawn, and the pipeline of ``ioi perceive`` reads it: MediaPipe's face detection,
the face mesh on its box, ``solve_head_pose``. A head is *found* when a face box holds its
nose tip's projection and the mesh and solvePnP give a pose. Per seed and band (the heads
whose |yaw| and |pitch| are both within 30, 45, 60 deg), the share found and the median
absolute errors; printed as mean +- sd over the seeds, with the 90th percentile over all
heads of the band; for the model's shape within +-45 deg also the slope of the estimates
on the truth (below 1: they shrink toward 0), the mean signed errors of heads turned either
way, how many seeds' medians exceed 3 deg, and the median with the heads not found counted
as failures. Seeds 1-20 are held out: the mesh was chosen on the training grid (``--grid
train``: yaw and pitch at +-7.5, 22.5, 37.5 and 52.5 deg, 1.0 and 1.5 m, positions drawn
from each seed; docs/vision.md); ``--plain-mesh`` runs the face mesh without its refined
eyes and lips, the alternative.

    python bench/validate_head_pose.py [--seeds 1-20] [--heads 48] [--grid random|train]
                                       [--plain-mesh] [--json]

Exit status: 0 when the target is met for the model's shape, 1 when not, 2 on bad options.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys

import numpy as np

BANDS = (30, 45, 60)


TRAIN_GRID = (-52.5, -37.5, -22.5, -7.5, 7.5, 22.5, 37.5, 52.5)


def _seeds(text: str) -> list[int]:
    try:
        a, dash, b = text.partition("-")
        lo, hi = int(a), int(b if dash else a)
    except ValueError:
        raise SystemExit(f"--seeds: expected N or N-M, got {text!r}") from None
    if lo < 0 or hi < lo or hi - lo >= 10000:
        raise SystemExit(f"--seeds: expected N-M with 0 <= N <= M and at most 10000 seeds, got {text!r}")
    return list(range(lo, hi + 1))


def _draw(rng: np.random.Generator) -> tuple[float, float, tuple[float, float, float]]:
    yaw, pitch = rng.uniform(-60, 60, 2)
    d = rng.uniform(0.8, 2.0)
    bearing, elev = math.radians(rng.uniform(-22, 22)), math.radians(rng.uniform(-15, 15))
    head = (d * math.cos(elev) * math.cos(bearing), d * math.cos(elev) * math.sin(bearing),
            1.2 + d * math.sin(elev))
    return float(yaw), float(pitch), head


def _grid(rng: np.random.Generator) -> list[tuple[float, float, tuple[float, float, float]]]:
    """The training grid: every (yaw, pitch) of TRAIN_GRID at 1.0 and 1.5 m, each head placed
    up to 0.3 d to either side and 0.4 m below to 0.2 m above the camera."""
    out = []
    for d in (1.0, 1.5):
        for yaw in TRAIN_GRID:
            for pitch in TRAIN_GRID:
                side, up = float(rng.uniform(-0.3, 0.3)) * d, float(rng.uniform(-0.4, 0.2))
                out.append((yaw, pitch, (d, side, 1.2 + up)))
    return out


def measure(seeds: list[int], heads: int, *, grid: str = "random",  # type: ignore[no-untyped-def]
            plain_mesh: bool = False, show=lambda s: None) -> dict:
    from skimage import data

    from ioi_fsm.perception.vision.camera import CameraModel, CameraPose
    from ioi_fsm.perception.vision.detect import make_detector
    from ioi_fsm.perception.vision.face_landmarks import MeshLandmarker
    from ioi_fsm.perception.vision.head_pose import solve_head_pose
    from ioi_fsm.perception.vision.head_render import TexturedHead

    fd, mesh = make_detector("face"), MeshLandmarker(refine=not plain_mesh)
    cam, pose = CameraModel.from_fov(640, 480, 60), CameraPose((0.0, 0.0, 1.2))
    shapes = {s: TexturedHead.from_photo(data.astronaut(), shape=s, landmarker=mesh)
              for s in ("model", "photo")}
    rows: dict[str, list[list[tuple[float, float, float, float]]]] = {s: [] for s in shapes}
    per = heads if grid == "random" else 2 * len(TRAIN_GRID) ** 2
    done, total = 0, len(seeds) * per * len(shapes)
    for seed in seeds:
        rng = np.random.default_rng(seed)
        draws = [_draw(rng) for _ in range(heads)] if grid == "random" else _grid(rng)
        for name, head in shapes.items():
            per_seed = []
            for yaw, pitch, pos in draws:
                r = head.render(cam, pose, head=pos, yaw_deg=yaw, pitch_deg=pitch)
                nose = r.landmarks[0]
                box = next((b for b in fd.detect(r.image)
                            if b.x1 <= nose[0] <= b.x2 and b.y1 <= nose[1] <= b.y2), None)
                pts = mesh.landmarks(r.image, box) if box is not None else None
                hp = solve_head_pose(pts, cam, pose) if pts is not None else None
                per_seed.append((yaw, pitch, math.nan if hp is None else hp.yaw_deg - yaw,
                                 math.nan if hp is None else hp.pitch_deg - pitch))
                done += 1
                show(f"rendered heads: {done}/{total} (seed {seed}, {name} shape)")
            rows[name].append(per_seed)
    show("")
    out: dict = {"seeds": [seeds[0], seeds[-1]], "heads_per_seed": per, "grid": grid,
                 "mesh": "plain" if plain_mesh else "refined",
                 "shapes": {name: {str(lim): _band(rows_, lim) for lim in BANDS}
                            for name, rows_ in rows.items()}}
    out["structure"] = _structure(rows["model"], 45)
    m = out["shapes"]["model"]["45"]
    out["target_met"] = bool(m["median_abs_yaw_error_deg"][0] <= 3
                             and m["median_abs_pitch_error_deg"][0] <= 3)
    return out


def _band(per_seed: list[list[tuple[float, float, float, float]]], lim: float) -> dict:
    """The heads within +-``lim`` deg in yaw and pitch: share found and median absolute errors
    per seed (mean, sd over the seeds), p90 and mean signed errors over all of them."""
    def ms(v: list[float]) -> list[float]:
        return [statistics.fmean(v) if v else math.nan, statistics.stdev(v) if len(v) > 1 else math.nan]

    def p90(v: np.ndarray) -> float:
        return float(np.percentile(np.abs(v), 90)) if len(v) else math.nan
    found, med_y, med_p, ok_all, n = [], [], [], [], 0
    for rows in per_seed:
        inb = [r for r in rows if abs(r[0]) <= lim and abs(r[1]) <= lim]
        ok = [r for r in inb if not math.isnan(r[2])]
        n += len(inb)
        ok_all += ok
        if inb:
            found.append(len(ok) / len(inb))
        if ok:
            med_y.append(statistics.median(abs(r[2]) for r in ok))
            med_p.append(statistics.median(abs(r[3]) for r in ok))
    ey, ep = np.array([r[2] for r in ok_all]), np.array([r[3] for r in ok_all])
    return {"heads": n, "found": ms(found), "median_abs_yaw_error_deg": ms(med_y),
            "median_abs_pitch_error_deg": ms(med_p),
            "p90_abs_yaw_error_deg": p90(ey), "p90_abs_pitch_error_deg": p90(ep),
            "mean_yaw_error_deg": float(ey.mean()) if len(ey) else math.nan,
            "mean_pitch_error_deg": float(ep.mean()) if len(ep) else math.nan}


def _structure(per_seed: list[list[tuple[float, float, float, float]]], lim: float) -> dict:
    """What a mean hides, for the heads within +-``lim``: the slope of the estimates on the
    truth, the mean signed error of heads turned each way, the seeds whose median exceeds 3
    deg, and the median (mean over seeds) with the heads not found counted as failures."""
    inb = [[r for r in rows if abs(r[0]) <= lim and abs(r[1]) <= lim] for rows in per_seed]
    ok = [r for rows in inb for r in rows if not math.isnan(r[2])]
    out: dict = {}
    for k, name in ((0, "yaw"), (1, "pitch")):
        truth = np.array([r[k] for r in ok])
        err = np.array([r[k + 2] for r in ok])
        out[f"{name}_slope"] = float(np.polyfit(truth, truth + err, 1)[0]) if len(ok) > 2 else math.nan
        for side, sel in (("positive", truth > 0), ("negative", truth < 0)):
            out[f"{name}_mean_error_{side}_deg"] = float(err[sel].mean()) if sel.any() else math.nan
        meds = [statistics.median(abs(r[k + 2]) for r in rows if not math.isnan(r[2]))
                for rows in inb if any(not math.isnan(r[2]) for r in rows)]
        out[f"{name}_seeds_median_above_3"] = sum(m > 3 for m in meds)
        failed = [statistics.median(math.inf if math.isnan(r[k + 2]) else abs(r[k + 2]) for r in rows)
                  for rows in inb if rows]
        out[f"{name}_median_counting_misses_deg"] = statistics.fmean(failed) if failed else math.nan
    out["seeds"] = len([rows for rows in inb if rows])
    return out


def _no_nan(x: object) -> object:
    """JSON's null for NaN and infinities (strict parsers refuse NaN)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_no_nan(v) for v in x]
    return x


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-20", help="seeds N-M (default 1-20: held out)")
    ap.add_argument("--heads", type=int, default=48, help="heads per seed and shape (default 48)")
    ap.add_argument("--grid", choices=("random", "train"), default="random",
                    help="random heads (default) or the training grid of poses")
    ap.add_argument("--plain-mesh", action="store_true",
                    help="the face mesh without its refined eyes and lips")
    ap.add_argument("--json", action="store_true", help="one JSON object on standard output")
    try:
        args = ap.parse_args()
    except SystemExit as e:
        return 2 if e.code else 0
    try:
        seeds = _seeds(args.seeds)
    except SystemExit as e:
        print(f"validate_head_pose: {e}", file=sys.stderr)
        return 2
    if not 1 <= args.heads <= 10000:
        print("validate_head_pose: --heads: expected 1-10000", file=sys.stderr)
        return 2
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    bar = sys.stderr.isatty()

    def show(text: str) -> None:
        if bar:
            sys.stderr.write("\r" + text[:79].ljust(79) + ("\r" if not text else ""))
            sys.stderr.flush()
    try:
        out = measure(seeds, args.heads, grid=args.grid, plain_mesh=args.plain_mesh, show=show)
    except KeyboardInterrupt:
        print("\nvalidate_head_pose: interrupted; nothing printed", file=sys.stderr)
        return 130
    except ImportError as exc:    # a missing extra, or Ctrl-C inside a library's import
        print(f"\nvalidate_head_pose: {exc} (pip install 'ioi-fsm[vision]' scikit-image)",
              file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(_no_nan(out)))
    else:
        print(f"head pose on rendered heads ({out['grid']} poses, {out['mesh']} mesh): seeds "
              f"{seeds[0]}-{seeds[-1]}, {out['heads_per_seed']} heads per seed; mean +- sd over the seeds "
              "(p90 over all heads)")
        print(f"  {'shape':7}{'band':>7}{'heads':>7}{'found':>14}{'|yaw error|':>24}{'|pitch error|':>24}")
        for name, bands in out["shapes"].items():
            for lim, b in bands.items():
                f, y, p = b["found"], b["median_abs_yaw_error_deg"], b["median_abs_pitch_error_deg"]
                print(f"  {name:7}{'+-' + lim:>7}{b['heads']:>7}{100 * f[0]:>8.1f}+-{100 * f[1]:<4.1f}%"
                      f"{y[0]:>9.2f} +- {y[1]:<4.2f} ({b['p90_abs_yaw_error_deg']:4.1f})"
                      f"{p[0]:>9.2f} +- {p[1]:<4.2f} ({b['p90_abs_pitch_error_deg']:4.1f})")
        m = out["shapes"]["model"]["45"]
        st = out["structure"]
        print(f"  within +-45, the model's shape: mean signed error yaw {m['mean_yaw_error_deg']:+.2f}, "
              f"pitch {m['mean_pitch_error_deg']:+.2f} deg")
        for k in ("yaw", "pitch"):
            print(f"    {k}: slope of the estimates on the truth {st[k + '_slope']:.2f}; mean signed "
                  f"error {st[k + '_mean_error_positive_deg']:+.2f} (turned +) / "
                  f"{st[k + '_mean_error_negative_deg']:+.2f} (turned -) deg; "
                  f"{st[k + '_seeds_median_above_3']} of {st['seeds']} seeds' medians above 3 deg; median "
                  f"counting the heads not found as failures {st[k + '_median_counting_misses_deg']:.2f}")
        print("target (median <= 3 deg in yaw and pitch within +-45, the model's shape): "
              + ("met" if out["target_met"] else "MISSED"))
    return 0 if out["target_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
