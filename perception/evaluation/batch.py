"""The batch evaluation path: the deterministic detector over a whole trace in one compiled
call (numba), for tuning (``ioi tune``), where the same traces are run hundreds of times.

It computes exactly what the online path computes (``Detector`` with ``Debounced`` decisions,
stepped by the ``Runner``): the same track table (eq. (1)'s candidates are the people in view,
then the tracks out of view at their last position, in the order they began; a track is
forgotten when its decided presence goes off), the same face decision, the same hysteresis,
the same engine (timers as start times, chained transitions, resets on entering a state,
a step ends on entering the initial state) and the same release of absent people, with the
same floating-point operations in the same order. ``tests/test_batch.py`` checks detection
for detection against the online detector on traces of every kind.

A trace is packed once (:func:`pack`: its frames as flat arrays) and run under any setting
(:func:`detect`). The path covers the shipped cue set (h, f, s and the application's e) and
any spec over it; :func:`supports` says whether a detector's cues are that set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ioi_fsm import expr as ex

from ..errors import FrameError
from ..frame import Detection

__all__ = ["Packed", "pack", "Tables", "tables", "detect", "supports", "available"]

numba: Any
try:  # an optional extra: pip install 'ioi-fsm[tune]'
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

RAD2DEG = 180.0 / math.pi   # as math.degrees multiplies
CONDITIONED_KEPT = 32   # conditioned pose arrays kept per packed trace (``Packed.poses``)
_OPS = {">=": 2, ">": 3, "<": 4, "<=": 5, "==": 6, "!=": 7}


def available() -> bool:
    """Whether numba is installed (the batch path needs it)."""
    return numba is not None


@dataclass
class Packed:
    """One trace's frames as flat arrays (CSR: frame k's persons are P_*[P_off[k]:P_off[k+1]])."""
    ids: list[str]             # track index -> person id
    T: np.ndarray              # (frames,) times
    P_off: np.ndarray
    P_tid: np.ndarray
    P_pos: np.ndarray          # (person-frames, 3)
    P_face: np.ndarray         # 0 no face, 1 frontal flag true, 2 false, 3 head pose
    P_yaw: np.ndarray
    P_pitch: np.ndarray        # nan: no pitch
    S_off: np.ndarray
    S_vec: np.ndarray          # (sounds, 3) unit directions
    S_planar: np.ndarray       # a bearing only (compared in the horizontal plane)
    S_speech: np.ndarray       # speech_prob (1 where a sound has none)
    G_off: np.ndarray          # the application's e, per frame: track indices (-1: unknown id)
    G_tid: np.ndarray
    given_names: frozenset[str]
    # (pose_tau_s, nearest, address_hold_s, cone) -> (P_face, P_yaw, P_pitch), conditioned as
    # the front end does; the CONDITIONED_KEPT settings used last are kept (a search revisits
    # its current setting while it varies the other dimensions)
    conditioned: dict[tuple[float, bool, float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = \
        field(default_factory=dict, repr=False, compare=False)

    def poses(self, tau_s: float, nearest: bool, hold_s: float = 0.0,
              cone_deg: float = 10.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(P_face, P_yaw, P_pitch) after the front end's head-pose conditioning
        (``frontend.gaze``, run here on the same values in the same order, so the floats are
        the online detector's): a pose given to another target becomes a face that is not
        frontal (code 2). Computed once per setting; the last CONDITIONED_KEPT are kept."""
        key = (float(tau_s), bool(nearest), float(hold_s), float(cone_deg) if hold_s > 0 else 0.0)
        kept = self.conditioned.pop(key, None)
        if kept is not None:
            self.conditioned[key] = kept               # now the most recently used
            return kept
        while len(self.conditioned) >= CONDITIONED_KEPT:
            del self.conditioned[next(iter(self.conditioned))]   # the least recently used
        from ..frontend.gaze import GazeConditioner
        cond = GazeConditioner(tau_s=key[0], nearest=key[1], hold_s=key[2], cone_deg=key[3])
        if not cond.active:
            self.conditioned[key] = (self.P_face, self.P_yaw, self.P_pitch)
            return self.P_face, self.P_yaw, self.P_pitch
        face, yaw, pitch = self.P_face.copy(), self.P_yaw.copy(), self.P_pitch.copy()
        tids, pos, codes = self.P_tid.tolist(), self.P_pos.tolist(), self.P_face.tolist()
        yaws, pitches, off = self.P_yaw.tolist(), self.P_pitch.tolist(), self.P_off.tolist()
        for k, t in enumerate(self.T.tolist()):
            a, b = off[k], off[k + 1]
            if a == b:
                continue
            got = cond.frame(t, tids[a:b], pos[a:b],
                             [(yaws[j], None if math.isnan(pitches[j]) else pitches[j])
                              if codes[j] == 3 else None for j in range(a, b)])
            for j, c in zip(range(a, b), got):
                if c is not None:
                    if c[2]:
                        yaw[j] = c[0]
                        pitch[j] = math.nan if c[1] is None else c[1]
                    else:
                        face[j], yaw[j], pitch[j] = 2, math.nan, math.nan
        self.conditioned[key] = (face, yaw, pitch)
        return face, yaw, pitch

    @property
    def person_frames(self) -> int:
        return int(self.P_tid.shape[0])


