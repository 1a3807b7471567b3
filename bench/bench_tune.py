"""Issue 11's speed targets for tuning, measured side by side in one run:

* the batch evaluation path (``evaluation.batch``) against the online detector, in
  person-frames per CPU second, on the same traces (target: >= 2 M person-frames/s);
* ``ioi tune`` (5-fold cross-validation, the default grid) over an hour of 10 Hz traces with
  two people (the paper's room: 24 sessions of about 2.5 min), wall time on one core
  (target: <= 60 s), with the batch engine and, for the ratio, the online one.

    python bench/bench_tune.py [--repeat 5] [--json] [--skip-online-tune]

The numba compilation (cached on disk after the first run) is timed apart.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm import Program  # noqa: E402
from ioi_fsm.perception.detectors.detector import Detector  # noqa: E402
from ioi_fsm.perception.evaluation import batch  # noqa: E402
from ioi_fsm.perception.learning.tune import Evaluator, Objective, load_traces, tune  # noqa: E402
from ioi_fsm.perception.runner import Runner  # noqa: E402
from ioi_fsm.perception.simulation.simulator import make_suite, write_suite  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--skip-online-tune", action="store_true", help="do not time ioi tune online")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_suite(tmp, make_suite(5, sessions=24), noise="paper")
        traces = load_traces(paths)
    hours = sum(t.duration for t in traces) / 3600
    program = Program(builtin_spec("ioi"))
    layout = Detector(program).layout
    t0 = time.process_time()
    packed = [batch.pack(t.frames) for t in traces]
    pack_s = time.process_time() - t0
    pf = sum(p.person_frames for p in packed)
    tabs = batch.tables(program)
    t0 = time.perf_counter()
    batch.detect(packed[0], program, layout, tabs)   # compiles, or loads the cache
    compile_s = time.perf_counter() - t0
    rates_b, rates_o = [], []
    for _ in range(args.repeat):   # alternately, so that both see the same machine state
        t0 = time.process_time()
        for p in packed:
            batch.detect(p, program, layout, tabs)
        rates_b.append(pf / (time.process_time() - t0))
        t0 = time.process_time()
        for tr in traces:
            Runner().run(tr, [Detector(program)])  # type: ignore[arg-type]
        rates_o.append(pf / (time.process_time() - t0))
    f1 = Objective.parse("f1")
    make = lambda p: builtin_spec("ioi", params=p)  # noqa: E731
    t0 = time.perf_counter()
    ev = Evaluator(traces, make, engine="batch")
    rep = tune(ev, f1, folds=5)
    tune_b = time.perf_counter() - t0
    tune_o = None
    if not args.skip_online_tune:
        t0 = time.perf_counter()
        rep_o = tune(Evaluator(traces, make, engine="online"), f1, folds=5)
        tune_o = time.perf_counter() - t0
        assert rep_o.chosen == rep.chosen and rep_o.folds == rep.folds  # the same answer
    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                      f"Python {platform.python_version()}",
           "hours": round(hours, 3), "traces": len(traces), "person_frames": pf,
           "pack_s": round(pack_s, 3), "first_call_s": round(compile_s, 2),
           "batch_pf_per_s": round(statistics.median(rates_b)),
           "online_pf_per_s": round(statistics.median(rates_o)),
           "speedup": round(statistics.median(rates_b) / statistics.median(rates_o), 1),
           "tune_batch_s": round(tune_b, 1), "tune_online_s": None if tune_o is None else round(tune_o, 1),
           "tune_runs": rep.evaluations}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['hours']:.2f} h of 10 Hz traces with two people ({pf:,} person-frames, "
              f"{len(traces)} traces)")
        print(f"batch path: {out['batch_pf_per_s'] / 1e6:.2f} M person-frames per CPU s (median of "
              f"{args.repeat}); online: {out['online_pf_per_s'] / 1e6:.2f} M; {out['speedup']}x")
        print(f"first call (numba compile or cache load): {compile_s:.2f} s; packing: {pack_s:.2f} s")
        print(f"ioi tune, 5 folds, default grid: {tune_b:.1f} s with the batch engine "
              f"({rep.evaluations} settings)"
              + ("" if tune_o is None else f", {tune_o:.1f} s online (the same settings)"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
