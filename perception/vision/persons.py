"""From images to the frame contract's persons: detection, tracking, the face's landmarks and
head pose, and the 3-D position, all in the robot frame (``CameraPerception.process``).

Per image (RGB, with its time ``t`` in seconds, and an aligned depth image when the camera has
one):

1. the detector's boxes (faces or bodies), tracked (``tracker.BoxTracker``): a confirmed
   track is a person, its id the track's;
2. the face: for a face box the box itself, for a body box the square on its top fifth
   (where a standing or seated person's head is); its landmarks (the face mesh) give the
   head pose relative to the line of sight to the robot (``head_pose``), kept when its
   confidence reaches ``min_pose_confidence``; without landmarks, the fallback (a frontal
   verdict only) when there is one; otherwise no face fields (no face seen);
3. the position of the head: from the depth image (the median of the valid depths in the
   face box, or in the torso for a body box with no face found: along the ray of its centre),
   else from the face model's size (the head pose's distance), else from the body box's
   height taken as ``body_height_m`` (a standing adult seen whole: documented assumption;
   a seated or cut-off person comes out too far), the head a sixteenth of the box below
   its top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import SettingError
from ..frame import Person
from .camera import CameraModel, CameraPose
from .detect import PersonDetector, check_image
from .head_pose import HeadPose, solve_head_pose
from .tracker import Box, BoxTracker, TrackedBox

__all__ = ["CameraPerception", "VisionSettings", "Seen"]


@dataclass(frozen=True)
class VisionSettings:
    min_pose_confidence: float = 0.2    # below: the head pose is not trusted (no angles)
    body_height_m: float = 1.7          # a whole standing adult, for distance from a body box
    hfov_deg: float = 60.0              # the field of view guessed when no intrinsics are given
    depth_scale: float = 0.001          # metres per unit of an integer depth image (mm)
    max_depth_m: float = 10.0

    def __post_init__(self) -> None:
        for name in ("min_pose_confidence", "body_height_m", "hfov_deg", "depth_scale", "max_depth_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise SettingError(f"must be a finite number >= 0, got {v!r}", field=name)


@dataclass(frozen=True)
class Seen:
    """What the camera made of one tracked person (for drawing): the track, its face box,
    the head pose (if any) and the person written to the trace."""
    track: TrackedBox
    face_box: Box | None
    pose: HeadPose | None
    person: Person


def _head_square(body: Box) -> Box:
    side = body.width * 0.45
    cx = (body.x1 + body.x2) / 2
    return Box(cx - side / 2, body.y1, cx + side / 2, body.y1 + max(side, body.height / 5), body.score,
               "face")


def _median_depth(depth: np.ndarray, box: Box, scale: float, max_m: float) -> float | None:
    h, w = depth.shape[:2]
    x1, y1 = int(max(0, box.x1)), int(max(0, box.y1))
    x2, y2 = int(min(w, math.ceil(box.x2))), int(min(h, math.ceil(box.y2)))
    if x2 <= x1 or y2 <= y1:
        return None
    d = depth[y1:y2, x1:x2].astype(float).ravel()
    if np.issubdtype(depth.dtype, np.integer):
        d = d * scale
    d = d[np.isfinite(d) & (d > 0) & (d <= max_m)]
    return float(np.median(d)) if d.size else None


class CameraPerception:
    """``process(t, image, depth=None)`` -> persons (robot frame) for one image; ``last_seen``
    holds the same with their boxes and head poses. Options are keyword-only: ``camera``
    (intrinsics; None: guessed from the first image, ``guessed`` is then True), ``pose`` (the
    camera on the robot), ``landmarker`` (``face_landmarks.MeshLandmarker``), ``fallback``
    (``face_landmarks.CascadeFrontal``), ``target`` (the point people look at when they look
    at the robot; default the camera), ``appearance`` (``appearance.ColourHistogram`` or
    ``MobileNetEmbedder``: vectors for the tracker)."""

    def __init__(self, detector: PersonDetector, *, camera: CameraModel | None = None,
                 pose: CameraPose | None = None, landmarker: Any = None, fallback: Any = None,
                 tracker: BoxTracker | None = None, target: tuple[float, float, float] | None = None,
                 settings: VisionSettings | None = None, appearance: Any = None) -> None:
        self.detector, self.camera, self.pose = detector, camera, pose or CameraPose()
        self.landmarker, self.fallback, self.target = landmarker, fallback, target
        self.tracker = tracker or BoxTracker()
        self.appearance = appearance
        self.settings = settings or VisionSettings()
        self.guessed = camera is None or camera.guessed
        self.last_seen: list[Seen] = []

    def _camera_for(self, image: np.ndarray) -> CameraModel:
        h, w = image.shape[:2]
        if self.camera is None:
            self.camera = CameraModel.from_fov(w, h, self.settings.hfov_deg)
        return self.camera.for_image(w, h)

    def process(self, t: float, image: np.ndarray, depth: np.ndarray | None = None) -> list[Person]:
        img = check_image(image)
        cam = self._camera_for(img)
        if depth is not None and np.asarray(depth).shape[:2] != img.shape[:2]:
            raise SettingError(f"the depth image is {np.asarray(depth).shape[:2]}, the colour image "
                               f"{img.shape[:2]}: depth must be aligned to the colour image", field="--depth")
        boxes = self.detector.detect(img)
        if self.appearance is not None and boxes:
            boxes = [replace(b, appearance=v) for b, v in zip(boxes, self.appearance.vectors(img, boxes))]
        tracks = self.tracker.update(t, boxes)
        seen = [self._one(tr, img, cam, depth) for tr in tracks]
        self.last_seen = seen
        return [s.person for s in seen]

    def _one(self, tr: TrackedBox, img: np.ndarray, cam: CameraModel, depth: np.ndarray | None) -> Seen:
        st = self.settings
        box = tr.box
        face = box if box.kind == "face" else _head_square(box)
        hp: HeadPose | None = None
        frontal: bool | None = None
        if self.landmarker is not None:
            pts = self.landmarker.landmarks(img, face)
            if pts is not None:
                hp = solve_head_pose(pts, cam, self.pose, target=self.target)
                if hp is not None and hp.confidence < st.min_pose_confidence:
                    hp = None
        if hp is None and self.fallback is not None and (box.kind == "face" or self.landmarker is None):
            frontal = bool(self.fallback.frontal(img, face))
        position = self._position(box, face, hp, cam, depth)
        person = Person(tr.id, position, frontal=frontal,
                        yaw_deg=hp.yaw_deg if hp is not None else None,
                        pitch_deg=max(-90.0, min(90.0, hp.pitch_deg)) if hp is not None else None)
        return Seen(tr, face if (hp is not None or frontal is not None or box.kind == "face") else None,
                    hp, person)

    def _position(self, box: Box, face: Box, hp: HeadPose | None, cam: CameraModel,
                  depth: np.ndarray | None) -> tuple[float, float, float]:
        st = self.settings
        u, v = (face.x1 + face.x2) / 2, (face.y1 + face.y2) / 2
        z = None
        if depth is not None:
            z = _median_depth(np.asarray(depth), face, st.depth_scale, st.max_depth_m)
            if z is None and box.kind == "body":   # no depth on the head: the torso's
                torso = Box(box.x1 + 0.3 * box.width, box.y1 + 0.2 * box.height, box.x2 - 0.3 * box.width,
                            box.y1 + 0.5 * box.height)
                z = _median_depth(np.asarray(depth), torso, st.depth_scale, st.max_depth_m)
        if z is None and hp is not None:
            x, y, zz = hp.position
            return (round(x, 4), round(y, 4), round(zz, 4))
        if z is None:
            if box.kind == "face":   # a face without a pose: its width taken as 0.15 m
                z = cam.fx * 0.15 / max(box.width, 1.0)
            else:
                z = cam.fy * st.body_height_m / max(box.height, 1.0)
                v = box.y1 + box.height / 16
        xy = cam.normalized(np.array([[u, v]]))[0]
        p = self.pose.to_robot(np.array([[xy[0] * z, xy[1] * z, z]]))[0]
        return (round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4))