def pack(frames: Any) -> Packed:
    """A validated frame stream (``(t, persons, sounds[, given])`` tuples) as arrays."""
    from ..frontend.association import sound_vector
    index: dict[str, int] = {}
    T: list[float] = []
    p_off, s_off, g_off = [0], [0], [0]
    tid: list[int] = []
    pos: list[tuple[float, float, float]] = []
    face: list[int] = []
    yaw: list[float] = []
    pitch: list[float] = []
    svec: list[tuple[float, float, float]] = []
    planar: list[bool] = []
    speech: list[float] = []
    gtid: list[int] = []
    names: set[str] = set()
    nan = math.nan
    last = -math.inf
    for k_frame, frame in enumerate(frames):
        t, persons, sounds = frame[0], frame[1], frame[2]
        if not t >= last:   # the online detector refuses it too: the same error, not other detections
            raise FrameError(f"frame {k_frame + 1}: time went backwards: t={t!r} after t={last!r}")
        last = t
        T.append(t)
        for p in persons:
            k = index.get(p.id)
            if k is None:
                k = index[p.id] = len(index)
            tid.append(k)
            pos.append(p.position)
            if p.frontal is not None:
                face.append(1 if p.frontal else 2)
                yaw.append(nan)
                pitch.append(nan)
            elif p.yaw_deg is not None:
                face.append(3)
                yaw.append(p.yaw_deg)
                pitch.append(nan if p.pitch_deg is None else p.pitch_deg)
            else:
                face.append(0)
                yaw.append(nan)
                pitch.append(nan)
        for s in sounds:
            x, y, z, flat = sound_vector(s)
            svec.append((x, y, z))
            planar.append(flat)
            speech.append(1.0 if s.speech_prob is None else s.speech_prob)
        if len(frame) > 3 and frame[3]:
            for name, who in frame[3].items():
                names.add(name)
                if name == "e":
                    gtid += [index.get(pid, -1) for pid in who]
        p_off.append(len(tid))
        s_off.append(len(svec))
        g_off.append(len(gtid))
    i64 = np.int64
    return Packed(list(index), np.asarray(T, float), np.asarray(p_off, i64), np.asarray(tid, i64),
                  np.asarray(pos, float).reshape(-1, 3), np.asarray(face, i64), np.asarray(yaw, float),
                  np.asarray(pitch, float), np.asarray(s_off, i64), np.asarray(svec, float).reshape(-1, 3),
                  np.asarray(planar, np.bool_), np.asarray(speech, float), np.asarray(g_off, i64),
                  np.asarray(gtid, i64),
                  frozenset(names))


