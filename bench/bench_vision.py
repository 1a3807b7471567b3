"""Speed of the camera pipeline on one core at 640 x 480 (issue 14's targets).

Frames: two real faces (scikit-image's astronaut, and the same photograph mirrored) side by
side on a 640 x 480 canvas, drifting a pixel per frame. Prints the median milliseconds over
``--frames`` frames of: face detection (both MediaPipe models), face mesh + solvePnP per face,
the HOG people detector, the tracker's update with 5 people, and the whole pipeline
(``CameraPerception.process``: detection, tracking, mesh and head pose for each person),
with its frames per second; and the appearance vectors per person (the histogram, and
MobileNetV2 when torch and its weights are installed).

    python bench/bench_vision.py [--frames 100] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np


def _frames(n: int) -> list[np.ndarray]:
    import cv2
    from skimage import data
    face = cv2.resize(data.astronaut()[20:260, 110:350], (200, 200))
    out = []
    for k in range(n):
        canvas = np.full((480, 640, 3), 90, np.uint8)
        dx = k % 40
        canvas[120:320, 40 + dx:240 + dx] = face
        canvas[140:340, 380 - dx:580 - dx] = face[:, ::-1]
        out.append(canvas)
    return out


def _median_ms(fn, items) -> float:  # type: ignore[no-untyped-def]
    times = []
    for x in items:
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2
    cv2.setNumThreads(1)
    from ioi_fsm.perception.vision.camera import CameraModel, CameraPose
    from ioi_fsm.perception.vision.detect import make_detector
    from ioi_fsm.perception.vision.face_landmarks import MeshLandmarker
    from ioi_fsm.perception.vision.head_pose import solve_head_pose
    from ioi_fsm.perception.vision.persons import CameraPerception
    from ioi_fsm.perception.vision.tracker import Box, BoxTracker

    frames = _frames(args.frames)
    fd, mesh, hog = make_detector("face"), MeshLandmarker(), make_detector("hog")
    cam, pose = CameraModel.from_fov(640, 480, 60), CameraPose()
    for f in frames[:5]:   # warm-up
        fd.detect(f)
    faces = [fd.detect(f) for f in frames]
    assert all(len(b) == 2 for b in faces), [len(b) for b in faces][:10]
    res = {"face_detection_ms": _median_ms(fd.detect, frames)}
    pairs = [(f, b) for f, bs in zip(frames, faces) for b in bs]
    res["mesh_pnp_per_face_ms"] = _median_ms(lambda fb: solve_head_pose(mesh.landmarks(*fb), cam, pose),
                                             pairs)
    res["detection_mesh_pnp_per_face_ms"] = res["face_detection_ms"] / 2 + res["mesh_pnp_per_face_ms"]
    res["hog_ms"] = _median_ms(hog.detect, frames[: max(10, args.frames // 5)])
    from ioi_fsm.perception.vision.appearance import ColourHistogram
    hist = ColourHistogram()
    res["appearance_histogram_per_person_ms"] = _median_ms(lambda fb: hist.vectors(fb[0], [fb[1]]), pairs)
    try:
        from ioi_fsm.perception.vision.appearance import MobileNetEmbedder
        net = MobileNetEmbedder()
        net.vectors(frames[0], faces[0])   # warm-up
        res["appearance_mobilenet_per_person_ms"] = _median_ms(
            lambda fb: net.vectors(fb[0], [fb[1]]), pairs[: max(10, len(pairs) // 5)])
    except Exception as exc:  # noqa: BLE001 - torch or the weights missing: say so, measure the rest
        print(f"(mobilenet appearance not measured: {exc})")
    tr = BoxTracker()
    seq = [[Box(20 + 110 * i + k, 100, 100 + 110 * i + k, 300, appearance=np.eye(5)[i]) for i in range(5)]
           for k in range(args.frames)]
    ts = iter(range(args.frames))
    res["tracker_5_people_ms"] = _median_ms(lambda d: tr.update(next(ts) / 30, d), seq)
    seeing = CameraPerception(fd, camera=cam, pose=pose, landmarker=mesh)
    ks = iter(range(args.frames))
    res["pipeline_two_people_ms"] = _median_ms(lambda f: seeing.process(next(ks) / 30, f), frames)
    res["pipeline_fps"] = 1000 / res["pipeline_two_people_ms"]
    res = {k: round(v, 2) for k, v in res.items()}
    res["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, " \
                     f"OpenCV {cv2.__version__}, frames {args.frames}"
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    for k, v in res.items():
        print(f"{k:32s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
