"""Multi-object tracking of boxes in the SORT / DeepSORT family (Bewley et al. 2016; Wojke
et al. 2017), one instance per camera, ids from the instance (no global counter).

Each track is a constant-velocity Kalman filter (filterpy) on the box's centre, area and
aspect ratio, as in SORT:

    x = [u, v, s, r, u', v', s']^T,   z = [u, v, s, r]^T,   u' = du/dt ...              (T1)
    x <- F(dt) x,  P <- F P F^T + Q(dt)                              (predict, dt in s)
    K = P H^T (H P H^T + R)^-1,  x <- x + K (z - H x),  P <- (I - K H) P    (update)

Per frame, detections are assigned to the predicted tracks by the Hungarian method
(``scipy.optimize.linear_sum_assignment``) on the cost

    c = w_app d_app + (1 - w_app) (1 - IoU)                                          (T2)

where ``d_app`` is the cosine distance between the detection's appearance vector and the
track's (an exponential average), when both have one, else the IoU term alone; a pair is
gated out when IoU < ``min_iou`` and the centres are further apart than ``max_jump`` box
widths, or ``d_app > max_app``. Life cycle: a new track is tentative, confirmed after
``n_init`` hits in a row, deleted when tentative and missed once, or after ``max_age``
seconds without a hit. Reported: confirmed tracks hit in this frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import SettingError

__all__ = ["Box", "BoxTracker", "TrackerParams", "TrackedBox", "iou_matrix"]


@dataclass(frozen=True)
class Box:
    """A detection: ``x1, y1, x2, y2`` in pixels, a score, a kind (``face`` or ``body``), and an
    optional appearance vector and keypoints (name -> (u, v))."""
    x1: float
    y1: float
    x2: float
    y2: float
    score: float = 1.0
    kind: str = "body"
    appearance: np.ndarray | None = field(default=None, compare=False, repr=False)
    keypoints: dict[str, tuple[float, float]] = field(default_factory=dict, compare=False, repr=False)

    @property
    def width(self) -> float:
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        return self.y2 - self.y1


@dataclass(frozen=True)
class TrackedBox:
    """A confirmed track's box in this frame (the detection's, not the filter's)."""
    id: str
    box: Box
    age: int          # frames since it began
    hits: int


@dataclass(frozen=True)
class TrackerParams:
    n_init: int = 3              # hits in a row to confirm
    max_age: float = 1.0         # seconds without a hit before a confirmed track is deleted
    min_iou: float = 0.1
    max_jump: float = 1.0        # ... or centres within this many box widths
    w_app: float = 0.5
    max_app: float = 0.4         # cosine distance beyond which appearance vetoes a pair
    app_momentum: float = 0.9
    q_pos: float = 50.0          # process noise: pixels / s^2 on the centre (white acceleration)
    q_area: float = 0.5          # relative area change / s^2
    r_pos: float = 4.0           # measurement noise, pixels

    def __post_init__(self) -> None:
        for name in ("max_age", "min_iou", "max_jump", "w_app", "max_app", "q_pos", "q_area", "r_pos"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise SettingError(f"must be a finite number >= 0, got {v!r}", field=name)
        if not (isinstance(self.n_init, int) and self.n_init >= 1):
            raise SettingError(f"must be a whole number >= 1, got {self.n_init!r}", field="n_init")
        if not 0 <= self.w_app <= 1:
            raise SettingError(f"must be in 0..1, got {self.w_app}", field="w_app")


def iou_matrix(a: Sequence[Box], b: Sequence[Box]) -> np.ndarray:
    """Intersection over union of every pair (len(a) x len(b))."""
    if not a or not b:
        return np.zeros((len(a), len(b)))
    A = np.array([[x.x1, x.y1, x.x2, x.y2] for x in a])
    B = np.array([[x.x1, x.y1, x.x2, x.y2] for x in b])
    lt = np.maximum(A[:, None, :2], B[None, :, :2])
    rb = np.minimum(A[:, None, 2:], B[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=2)
    area_a = np.prod(A[:, 2:] - A[:, :2], axis=1)
    area_b = np.prod(B[:, 2:] - B[:, :2], axis=1)
    out: np.ndarray = inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)
    return out


def _z(b: Box) -> np.ndarray:
    w, h = max(b.width, 1e-3), max(b.height, 1e-3)
    return np.array([b.x1 + w / 2, b.y1 + h / 2, w * h, w / h])


def _box(x: np.ndarray, like: Box) -> Box:
    s, r = max(float(x[2]), 1e-3), max(float(x[3]), 1e-3)
    w = math.sqrt(s * r)
    h = s / w
    return Box(float(x[0]) - w / 2, float(x[1]) - h / 2, float(x[0]) + w / 2, float(x[1]) + h / 2,
               like.score, like.kind)


class _Track:
    def __init__(self, tid: str, det: Box, t: float, p: TrackerParams) -> None:
        from filterpy.kalman import KalmanFilter
        kf = KalmanFilter(dim_x=7, dim_z=4)
        kf.H = np.hstack([np.eye(4), np.zeros((4, 3))])
        kf.x[:4, 0] = _z(det)
        w = max(det.width, 1.0)
        kf.P = np.diag([w, w, (w * w) ** 2, 0.1, 10 * w, 10 * w, (w * w) ** 2]).astype(float)
        self.kf, self.id, self.p = kf, tid, p
        self.last, self.t = det, t
        self.hits, self.streak, self.age = 1, 1, 1
        self.confirmed = p.n_init <= 1
        self.appearance = None if det.appearance is None else _unit(det.appearance)

    def predict(self, t: float) -> Box:
        dt = max(t - self.t, 0.0)
        p, kf = self.p, self.kf
        kf.F = np.eye(7)
        kf.F[0, 4] = kf.F[1, 5] = kf.F[2, 6] = dt
        s = float(kf.x[2, 0])
        q = np.zeros(7)
        q[[0, 1]] = p.q_pos * dt ** 2
        q[[4, 5]] = p.q_pos * dt
        q[2], q[6] = p.q_area * s * s * dt ** 2, p.q_area * s * s * dt
        q[3] = 1e-4 * dt
        kf.Q = np.diag(q) + 1e-9 * np.eye(7)
        kf.R = np.diag([p.r_pos ** 2, p.r_pos ** 2, (2 * p.r_pos * math.sqrt(max(s, 1.0))) ** 2, 1e-2])
        if kf.x[2, 0] + kf.x[6, 0] * dt <= 0:
            kf.x[6, 0] = 0.0
        kf.predict()
        self.t = t
        self.age += 1
        return _box(kf.x[:, 0], self.last)

    def update(self, det: Box) -> None:
        self.kf.update(_z(det).reshape(4, 1))
        self.last = det
        self.hits += 1
        self.streak += 1
        if det.appearance is not None:
            a = _unit(det.appearance)
            m = self.p.app_momentum
            self.appearance = a if self.appearance is None else _unit(m * self.appearance + (1 - m) * a)
        if self.streak >= self.p.n_init:
            self.confirmed = True


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float).ravel()
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


