# mypy: disable-error-code="no-untyped-def"
"""The batch path's kernel (``batch.py``): plain Python over numpy arrays, compiled by numba.

Each block mirrors the online code it names, operation for operation, so that the floats
come out the same: ``frontend.front_end.FrontEnd.pipeline`` (the per-frame steps),
``frontend.association.localize`` (eq. 1), ``frontend.face.FrontalFace``,
``decisions.debounce._DebouncedTrack.decide``, ``ioi_fsm.robot.Robot.step`` and
``ioi_fsm.engine.Machine.step``. Times that are None there are NaN here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

njit: Any
try:
    from numba import njit
except ImportError:  # pragma: no cover - the batch path refuses to run without numba
    def njit(*_args: Any, **_kw: Any) -> Any:  # noqa: D103 - a stand-in
        return lambda f: f

RAD2DEG = 180.0 / math.pi
GAP_SLACK = 1e-9   # decisions.debounce.GAP_SLACK (a constant here: numba's cache does not see imports)


@njit(cache=True, nogil=True)
def kernel(T, P_off, P_tid, P_pos, P_face, P_yaw, P_pitch, S_off, S_vec, S_planar,  # noqa: C901
           G_off, G_tid, n_tracks, delta_l, cosine, yaw_max, pitch_max, cue_bit, cue_on, cue_off,
           cue_gap, lead, presence, unobserved, f_bit, s_bit, e_bit, n_timers, run_mask, absent_bits,
           initial, goal, entry, cand_start, cand_end, cand_tr, code_start, code_end, code_op, code_i, code_c,
           tr_target, tr_path, resets):
    n_frames = T.shape[0]
    n_cues = cue_bit.shape[0]
    nan = np.nan
    # the track table
    active = np.zeros(n_tracks, np.bool_)
    seq = np.zeros(n_tracks, np.int64)
    pos = np.zeros((n_tracks, 3))
    out_b = np.zeros(n_tracks, np.int64)      # the debouncers' outputs
    pend = np.zeros(n_tracks, np.int64)
    since = np.full((n_tracks, max(n_cues, 1)), nan)
    absent = np.full((n_tracks, max(n_cues, 1)), nan)   # with gaps: the absence in a pending switch-on
    lead_run = np.full(n_tracks, nan)   # the face-leads-speech rule: the pending face run speech began in
    # the machines
    has_m = np.zeros(n_tracks, np.bool_)
    mode = np.zeros(n_tracks, np.int64)
    running = np.zeros(n_tracks, np.int64)
    starts = np.full((n_tracks, max(n_timers, 1)), nan)
    # per frame
    inview = np.zeros(n_tracks, np.bool_)
    speak = np.zeros(n_tracks, np.bool_)
    in_out = np.zeros(n_tracks, np.bool_)
    out_bits = np.zeros(n_tracks, np.int64)
    cand = np.zeros(n_tracks, np.int64)
    cx = np.zeros(n_tracks)
    cy = np.zeros(n_tracks)
    cz = np.zeros(n_tracks)
    stack = np.zeros(max(code_op.shape[0], 1), np.bool_)
    det_tid = np.zeros(max(P_tid.shape[0], 1), np.int64)
    det_t = np.zeros(max(P_tid.shape[0], 1))
    det_path = np.zeros(max(P_tid.shape[0], 1), np.int64)
    n_det = 0
    counter = 0
    for k in range(n_frames):
        t = T[k]
        p0, p1 = P_off[k], P_off[k + 1]
        for j in range(p0, p1):
            inview[P_tid[j]] = True
        # step 1: eq. (1) for the frame's sounds (association.candidates, localize)
        s0, s1 = S_off[k], S_off[k + 1]
        if s1 > s0:
            nc = 0
            for j in range(p0, p1):
                cand[nc] = P_tid[j]
                cx[nc] = P_pos[j, 0]
                cy[nc] = P_pos[j, 1]
                cz[nc] = P_pos[j, 2]
                nc += 1
            first_absent = nc
            for tid in range(n_tracks):   # the tracks out of view, in the order they began
                if active[tid] and not inview[tid]:
                    m = nc
                    while m > first_absent and seq[cand[m - 1]] > seq[tid]:
                        cand[m] = cand[m - 1]
                        cx[m] = cx[m - 1]
                        cy[m] = cy[m - 1]
                        cz[m] = cz[m - 1]
                        m -= 1
                    cand[m] = tid
                    cx[m] = pos[tid, 0]
                    cy[m] = pos[tid, 1]
                    cz[m] = pos[tid, 2]
                    nc += 1
            for q in range(s0, s1):
                sx, sy, sz = S_vec[q, 0], S_vec[q, 1], S_vec[q, 2]
                planar = S_planar[q]
                best = -1
                best_score = -np.inf
                best_cos = 0.0
                for c in range(nc):
                    x, y, z = cx[c], cy[c], cz[c]
                    if planar:
                        z = 0.0
                    norm = math.sqrt(x * x + y * y + z * z)
                    if norm == 0.0:
                        continue
                    dot = x * sx + y * sy + z * sz
                    score = dot / norm if cosine else dot
                    if score > best_score:
                        best = cand[c]
                        best_score = score
                        best_cos = dot / norm
                if best >= 0:
                    angle = math.acos(max(-1.0, min(1.0, best_cos))) * RAD2DEG
                    if angle <= delta_l:
                        speak[best] = True
        # steps 2-3: the people in view
        for j in range(p0, p1):
            tid = P_tid[j]
            if not active[tid]:   # a new track (again, if forgotten): fresh decision state
                active[tid] = True
                seq[tid] = counter
                counter += 1
                out_b[tid] = 0
                pend[tid] = 0
                for i in range(n_cues):
                    since[tid, i] = nan
                    absent[tid, i] = nan
                lead_run[tid] = nan
            pos[tid, 0] = P_pos[j, 0]
            pos[tid, 1] = P_pos[j, 1]
            pos[tid, 2] = P_pos[j, 2]
            bits = presence
            fc = P_face[j]
            if fc == 1:
                bits |= f_bit
            elif fc == 3:
                yaw = P_yaw[j]
                pitch = P_pitch[j]
                if -yaw_max <= yaw <= yaw_max and (math.isnan(pitch) or -pitch_max <= pitch <= pitch_max):
                    bits |= f_bit
            if speak[tid]:
                bits |= s_bit
            d = _decide(tid, bits, t, True, out_b, pend, since, cue_bit, cue_on, cue_off, n_cues,
                        presence, unobserved, cue_gap, absent, lead, lead_run)
            if d != 0:
                out_bits[tid] = d
                in_out[tid] = True
        # step 4: the tracks out of view (decided without a face; forgotten when not present)
        for tid in range(n_tracks):
            if active[tid] and not inview[tid]:
                bits = s_bit if speak[tid] else 0
                d = _decide(tid, bits, t, False, out_b, pend, since, cue_bit, cue_on, cue_off, n_cues,
                            presence, unobserved, cue_gap, absent, lead, lead_run)
                if d != 0:
                    out_bits[tid] = d
                    in_out[tid] = True
                if not (out_b[tid] & presence):
                    active[tid] = False
        # step 5: the application's e, for people in view with a decision
        for g in range(G_off[k], G_off[k + 1]):
            tid = G_tid[g]
            if tid >= 0 and in_out[tid] and inview[tid]:
                out_bits[tid] |= e_bit
        # the robot: every known machine and every newly decided person, stepped at t
        for tid in range(n_tracks):
            if not (has_m[tid] or in_out[tid]):
                continue
            if not has_m[tid]:   # Machine(program, t=t): absent inputs, their timers started at t
                has_m[tid] = True
                mode[tid] = initial
                running[tid] = run_mask[absent_bits]
                for i in range(n_timers):
                    starts[tid, i] = t if (running[tid] >> i) & 1 else nan
            obs = out_bits[tid] if in_out[tid] else absent_bits
            # Machine.step
            run = run_mask[obs]
            if run != running[tid]:
                changed = run ^ running[tid]
                for i in range(n_timers):
                    if (changed >> i) & 1:
                        starts[tid, i] = t if (run >> i) & 1 else nan
                running[tid] = run
            md = mode[tid]
            e = entry[md, obs]
            while e != -2:
                if e >= 0:
                    tr = e
                else:
                    tr = -1
                    for c in range(cand_start[md, obs], cand_end[md, obs]):
                        if _guard(code_start[c], code_end[c], code_op, code_i, code_c, stack, t, starts, tid):
                            tr = cand_tr[c]
                            break
                    if tr < 0:
                        break
                target = tr_target[tr]
                if target == goal:
                    det_tid[n_det] = tid
                    det_t[n_det] = t
                    det_path[n_det] = tr_path[tr]
                    n_det += 1
                md = target
                rs = resets[target]
                for i in range(n_timers):
                    if (rs >> i) & 1:
                        starts[tid, i] = t if (running[tid] >> i) & 1 else nan
                if target == initial:
                    break
                e = entry[target, obs]
            mode[tid] = md
            if md == initial and not in_out[tid]:   # absent and back in the initial state: released
                has_m[tid] = False
        # clear the frame's marks
        for j in range(p0, p1):
            inview[P_tid[j]] = False
        for tid in range(n_tracks):
            speak[tid] = False
            in_out[tid] = False
    return det_tid[:n_det].copy(), det_t[:n_det].copy(), det_path[:n_det].copy()


@njit(cache=True, nogil=True)
def _decide(tid, obs, t, seen, out_b, pend, since, cue_bit, cue_on, cue_off, n_cues, presence,
            unobserved, cue_gap, absent, lead, lead_run):
    """``_DebouncedTrack.decide`` (an absence is only ever recorded for a gap > 0); ``lead``
    its ``lead`` and ``lead_slack`` as floats (i_f, f bit, i_s, s bit, f_lead_on, f_lead_slack; i_f -1:
    no rule)."""
    out = out_b[tid]
    pending = pend[tid]
    todo = (obs ^ out) | pending
    if not seen:
        todo &= ~unobserved
    if todo:
        out0 = out
        i_f = int(lead[0])
        s_run = since[tid, int(lead[2])] if i_f >= 0 else np.nan
        for i in range(n_cues):
            bit = cue_bit[i]
            if bit & todo:
                r = obs & bit
                gap = cue_gap[i]
                if (out & bit) == r:
                    s0 = since[tid, i]
                    if r or gap <= 0 or math.isnan(s0):
                        since[tid, i] = np.nan
                        absent[tid, i] = np.nan
                        pending &= ~bit
                    else:
                        a0 = absent[tid, i]
                        if math.isnan(a0):
                            absent[tid, i] = t
                        elif t - a0 > gap + GAP_SLACK:
                            since[tid, i] = np.nan
                            absent[tid, i] = np.nan
                            pending &= ~bit
                else:
                    s0 = since[tid, i]
                    if not r:
                        absent[tid, i] = np.nan
                    elif not math.isnan(absent[tid, i]):
                        if t - absent[tid, i] > gap + GAP_SLACK:
                            s0 = np.nan
                        absent[tid, i] = np.nan
                    if math.isnan(s0):
                        s0 = t
                        since[tid, i] = t
                        pending |= bit
                    if t - s0 >= (cue_on[i] if r else cue_off[i]):
                        out ^= bit
                        since[tid, i] = np.nan
                        pending &= ~bit
            if i == 0 and not (out & bit):
                break
        if i_f >= 0 and out & presence:
            fbit = int(lead[1])
            sbit = int(lead[3])
            f0 = since[tid, i_f]
            lr = lead_run[tid]
            if out & fbit or math.isnan(f0) or (not math.isnan(lr) and lr != f0):
                lead_run[tid] = np.nan
            elif (math.isnan(lr) and out & sbit and not out0 & sbit
                  and f0 < (t if math.isnan(s_run) else s_run) + lead[5]):
                lead_run[tid] = f0
            if not math.isnan(lead_run[tid]) and todo & obs & fbit and t - f0 >= lead[4]:
                out |= fbit
                since[tid, i_f] = np.nan
                absent[tid, i_f] = np.nan
                lead_run[tid] = np.nan
                pending &= ~fbit
        out_b[tid] = out
        pend[tid] = pending
    return out if out & presence else 0


@njit(cache=True, nogil=True)
def _guard(c0, c1, code_op, code_i, code_c, stack, t, starts, tid):
    """A residual guard's postfix code (compile_timed's semantics: a stopped timer is 0)."""
    sp = 0
    for q in range(c0, c1):
        op = code_op[q]
        if op <= 1:
            stack[sp] = op == 1
            sp += 1
        elif op <= 7:
            s = starts[tid, code_i[q]]
            c = code_c[q]
            if op == 2:   # >=: as compile_timed, true at once for c <= 0
                v = True if c <= 0 else (not math.isnan(s) and t - s >= c)
            else:
                val = 0.0 if math.isnan(s) else t - s
                if op == 3:
                    v = val > c
                elif op == 4:
                    v = val < c
                elif op == 5:
                    v = val <= c
                elif op == 6:
                    v = val == c
                else:
                    v = val != c
            stack[sp] = v
            sp += 1
        elif op == 10:
            stack[sp - 1] = not stack[sp - 1]
        else:
            n = code_i[q]
            acc = op == 8
            for m in range(sp - n, sp):
                if op == 8:
                    acc = acc and stack[m]
                else:
                    acc = acc or stack[m]
            sp -= n
            stack[sp] = acc
            sp += 1
    return stack[0]
