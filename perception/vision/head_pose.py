"""Head pose from face landmarks, and its yaw and pitch relative to the line of sight to the
robot (the quantity the frontal-face decision reads).

Seven landmarks (nose tip, chin, the outer and inner eye corners, the nasion) are matched to a
3-D face model by ``cv2.solvePnP`` (iterative, from the camera's intrinsics):

    s [u v 1]^T = K (R_hc X + t),   X in the head frame                              (H1)

The head frame is ROS4HRI's ``face_<id>`` frame: x out of the face, y to the person's left,
z up, metres, origin at the nose tip. The face's forward direction in the robot frame is
``f = R_cam R_hc e_x`` (``R_cam``: the camera's optical -> robot rotation) and the head's
position ``p = R_cam t + c``. Against the line of sight from the head to the robot's
``target`` (by default the camera itself: the robot's eyes), ``l = target - p``:

    yaw   = atan2(f_y, f_x) - atan2(l_y, l_x)                  (wrapped to +-180)     (H2)
    pitch = atan2(f_z, |f_xy|) - atan2(l_z, |l_xy|)

both 0 when the person looks straight at the robot, yaw positive when the head is turned
counter-clockwise seen from above (to the person's own left: for a person facing the robot,
toward the robot's right), pitch positive above. A person off
the camera's axis who looks at the robot has a non-zero yaw in the camera's own frame and 0
here. The model's size (eye corners 90 mm apart) also gives the distance, so ``p`` is a
size-based position when the camera has no depth. The confidence falls with the
reprojection error: ``exp(-rmse / (0.05 w))`` for a face ``w`` pixels wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import CameraModel, CameraPose

__all__ = ["FACE_MODEL", "MESH_INDICES", "HeadPose", "solve_head_pose", "relative_angles", "face_forward"]

# The face model: adult anthropometric means (Farkas' craniofacial norms, rounded), points
# that do not move when the person talks or smiles (the mouth corners do): the outer eye
# corners 90 mm apart, 35 mm above and 45 mm behind the nose tip; the inner ones 32 mm apart,
# 35 mm above and 30 mm behind it; the nasion (the root of the nose) 45 mm above and 20 mm
# behind it; the chin (menton) 80 mm below and 28 mm behind. Head frame: x out of the face,
# y to the person's left, z up; metres.
FACE_MODEL = np.array([
    [0.000, 0.000, 0.000],      # nose tip (pronasale)
    [-0.028, 0.000, -0.080],    # chin (menton)
    [-0.045, 0.045, 0.035],     # left eye, outer corner (the person's left)
    [-0.045, -0.045, 0.035],    # right eye, outer corner
    [-0.030, 0.016, 0.035],     # left eye, inner corner
    [-0.030, -0.016, 0.035],    # right eye, inner corner
    [-0.020, 0.000, 0.045],     # nasion
])
# A face looking straight into the camera: head x -> optical -z, y (its left) -> optical +x,
# z (up) -> optical -y.
_FACING_CAMERA = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
# The same points among MediaPipe face mesh's 468 landmarks.
MESH_INDICES = (1, 152, 263, 33, 362, 133, 168)


@dataclass(frozen=True)
class HeadPose:
    """A head's pose: yaw and pitch relative to the line of sight to the robot (deg, eq. H2),
    its position in the robot frame (m), and a confidence in 0..1."""
    yaw_deg: float
    pitch_deg: float
    position: tuple[float, float, float]
    confidence: float


def face_forward(rotation_head_to_optical: np.ndarray, camera_pose: CameraPose) -> np.ndarray:
    """The face's forward direction (the head frame's x) in the robot frame."""
    out: np.ndarray = camera_pose.rotation @ rotation_head_to_optical[:, 0]
    return out


def relative_angles(forward: np.ndarray, head: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) in degrees of a face looking along ``forward`` from ``head``, relative to
    the line of sight to ``target`` (eq. H2); all in the robot frame."""
    los = np.asarray(target, dtype=float) - np.asarray(head, dtype=float)
    f = np.asarray(forward, dtype=float)
    yaw = math.degrees(math.atan2(f[1], f[0]) - math.atan2(los[1], los[0]))
    yaw = (yaw + 180.0) % 360.0 - 180.0
    pitch = math.degrees(math.atan2(f[2], math.hypot(f[0], f[1]))
                         - math.atan2(los[2], math.hypot(los[0], los[1])))
    return yaw, pitch


def solve_head_pose(points_px: np.ndarray, camera: CameraModel, pose: CameraPose, *,
                    target: tuple[float, float, float] | None = None) -> HeadPose | None:
    """The head pose from the landmarks (pixels, in ``FACE_MODEL``'s order); None when
    solvePnP finds no pose or one behind the camera."""
    import cv2
    n = len(FACE_MODEL)
    uv = np.asarray(points_px, dtype=np.float64).reshape(n, 2)
    if not np.isfinite(uv).all():
        return None
    dist = np.asarray(camera.distortion, dtype=np.float64) if camera.distortion else np.zeros(4)
    # start from a face looking into the camera at the distance its eye corners give, so that
    # the iterative fit does not fall into the mirrored pose behind the face
    width0 = float(np.linalg.norm(uv[2] - uv[3]))
    if width0 < 1.0:
        return None
    ray = camera.normalized(uv[:1])[0]
    z0 = camera.fx * 0.09 / width0
    rvec0, _ = cv2.Rodrigues(_FACING_CAMERA)
    tvec0 = np.array([[ray[0] * z0], [ray[1] * z0], [z0]])
    ok, rvec, tvec = cv2.solvePnP(FACE_MODEL, uv, camera.matrix, dist, rvec0, tvec0, useExtrinsicGuess=True,
                                  flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or tvec[2, 0] <= 0:
        return None
    r, _ = cv2.Rodrigues(rvec)
    if (r[:, 0] @ -tvec[:, 0]) <= 0:     # the face turned away from the camera: a mirrored fit
        return None
    back, _ = cv2.projectPoints(FACE_MODEL, rvec, tvec, camera.matrix, dist)
    rmse = float(np.sqrt(np.mean(np.sum((back.reshape(n, 2) - uv) ** 2, axis=1))))
    width = float(np.linalg.norm(uv[2] - uv[3])) or 1.0
    head = pose.to_robot(tvec.reshape(1, 3))[0]
    aim = np.asarray(pose.position if target is None else target, dtype=float)
    yaw, pitch = relative_angles(face_forward(r, pose), head, aim)
    conf = math.exp(-rmse / (0.05 * width))
    return HeadPose(round(yaw, 2), round(pitch, 2), (float(head[0]), float(head[1]), float(head[2])),
                    round(conf, 3))
