"""Table 1 of the paper in simulation: AV-IoI against Full-IoI on the same simulated suite."""

from __future__ import annotations

import functools
import tempfile
from typing import Any

from ioi_fsm import Program, Spec

from ..detectors.detector import Detector
from ..frontend.config import PerceptionConfig
from ..simulation.simulator import NOISE_LEVELS, make_suite, write_suite
from .evaluate import evaluate_files

__all__ = ["paper_table", "PAPER_TABLE"]

# Table 1 of Yun et al.: (precision, recall, F-measure) in percent
PAPER_TABLE = {"AV-IoI": (82.35, 70.0, 75.68), "Full-IoI": (86.36, 95.0, 90.48)}


def paper_table(*, seed: int = 1, sessions: int = 10, per_type: int = 2, noise: str = "paper",
                cfg: PerceptionConfig | None = None, tolerance: float = 1.0,
                specs: dict[str, Spec] | None = None) -> dict[str, Any]:
    """Both detectors on the same simulated suite, written to and read back from trace files."""
    from ioi_fsm import builtin_spec

    specs = specs or {"AV-IoI": builtin_spec("av_ioi"), "Full-IoI": builtin_spec("ioi")}
    cfg = cfg or PerceptionConfig()
    suite = make_suite(seed, sessions=sessions, per_type=per_type, sensors=NOISE_LEVELS[noise])
    rows = {}
    with tempfile.TemporaryDirectory(prefix="ioi-suite-") as tmp:
        paths = write_suite(tmp, suite, noise=noise)
        for name, spec in specs.items():
            program = Program(spec)
            make = functools.partial(Detector, program, config=cfg)
            scores = evaluate_files(paths, make, tolerance=tolerance)
            rows[name] = scores.to_json()
    kinds: dict[str, int] = {}
    for s in suite:
        for _p, _a, _b, k in s.truths_true:
            kinds[k] = kinds.get(k, 0) + 1
    return {"suite": {"seed": seed, "sessions": sessions, "per_type": per_type, "noise": noise,
                      "truths": kinds, "minutes": round(sum(s.duration for s in suite) / 60, 1)},
            "rows": rows, "paper": {k: dict(zip(("precision", "recall", "f1"), v))
                                    for k, v in PAPER_TABLE.items()}}
