"""Whole bodies by OpenCV's HOG people detector (Dalal and Triggs 2005, OpenCV's default
SVM: upright people about 64 x 128 pixels and larger), overlapping windows merged by
non-maximum suppression."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SettingError
from .detect import boxes_of, check_image, nms
from .libs import cv2
from .tracker import Box

__all__ = ["HogDetector"]


class HogDetector:
    """``stride`` (pixels) and ``scale`` (the pyramid's step) trade speed for recall;
    ``min_score``: the SVM's margin to keep a window."""
    name = "hog"

    def __init__(self, *, stride: int = 8, scale: float = 1.05, min_score: float = 0.3) -> None:
        if stride < 1 or not 1.0 < scale < 2.0:
            raise SettingError(f"stride >= 1 and scale in (1, 2), got {stride}, {scale}", field="hog")
        self._cv = cv2()
        if not hasattr(self._cv, "HOGDescriptor_getDefaultPeopleDetector"):
            raise SettingError("this OpenCV has no HOG people detector (5.x dropped it): "
                               "pip install 'opencv-python-headless<5'", field="hog")
        self._hog: Any = self._cv.HOGDescriptor()
        self._hog.setSVMDetector(self._cv.HOGDescriptor_getDefaultPeopleDetector())
        self.stride, self.scale, self.min_score = stride, scale, min_score
        self.too_small = 0     # images under 64 x 128 pixels, where no person can be found

    def detect(self, image: np.ndarray) -> list[Box]:
        img = check_image(image)
        if img.shape[0] < 128 or img.shape[1] < 64:   # smaller than the detector's window: nobody fits
            self.too_small += 1                      # (OpenCV would crash on it)
            return []
        gray = self._cv.cvtColor(img, self._cv.COLOR_RGB2GRAY)
        rects, weights = self._hog.detectMultiScale(gray, winStride=(self.stride, self.stride),
                                                    padding=(8, 8), scale=self.scale)
        if len(rects) == 0:
            return []
        r = np.asarray(rects, dtype=float).reshape(-1, 4)
        s = np.asarray(weights, dtype=float).ravel()
        boxes = np.column_stack([r[:, 0], r[:, 1], r[:, 0] + r[:, 2], r[:, 1] + r[:, 3]])
        keep = [i for i in nms(boxes, s, 0.4) if s[i] >= self.min_score]
        return boxes_of(boxes, s, keep, "body")
