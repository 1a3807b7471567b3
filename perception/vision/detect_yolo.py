"""People by a YOLO-family ONNX model that the user supplies (``--model FILE``), run by
onnxruntime on the CPU. No weights ship with the project and none are downloaded.

Pre-processing is YOLO's letterbox: the image scaled by ``g = min(S_w / w, S_h / h)`` into
the model's input size (from the model, else ``input_size``), centred on grey (114), RGB,
0..1, NCHW float32. Outputs understood (batch 1):

* YOLOv5 / v7: ``(1, N, 5 + C)``, rows ``[cx, cy, w, h, objectness, class scores...]``,
  score = objectness x class score;
* YOLOv8 and later: ``(1, 4 + C, N)``, columns ``[cx, cy, w, h, class scores...]``;
* an end-to-end export with NMS inside: rows ``[x1, y1, x2, y2, score, class]``
  (``--yolo-layout xyxy``).

The layout is read off the output's shape once, when the model is loaded (the longer side is
the candidates); rows of 6 values could be either a one-class v5 export or an end-to-end one,
so the user says which (``--yolo-layout``).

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

__all__ = ["YoloDetector", "letterbox", "decode", "resolve_layout", "LAYOUTS"]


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


LAYOUTS = ("auto", "v5", "v8", "xyxy")


def resolve_layout(shape: tuple[int, ...], layout: str, person_class: int) -> str:
    """The layout of an output of ``shape``: the one given, or (``auto``) the one its shape
    shows. Rows of 6 values are ambiguous (a one-class v5 export or an end-to-end one): say it."""
    dims = shape[1:] if len(shape) == 3 else shape
    if len(dims) != 2:
        raise SettingError(f"the model's output has shape {tuple(shape)}; expected (1, N, K) or (1, K, N)",
                           field="--model")
    if layout != "auto":
        return layout
    rows, cols = dims
    if cols == 6 or rows == 6:
        raise SettingError(f"the model's output {tuple(shape)} has 6 values per box: a one-class YOLOv5 "
                           "export [cx, cy, w, h, obj, class] or an end-to-end one [x1, y1, x2, y2, score, "
                           "class]; say which with --yolo-layout v5 or xyxy", field="--model")
    if max(rows, cols) < 100:
        raise SettingError(f"the model's output {tuple(shape)} is too small to tell its layout by shape (an "
                           "export has hundreds of candidates or more); say it with --yolo-layout v5, v8 or "
                           "xyxy", field="--model")
    return "v8" if rows < cols else "v5"     # exports have thousands of candidates, tens of values


def decode(out: np.ndarray, *, layout: str, person_class: int, min_score: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """(boxes N x 4 as x1 y1 x2 y2 in the model's input pixels, scores) of the person class."""
    a = np.asarray(out, dtype=float)
    a = a[0] if a.ndim == 3 else a
    if a.ndim != 2:
        raise SettingError(f"the model's output has shape {np.shape(out)}; expected (1, N, K) or (1, K, N)",
                           field="--model")
    if layout == "auto":
        layout = resolve_layout(np.shape(out), "auto", person_class)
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
        inputs = self._session.get_inputs()
        inp = inputs[0]
        shape = inp.shape
        channels_ok = len(shape) == 4 and (shape[1] == 3 or not isinstance(shape[1], int))
        if len(inputs) != 1 or not channels_ok or inp.type != "tensor(float)":
            raise SettingError(f"{model}: its input is {len(inputs)} tensor(s), the first {inp.type} of "
                               f"shape {shape}; a YOLO model takes one float image 1 x 3 x H x W",
                               field="--model")
        self._input = inp.name
        h, w = shape[2], shape[3]
        self.size = (w if isinstance(w, int) else input_size[0], h if isinstance(h, int) else input_size[1])
        self.min_score, self.iou, self.person_class = min_score, iou, person_class
        if layout not in LAYOUTS:
            raise SettingError(f"unknown layout {layout!r}: {', '.join(LAYOUTS)}", field="--yolo-layout")
        try:   # one blank image: the output's shape says the layout (checked now, not at frame 1)
            blank = np.zeros((1, 3, self.size[1], self.size[0]), np.float32)
            out = self._session.run(None, {self._input: blank})[0]
        except Exception as exc:  # onnxruntime's own errors
            raise SettingError(f"{model}: does not run on a 1 x 3 x {self.size[1]} x {self.size[0]} image "
                               f"({str(exc).splitlines()[0][:160]})", field="--model") from None
        self.layout = resolve_layout(np.shape(out), layout, person_class)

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
