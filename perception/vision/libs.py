"""The vision libraries, imported when a backend is made, with a message saying how to
install the one that is missing (install extra ``vision``)."""

from __future__ import annotations

import os
from typing import Any

from ..errors import SettingError

__all__ = ["cv2", "mediapipe_solutions"]

_HINT = "pip install 'ioi-fsm[vision]'"


def cv2() -> Any:
    """OpenCV (opencv-python-headless 4.x: 5.x dropped the HOG people detector and cascades)."""
    try:
        import cv2 as mod
    except ImportError:
        raise SettingError(f"this needs OpenCV: {_HINT} (opencv-python-headless<5)", field="vision") from None
    return mod


def mediapipe_solutions() -> Any:
    """MediaPipe's legacy ``solutions`` (face detection and face mesh with their models in
    the wheel: mediapipe 0.10.21 or older; later releases download models at run time)."""
    os.environ.setdefault("GLOG_minloglevel", "2")     # its C++ logging to stderr, quieted
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        import mediapipe as mp
    except ImportError:
        raise SettingError("this needs MediaPipe 0.10.21 (its face models ship in the wheel): "
                           "pip install --no-deps mediapipe==0.10.21, with the 'vision' extra",
                           field="vision") from None
    solutions = getattr(mp, "solutions", None)
    if solutions is None or not hasattr(solutions, "face_mesh"):
        raise SettingError(f"MediaPipe {getattr(mp, '__version__', '?')} has no bundled face models "
                           "(mediapipe.solutions); install mediapipe==0.10.21", field="vision")
    return solutions
