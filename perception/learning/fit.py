"""Learning the probabilistic detectors' parameters from traces (``ioi fit``).

* Per-cue models (s, f, h) from traces with cue truths (``frame.CueTruth``: when each cue
  truly held), by counting: the detector's hit and false-alarm rates against the true
  state, and the true state's dwell times (:func:`count_cue`).
* Per-cue models from the raw detections alone, for a cue without cue truths: Baum-Welch (EM) on each
  track's raw cue sequence, a two-state HMM with Bernoulli emissions at the traces'
  frame period, from several starts (EM finds local optima; the best log-likelihood
  wins), then converted to dwell times (dwell = frame period / P(leave)). The state
  with the higher hit rate is "on" (the labels of a two-state HMM are arbitrary).
* The joint intent model from labelled traces, by counting: each person-frame is
  labelled initiating (inside a ground-truth interval), attending (a frontal face
  outside one) or idle; rates are transitions per second spent in a state, emissions
  the share of frames with each cue on in each state (with add-one smoothing).

* With ground truth, the filtered detector's decision (thresholds, holds) and the joint
  detector's threshold are chosen on the same traces (``learning.calibrate``).

All use the detector's own association (eq. 1) and face decision, for the user's spec, so
what is learned is what the detector will see.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ioi_fsm import Program, builtin_spec

from ..decisions.bayes_filter import CueModel
from ..detectors.intent_model import JointModel
from ..detectors.params import DEFAULT_PARAMS, FilterParams
from ..errors import SettingError
from ..frame import CueTruth, Truth
from ..frontend.config import PerceptionConfig
from ..frontend.cues import cue_layout
from ..frontend.front_end import FrontEnd
from ..frontend.tracks import TRACK_SLOTS, Track

__all__ = ["raw_cues", "baum_welch", "fit_cue", "count_cue", "count_joint", "fit_params", "fit_traces",
           "RawTrack"]


@dataclass
class RawTrack:
    """One track's raw cues per frame (0/1 per cue name, the spec's inputs), frame times, and
    whether the track was in view in each frame."""
    times: list[float]
    cues: dict[str, list[int]]
    seen: list[bool]


# A raw track is kept while frames keep coming: recorded (h = 0 while out of view) until a
# gap of this many seconds between two of its frames.
RAW_GAP_S = 5.0


class _Recorder(Track):
    """The decision layer of ``raw_cues``: it decides nothing, it records the raw cues."""
    __slots__ = TRACK_SLOTS + ("times", "seqs", "last", "seen")

    def __init__(self, bits: Sequence[tuple[list[int], int]]) -> None:
        super().__init__()
        self.times: list[float] = []
        self.seen: list[bool] = []
        self.seqs = bits
        self.last = -math.inf

    def decide(self, dt: float | None, obs: int, t: float, seen: bool) -> int:
        self.times.append(t)
        self.seen.append(seen)
        self.last = t
        for seq, bit in self.seqs:
            seq.append(1 if obs & bit else 0)
        return 0

    def present(self, t: float) -> bool:
        return t - self.last < RAW_GAP_S


def raw_cues(frames: Iterable[tuple[Any, ...]], *,
             config: PerceptionConfig | None = None, spec: Any = None) -> dict[str, RawTrack]:
    """Every track's raw per-frame cues (the detectors' front end: eq. (1), the cue
    extractors, the track table), from its first frame on: a track out of view reads h = 0
    and no face, until a gap of RAW_GAP_S seconds in its frames."""
    program = Program(spec if spec is not None else builtin_spec("ioi"))
    layout = cue_layout(program.spec, program.input_names, config)
    names = [n for n in layout.names if n in layout.decided]  # the spec's order
    out: dict[str, RawTrack] = {}

    def new(pid: str) -> _Recorder:
        cues: dict[str, list[int]] = {n: [] for n in names}
        tr = _Recorder([(cues[n], layout.bits[n]) for n in names])
        out[pid] = RawTrack(tr.times, cues, tr.seen)
        return tr

    front = FrontEnd(layout, new)
    step = front.pipeline(lambda _t, _frame: None, timed=False, always=False)
    for frame in frames:  # the application's inputs (a 4th item) are not cues: not fitted
        step(frame[0], frame[1], frame[2])
    return out


def baum_welch(seqs: Sequence[Sequence[int]], *, starts: int = 4, iterations: int = 50,
               tol: float = 1e-5, seed: int = 0) -> tuple[list[list[float]], list[float], list[float], float]:
    """Fit a two-state HMM with Bernoulli emissions to 0/1 sequences.

    Returns (transition matrix A, emission P(z = 1 | state), initial distribution, log-likelihood)
    of the best of ``starts`` random starts. Scaled forward-backward (Rabiner 1989):
        alpha_t(j) = [sum_i alpha_t-1(i) A_ij] B_j(z_t) / c_t,   beta from the same c_t,
        gamma_t(i) = alpha_t(i) beta_t(i),   xi_t(i, j) = alpha_t(i) A_ij B_j(z_t+1) beta_t+1(j) / c_t+1
    """
    if starts < 1 or iterations < 1:
        raise SettingError(f"baum_welch: starts and iterations must be >= 1, got {starts} and {iterations}")
    rng = random.Random(seed)
    best: tuple[list[list[float]], list[float], list[float], float] | None = None
    for _ in range(starts):
        a = [[0.9 + 0.09 * rng.random(), 0.0], [0.0, 0.9 + 0.09 * rng.random()]]
        a[0][1], a[1][0] = 1 - a[0][0], 1 - a[1][1]
        e = sorted([0.05 + 0.4 * rng.random(), 0.5 + 0.45 * rng.random()])
        pi = [0.5, 0.5]
        prev_ll = -math.inf
        ll = -math.inf
        for _it in range(iterations):
            num_a = [[1e-9, 1e-9], [1e-9, 1e-9]]
            den_a = [2e-9, 2e-9]
            num_e = [1e-9, 1e-9]
            den_e = [2e-9, 2e-9]
            pi_acc = [1e-9, 1e-9]
            ll = 0.0
            for z in seqs:
                n = len(z)
                if n == 0:
                    continue
                b = [[1 - e[0], 1 - e[1]], [e[0], e[1]]]  # b[z][state]
                alpha = [[0.0, 0.0] for _ in range(n)]
                cs = [0.0] * n
                x0, x1 = pi[0] * b[z[0]][0], pi[1] * b[z[0]][1]
                c = x0 + x1
                alpha[0] = [x0 / c, x1 / c]
                cs[0] = c
                for t in range(1, n):
                    p0, p1 = alpha[t - 1]
                    bz = b[z[t]]
                    x0 = (p0 * a[0][0] + p1 * a[1][0]) * bz[0]
                    x1 = (p0 * a[0][1] + p1 * a[1][1]) * bz[1]
                    c = x0 + x1
                    alpha[t] = [x0 / c, x1 / c]
                    cs[t] = c
                ll += sum(math.log(c) for c in cs)
                beta = [1.0, 1.0]
                g = alpha[n - 1]
                for i in range(2):
                    num_e[i] += g[i] * z[n - 1]
                    den_e[i] += g[i]
                for t in range(n - 2, -1, -1):
                    bz = b[z[t + 1]]
                    c = cs[t + 1]
                    al = alpha[t]
                    for i in range(2):
                        for j in range(2):
                            num_a[i][j] += al[i] * a[i][j] * bz[j] * beta[j] / c
                    beta = [(a[0][0] * bz[0] * beta[0] + a[0][1] * bz[1] * beta[1]) / c,
                            (a[1][0] * bz[0] * beta[0] + a[1][1] * bz[1] * beta[1]) / c]
                    g0, g1 = al[0] * beta[0], al[1] * beta[1]
                    s = g0 + g1
                    g0, g1 = g0 / s, g1 / s
                    den_a[0] += g0
                    den_a[1] += g1
                    num_e[0] += g0 * z[t]
                    num_e[1] += g1 * z[t]
                    den_e[0] += g0
                    den_e[1] += g1
                    if t == 0:
                        pi_acc[0] += g0
                        pi_acc[1] += g1
            a = [[num_a[i][j] / (num_a[i][0] + num_a[i][1]) for j in range(2)] for i in range(2)]
            e = [min(max(num_e[i] / den_e[i], 1e-4), 1 - 1e-4) for i in range(2)]
            total = pi_acc[0] + pi_acc[1]
            pi = [pi_acc[0] / total, pi_acc[1] / total]
            if ll - prev_ll < tol * abs(ll):
                break
            prev_ll = ll
        if best is None or ll > best[3]:
            best = (a, e, pi, ll)
    assert best is not None
    return best


def fit_cue(seqs: Sequence[Sequence[int]], frame_dt: float, **kw: int) -> tuple[CueModel, float]:
    """A CueModel from raw 0/1 sequences at period ``frame_dt``; (model, log-likelihood)."""
    a, e, _pi, ll = baum_welch(seqs, **kw)
    on = 1 if e[1] >= e[0] else 0
    off = 1 - on
    leave_on, leave_off = max(a[on][off], 1e-6), max(a[off][on], 1e-6)
    return CueModel(dwell_on=frame_dt / leave_on, dwell_off=frame_dt / leave_off,
                    hit=e[on], false_alarm=e[off]), ll


def count_cue(tracks: dict[str, RawTrack], truths: Sequence[CueTruth], name: str, *,
              unobserved: bool = False) -> tuple[CueModel, dict[str, int]]:
    """A CueModel by counting the detections against the cue's true state (``truths``, the
    intervals where input ``name`` holds; false elsewhere), over every track's frames (for an
    ``unobserved`` cue, those in view):

        hit         = (#(z=1, x=1) + 1) / (#(x=1) + 2)        P(z = 1 | x = 1), add-one smoothed
        false_alarm = (#(z=1, x=0) + 1) / (#(x=0) + 2)        P(z = 1 | x = 0)
        dwell_on    = (time with x = 1) / (#(1 -> 0) + 1)     seconds, and dwell_off likewise

    Times in a state are the steps between consecutive frames of a track that begin in it.
    Returns the model and the counts (for the notes)."""
    iv: dict[str, list[tuple[float, float]]] = {}
    for c in truths:
        if c.input == name:
            iv.setdefault(c.person, []).append((c.start, c.end))
    n = [[0, 0], [0, 0]]           # n[x][z]
    time_in = [0.0, 0.0]
    leave = [0, 0]
    for pid, tr in tracks.items():
        spans = sorted(iv.get(pid, []))
        z = tr.cues[name]
        k = 0
        prev_x, prev_t = -1, 0.0
        for i, t in enumerate(tr.times):
            while k < len(spans) and spans[k][1] < t:
                k += 1
            x = 1 if k < len(spans) and spans[k][0] <= t else 0
            if prev_x >= 0:
                time_in[prev_x] += t - prev_t
                if x != prev_x:
                    leave[prev_x] += 1
            prev_x, prev_t = x, t
            if not unobserved or tr.seen[i]:
                n[x][z[i]] += 1
    hit = (n[1][1] + 1) / (n[1][0] + n[1][1] + 2)
    false_alarm = (n[0][1] + 1) / (n[0][0] + n[0][1] + 2)
    dwell_on = max(time_in[1], 1e-3) / (leave[1] + 1)
    dwell_off = max(time_in[0], 1e-3) / (leave[0] + 1)
    counts = {"frames_true": n[1][0] + n[1][1], "frames_false": n[0][0] + n[0][1],
              "changes": leave[0] + leave[1]}
    return CueModel(dwell_on=dwell_on, dwell_off=dwell_off, hit=hit, false_alarm=false_alarm), counts


def count_joint(tracks: dict[str, RawTrack], truths: Sequence[Truth], *, attending: str = "f") -> JointModel:
    """The intent model by counting labelled frames (add-one smoothed): initiating inside a
    ground-truth interval, attending where the cue ``attending`` (the frontal face) is on
    outside one, idle otherwise; emissions for every cue of the tracks."""
    names = list(next(iter(tracks.values())).cues) if tracks else ["s", "f", "h"]
    by_person: dict[str, list[tuple[float, float]]] = {}
    for truth in truths:
        by_person.setdefault(truth.person, []).append((truth.start, truth.end))
    trans = [[0.0] * 3 for _ in range(3)]
    time_in = [1e-9] * 3
    on = {c: [1.0, 1.0, 1.0] for c in names}
    total = [2.0, 2.0, 2.0]
    for pid, tr in tracks.items():
        iv = by_person.get(pid, [])
        prev = None
        for k, t in enumerate(tr.times):
            lab = 2 if any(a <= t <= b for a, b in iv) else (1 if tr.cues[attending][k] else 0)
            total[lab] += 1
            for c in names:
                on[c][lab] += tr.cues[c][k]
            if prev is not None:
                dt = t - tr.times[k - 1]
                time_in[prev] += dt
                if lab != prev:
                    trans[prev][lab] += 1
            prev = lab
    rates = tuple(tuple((trans[i][j] + 0.5) / (time_in[i] + 1.0) if i != j else 0.0 for j in range(3))
                  for i in range(3))
    emit = {c: tuple(on[c][i] / total[i] for i in range(3)) for c in names}
    return JointModel(rates, emit)  # type: ignore[arg-type]


def fit_params(paths: Sequence[str | Path], *, config: PerceptionConfig | None = None,
               max_frames: int = 60_000, starts: int = 4, seed: int = 0, spec: Any = None,
               format: str | None = None, calibrate: bool = True, objective: str = "f1",
               skip_bad_lines: bool = False, progress: Callable[[str], None] | None = None) -> FilterParams:
    """The probabilistic detectors' parameters from the frame sources ``paths`` (read whole):
    :func:`fit_traces`."""
    from .tune import load_traces
    if starts < 1 or max_frames < 1:
        raise SettingError(f"fit: starts and max_frames must be >= 1, got {starts} and {max_frames}")
    program = Program(spec if spec is not None else builtin_spec("ioi"))
    loaded = load_traces(paths, format=format, skip_bad_lines=skip_bad_lines)
    params = fit_traces(loaded, program=program, config=config, max_frames=max_frames, starts=starts,
                        seed=seed, calibrate=calibrate, objective=objective, progress=progress)
    skipped = sum(len(t.skipped) for t in loaded)
    if skipped:
        params.notes["skipped_lines"] = skipped
    return params


def fit_traces(loaded: Sequence[Any], *, program: Any, config: PerceptionConfig | None = None,
               max_frames: int = 60_000, starts: int = 4, seed: int = 0, calibrate: bool = True,
               objective: str = "f1", progress: Callable[[str], None] | None = None) -> FilterParams:
    """The parameters from labelled traces in memory (``tune.Trace``), for ``program``'s spec:
    each cue's model by counting against the traces' cue truths where they have them, by EM
    where not; the joint model by counting against the ground truth; with ground truth and
    ``calibrate``, the filtered decision (thresholds, holds) and the joint threshold chosen
    on the traces."""
    layout = cue_layout(program.spec, program.input_names, config)
    tracks: dict[str, RawTrack] = {}
    truths: list[Truth] = []
    cue_truths: list[CueTruth] = []
    gaps: list[float] = []
    labels: list[set[str]] = []   # per trace: the inputs its cue truths label
    for i, trace in enumerate(loaded):
        for pid, tr in raw_cues(trace, config=config, spec=program.spec).items():
            tracks[f"{i}:{pid}"] = tr
            gaps += [b - a for a, b in zip(tr.times[:50], tr.times[1:51])]
        truths += [Truth(f"{i}:{t.person}", t.start, t.end, t.kind) for t in trace.truths]
        cue_truths += [replace(c, person=f"{i}:{c.person}") for c in trace.cue_truths]
        labels.append({c.input for c in trace.cue_truths})
    if not tracks:
        names = ", ".join(str(getattr(t, "name", "?")) for t in loaded[:3])
        names += ", ..." if len(loaded) > 3 else ""
        raise SettingError(f"no person is ever in view in the traces given ({names}): nothing to fit",
                           field="traces")
    frame_dt = sorted(gaps)[len(gaps) // 2] if gaps else 0.1
    if not frame_dt > 0:
        raise SettingError("the traces' frames come with no time between them (the median step is "
                           f"{frame_dt} s): the cue models' dwell times cannot be fitted", field="traces")
    cues = {}
    warnings: list[str] = []
    notes: dict[str, object] = {"frame_dt_s": frame_dt, "traces": len(loaded), "tracks": len(tracks)}
    ignored = [(trace, c) for trace in loaded for c in trace.cue_truths if c.input not in layout.decided]
    if ignored:
        trace, c = ignored[0]
        warnings.append(f"{len(ignored)} cue line(s) name inputs the spec does not decide "
                        f"({', '.join(sorted({c.input for _t, c in ignored}))}; the first at "
                        f"{getattr(trace, 'name', '?')}:{c.line}): not used (the spec decides "
                        f"{', '.join(layout.decided)})")
    for cue in layout.decided:
        which = {i for i, lab in enumerate(labels) if cue in lab}
        if which:
            cues[cue] = _counted(cue, which, tracks, cue_truths, layout, loaded, notes, warnings)
            continue
        seqs, n = [], 0
        for tr in tracks.values():
            if n >= max_frames:
                break
            seq = tr.cues[cue][: max_frames - n]
            seqs.append(seq)
            n += len(seq)
        cues[cue], ll = fit_cue(seqs, frame_dt, starts=starts, seed=seed)
        notes[f"{cue}_fitted"] = "EM (no cue truths in the traces)"
        notes[f"{cue}_log_likelihood"] = round(ll, 3)
        notes[f"{cue}_frames"] = n
    if warnings:
        notes["warnings"] = warnings
    attending = next((n for n in layout.decided if layout.extractors[n].kind == "person"), layout.decided[0])
    joint = count_joint(tracks, truths, attending=attending) if truths else DEFAULT_PARAMS.joint
    notes["joint"] = "counted from ground truth" if truths else "defaults (no ground truth in the traces)"
    hold = {k: v for k, v in DEFAULT_PARAMS.hold.items() if k in cues}
    params = FilterParams(cues, joint, DEFAULT_PARAMS.on, DEFAULT_PARAMS.off,
                          source=f"ioi fit on {len(loaded)} trace(s)", notes=notes, hold=hold)
    if truths and calibrate:
        from .calibrate import calibrate_filter, calibrate_joint
        params = calibrate_filter(params, loaded, program, config=config, objective=objective,
                                  progress=progress)
        params = calibrate_joint(params, loaded, program, config=config)
    elif not truths:
        notes["decision"] = "built-in thresholds and holds (no ground truth in the traces to calibrate them)"
    else:
        notes["decision"] = "built-in thresholds and holds (not calibrated: --no-calibrate)"
    return params


def _counted(cue: str, which: set[int], tracks: dict[str, RawTrack], cue_truths: Sequence[CueTruth],
             layout: Any, loaded: Sequence[Any], notes: dict[str, object], warnings: list[str]) -> CueModel:
    """The model of ``cue`` counted on the traces ``which`` (those whose cue truths label it).
    What the truths cannot count (the hit rate of a cue that is never true, the false alarms of
    one never false, the dwell times of one that never changes) comes from the built-in model
    of the cue, with a warning; cue truths that name no track at all are an error."""
    sub = {k: tr for k, tr in tracks.items() if int(k.partition(":")[0]) in which}
    unobserved = bool(layout.bits[cue] & layout.unobserved_absent)
    model, counted = count_cue(sub, cue_truths, cue, unobserved=unobserved)
    named = {c.person for c in cue_truths if c.input == cue}
    unmatched = sorted(named - set(sub))
    if named and len(unmatched) == len(named):
        raise SettingError(f"the cue truths of {cue!r} name no track: their persons ({_short(named)}) "
                           f"are not the ids in the traces' frames ({_short(sub)})", field="cue")
    if unmatched:
        bare = sorted(set(sub) - named)
        warnings.append(f"cue truths of {cue!r} for {len(unmatched)} person id(s) that no frame has "
                        f"({_short(unmatched)}): not counted"
                        + (f"; the tracks they may have meant ({_short(bare)}) count as never holding it"
                           if bare else ""))
    missing = [what for what, gone in (("true", not counted["frames_true"]),
                                       ("false", not counted["frames_false"]),
                                       ("changes", not counted["changes"])) if gone]
    if missing:
        base = DEFAULT_PARAMS.cues.get(cue)
        says = {"true": "say it holds", "false": "say it is false", "changes": "change"}
        never = " or ".join(says[m] for m in missing)
        if base is None:
            raise SettingError(f"the cue truths of {cue!r} never {never}: its model cannot be counted",
                               field="cue")
        keep_dwell = counted["changes"] > 0
        model = CueModel(dwell_on=model.dwell_on if keep_dwell else base.dwell_on,
                         dwell_off=model.dwell_off if keep_dwell else base.dwell_off,
                         hit=model.hit if counted["frames_true"] else base.hit,
                         false_alarm=model.false_alarm if counted["frames_false"] else base.false_alarm)
        warnings.append(f"the cue truths of {cue!r} never {never} in these traces: the built-in model's "
                        "values stand in for what cannot be counted")
    part = "" if len(which) == len(loaded) else f" of {len(which)} of {len(loaded)} traces"
    notes[f"{cue}_fitted"] = f"counted against the cue truths{part}"
    notes.update({f"{cue}_{k}": v for k, v in counted.items()})
    return model


def _short(ids: Iterable[str]) -> str:
    """Up to five ids, without their trace prefixes."""
    return ", ".join(sorted(p.partition(":")[2] for p in ids)[:5])
