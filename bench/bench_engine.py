"""Benchmark: the core engine against the transitions adapter on one observation stream.

Measures, in one run on this machine:
  * per-step cost of ``Machine.step`` (the core engine) on spec/ioi.yaml;
  * per-step cost of the ``transitions``-library build of the same spec;
  * their ratio;
  * per-person-step cost of the robot-level ``Robot.step`` with 4 people in view;
  * wall time of the command ``ioi verify spec/ioi.yaml`` (process start included).

Per-step figures are the median (and 90th percentile) over batches of 1,000 steps of the
mean cost per step in the batch; timing a single 0.5 us step directly would measure the
clock instead. Usage: python bench/bench_engine.py [--steps N] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path

from ioi_fsm import Machine, Program, Robot, load_spec
from ioi_fsm.adapters.transitions_machine import TransitionsIoI

ROOT = Path(__file__).resolve().parent.parent
BATCH = 1000


def stream(n: int, seed: int = 7) -> list[int]:
    """A person's inputs at 10 Hz: long stretches of one valuation, changing now and then,
    weighted like a living room (mostly tracked, sometimes facing, rarely speaking)."""
    rng = random.Random(seed)
    out, bits = [], 0b0100
    while len(out) < n:
        h = rng.random() < 0.95
        f = h and rng.random() < 0.4
        s = h and rng.random() < 0.15
        bits = s | f << 1 | h << 2 | (rng.random() < 0.02) << 3
        out += [bits] * rng.randint(1, 60)
    return out[:n]


def per_step(step, obs: list[int], dt: float = 0.1) -> tuple[float, float]:
    """(median, p90) over batches of the mean seconds per step."""
    costs = []
    k = 0
    for start in range(0, len(obs) - BATCH + 1, BATCH):
        chunk = obs[start:start + BATCH]
        t0 = time.perf_counter()
        for b in chunk:
            step(k * dt, b)
            k += 1
        costs.append((time.perf_counter() - t0) / BATCH)
    costs.sort()
    return statistics.median(costs), costs[int(0.9 * (len(costs) - 1))]


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300_000, help="engine steps (default 300000)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()

    spec = load_spec(ROOT / "spec" / "ioi.yaml")
    prog = Program(spec)
    obs = stream(args.steps)
    say = (lambda *a: None) if args.json else print

    say(f"machine: {cpu_name()}, Python {platform.python_version()}, {platform.system()}")
    say(f"stream: {len(obs)} steps of one person at 10 Hz; spec spec/ioi.yaml")
    engine = Machine(prog, person="p")
    per_step(engine.step, obs[: 20 * BATCH])  # warm up
    engine = Machine(prog, person="p")
    e_med, e_p90 = per_step(engine.step, obs)
    say(f"core engine      : median {e_med * 1e6:.3f} us/step (p90 {e_p90 * 1e6:.3f})")

    n_tr = min(len(obs), 60_000)
    other = TransitionsIoI(spec, person="p")
    t_med, t_p90 = per_step(other.step, obs[:n_tr])
    say(f"transitions lib  : median {t_med * 1e6:.3f} us/step (p90 {t_p90 * 1e6:.3f}) "
        f"on the first {n_tr} steps")
    again = Machine(prog, person="p")
    e2_med, _ = per_step(again.step, obs[:n_tr])  # same steps, same run, for the ratio
    ratio = t_med / e2_med
    say(f"ratio            : the engine is {ratio:.1f}x faster on the same {n_tr} steps "
        f"(engine {e2_med * 1e6:.3f} us/step there)")

    # robot level: 4 people, their streams offset
    people = {f"p{i}": stream(args.steps // 4, seed=100 + i) for i in range(4)}
    robot = Robot(prog)
    frames = [{pid: s[k] for pid, s in people.items()} for k in range(args.steps // 4)]
    t0 = time.perf_counter()
    for k, fr in enumerate(frames):
        robot.step(k * 0.1, fr)
    r_cost = (time.perf_counter() - t0) / (len(frames) * 4)
    say(f"robot, 4 people  : {r_cost * 1e6:.3f} us per person-step (mean over {len(frames)} frames)")

    exe = Path(sys.executable).parent / "ioi"
    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([str(exe), "verify", str(ROOT / "spec" / "ioi.yaml")], check=True,
                       capture_output=True)
        walls.append(time.perf_counter() - t0)
    v_med = statistics.median(walls)
    say(f"ioi verify spec/ioi.yaml: median {v_med:.2f} s wall over 5 runs (min {min(walls):.2f})")

    targets = {"engine_median_le_1us": e_med <= 1e-6, "ratio_ge_10": ratio >= 10,
               "verify_lt_2s": v_med < 2.0}
    say("targets: " + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in targets.items()))
    if args.json:
        print(json.dumps({"cpu": cpu_name(), "python": platform.python_version(),
                          "steps": len(obs), "engine_median_us": e_med * 1e6,
                          "engine_p90_us": e_p90 * 1e6, "transitions_median_us": t_med * 1e6,
                          "transitions_p90_us": t_p90 * 1e6, "ratio": ratio,
                          "robot_us_per_person_step": r_cost * 1e6, "verify_wall_s": v_med,
                          "targets": targets}, indent=2))
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
