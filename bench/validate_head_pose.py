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
heads of the band. Seeds 1-20 are held out: the settings were chosen on a separate grid of
training poses (docs/vision.md).

    python bench/validate_head_pose.py [--seeds 1-20] [--heads 48] [--json]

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


def _seeds(text: str) -> list[int]:
    try:
        a, _, b = text.partition("-")
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise SystemExit(f"--seeds: expected N or N-M, got {text!r}") from None
    if lo < 0 or hi < lo:
        raise SystemExit(f"--seeds: expected N-M with 0 <= N <= M, got {text!r}")
    return list(range(lo, hi + 1))


def _draw(rng: np.random.Generator) -> tuple[float, float, tuple[float, float, float]]:
    yaw, pitch = rng.uniform(-60, 60, 2)
    d = rng.uniform(0.8, 2.0)
    bearing, elev = math.radians(rng.uniform(-22, 22)), math.radians(rng.uniform(-15, 15))
    head = (d * math.cos(elev) * math.cos(bearing), d * math.cos(elev) * math.sin(bearing),
            1.2 + d * math.sin(elev))
    return float(yaw), float(pitch), head


def measure(seeds: list[int], heads: int, *, show=lambda s: None) -> dict:  # type: ignore[no-untyped-def]
    from skimage import data

    from ioi_fsm.perception.vision.camera import CameraModel, CameraPose
    from ioi_fsm.perception.vision.detect import make_detector
    from ioi_fsm.perception.vision.face_landmarks import MeshLandmarker
    from ioi_fsm.perception.vision.head_pose import solve_head_pose
    from ioi_fsm.perception.vision.head_render import TexturedHead

    fd, mesh = make_detector("face"), MeshLandmarker()
    cam, pose = CameraModel.from_fov(640, 480, 60), CameraPose((0.0, 0.0, 1.2))
    shapes = {s: TexturedHead.from_photo(data.astronaut(), shape=s, landmarker=mesh)
              for s in ("model", "photo")}
    rows: dict[str, list[list[tuple[float, float, float, float]]]] = {s: [] for s in shapes}
    done, total = 0, len(seeds) * heads * len(shapes)
    for seed in seeds:
        rng = np.random.default_rng(seed)
        draws = [_draw(rng) for _ in range(heads)]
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
    out: dict = {"seeds": [seeds[0], seeds[-1]], "heads_per_seed": heads,
                 "shapes": {name: {str(lim): _band(per, lim) for lim in BANDS} for name, per in rows.items()}}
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-20", help="seeds N-M (default 1-20: held out)")
    ap.add_argument("--heads", type=int, default=48, help="heads per seed and shape (default 48)")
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
        out = measure(seeds, args.heads, show=show)
    except KeyboardInterrupt:
        print("\nvalidate_head_pose: interrupted; nothing printed", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(out))
    else:
        print(f"head pose on rendered heads: seeds {seeds[0]}-{seeds[-1]}, {args.heads} heads per seed; "
              "mean +- sd over the seeds (p90 over all heads)")
        print(f"  {'shape':7}{'band':>7}{'heads':>7}{'found':>14}{'|yaw error|':>24}{'|pitch error|':>24}")
        for name, bands in out["shapes"].items():
            for lim, b in bands.items():
                f, y, p = b["found"], b["median_abs_yaw_error_deg"], b["median_abs_pitch_error_deg"]
                print(f"  {name:7}{'+-' + lim:>7}{b['heads']:>7}{100 * f[0]:>8.1f}+-{100 * f[1]:<4.1f}%"
                      f"{y[0]:>9.2f} +- {y[1]:<4.2f} ({b['p90_abs_yaw_error_deg']:4.1f})"
                      f"{p[0]:>9.2f} +- {p[1]:<4.2f} ({b['p90_abs_pitch_error_deg']:4.1f})")
        m = out["shapes"]["model"]["45"]
        print(f"  mean signed error within +-45 (model's shape): yaw {m['mean_yaw_error_deg']:+.2f}, "
              f"pitch {m['mean_pitch_error_deg']:+.2f} deg")
        print("target (median <= 3 deg in yaw and pitch within +-45, the model's shape): "
              + ("met" if out["target_met"] else "MISSED"))
    return 0 if out["target_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
