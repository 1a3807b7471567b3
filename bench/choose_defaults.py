"""How the shipped perception defaults were chosen (issue 11), and what they measure.

1. **Choose** on training seeds only: the home family (docs/simulation.md) at every noise
   level (none, low, mid, high), seeds 101-200, ``--train-episodes`` episodes each. The
   tuner's coordinate descent (``learning.tune.search``) maximizes the *worst* level's F1
   (``reduce=min``), from three starts (the paper preset with ``metric=cosine``, and the
   settings best at the lowest and at the highest level alone); the best of the three is the
   default. ``metric`` is not searched: eq. (1)'s raw dot product gives a speaker's speech
   to anyone farther away near their bearing, whom the delta_l check then rejects, so with
   it the detector hears much less of the speech (counted against the cue truths: s hit
   rate 0.15 on the family at no noise, seed 5, against > 0.95 with cosine) and its audio
   path falls silent; a search that maximizes F1 alone can prefer that (the family's
   vision path then detects the same people seconds later).
2. **Report** on held-out seeds 1-20 (``--test-episodes`` episodes per seed and level):
   mean +- sd over the 20 seeds of F1, precision, recall and the audio path's median
   latency (from the truth's start, and from the first moment the person both speaks and
   faces the robot, by the cue truths), for the paper preset, the chosen setting, and the
   settings best at the lowest and at the highest level alone (the trade-off the docs'
   table shows).

    python bench/choose_defaults.py [--json] [--train-episodes 2] [--test-episodes 3]
        [--latency-budget S] [--lead] [--criterion worst|targets|latency] [--latency-target S]

``--latency-budget S`` searches the on-delays ``f_on`` and ``s_on`` only up to S seconds (the
audio path cannot detect before both its cues have switched on): the trade-off row of
docs/perception.md and ``docs/examples/responsive.yaml``. ``--lead`` requires the
face-leads-speech rule (``f_lead_on``, docs/perception.md); with a budget it holds
``f_lead_on`` and ``s_on`` to it and leaves ``f_on`` free.

The audio-path latency is printed for the training seeds too (step 1's traces): a choice
between rows by latency is made on those, not on the held-out ones.

``--criterion latency`` (issue 11's latency target, 2026-12-24, fourth session) maximizes the
worst level's F1 among the settings whose audio-path median latency from the evidence is at
most ``--latency-target`` (0.5 s) at every training level. The rule between its row and the
worst-level row, fixed before either ran: the latency row becomes the default if its
*training* figures meet all three of issue 11's targets for the default detector (F1 >= 0.90
at ``low``, F1 >= 0.80 at ``high``, the audio path's median latency from the evidence <= 0.5 s
at every level); otherwise the worst-level row does.

Nothing here reads the held-out seeds before step 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ioi_fsm.perception.evaluation.matching import match  # noqa: E402
from ioi_fsm.perception.frontend.settings_file import PRESETS  # noqa: E402
from ioi_fsm.perception.learning.tune import (  # noqa: E402
    DEFAULT_SPACE,  # noqa: E402
    Counts,
    Evaluator,
    Objective,
    Trace,
    search,
    total,
)
from ioi_fsm.perception.simulation.family import NOISE, make_family  # noqa: E402
from ioi_fsm.spec.loader import builtin_spec  # noqa: E402

LEVELS = tuple(NOISE)
TRAIN_SEEDS = tuple(range(101, 201))
TEST_SEEDS = tuple(range(1, 21))
TARGETS = (0.90, 0.90, 0.85, 0.80)   # --criterion targets: F1 per level (issue 11: low 0.90, high 0.80)
F1 = Objective.parse("f1")


def traces(seeds: tuple[int, ...], level: str, episodes: int) -> list[Trace]:
    out = []
    for seed in seeds:
        for ep in make_family(seed, episodes=episodes, level=level):
            frames = list(ep.frames())
            out.append(Trace(f"{level}/{ep.seed}", frames, list(ep.truths), ep.duration,
                             cue_truths=list(ep.cue_truths or [])))
    return out


@dataclass(frozen=True)
class WithinLatency:
    """``--criterion latency``'s objective on one level's counts: F1 where the audio path's
    median latency from the evidence is at most ``target`` s, else minus how far over (so a
    setting within the target at every level beats every setting over it at some level, and
    among those over it the descent moves toward it); -1 with no audio-path detection."""
    target: float
    label: str = "F1 within the latency target"

    def __call__(self, c: Counts) -> float:
        if not c.audio_lags:
            return -1.0
        med = statistics.median(c.audio_lags)
        if med > self.target:
            return -(med - self.target)
        return float(F1(c))


def audio_latency(ev: Evaluator, cfg: dict[str, Any], idx: list[int]) -> tuple[float | None, float | None]:
    """Median latency of the audio path's true detections on the traces ``idx``: from the
    truth's start (the turn to the robot, or the first word of a person who speaks and then
    turns), and from the evidence (the first moment the person both speaks and faces it)."""
    lat: list[float] = []
    ev_lat: list[float] = []
    for i, found in zip(idx, ev.detections(cfg, idx)):   # the batch path when it can
        tr = ev.traces[i]
        m = match(found, tr.truths)
        lat += [d.t - t.start for d, t in m.tp if d.path == "audio"]
        ev_lat += Counts.of(m, tr.duration, tr.cue_truths).audio_lags   # from the evidence
    return (statistics.median(lat) if lat else None, statistics.median(ev_lat) if ev_lat else None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-episodes", type=int, default=2)
    ap.add_argument("--test-episodes", type=int, default=3)
    ap.add_argument("--latency-budget", type=float, default=None, metavar="S",
                    help="search the on-delays f_on and s_on only up to S seconds: the audio path "
                         "cannot detect before both its cues have switched on")
    ap.add_argument("--lead", action="store_true",
                    help="require the face-leads-speech rule (f_lead_on searched without 'off'); with "
                         "--latency-budget, f_lead_on and s_on are the on-delays held to the budget "
                         "(f_on is free: the rule answers a person who turns and then speaks)")
    ap.add_argument("--criterion", choices=("worst", "targets", "latency"), default="worst",
                    help="worst: maximize the worst level's F1 (the default); targets: maximize the "
                         "worst margin over issue 11's F1 targets (none and low 0.90, mid 0.85, high "
                         "0.80), so that a level above its target by more gives way to one below; "
                         "latency: the worst level's F1 among the settings whose audio-path median "
                         "latency from the evidence is at most --latency-target at every level (a "
                         "setting over it scores below every setting within it, by how far over)")
    ap.add_argument("--latency-target", type=float, default=0.5, metavar="S",
                    help="--criterion latency: the audio path's median latency from the evidence, "
                         "per level (default 0.5 s, issue 11's target)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.train_episodes < 1 or args.test_episodes < 1:
        ap.error("--train-episodes and --test-episodes: at least 1")
    if args.latency_budget is not None and not args.latency_budget >= 0:
        ap.error("--latency-budget: a number of seconds >= 0")
    if not 0 <= args.latency_target < float("inf"):
        ap.error("--latency-target: a finite number of seconds >= 0")
    if args.criterion != "latency" and args.latency_target != ap.get_default("latency_target"):
        ap.error("--latency-target is --criterion latency's")
    f1 = Objective.parse("f1")
    make_spec = lambda p: builtin_spec("ioi", params=p)  # noqa: E731
    t0 = time.time()
    train = [tr for level in LEVELS for tr in traces(TRAIN_SEEDS, level, args.train_episodes)]
    per = len(train) // len(LEVELS)
    groups = [list(range(k * per, (k + 1) * per)) for k in range(len(LEVELS))]
    paper = PRESETS["paper"]
    ev = Evaluator(train, make_spec, base=paper)

    def say(msg: str) -> None:
        print(f"[{time.time() - t0:6.0f} s] {msg}", file=sys.stderr, flush=True)

    start: dict[str, Any] = {}
    # eq. (1)'s metric is not searched: the raw dot product drops the speech of a speaker
    # with someone farther away near their bearing (see the module's text); cosine throughout
    space = [d for d in DEFAULT_SPACE if d.name != "metric"]
    cos: dict[str, Any] = {"metric": "cosine"}
    if args.lead:
        space = [replace(d, values=tuple(v for v in d.values if v is not None)) if d.name == "f_lead_on"
                 else d for d in space]
    held = ("f_lead_on", "s_on") if args.lead else ("f_on", "s_on")
    if args.latency_budget is not None:
        space = [replace(d, values=tuple(v for v in d.values if float(v) <= args.latency_budget))
                 if d.name in held else d for d in space]
    if args.lead:
        cos["f_lead_on"] = max(next(d for d in space if d.name == "f_lead_on").values)
    low, _ = search(ev, groups[1:2], f1, space=space, start=cos, progress=say)
    high, _ = search(ev, groups[3:4], f1, space=space, start=cos, progress=say)
    objective: Any = f1
    if args.criterion == "targets":
        reduce = lambda xs: min(x - t for x, t in zip(xs, TARGETS))  # noqa: E731
    else:
        reduce = min
        if args.criterion == "latency":
            objective = WithinLatency(args.latency_target)
    found = [search(ev, groups, objective, space=space, reduce=reduce, start=s, progress=say)
             for s in (cos, low, high)]
    robust, score = max(found, key=lambda cs: cs[1])
    label = "margin over the targets" if args.criterion == "targets" else objective.label
    say(f"worst-level {label} from each "
        "start (paper, best-low, best-high): "
        + ", ".join(f"{s:.3f}" for _, s in found))
    train_scores = {name: [f1(total(ev.counts(c), g)) for g in groups]
                    for name, c in (("paper", start), ("robust", robust), ("best_low", low),
                                    ("best_high", high))}
    say(f"chosen on training seeds: {robust} (criterion {args.criterion}: {score:.3f}); {ev.runs} runs, "
        f"{ev.person_frames / max(ev.seconds, 1e-9):,.0f} person-frames per CPU second")
    train_latency = {name: [audio_latency(ev, c, g)[1] for g in groups]
                     for name, c in (("paper", start), ("robust", robust), ("best_low", low),
                                     ("best_high", high))}
    say("audio latency from the evidence on the training seeds (median, per level): "
        + "; ".join(f"{n} " + "/".join("-" if v is None else f"{v:.2f}" for v in xs)
                    for n, xs in train_latency.items()))
    # ---- held out: seeds 1-20, per seed and level
    rows: dict[str, dict[str, Any]] = {}
    test = [tr for level in LEVELS for tr in traces(TEST_SEEDS, level, args.test_episodes)]
    tev = Evaluator(test, make_spec, base=paper)
    per_t = len(test) // len(LEVELS)
    for name, cfg in (("paper", start), ("robust", robust), ("best_low", low), ("best_high", high)):
        parts = tev.counts(cfg)
        row: dict[str, Any] = {"config": cfg, "train_f1": train_scores[name],
                               "train_audio_latency_from_evidence_median_s": train_latency[name]}
        for k, level in enumerate(LEVELS):
            idx = list(range(k * per_t, (k + 1) * per_t))
            by_seed = [idx[j:j + args.test_episodes] for j in range(0, per_t, args.test_episodes)]
            vals = {key: [total(parts, s).metrics()[key] for s in by_seed]
                    for key in ("f1", "precision", "recall")}
            row[level] = {key: {"mean": statistics.fmean([v for v in xs if v is not None]),
                                "sd": statistics.stdev([v for v in xs if v is not None])}
                          for key, xs in vals.items()}
            row[level]["audio_latency_median_s"], row[level]["audio_latency_from_evidence_median_s"] = \
                audio_latency(tev, cfg, idx)
        rows[name] = row
        say(f"held out: {name} " + ", ".join(f"{lv} {row[lv]['f1']['mean']:.3f}" for lv in LEVELS))
    out = {"train_seeds": [TRAIN_SEEDS[0], TRAIN_SEEDS[-1]], "train_episodes": args.train_episodes,
           "test_seeds": [TEST_SEEDS[0], TEST_SEEDS[-1]], "test_episodes": args.test_episodes,
           "latency_budget_s": args.latency_budget, "lead": args.lead, "criterion": args.criterion,
           "latency_target_s": args.latency_target if args.criterion == "latency" else None,
           "levels": list(LEVELS), "rows": rows,
           "runs": ev.runs + tev.runs,
           "seconds": round(time.time() - t0, 1)}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print("| setting | " + " | ".join(f"F1 {lv}" for lv in LEVELS)
              + " | audio latency (mid), from the truth's start / from the evidence |")
        print("|---|" + "---|" * (len(LEVELS) + 1))
        for name, row in rows.items():
            cells = [f"{row[lv]['f1']['mean']:.3f} +- {row[lv]['f1']['sd']:.3f}" for lv in LEVELS]
            lats = [row["mid"]["audio_latency_median_s"], row["mid"]["audio_latency_from_evidence_median_s"]]
            print(f"| {name} | " + " | ".join(cells) + " | "
                  + " / ".join("-" if v is None else f"{v:.2f} s" for v in lats) + " |")
        for name, row in rows.items():
            print(name, json.dumps(row["config"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
