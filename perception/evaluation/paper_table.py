"""Table 1 of the paper in simulation: AV-IoI against Full-IoI on the same simulated suites,
over many seeds (a mean +- sd, never one seed)."""

from __future__ import annotations

import functools
import statistics
import tempfile
from collections.abc import Callable, Sequence
from typing import Any

from ioi_fsm import Program, Spec

from ..detectors.detector import Detector
from ..frontend.config import PerceptionConfig
from ..simulation.simulator import NOISE_LEVELS, make_suite, write_suite
from .evaluate import evaluate_files
from .matching import Scores

__all__ = ["paper_table", "PAPER_TABLE"]

# Table 1 of Yun et al.: (precision, recall, F-measure) in percent
PAPER_TABLE = {"AV-IoI": (82.35, 70.0, 75.68), "Full-IoI": (86.36, 95.0, 90.48)}


def _one_seed(seed: int, *, sessions: int, per_type: int, noise: str, cfg: PerceptionConfig,
              tolerance: float, specs: dict[str, Spec]) -> tuple[dict[str, Scores], dict[str, int], float]:
    """Every spec on the suite of one seed, written to and read back from trace files:
    (scores by spec, ground-truth intervals by kind, minutes)."""
    suite = make_suite(seed, sessions=sessions, per_type=per_type, sensors=NOISE_LEVELS[noise])
    rows = {}
    with tempfile.TemporaryDirectory(prefix="ioi-suite-") as tmp:
        paths = write_suite(tmp, suite, noise=noise)
        for name, spec in specs.items():
            make = functools.partial(Detector, Program(spec), config=cfg)
            rows[name] = evaluate_files(paths, make, tolerance=tolerance)
    kinds: dict[str, int] = {}
    for sess in suite:
        for _p, _a, _b, k in sess.truths_true:
            kinds[k] = kinds.get(k, 0) + 1
    return rows, kinds, sum(sess.duration for sess in suite) / 60


def _spread(values: Sequence[float | None]) -> dict[str, float | None]:
    """Mean and sample standard deviation (and range) over seeds, of the values defined."""
    xs = [v for v in values if v is not None]
    if not xs:
        return {"mean": None, "sd": None, "min": None, "max": None, "seeds": 0}
    return {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0,
            "min": min(xs), "max": max(xs), "seeds": len(xs)}


def paper_table(*, seeds: Sequence[int] = tuple(range(1, 21)), sessions: int = 10, per_type: int = 2,
                noise: str = "paper", cfg: PerceptionConfig | None = None, tolerance: float = 1.0,
                specs: dict[str, Spec] | None = None, on_seed: Callable[[int], None] | None = None
                ) -> dict[str, Any]:
    """Both detectors on the same simulated suites, one per seed: the scores of each seed,
    their mean +- sd over the seeds (``summary``), and the scores pooled over every seed
    (``rows``)."""
    from ioi_fsm import builtin_spec

    from ..frontend.settings_file import PRESETS
    if specs is None:  # the shipped specs with the paper preset's extension parameters
        specs = {}
        for label, name in (("AV-IoI", "av_ioi"), ("Full-IoI", "ioi")):
            declared = {p.name for p in builtin_spec(name).parameters}
            specs[label] = builtin_spec(name, params={k: v for k, v in PRESETS["paper"].spec_params.items()
                                                      if k in declared})
    cfg = cfg or PerceptionConfig.paper()
    pooled = {name: Scores() for name in specs}
    per_seed: list[dict[str, Any]] = []
    kinds_total: dict[str, int] = {}
    minutes = 0.0
    for seed in seeds:
        if on_seed is not None:
            on_seed(seed)
        rows, kinds, mins = _one_seed(seed, sessions=sessions, per_type=per_type, noise=noise, cfg=cfg,
                                      tolerance=tolerance, specs=specs)
        for name, sc in rows.items():
            pooled[name].merge(sc)
        per_seed.append({"seed": seed, "rows": {name: sc.to_json() for name, sc in rows.items()}})
        for k, v in kinds.items():
            kinds_total[k] = kinds_total.get(k, 0) + v
        minutes += mins
    summary: dict[str, dict[str, Any]] = {}
    for name in specs:
        seed_rows = [r["rows"][name] for r in per_seed]
        summary[name] = {key: _spread([row[key] for row in seed_rows])
                         for key in ("precision", "recall", "f1", "fp", "false_alarms_per_hour")}
        for kind in sorted(kinds_total):
            summary[name][f"recall_{kind}"] = _spread([row["recall_by_kind"].get(kind) for row in seed_rows])
    return {"suite": {"seeds": list(seeds), "sessions": sessions, "per_type": per_type, "noise": noise,
                      "truths": kinds_total, "minutes": round(minutes, 1)},
            "summary": summary, "rows": {name: sc.to_json() for name, sc in pooled.items()},
            "per_seed": per_seed,
            "paper": {k: dict(zip(("precision", "recall", "f1"), v)) for k, v in PAPER_TABLE.items()}}