class BoxTracker:
    """Tracks boxes across frames: ``update(t, detections)`` -> the confirmed tracks hit now.

    ``t`` (seconds) must not decrease; ids are ``prefix`` plus a number counted by this
    instance. ``snapshot``/``restore`` are not provided: a restarted tracker begins anew."""

    def __init__(self, params: TrackerParams | None = None, *, prefix: str = "t") -> None:
        self.params = params or TrackerParams()
        self.prefix = prefix
        self._next = 1
        self._tracks: list[_Track] = []
        self._last_hit: dict[str, float] = {}
        self._t: float | None = None

    @property
    def tracks(self) -> int:
        """How many tracks are alive (tentative or confirmed)."""
        return len(self._tracks)

    def update(self, t: float, detections: Sequence[Box]) -> list[TrackedBox]:
        from scipy.optimize import linear_sum_assignment
        if not math.isfinite(t) or (self._t is not None and t < self._t):
            raise SettingError(f"frame time went backwards or is not finite: {t!r} after {self._t!r}",
                               field="t")
        self._t = t
        p = self.params
        predicted = [tr.predict(t) for tr in self._tracks]
        dets = list(detections)
        matches: list[tuple[int, int]] = []
        if predicted and dets:
            cost = self._cost(predicted, dets)
            rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e6))
            matches = [(int(r), int(c)) for r, c in zip(rows, cols) if np.isfinite(cost[r, c])]
        hit_tracks = {r for r, _ in matches}
        hit_dets = {c for _, c in matches}
        out: list[TrackedBox] = []
        for r, c in matches:
            tr = self._tracks[r]
            tr.update(dets[c])
            self._last_hit[tr.id] = t
        keep = []
        for i, tr in enumerate(self._tracks):
            if i not in hit_tracks:
                tr.streak = 0
                if not tr.confirmed or t - self._last_hit.get(tr.id, t) > p.max_age:
                    self._last_hit.pop(tr.id, None)
                    continue
            keep.append(tr)
        for c, det in enumerate(dets):
            if c not in hit_dets:
                tr = _Track(f"{self.prefix}{self._next}", det, t, p)
                self._next += 1
                self._last_hit[tr.id] = t
                keep.append(tr)
        self._tracks = keep
        for tr in self._tracks:
            if tr.confirmed and self._last_hit.get(tr.id) == t:
                out.append(TrackedBox(tr.id, tr.last, tr.age, tr.hits))
        return out

    def _cost(self, predicted: list[Box], dets: list[Box]) -> np.ndarray:
        p = self.params
        iou = iou_matrix(predicted, dets)
        cost = 1.0 - iou
        pc = np.array([[(b.x1 + b.x2) / 2, (b.y1 + b.y2) / 2, max(b.width, 1.0)] for b in predicted])
        dc = np.array([[(b.x1 + b.x2) / 2, (b.y1 + b.y2) / 2] for b in dets])
        jump = np.linalg.norm(pc[:, None, :2] - dc[None, :, :], axis=2) / pc[:, None, 2]
        gated = (iou < p.min_iou) & (jump > p.max_jump)
        for i, tr in enumerate(self._tracks):
            if tr.appearance is None:
                continue
            for j, d in enumerate(dets):
                if d.appearance is None:
                    continue
                d_app = 1.0 - float(tr.appearance @ _unit(d.appearance))
                if d_app > p.max_app:
                    gated[i, j] = True
                cost[i, j] = p.w_app * d_app + (1 - p.w_app) * cost[i, j]
        kinds = np.array([[a.kind != b.kind for b in dets] for a in predicted])
        out: np.ndarray = np.where(gated | kinds, np.inf, cost)
        return out

