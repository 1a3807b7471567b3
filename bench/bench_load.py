"""How long a spec takes to load (parse and load-time proofs) and to compile for stepping,
from 4 to 16 inputs (the documented maximum), optionally beside an earlier revision.

The specs: ``spec/ioi.yaml`` with 0, 4, 8 or 12 more inputs, every forward guard also
requiring a random DNF of them (``tests/test_wide_specs.py::wide_spec_text``, seeds 0-4):
the guards read every input, the hard case for the analysis. For each size, the median
and the largest over the 5 specs of ``parse_spec`` and of ``Program(spec)``, wall time in
one process. With ``--against REV`` the same spec texts are loaded by that revision (laid
out by ``bench/ab_revisions.py``) in a subprocess, each stopped after ``--timeout`` s.

    python bench/bench_load.py [--against REV] [--timeout 60] [--json]

Exits 1 if a 16-input spec takes a second or more to load (the target of issue 12).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from ab_revisions import layout  # noqa: E402
from test_wide_specs import wide_spec_text  # noqa: E402

from ioi_fsm.engine import Program  # noqa: E402
from ioi_fsm.spec import parse_spec  # noqa: E402

EXTRA = (0, 4, 8, 12)
SEEDS = range(5)
TIMED = """
import sys, time
from ioi_fsm.spec import load_spec
t = time.perf_counter(); load_spec(sys.argv[1]); print(time.perf_counter() - t)
"""


def _old(tree: Path, path: Path, timeout: float) -> float | None:
    env = dict(os.environ, PYTHONPATH=str(tree))
    try:
        out = subprocess.run([sys.executable, "-c", TIMED, str(path)], env=env, cwd=tree,
                             capture_output=True, text=True, timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return None
    return float(out.stdout.split()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", metavar="REV", help="also load the specs with this revision")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per spec for REV (default 60)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = layout(args.against, Path(tmp)) if args.against else None
        for extra in EXTRA:
            loads, builds, olds = [], [], []
            for seed in SEEDS:
                text = wide_spec_text(extra, seed)
                t0 = time.perf_counter()
                spec = parse_spec(text, source=f"wide{extra}-{seed}.yaml")
                t1 = time.perf_counter()
                Program(spec)
                t2 = time.perf_counter()
                loads.append(t1 - t0)
                builds.append(t2 - t1)
                if old_tree is not None:
                    path = Path(tmp) / f"wide{extra}-{seed}.yaml"
                    path.write_text(text)
                    olds.append(_old(old_tree, path, args.timeout))
            row = {"inputs": 4 + extra, "load_s": {"median": statistics.median(loads), "max": max(loads)},
                   "program_s": {"median": statistics.median(builds), "max": max(builds)}}
            if old_tree is not None:
                row["against"] = {"rev": args.against, "load_s": olds}
            rows.append(row)
    ok = all(r["load_s"]["max"] < 1.0 for r in rows if r["inputs"] == 16)
    report = {"machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores".strip(),
              "python": platform.python_version(), "specs": rows, "target_met": ok}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"spec load and compile times ({report['machine']}, Python {report['python']}); "
              f"5 specs per size, guards reading every input")
        for r in rows:
            line = (f"  {r['inputs']:2d} inputs: load median {r['load_s']['median']:.3f} s "
                    f"(max {r['load_s']['max']:.3f}), Program median {r['program_s']['median']:.3f} s "
                    f"(max {r['program_s']['max']:.3f})")
            if "against" in r:
                got = r["against"]["load_s"]
                shown = ", ".join(f"{v:.2f}" if v is not None else f">{args.timeout:g}" for v in got)
                line += f"; {r['against']['rev']} load: {shown} s"
            print(line)
        print(f"  target: a 16-input spec loads in under 1 s: {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
