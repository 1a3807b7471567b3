"""Before and after, side by side: the evaluation and detector benchmarks of an earlier
revision and of this working tree, run alternately on this machine.

    python bench/ab_revisions.py REV [--rounds 3] [--json]

REV (a commit, e.g. the one before a change) is checked out into a temporary folder and laid
out as the installed package is (perception/ as ioi_fsm.perception, ...), so that both trees
run in this venv. Each round runs bench_eval.py and bench_bayes.py (--json) in the earlier
tree, then in this one; the table gives the best of the rounds for each figure (the
benchmarks already take the best or the median of several runs inside). Nothing is written
outside the temporary folder. The figures are read off the scripts' printed reports, which
have kept their wording.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# figure: (bench script, pattern in its printed report, better when "higher" or "lower")
FIGURES = {
    "eval, person-frames per CPU s (median)": ("bench_eval.py", r"median ([\d,]+) person-frames", "higher"),
    "deterministic detector, us per person-frame": ("bench_bayes.py", r"deterministic ([\d.]+) us", "lower"),
    "filtered detector, us per person-frame": ("bench_bayes.py", r"filtered ([\d.]+) us", "lower"),
    "joint detector, us per person-frame": ("bench_bayes.py", r"joint ([\d.]+) us", "lower"),
    "ioi eval alone, CPU s": ("bench_bayes.py", r"deterministic alone ([\d.]+) s", "lower"),
    "ioi compare, CPU s": ("bench_bayes.py", r"\(ioi compare\) ([\d.]+) s", "lower"),
    "compare / eval ratio": ("bench_bayes.py", r": ([\d.]+)x \(target", "lower"),
}


def layout(rev: str, into: Path) -> Path:
    """The tree of ``rev`` as the installed package lays it out."""
    src = into / "src"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(src), rev], check=True)
    try:
        pkg = into / "pkg"
        shutil.copytree(src / "ioi_fsm", pkg / "ioi_fsm")
        for folder, name in (("perception", "perception"), ("adapters", "adapters"), ("spec", "specs")):
            if (src / folder).is_dir():
                shutil.copytree(src / folder, pkg / "ioi_fsm" / name, dirs_exist_ok=True)
        shutil.copytree(src / "spec", pkg / "spec")
        shutil.copytree(src / "bench", pkg / "bench")
        return pkg
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(src)], check=True)


def run(tree: Path, script: str, pythonpath: str | None) -> str:
    """The report a bench script prints (both trees print the same lines)."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, str(tree / "bench" / script)], cwd=tree, env=env,
                         capture_output=True, text=True)
    if "person-frames" not in out.stdout:
        raise SystemExit(f"{tree}/bench/{script} failed:\n{out.stderr[-2000:]}")
    return out.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the earlier revision (a commit or a branch)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="ioi-ab-") as tmp:
        old = layout(args.rev, Path(tmp))
        best: dict[str, dict[str, float]] = {"before": {}, "after": {}}
        for k in range(args.rounds):
            for side, tree, path in (("before", old, str(old)), ("after", ROOT, None)):
                print(f"round {k + 1}/{args.rounds}: {side}", file=sys.stderr)
                got = {script: run(tree, script, path) for script in ("bench_eval.py", "bench_bayes.py")}
                for name, (script, pattern, better) in FIGURES.items():
                    m = re.search(pattern, got[script])
                    if m is None:
                        continue
                    v = float(m.group(1).replace(",", ""))
                    cur = best[side].get(name)
                    if cur is None or (v > cur if better == "higher" else v < cur):
                        best[side][name] = v
    if args.json:
        print(json.dumps({"rev": args.rev, "rounds": args.rounds, **best}))
        return 0
    print(f"{'best of ' + str(args.rounds) + ' rounds':46}{'before (' + args.rev[:10] + ')':>22}{'after':>12}"
          f"{'change':>10}")
    for name in FIGURES:
        b, a = best["before"].get(name), best["after"].get(name)
        if b is None or a is None:
            continue
        print(f"{name:46}{b:>22.4g}{a:>12.4g}{(a / b - 1) * 100:>+9.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
