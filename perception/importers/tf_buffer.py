"""A transform buffer for recorded TF (``/tf`` and ``/tf_static``): the pose of any frame in
the robot's frame at a time, composed along the tree of recorded parent -> child transforms.

Each edge keeps its transforms in time order; a lookup at ``t`` takes, on every edge of the
path, the latest transform at or before ``t`` (no interpolation: recordings are dense), and
is None when one of them is older than ``max_age`` seconds (a frame gone stale) or there is
no path. Static transforms never go stale. A transform is a 4 x 4 matrix:

    T = [[R(q), p], [0, 1]],   R(q) for the unit quaternion q = (x, y, z, w)          (F1)
    T_robot<-frame = T_robot<-a T_a<-b ... T_y<-frame                                (F2)
"""

from __future__ import annotations

import bisect
import math
from collections import defaultdict, deque
from collections.abc import Sequence

import numpy as np

__all__ = ["TfBuffer", "matrix"]


def matrix(p: Sequence[float], q: Sequence[float]) -> np.ndarray:
    """Eq. F1: the 4 x 4 transform of translation ``p`` and quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    if not all(math.isfinite(v) for v in (x, y, z, w, *(float(u) for u in p))):
        raise ValueError("a transform with a value that is not a finite number")
    n = x * x + y * y + z * z + w * w
    if not n > 1e-12:
        raise ValueError("a zero-length quaternion")
    s = 2.0 / n
    out = np.eye(4)
    out[:3, :3] = [[1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
                   [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
                   [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]]
    out[:3, 3] = [float(v) for v in p]
    return out


class TfBuffer:
    def __init__(self, *, max_age: float = 0.5) -> None:
        self.max_age = max_age
        self._times: dict[tuple[str, str], list[float]] = defaultdict(list)
        self._mats: dict[tuple[str, str], list[np.ndarray]] = defaultdict(list)
        self._static: dict[tuple[str, str], np.ndarray] = {}
        self._near: dict[str, set[str]] = defaultdict(set)

    def add(self, parent: str, child: str, t: float, transform: np.ndarray, *, static: bool = False) -> None:
        """The pose of ``child`` in ``parent`` from time ``t`` on."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        self._near[parent].add(child)
        self._near[child].add(parent)
        key = (parent, child)
        if static:
            self._static[key] = transform
            return
        times, mats = self._times[key], self._mats[key]
        i = bisect.bisect_right(times, t)
        times.insert(i, t)
        mats.insert(i, transform)

    def forget(self, before: float) -> None:
        """Drop the transforms no lookup at or after ``before`` can use: on each edge those
        before the one in force then, and edges that are stale by then (a person gone)."""
        for key in list(self._times):
            times, mats = self._times[key], self._mats[key]
            if times[-1] < before - self.max_age:
                del self._times[key], self._mats[key]
                parent, child = key
                if key not in self._static and (child, parent) not in self._static \
                        and (child, parent) not in self._times:
                    self._near[parent].discard(child)
                    self._near[child].discard(parent)
                    for f in (parent, child):
                        if not self._near[f]:
                            del self._near[f]
                continue
            i = bisect.bisect_right(times, before) - 1
            if i > 0:
                del times[:i], mats[:i]

    def newest(self, frame: str) -> float | None:
        """The newest stamp of a transform into ``frame`` (None: none received; static: +inf)."""
        return self.stamp_at(frame, math.inf)

    def stamp_at(self, frame: str, t: float) -> float | None:
        """The stamp of the latest transform into ``frame`` at or before ``t`` (static: +inf)."""
        frame = frame.lstrip("/")
        best = None
        for g in self._near.get(frame, ()):
            if (g, frame) in self._static:
                return math.inf
            times = self._times.get((g, frame))
            if times:
                i = bisect.bisect_right(times, t) - 1
                if i >= 0 and (best is None or times[i] > best):
                    best = times[i]
        return best

    def size(self) -> int:
        """How many transforms are held."""
        return len(self._static) + sum(len(t) for t in self._times.values())

    def _edge(self, parent: str, child: str, t: float) -> np.ndarray | None:
        key = (parent, child)
        if key in self._static:
            return self._static[key]
        times = self._times.get(key)
        if not times:
            return None
        i = bisect.bisect_right(times, t) - 1
        if i < 0 or t - times[i] > self.max_age:
            return None
        return self._mats[key][i]

    def lookup(self, target: str, source: str, t: float) -> np.ndarray | None:
        """Eq. F2: T_target<-source at ``t`` (None: no path, or a stale transform on it)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        if target == source:
            return np.eye(4)
        back: dict[str, str | None] = {target: None}
        todo = deque([target])
        while todo and source not in back:
            f = todo.popleft()
            for g in sorted(self._near.get(f, ())):     # sorted: the same path on every run
                if g not in back:
                    back[g] = f
                    todo.append(g)
        if source not in back:
            return None
        out = np.eye(4)
        f = source
        while f != target:      # walk from the source up to the target, composing on the left
            up = back[f]
            assert up is not None
            g = up
            if (g, f) in self._static or (g, f) in self._times:
                step = self._edge(g, f, t)                 # T_g<-f
            else:
                inv = self._edge(f, g, t)                  # T_f<-g, inverted
                step = None if inv is None else np.linalg.inv(inv)
            if step is None:
                return None
            out = step @ out
            f = g
        return out
