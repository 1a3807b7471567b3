"""Evaluation: event-level matching of IoI detections against ground-truth intervals.

A detection of person p at time t is a true positive when it falls in a ground-truth
interval of p, from the interval's start to its end plus ``tolerance`` (default 1.0 s).
Each interval and each detection matches at most once; unmatched detections are false
positives, unmatched intervals false negatives. Matching takes detections in time order
and gives each the open interval (of that person, containing it) that ends first, which
is a maximum matching for points against intervals. Latency is detection time minus the
interval's start; where a recording has cue truths, an audio-path detection's latency can also
be counted from its evidence (``evidence_time``: the first moment within the interval at
which the person truly speaks and truly faces the robot at once), the earliest any detector
of the audio path could answer.

Where a detector exposes a per-frame score (the probabilistic detectors do), the
frame-level AUROC is computed too: every person-frame is labelled positive when it lies
inside one of that person's intervals.
"""

from __future__ import annotations

import itertools
import math
import statistics
from bisect import bisect_right
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..frame import Detection, Truth

__all__ = ["Detection", "Matching", "Scores", "match", "auroc", "percentile", "label_frames",
           "evidence_time", "KEYS"]

KEYS = ("precision", "recall", "f1", "tp", "fp", "fn", "latency_median_s", "latency_p90_s",
        "false_alarms_per_hour")


@dataclass(frozen=True)
class Matching:
    tp: list[tuple[Detection, Truth]]
    fp: list[Detection]
    fn: list[Truth]


def match(detections: Iterable[Detection], truths: Iterable[Truth], *, tolerance: float = 1.0) -> Matching:
    by_person: dict[str, list[Truth]] = {}
    for tr in truths:
        by_person.setdefault(tr.person, []).append(tr)
    used: set[int] = set()
    tp: list[tuple[Detection, Truth]] = []
    fp: list[Detection] = []
    for d in sorted(detections, key=lambda d: (d.t, d.person)):
        open_ = [tr for tr in (by_person.get(d.person, ()) if d.person is not None else ())
                 if id(tr) not in used and tr.start <= d.t <= tr.end + tolerance]
        if open_:
            best = min(open_, key=lambda tr: (tr.end, tr.start))
            used.add(id(best))
            tp.append((d, best))
        else:
            fp.append(d)
    fn = [tr for trs in by_person.values() for tr in trs if id(tr) not in used]
    return Matching(tp, fp, sorted(fn, key=lambda tr: (tr.start, tr.person)))


def evidence_time(cues: Iterable[Any], person: str, start: float, end: float) -> float | None:
    """The first moment of [start, end] at which ``person`` truly speaks and truly faces the
    robot at once (their cue truths of s and f), or None if never."""
    s: list[tuple[float, float]] = []
    f: list[tuple[float, float]] = []
    for c in cues:
        if c.person == person and c.input in ("s", "f"):
            (s if c.input == "s" else f).append((c.start, c.end))
    both = [max(a0, b0, start) for a0, a1 in s for b0, b1 in f if max(a0, b0, start) <= min(a1, b1, end)]
    return min(both) if both else None


def percentile(values: Sequence[float], q: float) -> float | None:
    """Linear-interpolation percentile (numpy's default), None for no values."""
    if not values:
        return None
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def auroc(scores: Sequence[float], labels: Sequence[bool]) -> float | None:
    """Area under the ROC curve (Mann-Whitney U with ties counted half); None without both classes.

    U = R_pos - n_pos (n_pos + 1) / 2, R_pos the sum of the positives' ranks (a tied block of
    scores shares its average rank); AUROC = U / (n_pos n_neg)."""
    total = Counter(scores)                                   # frames per distinct score
    positive = Counter(itertools.compress(scores, labels))    # positive frames per score
    n_pos = sum(positive.values())
    n_neg = len(scores) - n_pos
    if n_pos == 0 or n_neg == 0:
        return None
    rank_sum = 0.0
    below = 0  # frames with a lower score
    for v in sorted(total):
        n = total[v]
        k = positive.get(v)
        if k:
            rank_sum += k * (below + (n + 1) / 2)  # the block's average 1-based rank
        below += n
    return (rank_sum - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg)


