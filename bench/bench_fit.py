"""How long ``ioi fit`` takes on an hour of traces, and its parts.

The traces: an hour of the paper's room at its 'paper' noise (24 sessions of about 2.5 min,
10 Hz, two people, with ground truth and cue truths), as ``bench/bench_tune.py`` uses.
Measured, wall time on one core, in one run: reading the traces; counting the cue models
against the cue truths (``--no-calibrate``); the whole fit (counting, the decision's
calibration, the joint threshold's); and, for comparison, EM on the same traces with the cue
truths taken out (4 starts, the default 60,000 frames per cue).

    python bench/bench_fit.py [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm import Program  # noqa: E402
from ioi_fsm.perception.learning.fit import fit_traces  # noqa: E402
from ioi_fsm.perception.learning.tune import load_traces  # noqa: E402
from ioi_fsm.perception.simulation.simulator import make_suite, write_suite  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    program = Program(builtin_spec("ioi"))
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_suite(tmp, make_suite(7, sessions=24))
        t0 = time.perf_counter()
        traces = load_traces(paths)
        read_s = time.perf_counter() - t0
    hours = sum(t.duration for t in traces) / 3600
    pf = sum(len(f[1]) for t in traces for f in t.frames)
    timings = {"read_s": read_s}
    for name, kw, data in (("count_s", {"calibrate": False}, traces),
                           ("fit_s", {}, traces),
                           ("em_s", {"calibrate": False},
                            [type(t)(t.name, t.frames, t.truths, t.duration) for t in traces])):
        t0 = time.perf_counter()
        params = fit_traces(data, program=program, **kw)
        timings[name] = time.perf_counter() - t0
        if name == "fit_s":
            decision = params.notes.get("decision")
    out = {"hours": round(hours, 3), "traces": len(traces), "person_frames": pf,
           **{k: round(v, 2) for k, v in timings.items()}, "decision": decision,
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                      f"Python {platform.python_version()}"}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['hours']:.2f} h, {len(traces)} traces, {pf:,} person-frames ({out['machine']})")
        print(f"  read {out['read_s']:.1f} s; counting {out['count_s']:.1f} s; whole fit "
              f"{out['fit_s']:.1f} s ({decision}); EM instead of counting {out['em_s']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
