"""Images of a head at a known pose: the ground truth for head-pose accuracy.

A ``TexturedHead`` is a face surface in the head frame of ``head_pose`` (x out of the face,
y to the person's left, z up, metres, origin at the nose tip) with a photograph as its
texture. ``TexturedHead.from_photo`` builds one from a real photograph of a face:

1. the face mesh's 468 points on the photo (pixels, with MediaPipe's relative depth) are
   the vertices' texture coordinates, and their 3-D positions the surface;
2. the surface is moved into the head frame by the similarity (rotation, scale, shift)
   that best maps its seven pose landmarks onto ``head_pose.FACE_MODEL`` (Umeyama's least
   squares), so the photo's own pose does not matter;
3. with ``shape="model"`` (the default) a thin-plate-spline warp then moves every vertex so
   that the seven landmarks are exactly the face model's points: a head *of the 3-D model*,
   whose pose a perfect landmark detector recovers exactly; with ``shape="photo"`` the
   surface keeps the photo's own shape (MediaPipe's guess of its depth), a head that is not
   the model's, as a real person's is not;
4. three rings outside the face's oval, farther back, textured from the photo around the
   face (hair, ears, neck): a head, not a mask floating in the image (the face detector
   rarely finds a bare mask).

``render`` places the head (its nose tip at ``head``, robot frame) looking ``yaw_deg`` and
``pitch_deg`` off the line of sight to ``target`` (the quantity eq. H2 measures; roll 0),
and draws it through a pinhole camera: triangles farthest first, each pixel's texture
coordinate interpolated barycentrically, sampled with ``cv2.remap``. It returns the image
and the seven landmarks' exact projections.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..errors import SettingError
from .camera import CameraModel, CameraPose
from .head_pose import FACE_MODEL, MESH_INDICES
from .libs import cv2, mediapipe_solutions

__all__ = ["TexturedHead", "Rendered", "look_rotation"]

# rings outside the oval: (scale about the oval's centre, in the photo and on the surface;
# how far back, m): chosen by eye so that hair and ears come out behind the face
_RINGS = ((1.3, 0.03), (1.6, 0.08), (1.85, 0.14))


@dataclass(frozen=True)
class Rendered:
    """One drawn head: ``image`` (H x W x 3 RGB), ``landmarks`` (7 x 2 pixels, the exact
    projections of ``FACE_MODEL``'s points, whether or not the nose hides one), and the
    truth: ``yaw_deg`` (wrapped to -180..180), ``pitch_deg`` off the line of sight and the
    nose tip's ``position`` (robot frame, m)."""
    image: np.ndarray
    landmarks: np.ndarray
    yaw_deg: float
    pitch_deg: float
    position: tuple[float, float, float]


def look_rotation(forward: np.ndarray) -> np.ndarray:
    """Head -> robot rotation of a head looking along ``forward`` with no roll (its z as
    near the robot's up as the look allows)."""
    x = np.asarray(forward, dtype=float) / np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0]) - x[2] * x
    if np.linalg.norm(up) < 1e-9:
        raise SettingError("a head looking straight up or down has no defined yaw", field="pitch_deg")
    z = up / np.linalg.norm(up)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _point(value: object, name: str) -> np.ndarray:
    """Three finite numbers (m), or a SettingError naming ``name``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = np.array([])
    if a.shape != (3,) or not np.isfinite(a).all():
        raise SettingError(f"{name} must be three finite numbers x, y, z (m), got {value!r}", field=name)
    return a


def _similarity(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """R, s, t minimizing sum |s R a_i + t - b_i|^2 (Umeyama 1991)."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    ac, bc = a - ma, b - mb
    u, sv, vt = np.linalg.svd(bc.T @ ac)
    d = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt)))])
    r = u @ d @ vt
    s = float(np.trace(np.diag(sv) @ d) / (ac ** 2).sum())
    return r, s, mb - s * ma @ r.T


def _oval_cycle(solutions: Any) -> list[int]:
    """The face oval's landmark indices in order around it."""
    nbr: dict[int, list[int]] = {}
    for a, b in solutions.face_mesh_connections.FACEMESH_FACE_OVAL:
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)
    start = min(nbr)
    cycle, prev = [start], -1
    while True:
        step = next(c for c in nbr[cycle[-1]] if c != prev)
        if step == start:
            return cycle
        prev = cycle[-1]
        cycle.append(step)


