"""The face's seven pose landmarks, from MediaPipe's bundled face mesh; and a fallback that
needs no landmarks and only says whether a face is frontal (OpenCV's Haar cascade).

The mesh runs on a crop around the face (the face box grown by ``grow`` and scaled so that
its side is at least ``min_side`` pixels, since the mesh model wants about 192 x 192), in
static-image mode (each crop on its own: the tracker, not the mesh, follows people), with
the refined eye and lip landmarks (``refine_landmarks``: the attention mesh, which places
the eye corners the pose uses better; chosen on rendered heads' training poses,
docs/vision.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .detect import check_image
from .head_pose import MESH_INDICES
from .libs import cv2, mediapipe_solutions, quiet_native_stderr
from .tracker import Box

__all__ = ["MeshLandmarker", "CascadeFrontal", "crop_box"]


def crop_box(box: Box, width: int, height: int, grow: float) -> tuple[int, int, int, int]:
    """The square around ``box`` grown by ``grow``, clipped to the image: (x1, y1, x2, y2)."""
    cx, cy = (box.x1 + box.x2) / 2, (box.y1 + box.y2) / 2
    side = max(box.width, box.height) * grow
    x1, y1 = int(max(0, cx - side / 2)), int(max(0, cy - side / 2))
    x2, y2 = int(min(width, cx + side / 2)), int(min(height, cy + side / 2))
    return x1, y1, x2, y2


class MeshLandmarker:
    """``landmarks(image, face_box)`` -> 7 x 2 pixels in ``head_pose.FACE_MODEL``'s order, or
    None when the mesh finds no face in the crop; ``mesh(image, face_box)`` -> all 468 points
    as N x 3 (pixels; the third, MediaPipe's relative depth, in pixels too, smaller nearer).
    ``refine=False`` runs the plain mesh (without the refined eyes and lips), for comparison."""

    def __init__(self, *, grow: float = 1.6, min_side: int = 192, min_confidence: float = 0.5,
                 refine: bool = True) -> None:
        sol = mediapipe_solutions()
        self._cv = cv2()
        with quiet_native_stderr():
            self._mesh: Any = sol.face_mesh.FaceMesh(static_image_mode=True, max_num_faces=1,
                                                     refine_landmarks=refine,
                                                     min_detection_confidence=min_confidence)
        self._first = True
        self.grow, self.min_side = grow, min_side

    def landmarks(self, image: np.ndarray, box: Box) -> np.ndarray | None:
        found = self._run(image, box)
        if found is None:
            return None
        lm, (x1, y1, sx, sy) = found
        return np.array([[lm[i].x * sx + x1, lm[i].y * sy + y1] for i in MESH_INDICES])

    def mesh(self, image: np.ndarray, box: Box) -> np.ndarray | None:
        found = self._run(image, box)
        if found is None:
            return None
        lm, (x1, y1, sx, sy) = found
        return np.array([[p.x * sx + x1, p.y * sy + y1, p.z * sx] for p in lm[:468]])

    def _run(self, image: np.ndarray, box: Box) -> tuple[Any, tuple[float, float, float, float]] | None:
        """The mesh's landmarks and the crop's offset and scale (x1, y1, sx, sy) back to the image."""
        img = check_image(image)
        x1, y1, x2, y2 = crop_box(box, img.shape[1], img.shape[0], self.grow)
        if x2 - x1 < 8 or y2 - y1 < 8:
            return None
        crop = img[y1:y2, x1:x2]
        k = max(1.0, self.min_side / min(crop.shape[:2]))
        if k > 1.0:
            crop = self._cv.resize(crop, (round(crop.shape[1] * k), round(crop.shape[0] * k)),
                                   interpolation=self._cv.INTER_LINEAR)
        if self._first:
            self._first = False
            with quiet_native_stderr():
                result = self._mesh.process(np.ascontiguousarray(crop))
        else:
            result = self._mesh.process(np.ascontiguousarray(crop))
        if not result.multi_face_landmarks:
            return None
        ch, cw = crop.shape[:2]
        return result.multi_face_landmarks[0].landmark, (x1, y1, cw / k, ch / k)

    def close(self) -> None:
        self._mesh.close()


class CascadeFrontal:
    """``frontal(image, face_box)`` -> whether OpenCV's frontal-face Haar cascade finds a face
    in the box's crop (True), or not (False): a verdict without head angles."""

    def __init__(self, *, grow: float = 1.4) -> None:
        cv = cv2()
        path = getattr(getattr(cv, "data", None), "haarcascades", "") + "haarcascade_frontalface_default.xml"
        self._cascade = cv.CascadeClassifier(path)
        if self._cascade.empty():
            from ..errors import SettingError
            raise SettingError(f"OpenCV's frontal-face cascade is missing ({path}): "
                               "opencv-python-headless 5.x "
                               "ships none; install opencv-python-headless<5", field="vision")
        self._cv, self.grow = cv, grow

    def frontal(self, image: np.ndarray, box: Box) -> bool:
        img = check_image(image)
        x1, y1, x2, y2 = crop_box(box, img.shape[1], img.shape[0], self.grow)
        crop = self._cv.cvtColor(img[y1:y2, x1:x2], self._cv.COLOR_RGB2GRAY)
        side = min(crop.shape[:2])
        if side < 24:
            return False
        found = self._cascade.detectMultiScale(crop, scaleFactor=1.1, minNeighbors=4,
                                               minSize=(max(24, side // 3), max(24, side // 3)))
        return len(found) > 0
