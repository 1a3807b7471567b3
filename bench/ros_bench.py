"""What the ROS latency benchmarks share (bench_ros1.py, bench_ros2.py): the options, the
frames' pacing and the moving heads, the node's CPU from /proc, latency statistics, stopping
the processes and the report."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def options(doc: str) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="measured span (default 30)")
    ap.add_argument("--people", type=int, default=5)
    ap.add_argument("--rate", type=float, default=30.0)
    ap.add_argument("--json", action="store_true")
    return ap.parse_args()


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Pacer:
    """Frames at ``rate`` Hz for ``warm`` + ``seconds`` s: ``frames()`` yields (k, measuring),
    measuring (also ``self.measuring``) once the warm-up is over; ``cpu`` is then the share of
    a core that process ``pid`` used while measuring. Between frames it sleeps, or calls
    ``idle(due)``, which must return by the monotonic time ``due``."""

    def __init__(self, rate: float, seconds: float, pid: int, *, warm: float = 5.0) -> None:
        self.period, self.span, self.warm, self.pid = 1.0 / rate, warm + seconds, warm, pid
        self.sent = 0
        self.measuring = False
        self._cpu0: float | None = None
        self._wall0 = 0.0

    def frames(self, idle: Callable[[float], None] | None = None) -> Iterator[tuple[int, bool]]:
        start = time.monotonic()
        k = 0
        while (now := time.monotonic()) - start <= self.span:
            self.measuring = now - start > self.warm
            if self.measuring and self._cpu0 is None:
                self._cpu0, self._wall0 = cpu_seconds(self.pid), now
            yield k, self.measuring
            k += 1
            self.sent = k
            due = start + k * self.period
            if idle is not None:
                idle(due)
            else:
                time.sleep(max(0.0, due - time.monotonic()))

    @property
    def cpu(self) -> float:
        if self._cpu0 is None:
            return math.nan
        return (cpu_seconds(self.pid) - self._cpu0) / (time.monotonic() - self._wall0)


def face_poses(ids: list[str], k: int, period: float) -> list[tuple[str, tuple[float, float, float],
                                                                  tuple[float, float, float, float]]]:
    """Frame ``k``'s heads: (id, position, orientation quaternion) of people on a circle 2 m
    ahead, each turning to and fro through +-60 deg at its own pace."""
    from ioi_fsm.adapters.ros4hri_frames import face_quaternion
    out = []
    for j, pid in enumerate(ids):
        a = 2 * math.pi * j / len(ids)
        pos = (2.0 + math.cos(a), math.sin(a), 1.2)
        yaw = 60.0 * math.sin(2 * math.pi * (k * period) / (4.0 + j))
        out.append((pid, pos, face_quaternion(pos, yaw, 0.0, (0.0, 0.0, 1.2))))
    return out


def stats(xs: list[float]) -> dict[str, float] | None:
    if not xs:
        return None
    xs = sorted(xs)
    p99 = xs[min(len(xs) - 1, int(0.99 * len(xs)))]
    return {"n": len(xs), "median_ms": statistics.median(xs), "p99_ms": p99, "max_ms": xs[-1]}


def stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        p.send_signal(signal.SIGINT)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


def result(args: argparse.Namespace, frames: int, lat: dict[str, list[float]], cpu: float) -> dict[str, Any]:
    return {"people": args.people, "rate_hz": args.rate, "seconds": args.seconds, "frames": frames,
            "ioi": stats(lat["ioi"]), "relay": stats(lat["relay"]),
            "node_cpu_percent": 100 * cpu if math.isfinite(cpu) else None,
            "machine": f"{os.cpu_count()} cores, {os.uname().machine}, Python {sys.version.split()[0]}"}


def report(out: dict[str, Any], *, title: str, labels: tuple[str, str], as_json: bool) -> None:
    if as_json:
        print(json.dumps(out, indent=2))
        return
    print(f"{title}, {out['people']} people at {out['rate_hz']:g} Hz, {out['seconds']:g} s measured "
          f"({out['machine']})")
    for name, label in zip(("ioi", "relay"), labels):
        s = out[name]
        if s is None:
            print(f"  {label:26s} no engagement messages received")
            continue
        print(f"  {label:26s} latency median {s['median_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms, "
              f"max {s['max_ms']:.1f} ms ({s['n']} messages)")
    cpu = out["node_cpu_percent"]
    print(f"  {labels[0]} CPU: " + ("n/a" if cpu is None else f"{cpu:.1f} % of one core"))
