"""The three detectors across noise levels and seeds (``ioi compare --sweep --seeds A-B``):
for each level and seed, one simulated suite (the paper's room at ``k`` times its 'paper'
noise, or the home family at a named level) with the three detectors in lockstep; then the
mean +- sd over the seeds of each detector's scores, and on how many seeds the filtered
detector is within 0.01 of the deterministic one or better."""

from __future__ import annotations

import statistics
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .evaluate import DETECTORS, compare_files

__all__ = ["sweep_seeds", "KEYS"]

KEYS = ("f1", "precision", "recall", "latency_median_s", "false_alarms_per_hour")


def _suite(family: str, level: Any, seed: int, sessions: int) -> list[Any]:
    if family == "home":
        from ..simulation.family import make_family
        return make_family(seed, episodes=sessions, level=str(level))
    from ..simulation.simulator import SensorModel, make_suite
    return make_suite(seed, sessions=sessions, sensors=SensorModel().scaled(float(level)))


def sweep_seeds(spec: Any, *, family: str, levels: Sequence[Any], seeds: Sequence[int], sessions: int = 10,
                params: Any = None, cfg: Any = None, tolerance: float = 1.0,
                on_step: Callable[[Any, int], None] | None = None) -> list[dict[str, Any]]:
    """One row per (level, detector): the mean and sd over ``seeds`` of each of ``KEYS``
    (``<key>`` and ``<key>_sd``), every seed's F1 (``per_seed``), and for the filtered
    detector ``seeds_within_0.01`` (seeds on which its F1 >= the deterministic one's - 0.01)."""
    from ..simulation.simulator import write_suite
    per: dict[tuple[Any, str], list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory(prefix="ioi-sweep-") as tmp:
        for level in levels:
            for seed in seeds:
                if on_step is not None:
                    on_step(level, seed)
                folder = Path(tmp) / f"{level}_{seed}"
                paths = write_suite(folder, _suite(family, level, seed, sessions), noise=str(level))
                for row in compare_files(paths, spec, params=params, cfg=cfg, tolerance=tolerance):
                    per.setdefault((level, row["detector"]), []).append(row)
                for p in paths:
                    p.unlink()
    out = []
    for level in levels:
        det_f1 = [r["f1"] for r in per[(level, "deterministic")]]
        for name in DETECTORS:
            rows = per[(level, name)]
            agg: dict[str, Any] = {"noise": level, "detector": name, "seeds": len(rows)}
            for key in KEYS:
                xs = [r[key] for r in rows if r[key] is not None]
                agg[key] = statistics.fmean(xs) if xs else None
                agg[key + "_sd"] = statistics.stdev(xs) if len(xs) > 1 else None
            agg["per_seed"] = [r["f1"] for r in rows]
            if name == "filtered":
                agg["seeds_within_0.01"] = sum(1 for f, d in zip(agg["per_seed"], det_f1)
                                               if f is not None and d is not None and f >= d - 0.01)
            out.append(agg)
    return out