@dataclass
class Tables:
    """A Program's step tables as arrays: entry[s, b] (-2 stay, -1 candidates, else the one
    transition), candidates with residual guards as postfix code, targets, paths, resets."""
    n_timers: int
    run_mask: np.ndarray
    absent_bits: int
    initial: int
    goal: int
    entry: np.ndarray
    cand_start: np.ndarray
    cand_end: np.ndarray
    cand_tr: np.ndarray
    code_start: np.ndarray
    code_end: np.ndarray
    code_op: np.ndarray
    code_i: np.ndarray
    code_c: np.ndarray
    tr_target: np.ndarray
    tr_path: np.ndarray
    resets: np.ndarray
    paths: list[str | None]


def _emit(e: Any, op: list[int], ia: list[int], ca: list[float]) -> None:
    """A residual guard (inputs already specialized away) as postfix code."""
    if isinstance(e, ex.Const):
        op.append(1 if e.value else 0)
        ia.append(0)
        ca.append(0.0)
    elif isinstance(e, ex.Cmp):
        op.append(_OPS[e.op])
        ia.append(e.index)
        ca.append(e.value)
    elif isinstance(e, ex.And | ex.Or):
        for item in e.items:
            _emit(item, op, ia, ca)
        op.append(8 if isinstance(e, ex.And) else 9)
        ia.append(len(e.items))
        ca.append(0.0)
    elif isinstance(e, ex.Not):
        _emit(e.item, op, ia, ca)
        op.append(10)
        ia.append(0)
        ca.append(0.0)
    else:
        raise ValueError(f"not a residual guard: {e!r}")


def tables(program: Any) -> Tables:
    """The step tables of ``program`` (an ``ioi_fsm.Program`` at time unit 1), built as the
    Program builds its own (each guard partially evaluated for each state and inputs)."""
    spec = program.spec
    n_bits = program.n_bits
    nst = len(program.states)
    entry = np.full((nst, n_bits), -2, np.int64)
    cs = np.zeros((nst, n_bits), np.int64)
    ce = np.zeros((nst, n_bits), np.int64)
    cand_tr: list[int] = []
    code_s: list[int] = []
    code_e: list[int] = []
    op: list[int] = []
    ia: list[int] = []
    ca: list[float] = []
    for si, s in enumerate(spec.states):
        for bits in range(n_bits):
            cands = []
            for t in spec.transitions_from(s.name):
                res = ex.specialize(t.guard, bits)
                if res == ex.FALSE:
                    continue
                cands.append((res, t.index))
            if not cands:
                continue
            if len(cands) == 1 and cands[0][0] == ex.TRUE:
                entry[si, bits] = cands[0][1]
                continue
            entry[si, bits] = -1
            cs[si, bits] = len(cand_tr)
            for res, i in cands:
                cand_tr.append(i)
                code_s.append(len(op))
                _emit(res, op, ia, ca)
                code_e.append(len(op))
            ce[si, bits] = len(cand_tr)
    paths: list[str | None] = [None]
    tr_path = []
    for p in program.tr_path:
        if p not in paths:
            paths.append(p)
        tr_path.append(paths.index(p))
    resets = np.asarray([sum(1 << i for i in r) for r in program.resets], np.int64)
    i64 = np.int64
    return Tables(len(program.timer_names), np.asarray(program.run_mask, i64), int(program.absent_bits),
                  int(program.initial), int(program.goal), entry, cs, ce, np.asarray(cand_tr, i64),
                  np.asarray(code_s, i64), np.asarray(code_e, i64), np.asarray(op, i64),
                  np.asarray(ia, i64), np.asarray(ca, float), np.asarray(program.tr_target, i64),
                  np.asarray(tr_path, i64), resets, paths)


def supports(layout: Any) -> bool:
    """Whether a detector's cue layout is the one the batch path computes: h, f and s with
    the registry's extractors (frontal face from head pose, eq. (1)) and e given."""
    from ..frontend.cues import EndOfInteraction, Speech, Tracked
    from ..frontend.face import FrontalFace
    kinds = {Tracked: "h", FrontalFace: "f", Speech: "s", EndOfInteraction: "e"}
    for name, x in layout.extractors.items():
        if kinds.get(type(x)) != name:
            return False
    return bool(layout.presence == "h")


