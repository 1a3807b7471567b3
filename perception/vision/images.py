"""Where images come from (``ioi perceive SOURCE``): a video file, one image, a folder or a
glob of images, or a camera (OpenCV capture). Each yields (t seconds, RGB image, name).

Times: a video's own timestamps (its frame times, from the container), else the frame
number over ``fps``; images in name order at ``fps``; a camera's frames by the time since
the capture opened (the one place a clock is read: this is the adapter at the edge). Depth
images for a folder come from ``--depth DIR``: the file with the same stem (16-bit PNG in
millimetres, or ``.npy`` in metres).
"""

from __future__ import annotations

import glob
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SettingError
from .libs import cv2

__all__ = ["ImageSource", "open_images", "IMAGE_SUFFIXES", "VIDEO_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")


class ImageSource:
    """Iterate for (t, RGB image, name); ``depth(name)`` gives the aligned depth image or None."""

    def __init__(self, kind: str, items: Any, *, fps: float, depth_dir: Path | None = None,
                 limit: int | None = None) -> None:
        self.kind, self.items, self.fps, self.depth_dir, self.limit = kind, items, fps, depth_dir, limit

    def __iter__(self) -> Iterator[tuple[float, np.ndarray, str]]:
        cv = cv2()
        n = 0
        if self.kind == "files":
            for i, path in enumerate(self.items):
                if self.limit is not None and n >= self.limit:
                    return
                img = cv.imread(str(path), cv.IMREAD_COLOR)
                if img is None:
                    raise SettingError("not an image OpenCV can read", source=str(path))
                n += 1
                yield round(i / self.fps, 6), cv.cvtColor(img, cv.COLOR_BGR2RGB), str(path)
            return
        cap = self.items
        start = time.monotonic()
        last = 0.0
        try:
            i = 0
            while self.limit is None or n < self.limit:
                ok, img = cap.read()
                if not ok:
                    return
                if self.kind == "camera":
                    t = time.monotonic() - start
                else:   # the container's time of the frame, else its number over fps
                    ms = cap.get(cv.CAP_PROP_POS_MSEC)
                    t = ms / 1000.0 if ms and ms > 0 else i / self.fps
                t = max(t, last)
                last = t
                n += 1
                yield round(t, 6), cv.cvtColor(img, cv.COLOR_BGR2RGB), f"frame {i}"
                i += 1
        finally:
            cap.release()

    def depth(self, name: str) -> np.ndarray | None:
        if self.depth_dir is None:
            return None
        stem = Path(name).stem
        npy = self.depth_dir / f"{stem}.npy"
        if npy.is_file():
            arr: np.ndarray = np.load(npy, allow_pickle=False)
            return arr
        png = self.depth_dir / f"{stem}.png"
        if png.is_file():
            cv = cv2()
            d = cv.imread(str(png), cv.IMREAD_UNCHANGED)
            if d is None or d.ndim != 2:
                raise SettingError("a depth image is one channel (16-bit PNG, millimetres)", source=str(png))
            out: np.ndarray = d
            return out
        raise SettingError(f"no depth image for {Path(name).name} ({stem}.png or {stem}.npy)",
                           source=str(self.depth_dir), field="--depth")


def open_images(source: str | None, *, camera: int | None = None, fps: float = 10.0,
                depth_dir: str | None = None, limit: int | None = None) -> ImageSource:
    """The images of SOURCE (a video, an image, a folder, a glob) or of camera ``camera``;
    checked now (a SettingError names what is wrong before anything is written)."""
    cv = cv2()
    ddir = None
    if depth_dir is not None:
        ddir = Path(depth_dir)
        if not ddir.is_dir():
            raise SettingError(f"{depth_dir}: not a folder", field="--depth")
    if camera is not None:
        cap = cv.VideoCapture(camera)
        if not cap.isOpened():
            raise SettingError(f"camera {camera}: cannot be opened (no such device, or it is busy)",
                               field="--camera")
        if ddir is not None:
            raise SettingError("--depth goes with a folder of images, not a camera", field="--depth")
        return ImageSource("camera", cap, fps=fps, limit=limit)
    if source is None:
        raise SettingError("give a SOURCE (video, image, folder or glob) or --camera N", field="SOURCE")
    p = Path(source)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise SettingError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder", source=source)
        return ImageSource("files", files, fps=fps, depth_dir=ddir, limit=limit)
    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSource("files", [p], fps=fps, depth_dir=ddir, limit=limit)
    if p.is_file():
        cap = cv.VideoCapture(str(p))
        if not cap.isOpened():
            raise SettingError("not a video or image OpenCV can read", source=source)
        if ddir is not None:
            cap.release()
            raise SettingError("--depth goes with a folder of images (one depth image per colour image)",
                               field="--depth")
        return ImageSource("video", cap, fps=fps, limit=limit)
    matches = sorted(Path(m) for m in glob.glob(source) if Path(m).suffix.lower() in IMAGE_SUFFIXES)
    if matches:
        return ImageSource("files", matches, fps=fps, depth_dir=ddir, limit=limit)
    raise SettingError("no such file or folder, and no image matches it as a glob", source=source)