@dataclass(frozen=True)
class TexturedHead:
    """A textured surface in the head frame: ``vertices`` (N x 3, m), ``uv`` (N x 2, pixels
    of ``texture``), ``triangles`` (T x 3 vertex indices), ``texture`` (H x W x 3 RGB)."""
    vertices: np.ndarray
    uv: np.ndarray
    triangles: np.ndarray
    texture: np.ndarray

    @classmethod
    def from_photo(cls, photo: np.ndarray, *, shape: Literal["model", "photo"] = "model",
                   landmarker: Any = None) -> TexturedHead:
        """A head textured from ``photo`` (RGB, one face), of the face model's shape or the
        photo's own (module docstring)."""
        from scipy.interpolate import RBFInterpolator
        from scipy.spatial import Delaunay

        from .detect import make_detector
        from .face_landmarks import MeshLandmarker
        if shape not in ("model", "photo"):
            raise SettingError(f"shape is 'model' or 'photo', not {shape!r}", field="shape")
        img = np.ascontiguousarray(photo)
        boxes = make_detector("face").detect(img)
        if not boxes:
            raise SettingError("no face found in the photograph", field="photo")
        box = max(boxes, key=lambda b: b.width * b.height)
        pts = (landmarker or MeshLandmarker()).mesh(img, box)
        if pts is None:
            raise SettingError("the face mesh found no landmarks on the photograph's face", field="photo")
        uv = pts[:, :2]
        # image (right, down, away) -> head frame (out of the face, the person's left, up)
        surf = np.stack([-pts[:, 2], pts[:, 0], -pts[:, 1]], axis=1)
        idx = list(MESH_INDICES)
        r, s, t = _similarity(surf[idx], FACE_MODEL)
        surf = s * surf @ r.T + t
        if shape == "model":
            warp = RBFInterpolator(surf[idx], FACE_MODEL - surf[idx], kernel="thin_plate_spline", degree=1)
            surf = surf + warp(surf)
            surf[idx] = FACE_MODEL
        tri = Delaunay(uv).simplices
        oval = _oval_cycle(mediapipe_solutions())
        c_uv, c_3d = uv[oval].mean(axis=0), surf[oval].mean(axis=0)
        verts, uvs, tris = [surf], [uv], [tri]
        prev = np.array(oval)
        for k, (grow, back) in enumerate(_RINGS):
            ring = c_3d + grow * (surf[oval] - c_3d)
            ring[:, 0] -= back
            verts.append(ring)
            uvs.append(c_uv + grow * (uv[oval] - c_uv))
            cur = len(uv) + k * len(oval) + np.arange(len(oval))
            nxt_prev, nxt_cur = np.roll(prev, -1), np.roll(cur, -1)
            tris.append(np.concatenate([np.stack([prev, nxt_prev, cur], 1),
                                        np.stack([nxt_prev, nxt_cur, cur], 1)]))
            prev = cur
        return cls(np.vstack(verts), np.vstack(uvs), np.vstack(tris).astype(np.int64), img)

    def render(self, camera: CameraModel, pose: CameraPose, *, head: tuple[float, float, float],
               yaw_deg: float, pitch_deg: float, target: tuple[float, float, float] | None = None,
               background: int = 110) -> Rendered:
        """The head with its nose tip at ``head`` (robot frame, m), looking ``yaw_deg`` and
        ``pitch_deg`` off its line of sight to ``target`` (default the camera), drawn by
        ``camera`` at ``pose``."""
        cv = cv2()
        p = _point(head, "head")
        los = (np.asarray(pose.position, dtype=float) if target is None else _point(target, "target")) - p
        for name, v in (("yaw_deg", yaw_deg), ("pitch_deg", pitch_deg)):
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise SettingError(f"{name} must be a finite number of degrees, got {v!r}", field=name)
        if float(np.linalg.norm(los)) < 1e-6:
            raise SettingError("the head is at the target: no line of sight", field="target")
        az = math.atan2(los[1], los[0]) + math.radians(yaw_deg)
        el = math.atan2(los[2], math.hypot(los[0], los[1])) + math.radians(pitch_deg)
        if abs(el) >= math.radians(89.0):
            raise SettingError(f"pitch_deg {pitch_deg!r} leaves the head looking (nearly) straight up or "
                               "down or over backwards: keep it within 89 deg of the horizontal",
                               field="pitch_deg")
        rot = look_rotation(np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                      math.sin(el)]))
        optical = (self.vertices @ rot.T + p - np.asarray(pose.position)) @ pose.rotation   # robot -> optical
        if (optical[:, 2] <= 0.01).any():
            raise SettingError("the head is not in front of the camera", field="head")
        px = np.stack([camera.fx * optical[:, 0] / optical[:, 2] + camera.cx,
                       camera.fy * optical[:, 1] / optical[:, 2] + camera.cy], axis=1)
        h, w = camera.height, camera.width
        nose = px[MESH_INDICES[0]]
        if not (0 <= nose[0] < w and 0 <= nose[1] < h):
            raise SettingError(f"the head is outside the camera's view (its nose at pixel "
                               f"{nose[0]:.0f}, {nose[1]:.0f} of {w} x {h})", field="head")
        ids = np.full((h, w), -1, np.int32)
        depth = optical[self.triangles, 2].mean(axis=1)
        fixed = np.round(px * 16).astype(np.int32)          # 4 fractional bits
        for k in np.argsort(-depth, kind="stable"):          # farthest first (painter's)
            cv.fillConvexPoly(ids, fixed[self.triangles[k]], int(k), lineType=cv.LINE_8, shift=4)
        ys, xs = np.nonzero(ids >= 0)
        tri = self.triangles[ids[ys, xs]]
        a, b, c = px[tri[:, 0]], px[tri[:, 1]], px[tri[:, 2]]
        q = np.stack([xs, ys], axis=1).astype(float)
        # barycentric coordinates of q in (a, b, c): q = a + wb (b - a) + wc (c - a)
        v0, v1, v2 = b - a, c - a, q - a
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        den = d00 * d11 - d01 * d01
        den[np.abs(den) < 1e-12] = 1e-12
        wb, wc = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
        src = (1 - wb - wc)[:, None] * self.uv[tri[:, 0]] + wb[:, None] * self.uv[tri[:, 1]] \
            + wc[:, None] * self.uv[tri[:, 2]]
        mapx = np.full((h, w), -1.0, np.float32)
        mapy = np.full((h, w), -1.0, np.float32)
        mapx[ys, xs], mapy[ys, xs] = src[:, 0], src[:, 1]
        image = cv.remap(self.texture, mapx, mapy, cv.INTER_LINEAR, borderMode=cv.BORDER_CONSTANT,
                         borderValue=(background,) * 3)
        yaw = (float(yaw_deg) + 180.0) % 360.0 - 180.0
        return Rendered(image, px[list(MESH_INDICES)], yaw, float(pitch_deg),
                        (float(p[0]), float(p[1]), float(p[2])))
