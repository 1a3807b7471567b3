"""Person detection: the ``PersonDetector`` protocol, non-maximum suppression, and the
registry of backends (``ioi perceive --detector NAME``).

A detector takes an RGB image (height x width x 3, uint8) and returns ``tracker.Box``es in
its pixels: ``kind`` says whether a box holds a face (``face``) or a body (``body``). The
backends (one per file) import their libraries when they are made, never at import time:

* ``face``: MediaPipe's bundled full-range face detector (``detect_face.py``), for people
  who face the camera;
* ``hog``: OpenCV's HOG people detector (``detect_hog.py``), for whole bodies;
* ``yolo``: a YOLO-family ONNX model that the user supplies (``--model FILE``,
  ``detect_yolo.py``), its person class.

Nothing is downloaded: a backend whose library or model is missing says what it needs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ..errors import SettingError
from .tracker import Box

__all__ = ["PersonDetector", "DETECTORS", "make_detector", "nms", "check_image", "boxes_of"]


class PersonDetector(Protocol):
    """Boxes of the people in one RGB image."""
    name: str

    def detect(self, image: np.ndarray) -> list[Box]: ...


def check_image(image: Any) -> np.ndarray:
    """An H x W x 3 uint8 array, or a SettingError saying what it is instead."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or a.shape[0] < 8 or a.shape[1] < 8:
        raise SettingError(f"an image is H x W x 3 uint8 (RGB), at least 8 x 8; got {a.shape} {a.dtype}",
                           field="image")
    return a


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float = 0.45) -> list[int]:
    """Greedy non-maximum suppression: indices kept, best score first; a box is dropped when
    its IoU with a kept one exceeds ``iou``. ``boxes`` N x 4 (x1, y1, x2, y2)."""
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    order = list(np.argsort(-np.asarray(scores, dtype=float), kind="stable"))
    area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    keep: list[int] = []
    while order:
        i = order.pop(0)
        keep.append(int(i))
        if not order:
            break
        rest = np.asarray(order)
        lt = np.maximum(b[i, :2], b[rest, :2])
        rb = np.minimum(b[i, 2:], b[rest, 2:])
        inter = np.prod(np.clip(rb - lt, 0, None), axis=1)
        overlap = inter / np.maximum(area[i] + area[rest] - inter, 1e-9)
        order = [int(j) for j, o in zip(rest, overlap) if o <= iou]
    return keep


def boxes_of(xyxy: np.ndarray, scores: np.ndarray, keep: list[int], kind: str) -> list[Box]:
    """``Box``es of the rows ``keep`` of an N x 4 array (x1, y1, x2, y2), non-empty ones only."""
    out = []
    for i in keep:
        x1, y1, x2, y2 = (float(v) for v in xyxy[i])
        if x2 > x1 and y2 > y1:
            out.append(Box(x1, y1, x2, y2, float(scores[i]), kind))
    return out


def _face(**kw: Any) -> PersonDetector:
    from .detect_face import FaceDetector
    return FaceDetector(**kw)


def _hog(**kw: Any) -> PersonDetector:
    from .detect_hog import HogDetector
    return HogDetector(**kw)


def _yolo(**kw: Any) -> PersonDetector:
    from .detect_yolo import YoloDetector
    return YoloDetector(**kw)


DETECTORS: dict[str, Callable[..., PersonDetector]] = {"face": _face, "hog": _hog, "yolo": _yolo}


def make_detector(name: str, **options: Any) -> PersonDetector:
    """The backend ``name`` (one of DETECTORS) with its options (``model=`` for yolo)."""
    if name not in DETECTORS:
        raise SettingError(f"unknown detector {name!r}; known: {', '.join(DETECTORS)}", field="--detector")
    return DETECTORS[name](**options)
