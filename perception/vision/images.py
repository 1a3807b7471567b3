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


def _check_whole(path: Path) -> None:
    """Refuse a JPEG cut short: OpenCV decodes what is there and fills the rest with grey,
    saying so only on the native standard error (which the commands quiet)."""
    try:
        with open(path, "rb") as fh:
            if fh.read(2) != b"\xff\xd8":
                return                          # not a JPEG: the decoder itself refuses a broken one
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 1024))
            tail = fh.read()
    except OSError as exc:
        raise SettingError(f"cannot read it ({exc.strerror or exc})", source=str(path)) from None
    if b"\xff\xd9" not in tail:
        raise SettingError("a JPEG cut short: it has no end-of-image marker (an interrupted copy or "
                           "download?)", source=str(path))


class ImageSource:
    """Iterate for (t, RGB image, name); ``depth(name)`` gives the aligned depth image or None."""

    def __init__(self, kind: str, items: Any, *, fps: float, depth_dir: Path | None = None,
                 limit: int | None = None) -> None:
        self.kind, self.items, self.fps, self.depth_dir, self.limit = kind, items, fps, depth_dir, limit
        self.not_images = 0
        self.announced: int | None = None
        self.video_fps: float | None = None
        self.read = 0
        if kind == "files":     # every image checked (and its depth image found) before anything runs
            for p in items[: limit or len(items)]:
                _check_whole(p)
                if depth_dir is not None:
                    self.depth_path(str(p))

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
                self.read += 1
                yield round(t, 6), cv.cvtColor(img, cv.COLOR_BGR2RGB), f"frame {i}"
                i += 1
        finally:
            cap.release()

    def depth_path(self, name: str) -> Path:
        """The depth image that goes with colour image ``name`` (SettingError if there is none)."""
        assert self.depth_dir is not None
        stem = Path(name).stem
        for suffix in (".npy", ".png"):
            p = self.depth_dir / f"{stem}{suffix}"
            if p.is_file():
                return p
        raise SettingError(f"no depth image for {Path(name).name} ({stem}.png or {stem}.npy)",
                           source=str(self.depth_dir), field="--depth")

    def depth(self, name: str) -> np.ndarray | None:
        """The aligned depth image: a 16-bit PNG (millimetres) or a .npy of floats (metres)."""
        if self.depth_dir is None:
            return None
        path = self.depth_path(name)
        if path.suffix == ".npy":
            try:
                arr: np.ndarray = np.load(path, allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise SettingError(f"not a readable .npy array ({exc})", source=str(path),
                                   field="--depth") from None
            if arr.ndim != 2 or arr.dtype.kind != "f":
                raise SettingError(f"a .npy depth image is one channel of floats in metres, got {arr.dtype} "
                                   f"{arr.shape}", source=str(path), field="--depth")
            return arr
        d = cv2().imread(str(path), cv2().IMREAD_UNCHANGED)
        if d is None or d.ndim != 2 or d.dtype != np.uint16:
            what = "unreadable" if d is None else f"{d.dtype} {d.shape}"
            raise SettingError(f"a depth PNG is one channel of 16 bits (millimetres), this one is {what}",
                               source=str(path), field="--depth")
        out: np.ndarray = d
        return out

    def notes(self) -> list[str]:
        """What the user should know about what was read (files left out, a short video)."""
        out = []
        if self.not_images:
            out.append(f"{self.not_images} files in the folder are not images (left out)")
        if self.announced is not None and self.read < self.announced and self.limit is None:
            out.append(f"the video gave {self.read} of the {self.announced} frames its container announces "
                       "(cut short or damaged?)")
        return out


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
    if not 0.01 <= fps <= 10_000:
        raise SettingError(f"a frame rate of 0.01..10000 per second, got {fps:g}", field="--fps")
    if camera is not None:
        try:
            cap = cv.VideoCapture(camera)
        except (OverflowError, cv.error):
            raise SettingError(f"camera {camera}: no such camera", field="--camera") from None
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
        every = [f for f in p.iterdir() if f.is_file()]
        files = sorted(f for f in every if f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise SettingError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder", source=source)
        src = ImageSource("files", files, fps=fps, depth_dir=ddir, limit=limit)
        src.not_images = len(every) - len(files)
        return src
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
        src = ImageSource("video", cap, fps=fps, limit=limit)
        count = int(cap.get(cv.CAP_PROP_FRAME_COUNT) or 0)
        src.announced = count if count > 0 else None
        src.video_fps = float(cap.get(cv.CAP_PROP_FPS) or 0.0) or None
        return src
    matches = sorted(Path(m) for m in glob.glob(source) if Path(m).suffix.lower() in IMAGE_SUFFIXES)
    if matches:
        return ImageSource("files", matches, fps=fps, depth_dir=ddir, limit=limit)
    raise SettingError("no such file or folder, and no image matches it as a glob", source=source)
