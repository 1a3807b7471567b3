"""PNG plots for ``ioi compare --sweep --plots DIR`` (needs matplotlib: ``pip install matplotlib``).

* ``f_measure_vs_noise.png`` and ``latency_vs_noise.png``: the three detectors across the
  sweep's noise levels;
* ``timeline.png``: one simulated "look" episode at high noise: the raw detections, the
  filtered beliefs, the deterministic (debounced) inputs, both machines' states and the
  joint model's P(initiating), with the ground-truth interval shaded.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ioi_fsm import Program, Spec

from .frontend.config import PerceptionConfig

__all__ = ["plot_sweep", "plot_timeline"]

COLOURS = {"deterministic": "#333333", "filtered": "#1f78b4", "joint": "#d95f02"}


def _plt() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise ImportError("plots need matplotlib: pip install matplotlib") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_sweep(rows: Sequence[dict[str, Any]], folder: str | Path) -> list[str]:
    plt = _plt()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, label, name in (("f1", "F-measure", "f_measure_vs_noise.png"),
                             ("latency_median_s", "median detection latency (s)", "latency_vs_noise.png")):
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
        for det, colour in COLOURS.items():
            pts = [(r["noise"], r[key]) for r in rows if r["detector"] == det and r[key] is not None]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=colour, label=det)
        ax.set_xlabel("sensor noise (x the 'paper' setting)")
        ax.set_ylabel(label)
        if key == "f1":
            ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"{label} against sensor noise, simulated suite")
        fig.tight_layout()
        path = out / name
        fig.savefig(path)
        plt.close(fig)
        written.append(str(path))
    return written


def plot_timeline(spec: Spec, params: Any, cfg: PerceptionConfig, folder: str | Path, *,
                  noise: float = 2.5, seed: int = 1) -> str:
    """One 'look' scene of the suite's first session at ``noise`` x the 'paper' setting."""
    from ioi_fsm import Event

    from .detectors.detector import Detector, filtered_detector
    from .detectors.joint import JointDetector
    from .simulation.simulator import SensorModel, make_session

    plt = _plt()
    session = make_session(seed * 1000, sensors=SensorModel().scaled(noise))
    frames = list(session.frames())  # renders the sensors and fills the truths with track ids
    _kind, a, b, _who = next(sc for sc in session.scenes if sc[0] == "look")
    truth = next(tr for tr in (session.truths or []) if tr.kind == "look" and a <= tr.start <= b)
    pid = truth.person
    program = Program(spec)
    det = Detector(program, config=cfg)
    filt = filtered_detector(program, params=params, config=cfg)
    fb, hb = det.layout.bits["f"], det.layout.bits["h"]
    joint = JointDetector(program, params=params, config=cfg)
    rows: list[dict[str, Any]] = []
    for t, persons, sounds in frames:
        d_ev, f_ev, j_ev = (det.process(t, persons, sounds), filt.process(t, persons, sounds),
                            joint.process(t, persons, sounds))
        if not a - 2 <= t <= b + 8:
            continue
        me = next((p for p in persons if p.id == pid), None)
        tr = det.decisions().get(pid)
        fs = filt.decisions().get(pid)
        belief = fs.beliefs if fs is not None else {}
        rows.append({
            "t": t, "raw_h": me is not None,
            "raw_f": me is not None and me.yaw_deg is not None and abs(me.yaw_deg) <= cfg.yaw_max_deg,
            "raw_s": any(x.person == pid for x in det.last_associations),
            "det_f": bool(tr and tr.out & fb), "pf": belief.get(fb, 0.0), "ph": belief.get(hb, 0.0),
            "det_state": det.robot.persons.get(pid, "monitoring"),
            "filt_state": filt.robot.persons.get(pid, "monitoring"),
            "joint": joint.frame_scores().get(pid, 0.0),
            "det_ioi": any(isinstance(e, Event) and e.detected and e.person == pid for e in d_ev),
            "filt_ioi": any(isinstance(e, Event) and e.detected and e.person == pid for e in f_ev),
            "joint_ioi": any(e.person == pid for e in j_ev),
        })
    states = [s.name for s in spec.states]
    ts = [r["t"] for r in rows]
    fig, axes = plt.subplots(4, 1, figsize=(9, 7.5), dpi=120, sharex=True)
    for ax in axes:
        ax.axvspan(truth.start, truth.end, color="#2ca02c", alpha=0.12)
        ax.grid(alpha=0.25)
    ax = axes[0]
    cues = (("raw_h", "tracked (h)"), ("raw_f", "frontal face (f)"), ("raw_s", "speech (s)"))
    for k, (key, _label) in enumerate(cues):
        xs = [r["t"] for r in rows if r[key]]
        ax.plot(xs, [k] * len(xs), "|", color="#555555", markersize=9)
    ax.set_yticks([0, 1, 2], [label for _key, label in cues], fontsize=7)
    ax.set_title(f"raw detections of person {pid} (one 'look' scene, noise {noise:g} x 'paper'; "
                 "green: ground truth)", fontsize=9)
    ax = axes[1]
    ax.plot(ts, [r["pf"] for r in rows], color=COLOURS["filtered"], label="filtered P(f)")
    ax.plot(ts, [r["ph"] for r in rows], color=COLOURS["filtered"], ls=":", label="filtered P(h)")
    ax.step(ts, [0.98 if r["det_f"] else 0.02 for r in rows], where="post",
            color=COLOURS["deterministic"], label="debounced f")
    ax.axhline(params.on, color="#999999", lw=0.8, ls="--")
    ax.axhline(params.off, color="#999999", lw=0.8, ls="--")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("beliefs and decisions (dashed: hysteresis thresholds)", fontsize=9)
    ax = axes[2]
    ax.step(ts, [states.index(r["det_state"]) for r in rows], where="post",
            color=COLOURS["deterministic"], label="deterministic")
    ax.step(ts, [states.index(r["filt_state"]) + 0.08 for r in rows], where="post",
            color=COLOURS["filtered"], label="filtered")
    ax.set_yticks(range(len(states)), states, fontsize=7)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("machine state", fontsize=9)
    ax = axes[3]
    ax.plot(ts, [r["joint"] for r in rows], color=COLOURS["joint"], label="joint P(initiating)")
    for key, colour, y in (("det_ioi", "deterministic", 0.9), ("filt_ioi", "filtered", 0.8),
                           ("joint_ioi", "joint", 0.7)):
        xs = [r["t"] for r in rows if r[key]]
        ax.plot(xs, [y] * len(xs), "v", color=COLOURS[colour], markersize=8, label=f"{colour} IoI")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("joint model and IoI detections", fontsize=9)
    fig.tight_layout()
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "timeline.png"
    fig.savefig(path)
    plt.close(fig)
    return str(path)
