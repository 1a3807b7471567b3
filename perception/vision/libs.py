"""The vision libraries, imported when a backend is made, with a message saying how to
install the one that is missing (install extra ``vision``)."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any

from ..errors import SettingError

__all__ = ["cv2", "mediapipe_solutions", "quiet_native_stderr", "silence_native_stderr"]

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
        with quiet_native_stderr():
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


@contextlib.contextmanager
def quiet_native_stderr() -> Iterator[None]:
    """Standard error's file descriptor sent to /dev/null while inside: MediaPipe's and
    TensorFlow Lite's C++ libraries print start-up notes there (``INFO: Created TensorFlow
    Lite XNNPACK delegate``, absl warnings) that no setting silences. Used around loading a
    graph and its first frame only, so that later native errors still show."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):   # no real stderr (captured): nothing to do
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            try:
                yield
            finally:
                os.dup2(saved, fd)
    finally:
        os.close(saved)


def silence_native_stderr() -> bool:
    """For the commands: the native libraries' notes (MediaPipe's threads write theirs to file
    descriptor 2 whenever they please) go to /dev/null for the rest of the process, while
    Python's ``sys.stderr`` (every message of this project) keeps the real standard error.
    Not done when ``IOI_NATIVE_STDERR`` is set, or when stderr is not file descriptor 2 (a
    test capturing it). True when done."""
    if os.environ.get("IOI_NATIVE_STDERR"):
        return False
    try:
        if sys.stderr.fileno() != 2:
            return False
    except (AttributeError, OSError, ValueError):
        return False
    sys.stderr.flush()
    keep = os.dup(2)
    sys.stderr = open(keep, "w", buffering=1, encoding=sys.stderr.encoding or "utf-8",  # noqa: SIM115
                      errors="backslashreplace")
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 2)
    os.close(null)
    return True
