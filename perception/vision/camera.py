"""The camera: its intrinsics, its pose on the robot, and the geometry from pixels to the
robot frame (REP 103: x forward, y left, z up, metres).

Intrinsics come from a file (this project's form, a ROS ``camera_info`` YAML as written by
``camera_calibration``, or a ``sensor_msgs/CameraInfo`` as a mapping with ``K``/``k``), or are
guessed from a horizontal field of view (``CameraModel.from_fov``; flagged ``guessed``, and
the commands warn). The optical frame is the usual one: z along the optical axis, x right,
y down in the image. The camera's pose is its position on the robot and its roll, pitch and
yaw (degrees, REP 103, applied yaw then pitch then roll) of a body frame whose x is the
optical axis:

    p_robot = t + R_rpy (B p_optical),   B = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]      (C1)

(``B`` turns optical axes into REP 103 ones). Nothing here imports OpenCV unless the lens has
distortion to undo.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SettingError, read_small_text

__all__ = ["CameraModel", "CameraPose", "OPTICAL_TO_BODY"]

OPTICAL_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _read_mapping(path: str | Path, what: str) -> Mapping[str, Any]:
    """A JSON or YAML file's top-level mapping (YAML read safely: data, never code)."""
    import yaml
    text = read_small_text(str(path), limit=1 << 20, error=SettingError, what=f"{what} file")
    from ioi_fsm.spec.yaml_source import load_data
    try:
        data = json.loads(text) if str(path).endswith(".json") else load_data(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise SettingError(f"not a readable {what} file: {str(exc).splitlines()[0][:120]}",
                           source=str(path)) from None
    if not isinstance(data, Mapping):
        raise SettingError(f"a {what} file holds a mapping, got {type(data).__name__}", source=str(path))
    return data


def _numbers(value: Any, n: int | None, field_name: str, source: str) -> list[float]:
    if isinstance(value, Mapping) and "data" in value:    # camera_calibration's {rows, cols, data}
        value = value["data"]
    if not isinstance(value, Sequence) or isinstance(value, str) or (n is not None and len(value) != n):
        raise SettingError(f"expected {n or 'a list of'} numbers, got {str(value)[:80]}", source=source,
                           field=field_name)
    out = []
    for v in value:
        if isinstance(v, str) and _EXPONENT.fullmatch(v.strip()):
            v = float(v)      # YAML 1.1 reads 5e2 (no dot) as a string; it is a number here
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise SettingError(f"not a finite number: {v!r}", source=source, field=field_name)
        out.append(float(v))
    return out


_EXPONENT = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+")


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics (pixels) of an image ``width`` x ``height``, with OpenCV's distortion
    coefficients (k1, k2, p1, p2[, k3...]); ``guessed`` when they came from a field of view."""
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = ()
    guessed: bool = False

    def __post_init__(self) -> None:
        if not (0 < self.width <= 100_000 and 0 < self.height <= 100_000):
            raise SettingError(f"image size must be 1..100000 pixels, got {self.width} x {self.height}",
                               field="width")
        for name in ("fx", "fy"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 1.0 <= v <= 1e6):
                raise SettingError(f"must be a focal length of 1..1e6 pixels, got {v}", field=name)
        for name, size in (("cx", self.width), ("cy", self.height)):
            v = getattr(self, name)
            if not (math.isfinite(v) and -size <= v <= 2 * size):
                raise SettingError(f"the principal point must lie near the image (-{size}..{2 * size} "
                                   f"pixels), got {v}", field=name)
        dist = self.distortion
        if len(dist) not in (0, 4, 5, 8, 12, 14) or not all(math.isfinite(d) for d in dist):
            raise SettingError(f"OpenCV's distortion model has 4, 5, 8, 12 or 14 finite coefficients, got "
                               f"{len(self.distortion)}", field="distortion")

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float = 60.0) -> CameraModel:
        """A guess: square pixels, the principal point at the centre, this horizontal field of
        view (60 deg: a typical webcam's; the Azure Kinect's colour camera has 90)."""
        if not 1.0 <= hfov_deg <= 179.0:
            raise SettingError(f"a horizontal field of view in 1..179 deg, got {hfov_deg}", field="hfov_deg")
        f = width / 2 / math.tan(math.radians(hfov_deg) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2, (), True)

    @classmethod
    def load(cls, path: str | Path) -> CameraModel:
        """Intrinsics from a YAML or JSON file: ``{width, height, fx, fy, cx, cy[, distortion]}``,
        a ROS ``camera_info`` YAML (``image_width``, ``camera_matrix``, ``distortion_coefficients``)
        or a CameraInfo mapping (``width``, ``K``/``k``, ``D``/``d``)."""
        d = _read_mapping(path, "camera intrinsics")
        src = str(path)
        try:
            if "camera_matrix" in d or "K" in d or "k" in d:
                key = "camera_matrix" if "camera_matrix" in d else ("K" if "K" in d else "k")
                k = _numbers(d[key], 9, key, src)
                w = d.get("image_width", d.get("width"))
                h = d.get("image_height", d.get("height"))
                dist_key = next((x for x in ("distortion_coefficients", "D", "d") if x in d), None)
                dist = _numbers(d[dist_key], None, dist_key, src) if dist_key else []
                if k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
                    raise SettingError(f"not a camera matrix [fx, s, cx, 0, fy, cy, 0, 0, 1]: {k}",
                                       source=src, field=key)
                fx, fy, cx, cy = k[0], k[4], k[2], k[5]
            else:
                missing = [x for x in ("width", "height", "fx", "fy", "cx", "cy") if x not in d]
                if missing:
                    raise SettingError(f"missing {', '.join(missing)} (or a camera_matrix)", source=src,
                                       field=missing[0])
                w, h = d["width"], d["height"]
                fx, fy, cx, cy = (_numbers([d[x]], 1, x, src)[0] for x in ("fx", "fy", "cx", "cy"))
                dist = _numbers(d["distortion"], None, "distortion", src) if "distortion" in d else []
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (w, h)):
                raise SettingError(f"the image size must be whole numbers of pixels, got {w!r} x {h!r}",
                                   source=src, field="width")
            return cls(int(w), int(h), fx, fy, cx, cy, tuple(dist), False)
        except SettingError as exc:
            if exc.source is None:
                raise SettingError(exc.problem, source=src, field=exc.field) from None
            raise

    def for_image(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (a resized stream): intrinsics scaled; a
        SettingError when the shape differs (another camera, or a crop: scaling would be wrong)."""
        if (width, height) == (self.width, self.height):
            return self
        if abs(width / height - self.width / self.height) > 0.01 * self.width / self.height:
            raise SettingError(f"the intrinsics are for {self.width} x {self.height} images, this one is "
                               f"{width} x {height} (another shape: not the same camera, or cropped)",
                               field="--intrinsics")
        sx, sy = width / self.width, height / self.height
        return CameraModel(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                           (self.cy + 0.5) * sy - 0.5, self.distortion, self.guessed)

    @property
    def matrix(self) -> np.ndarray:
        """K, 3 x 3."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def normalized(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N x 2) to normalized image coordinates (x/z, y/z) in the optical frame,
        distortion undone (OpenCV's undistortPoints when there is any)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        if any(self.distortion):
            import cv2
            out: np.ndarray = cv2.undistortPoints(uv[:, None, :], self.matrix,
                                                  np.asarray(self.distortion)).reshape(-1, 2)
            return out
        return np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy], axis=1)


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in degrees (REP 103 fixed axes)."""
    r, p, y = (math.radians(a) for a in (roll, pitch, yaw))
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    out: np.ndarray = rz @ ry @ rx
    return out


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is on the robot: ``position`` (m) and ``roll``, ``pitch``, ``yaw`` (deg)
    of its optical axis in the robot frame (eq. C1). The default: 1.2 m up, looking forward."""
    position: tuple[float, float, float] = (0.0, 0.0, 1.2)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    _r: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        vals = [*self.position, self.roll, self.pitch, self.yaw]
        if len(self.position) != 3 or not all(math.isfinite(v) for v in vals) \
                or any(abs(v) > 100 for v in self.position) or any(abs(a) > 360 for a in vals[3:]):
            raise SettingError(f"a pose is x, y, z (m, within 100 m) and roll, pitch, yaw (deg, within "
                               f"360); got {vals}", field="camera pose")
        object.__setattr__(self, "_r", _rpy(self.roll, self.pitch, self.yaw) @ OPTICAL_TO_BODY)

    @classmethod
    def parse(cls, text: str) -> CameraPose:
        """``x,y,z[,roll,pitch,yaw]`` (m, deg) or a YAML/JSON file with ``position`` and
        ``rpy_deg``."""
        if Path(text).is_file():
            d = _read_mapping(text, "camera pose")
            unknown = sorted(set(d) - {"position", "rpy_deg"})
            if unknown:
                raise SettingError(f"unknown key {unknown[0]!r}: a pose file has position and rpy_deg",
                                   source=text)
            pos = _numbers(d.get("position", [0.0, 0.0, 1.2]), 3, "position", text)
            rpy = _numbers(d.get("rpy_deg", [0.0, 0.0, 0.0]), 3, "rpy_deg", text)
            return cls((pos[0], pos[1], pos[2]), *rpy)
        try:
            v = [float(x) for x in text.split(",")]
        except ValueError:
            raise SettingError(f"{text}: not x,y,z[,roll,pitch,yaw] numbers, and no such pose file",
                               field="--camera-pose") from None
        if len(v) not in (3, 6):
            raise SettingError(f"{text!r}: expected 3 or 6 numbers, got {len(v)}", field="--camera-pose")
        return cls((v[0], v[1], v[2]), *(v[3:] or [0.0, 0.0, 0.0]))

    @property
    def rotation(self) -> np.ndarray:
        """Optical frame -> robot frame, 3 x 3 (eq. C1's R_rpy B)."""
        return self._r

    def to_robot(self, p_optical: np.ndarray) -> np.ndarray:
        """Points (N x 3, metres, optical frame) in the robot frame (eq. C1)."""
        p = np.asarray(p_optical, dtype=float).reshape(-1, 3)
        out: np.ndarray = p @ self._r.T + np.asarray(self.position)
        return out