def detect(packed: Packed, program: Any, layout: Any, tabs: Tables | None = None) -> list[Detection]:
    """The IoI detections of the deterministic detector on one packed trace (the online
    detector's, exactly); ``layout`` the detector's cue layout (``frontend.cues.cue_layout``)."""
    if numba is None:
        raise ImportError("the batch path needs numba: pip install 'ioi-fsm[tune]'")
    tabs = tabs or tables(program)
    cfg = layout.config
    bits = layout.bits
    cue_bit, cue_on, cue_off, cue_gap = [], [], [], []
    for name in layout.decided:
        on_d, off_d = layout.extractors[name].debounce
        cue_bit.append(bits[name])
        cue_on.append(float(getattr(cfg, f"{name}_on", on_d)))
        cue_off.append(float(getattr(cfg, f"{name}_off", off_d)))
        cue_gap.append(float(getattr(cfg, f"{name}_gap", 0.0)))
    from ..frontend.cues import lead_rule
    rule = lead_rule(layout.decided, list(zip(cue_bit, cue_on, cue_off)), getattr(cfg, "f_lead_on", None),
                     float(getattr(cfg, "f_lead_slack", 0.0)))
    lead = np.asarray(rule if rule is not None else (-1, 0, 0, 0, 0.0, 0.0), float)
    unknown = packed.given_names - {n for n, _ in layout.given}
    if unknown:
        raise FrameError(f"the spec has no application-given input {sorted(unknown)[0]!r} (it has "
                         f"{sorted(n for n, _ in layout.given)})", field="given")
    k = _kernel()
    s_off, s_vec, s_planar = packed.S_off, packed.S_vec, packed.S_planar
    if cfg.min_speech_prob > 0:   # eq. (1) takes only speech: the other sounds are not there for it
        keep = packed.S_speech >= cfg.min_speech_prob
        s_off = np.concatenate([[0], np.cumsum(keep)])[s_off].astype(np.int64)
        s_vec, s_planar = np.ascontiguousarray(s_vec[keep]), s_planar[keep]
    p_face, p_yaw, p_pitch = packed.poses(cfg.pose_tau_s, cfg.gaze_target == "nearest",
                                          cfg.address_hold_s, cfg.yaw_max_deg)
    tid, tt, path = k(packed.T, packed.P_off, packed.P_tid, packed.P_pos, p_face, p_yaw,
                      p_pitch, s_off, s_vec, s_planar, packed.G_off, packed.G_tid,
                      len(packed.ids), float(cfg.delta_l_deg), cfg.metric == "cosine", float(cfg.yaw_max_deg),
                      float(cfg.pitch_max_deg), np.asarray(cue_bit, np.int64), np.asarray(cue_on, float),
                      np.asarray(cue_off, float), np.asarray(cue_gap, float), lead, int(bits["h"]),
                      int(layout.unobserved_absent),
                      int(bits.get("f", 0)), int(bits.get("s", 0)), int(bits.get("e", 0)),
                      tabs.n_timers, tabs.run_mask, tabs.absent_bits, tabs.initial, tabs.goal, tabs.entry,
                      tabs.cand_start, tabs.cand_end, tabs.cand_tr, tabs.code_start,
                      tabs.code_end, tabs.code_op, tabs.code_i, tabs.code_c, tabs.tr_target,
                      tabs.tr_path, tabs.resets)
    ids, paths = packed.ids, tabs.paths
    return [Detection(ids[a], float(b), paths[c])
            for a, b, c in zip(tid.tolist(), tt.tolist(), path.tolist())]


def _kernel() -> Any:
    """The compiled kernel (numba compiles it on first use and caches it on disk)."""
    from ._batch_kernel import kernel
    return kernel
