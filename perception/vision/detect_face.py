"""Faces by MediaPipe's bundled face detectors (BlazeFace: short range, within about 2 m,
and full range, up to about 5 m).

One box per face (``kind="face"``) with its six keypoints (the eyes, the nose tip, the mouth
centre, the ear tragions; the person's own left and right), in the image's pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SettingError
from .detect import check_image, nms
from .libs import mediapipe_solutions, quiet_native_stderr
from .tracker import Box

__all__ = ["FaceDetector"]

_KEYPOINTS = ("right_eye", "left_eye", "nose_tip", "mouth_center", "right_ear", "left_ear")


class FaceDetector:
    """``min_confidence``: the detector's score to keep a face (0.5, MediaPipe's default);
    ``models``: ``both`` (default: the short-range model, made for faces within about 2 m, and
    the full-range one, up to about 5 m; their faces merged by NMS), ``full`` or ``short``.

    Disclosed: ``both`` was chosen after seeing each model alone on scikit-image's LFW crops
    (docs/vision.md); a robot meets people both near and far, which is the reason kept."""
    name = "face"

    def __init__(self, *, min_confidence: float = 0.5, models: str = "both") -> None:
        if not 0.0 < min_confidence <= 1.0:
            raise SettingError(f"a confidence in (0, 1], got {min_confidence}", field="min_confidence")
        chosen = {"both": (0, 1), "short": (0,), "full": (1,)}.get(models)
        if chosen is None:
            raise SettingError(f"models must be both, short or full, got {models!r}", field="models")
        sol = mediapipe_solutions()
        with quiet_native_stderr():
            self._fds: list[Any] = [sol.face_detection.FaceDetection(model_selection=m,
                                                                     min_detection_confidence=min_confidence)
                                    for m in chosen]
        self._first = True

    def detect(self, image: np.ndarray) -> list[Box]:
        img = np.ascontiguousarray(check_image(image))
        h, w = img.shape[:2]
        found: list[Box] = []
        if self._first:      # the graphs' start-up notes on the native stderr, once
            self._first = False
            with quiet_native_stderr():
                results = [fd.process(img) for fd in self._fds]
        else:
            results = [fd.process(img) for fd in self._fds]
        for result in results:
            for d in result.detections or []:
                rb = d.location_data.relative_bounding_box
                x1, y1 = rb.xmin * w, rb.ymin * h
                kp = {name: (p.x * w, p.y * h)
                      for name, p in zip(_KEYPOINTS, d.location_data.relative_keypoints)}
                found.append(Box(float(x1), float(y1), float(x1 + rb.width * w), float(y1 + rb.height * h),
                                 float(d.score[0]), "face", keypoints=kp))
        if len(self._fds) == 1 or len(found) < 2:
            return found
        xyxy = np.array([[b.x1, b.y1, b.x2, b.y2] for b in found])
        return [found[i] for i in nms(xyxy, np.array([b.score for b in found]), 0.5)]

    def close(self) -> None:
        for fd in self._fds:
            fd.close()
