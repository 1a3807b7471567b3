"""People by a YOLO-family ONNX model that the user supplies (``--model FILE``), run by
onnxruntime on the CPU. No weights ship with the project and none are downloaded.

Pre-processing is YOLO's letterbox: the image scaled by ``g = min(S_w / w, S_h / h)`` into
the model's input size (from the model, else ``input_size``), centred on grey (114), RGB,
0..1, NCHW float32. Outputs understood (batch 1):

* YOLOv5 / v7: ``(1, N, 5 + C)``, rows ``[cx, cy, w, h, objectness, class scores...]``,
  score = objectness x class score;
* YOLOv8 and later: ``(1, 4 + C, N)``, columns ``[cx, cy, w, h, class scores...]``;
* an end-to-end export with NMS inside: ``(1, N, 6)`` or ``(N, 7)``-style rows
  ``[x1, y1, x2, y2, score, class]`` (``--yolo-layout xyxy``).

Boxes of ``person_class`` (COCO's 0) above ``min_score`` are mapped back through the
letterbox, ``(x - pad_x) / g``, clipped to the image, and merged by NMS.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SettingError
from .detect import boxes_of, check_image, nms
from .libs import cv2
from .tracker import Box

__all__ = ["YoloDetector", "letterbox", "decode"]


def letterbox(image: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, float, float, float]:
    """(the 1 x 3 x H x W float32 input, gain g, pad x, pad y) for a model of ``size`` (w, h)."""
    cv = cv2()
    h, w = image.shape[:2]
    sw, sh = size
    g = min(sw / w, sh / h)
    nw, nh = max(1, round(w * g)), max(1, round(h * g))
    canvas = np.full((sh, sw, 3), 114, dtype=np.uint8)
    px, py = (sw - nw) // 2, (sh - nh) // 2
    canvas[py:py + nh, px:px + nw] = cv.resize(image, (nw, nh), interpolation=cv.INTER_LINEAR)
    blob = canvas.astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    return np.ascontiguousarray(blob), g, float(px), float(py)


def decode(out: np.ndarray, *, layout: str, person_class: int, min_score: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """(boxes N x 4 as x1 y1 x2 y2 in the model's input pixels, scores) of the person class."""
    a = np.asarray(out, dtype=float)
    a = a[0] if a.ndim == 3 else a
    if a.ndim != 2:
        raise SettingError(f"the model's output has shape {np.shape(out)}; expected (1, N, K) or (1, K, N)",
                           field="--model")
    if layout == "auto":
        layout = "v8" if a.shape[0] < a.shape[1] and a.shape[0] >= 5 else "v5"
    if layout == "v8":
        a = a.T                                       # (N, 4 + C)
        if a.shape[1] < 5 + person_class:
            raise SettingError(f"the model has {a.shape[1] - 4} classes; person_class {person_class}",
                               field="--model")
        scores = a[:, 4 + person_class]
        cxcywh = a[:, :4]
    elif layout == "v5":
        if a.shape[1] < 6 + person_class:
            raise SettingError(f"rows of {a.shape[1]} values: not [cx, cy, w, h, obj, classes...] with "
                               f"class {person_class}", field="--model")
        scores = a[:, 4] * a[:, 5 + person_class]
        cxcywh = a[:, :4]
    elif layout == "xyxy":
        if a.shape[1] < 6:
            raise SettingError(f"rows of {a.shape[1]} values: not [x1, y1, x2, y2, score, class]",
                               field="--model")
        a = a[:, -6:]
        keep = (np.round(a[:, 5]) == person_class) & (a[:, 4] >= min_score)
        return a[keep, :4], a[keep, 4]
    else:
        raise SettingError(f"unknown layout {layout!r}: auto, v5, v8 or xyxy", field="--yolo-layout")
    keep = scores >= min_score
    c = cxcywh[keep]
    boxes = np.column_stack([c[:, 0] - c[:, 2] / 2, c[:, 1] - c[:, 3] / 2,
                             c[:, 0] + c[:, 2] / 2, c[:, 1] + c[:, 3] / 2])
    return boxes, scores[keep]


class YoloDetector:
    """``model``: the ONNX file; ``input_size`` (w, h) when the model's is dynamic."""
    name = "yolo"

    def __init__(self, *, model: str | Path | None = None, min_score: float = 0.4, iou: float = 0.45,
                 person_class: int = 0, layout: str = "auto", input_size: tuple[int, int] = (640, 640)
                 ) -> None:
        if model is None:
            raise SettingError("the yolo detector needs the ONNX model it runs: --model FILE (a YOLOv5, "
                               "v7 or v8 export; none ships with the project)", field="--model")
        if not Path(model).is_file():
            raise SettingError(f"{model}: no such model file", field="--model")
        try:
            import onnxruntime as ort
        except ImportError:
            raise SettingError("the yolo detector needs onnxruntime: pip install 'ioi-fsm[vision]'",
                               field="--model") from None
        try:
            self._session: Any = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own classes for a bad file
            raise SettingError(f"{model}: not a model onnxruntime can run "
                               f"({str(exc).splitlines()[0][:160]})", field="--model") from None
        inp = self._session.get_inputs()[0]
        shape = inp.shape
        self._input = inp.name
        h, w = (shape[2], shape[3]) if len(shape) == 4 else (None, None)
        self.size = (w if isinstance(w, int) else input_size[0], h if isinstance(h, int) else input_size[1])
        self.min_score, self.iou, self.person_class, self.layout = min_score, iou, person_class, layout

    def detect(self, image: np.ndarray) -> list[Box]:
        img = check_image(image)
        blob, g, px, py = letterbox(img, self.size)
        out = self._session.run(None, {self._input: blob})[0]
        boxes, scores = decode(out, layout=self.layout, person_class=self.person_class,
                               min_score=self.min_score)
        if len(boxes) == 0:
            return []
        h, w = img.shape[:2]
        boxes = (boxes - [px, py, px, py]) / g
        boxes = np.clip(boxes, 0, [w, h, w, h])
        return boxes_of(boxes, scores, nms(boxes, scores, self.iou), "body")
