"""Annotated frames (``ioi perceive --annotate OUT``): each person's box and id, the face box,
the head's yaw and pitch relative to the line of sight to the robot (green when the face
counts as frontal), and the robot-level state of the machine; written as PNG files into a
folder, or as an MP4 video (OpenCV's ``mp4v`` codec) when OUT ends in ``.mp4``, at the
video's own frame rate when the source is a video. Both are written beside and moved into
place when the run is complete (a failed or interrupted run leaves no frames); a folder's
earlier ``frame_*.png`` are replaced. Images of another size than the first are scaled to it."""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SettingError
from .libs import cv2
from .persons import Seen

__all__ = ["Annotator"]


class Annotator:
    def __init__(self, out: str | Path, *, fps: float = 10.0) -> None:
        self.out, self.fps = Path(out), fps
        self.video = self.out.suffix.lower() == ".mp4"
        self._writer: Any = None
        self._tmp: Path | None = None
        self.frames = 0
        self._size: tuple[int, int] | None = None
        if self.video:
            if not self.out.parent.is_dir():
                raise SettingError(f"{self.out.parent}: no such folder", field="--annotate")
        else:
            if self.out.exists() and not self.out.is_dir():
                raise SettingError(f"{out}: not a folder (give a folder, or a file ending in .mp4)",
                                   field="--annotate")
            if not self.out.parent.is_dir():
                raise SettingError(f"{self.out.parent}: no such folder", field="--annotate")
            # the frames go to a folder beside it, moved in when the run is complete
            self._dir = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", dir=self.out.parent))

    def draw(self, image: np.ndarray, seen: Sequence[Seen], *, frontal: Any, state: str, t: float) -> None:
        """Draw one frame; ``frontal(person)`` says whether a person's face counts as frontal."""
        cv = cv2()
        img = cv.cvtColor(np.ascontiguousarray(image), cv.COLOR_RGB2BGR)
        for s in seen:
            b = s.track.box
            cv.rectangle(img, (int(b.x1), int(b.y1)), (int(b.x2), int(b.y2)), (255, 160, 0), 2)
            face = s.face_box
            ok = frontal(s.person)
            colour = (0, 200, 0) if ok else (0, 0, 230)
            if face is not None and face is not b:
                cv.rectangle(img, (int(face.x1), int(face.y1)), (int(face.x2), int(face.y2)), colour, 1)
            p = s.person
            text = p.id
            if p.yaw_deg is not None:
                text += f" yaw {p.yaw_deg:+.0f} pitch {p.pitch_deg or 0:+.0f}"
            elif p.frontal is not None:
                text += " frontal" if p.frontal else " not frontal"
            text += f" {p.position[0]:.1f} m"
            cv.putText(img, text, (int(b.x1), max(12, int(b.y1) - 5)), cv.FONT_HERSHEY_SIMPLEX, 0.45,
                       colour, 1, cv.LINE_AA)
        cv.putText(img, f"t {t:.2f} s  {state}", (8, 20), cv.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2,
                   cv.LINE_AA)
        if self._size is None:
            self._size = (img.shape[1], img.shape[0])
        elif (img.shape[1], img.shape[0]) != self._size:   # one size for the whole run (a video needs it)
            img = cv.resize(img, self._size, interpolation=cv.INTER_AREA)
        if self.video:
            if self._writer is None:
                h, w = img.shape[:2]
                self._tmp = self.out.with_name(f".{self.out.name}.{os.getpid()}.tmp.mp4")
                fourcc = cv.VideoWriter_fourcc(*"mp4v")
                self._writer = cv.VideoWriter(str(self._tmp), fourcc, self.fps, (w, h))
                if not self._writer.isOpened():
                    raise SettingError(f"{self.out}: OpenCV cannot write an MP4 video here",
                                       field="--annotate")
            self._writer.write(img)
        else:
            path = self._dir / f"frame_{self.frames:06d}.png"
            if not cv.imwrite(str(path), img):
                raise OSError(errno.EIO, "cannot write an annotated frame", str(self.out / path.name))
        self.frames += 1

    def close(self, *, keep: bool = True) -> None:
        """Finish: the video renamed into place, or the frames moved into the folder (whose
        earlier ``frame_*.png`` are removed first), when ``keep``; dropped otherwise."""
        if not self.video:
            if keep:
                self.out.mkdir(exist_ok=True)
                for old in self.out.glob("frame_*.png"):
                    old.unlink()
                for new in sorted(self._dir.iterdir()):
                    os.replace(new, self.out / new.name)
            shutil.rmtree(self._dir, ignore_errors=True)
            return
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            assert self._tmp is not None
            if keep:
                os.replace(self._tmp, self.out)
            else:
                self._tmp.unlink(missing_ok=True)
