"""Before and after, in instructions: the CPU instructions each detector takes on the same
frames, counted by valgrind's callgrind (repeatable, whatever else the machine is doing),
in an earlier revision's tree and in this one.

    python bench/count_instructions.py REV [--traces 4]

The frames are the first N traces of the documented suite (``ioi simulate`` defaults),
read before counting starts to matter: each count is that of a run with the detector minus
that of the same run without it, with PYTHONHASHSEED=0. Needs valgrind (Debian's package).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ab_revisions import ROOT, layout  # noqa: E402

RUN = r"""
import glob, sys
from ioi_fsm import Program, builtin_spec
try:  # this tree's names, then the earlier ones
    from ioi_fsm.perception.detectors.detector import Detector, filtered_detector as Filtered
    from ioi_fsm.perception.detectors.joint import JointDetector as Joint
    from ioi_fsm.perception.io.trace import TraceReader
except ImportError:
    from ioi_fsm.perception.detector import Detector
    from ioi_fsm.perception.bayes_detectors import FilteredDetector as Filtered, JointDetector as Joint
    from ioi_fsm.perception.trace import TraceReader
frames = [list(TraceReader(p)) for p in sorted(glob.glob(sys.argv[1] + "/*.jsonl"))[:int(sys.argv[2])]]
program = Program(builtin_spec("ioi"))
make = {"deterministic": Detector, "filtered": Filtered, "joint": Joint, "none": None}[sys.argv[3]]
if make is not None:
    for fr in frames:
        d = make(program)
        for t, persons, sounds in fr:
            d.process(t, persons, sounds)
"""
DETECTORS = ("deterministic", "filtered", "joint")


def count(tree: Path, pythonpath: str | None, suite: Path, traces: int, which: str, script: Path) -> int:
    env = dict(os.environ, PYTHONHASHSEED="0")
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
                          str(script), str(suite), str(traces), which], cwd=tree, env=env,
                         capture_output=True, text=True)
    m = re.search(r"Collected : (\d+)", out.stderr)
    if m is None:
        raise SystemExit(f"callgrind failed:\n{out.stderr[-2000:]}")
    return int(m.group(1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the earlier revision")
    ap.add_argument("--traces", type=int, default=4)
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (apt-get install valgrind)", file=sys.stderr)
        return 3
    with tempfile.TemporaryDirectory(prefix="ioi-instr-") as tmp:
        old = layout(args.rev, Path(tmp))
        suite, script = Path(tmp) / "suite", Path(tmp) / "run.py"
        script.write_text(RUN)
        subprocess.run([sys.executable, "-m", "ioi_fsm.cli", "simulate", "-o", str(suite)], check=True,
                       capture_output=True, cwd=ROOT)
        rows = {}
        for side, tree, path in (("before", old, str(old)), ("after", ROOT, None)):
            base = count(tree, path, suite, args.traces, "none", script)
            rows[side] = {d: count(tree, path, suite, args.traces, d, script) - base for d in DETECTORS}
    print(f"{'instructions, first ' + str(args.traces) + ' traces':34}{'before (' + args.rev[:10] + ')':>22}"
          f"{'after':>16}{'change':>10}")
    for d in DETECTORS:
        b, a = rows["before"][d], rows["after"][d]
        print(f"{d + ' detector':34}{b:>22,}{a:>16,}{(a / b - 1) * 100:>+9.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