@dataclass
class Scores:
    """Totals over one or many traces."""
    tp: int = 0
    fp: int = 0
    fn: int = 0
    latencies: list[float] = field(default_factory=list)
    duration_s: float = 0.0
    frames: int = 0
    person_frames: int = 0
    traces: int = 0
    skipped_lines: int = 0
    by_kind: dict[str, list[int]] = field(default_factory=dict)   # kind -> [detected, total]
    frame_scores: list[float] = field(default_factory=list)
    frame_labels: list[bool] = field(default_factory=list)

    def add(self, m: Matching) -> None:
        self.tp += len(m.tp)
        self.fp += len(m.fp)
        self.fn += len(m.fn)
        self.latencies += [d.t - tr.start for d, tr in m.tp]
        for _d, tr in m.tp:
            self.by_kind.setdefault(tr.kind, [0, 0])[0] += 1
            self.by_kind[tr.kind][1] += 1
        for tr in m.fn:
            self.by_kind.setdefault(tr.kind, [0, 0])[1] += 1

    def merge(self, other: Scores) -> None:
        """Add another set of totals (e.g. of other traces) to these."""
        self.tp += other.tp
        self.fp += other.fp
        self.fn += other.fn
        self.latencies += other.latencies
        self.duration_s += other.duration_s
        self.frames += other.frames
        self.person_frames += other.person_frames
        self.traces += other.traces
        self.skipped_lines += other.skipped_lines
        for kind, (hit, total) in other.by_kind.items():
            mine = self.by_kind.setdefault(kind, [0, 0])
            mine[0] += hit
            mine[1] += total
        self.frame_scores += other.frame_scores
        self.frame_labels += other.frame_labels

    @property
    def precision(self) -> float | None:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else None

    @property
    def recall(self) -> float | None:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else None

    @property
    def f1(self) -> float | None:
        """2 TP / (2 TP + FP + FN): 0 for a detector that found none of the truths (even with
        no detection at all, when precision is undefined); None only with nothing to count."""
        p, r = self.precision, self.recall
        if p is None or r is None:   # no detection (p) or no truth (r)
            return 0.0 if self.fn and not self.tp else None
        return 2 * p * r / (p + r) if p + r else 0.0

    def to_json(self) -> dict[str, Any]:
        hours = self.duration_s / 3600
        lat = self.latencies
        out: dict[str, Any] = {
            "precision": self.precision, "recall": self.recall, "f1": self.f1,
            "tp": self.tp, "fp": self.fp, "fn": self.fn,
            "latency_median_s": statistics.median(lat) if lat else None,
            "latency_p90_s": percentile(lat, 90),
            "false_alarms_per_hour": self.fp / hours if hours > 0 else None,
            "frame_auroc": auroc(self.frame_scores, self.frame_labels) if self.frame_scores else None,
            "recall_by_kind": {k: v[0] / v[1] for k, v in sorted(self.by_kind.items()) if v[1]},
            "traces": self.traces, "frames": self.frames, "person_frames": self.person_frames,
            "duration_s": self.duration_s, "skipped_lines": self.skipped_lines,
        }
        return out


def label_frames(scored: Iterable[tuple[float, str, float]], truths: Iterable[Truth]
                 ) -> tuple[list[float], list[bool]]:
    """(scores, labels) for frame-level AUROC: a person-frame is positive inside one of that
    person's ground-truth intervals (ends included)."""
    spans: dict[str, tuple[list[float], list[float]]] = {}  # person -> merged (starts, ends)
    for tr in sorted(truths, key=lambda tr: tr.start):
        starts, ends = spans.setdefault(tr.person, ([], []))
        if ends and tr.start <= ends[-1]:
            ends[-1] = max(ends[-1], tr.end)
        else:
            starts.append(tr.start)
            ends.append(tr.end)
    scores, labels = [], []
    none: tuple[list[float], list[float]] = ([], [])
    for t, pid, v in scored:
        starts, ends = spans.get(pid, none)
        i = bisect_right(starts, t) - 1  # the last interval that starts at or before t
        scores.append(v)
        labels.append(i >= 0 and t <= ends[i])
    return scores, labels
