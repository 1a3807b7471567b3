"""What the robot's sensors report of a home-family episode (``family.py``), frame by frame.

The camera sees people within its field of view (a person hidden behind a nearer one is
missed with ``occlusion_prob`` per frame), at irregular times (``jitter``) with dropped
frames; the tracker drops people for short spells and switches ids now and then, and a
person back in view after half a second out of it gets a new id. Faces come as yaw and
pitch relative to the line of sight to the robot (with noise and a pitch bias) or as a
face detector's frontal flag (its own yaw limit, with flips). Speech is localized (with an
elevation in worlds that have one) and missed more often far away; radios and TVs are
localized while on, and spurious sounds come at random bearings. Where the application
ends an interaction the frame carries ``{"e": [id]}``. Each cue's true state (speaking,
looking at the robot, within the camera's view) is recorded as cue truths (``cue_log``).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from typing import Any

from ..frame import Person, Sound, Truth
from .cue_log import CueLog
from .family import ROBOT, Episode, Point, Seg, bearing

__all__ = ["render", "true_yaw"]


def _los_yaw(me: Point, target: Point) -> float:
    """Horizontal angle between my line of sight to the robot and my direction to ``target``."""
    to_robot = math.atan2(ROBOT[1] - me[1], ROBOT[0] - me[0])
    to_target = math.atan2(target[1] - me[1], target[0] - me[0])
    return (math.degrees(to_target - to_robot) + 180.0) % 360.0 - 180.0


def _at(seg: Seg, t: float) -> Point:
    if seg.t1 <= seg.t0 or seg.pos0 == seg.pos1:
        return seg.pos0
    f = min(1.0, max(0.0, (t - seg.t0) / (seg.t1 - seg.t0)))
    a, b = seg.pos0, seg.pos1
    return (a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f)


def true_yaw(seg: Seg, pos: Point, t: float, where: dict[str, Point], rng: random.Random
             ) -> tuple[float, float]:
    """(yaw, pitch) of the head relative to the line of sight to the robot, in degrees."""
    if seg.look == "robot":
        return rng.gauss(0.0, 3.0), rng.gauss(0.0, 3.0)
    if seg.look == "away":
        yaw, pitch = seg.arg
        return yaw, pitch
    if seg.look == "person":
        return _los_yaw(pos, where[seg.arg]), 0.0
    if seg.look == "sweep":
        y0, y1 = seg.arg
        f = 0.0 if seg.t1 <= seg.t0 else min(1.0, max(0.0, (t - seg.t0) / (seg.t1 - seg.t0)))
        return y0 + (y1 - y0) * f, 0.0
    # ahead: the direction of walking
    if seg.pos0 == seg.pos1:
        return 90.0, 0.0
    ahead = (pos[0] + seg.pos1[0] - seg.pos0[0], pos[1] + seg.pos1[1] - seg.pos0[1], pos[2])
    return _los_yaw(pos, ahead), 0.0


def _direction(rng: random.Random, ep: Episode, p: Point) -> tuple[float, float | None]:
    """A localized (azimuth, elevation) of a source at ``p``, with the episode's noise."""
    n = ep.noise
    if rng.random() < n.doa_outlier_prob:
        return rng.uniform(-180.0, 180.0), (rng.uniform(-30.0, 60.0) if ep.world.elevation else None)
    az = (bearing(p) + rng.gauss(0.0, n.doa_sigma_deg) + 180.0) % 360.0 - 180.0
    if not ep.world.elevation:
        return az, None
    el = math.degrees(math.atan2(p[2] - 0.1, math.hypot(p[0], p[1])))   # from the frame origin, as positions
    return az, el + rng.gauss(0.0, n.elevation_sigma_deg)


def _sound(rng: random.Random, ep: Episode, p: Point, power: float) -> Sound:
    az, el = _direction(rng, ep, p)
    return Sound(azimuth_deg=round(az, 1), elevation_deg=None if el is None else round(el, 1),
                 power=round(power, 2))


def render(ep: Episode) -> Iterator[Any]:
    w, n = ep.world, ep.noise
    rng = random.Random(ep.seed * 7919 + 17)
    segs = {k: sorted(v, key=lambda s: s.t0) for k, v in ep.segs.items()}
    agents = {a.name: a for a in w.agents}
    ptr = {k: 0 for k in segs}
    next_id = 1
    ids: dict[str, str] = {}
    for name in segs:
        ids[name] = f"p{next_id}"
        next_id += 1
    out_since: dict[str, float | None] = {k: None for k in segs}
    dropout_until = {k: -1.0 for k in segs}
    pending = sorted(ep.truths_true, key=lambda x: x[1])
    ends = sorted(ep.ends_true, key=lambda x: x[1])
    truths: list[Truth] = []
    ep.truths = truths
    cues = CueLog()   # each cue's true state: speaking, looking at the robot, in view
    given: list[str] = []   # the application's ends not yet delivered (a dropped frame carries over)
    period = 1.0 / w.rate_hz
    t_nominal, t_last = 0.0, -1.0
    while t_nominal < w.duration:
        t = round(max(t_last + 1e-3, t_nominal + rng.gauss(0.0, n.jitter * period) if t_nominal else 0.0), 6)
        t_nominal += period
        dropped = t > 0 and rng.random() < n.frame_drop_prob
        where: dict[str, Point] = {}
        for name, ss in segs.items():
            while ptr[name] < len(ss) - 1 and ss[ptr[name]].t1 <= t:
                ptr[name] += 1
            where[name] = _at(ss[ptr[name]], t)
        persons: list[Person] = []
        sounds: list[Sound] = []
        visible = {k: abs(bearing(p)) <= w.half_fov_deg and math.hypot(p[0], p[1]) >= 0.5
                   for k, p in where.items()}
        for name in segs:   # ids: a switch now and then; a new one after half a second out of view
            if not visible[name]:
                if out_since[name] is None:
                    out_since[name] = t
                continue
            gone = out_since[name]
            switch = rng.random() < n.id_switch_rate_per_h / 3600 * period
            if (gone is not None and t - gone >= 0.5) or switch:
                ids[name] = f"p{next_id}"
                next_id += 1
            out_since[name] = None
        while pending and pending[0][1] <= t:
            who, start, end, kind = pending.pop(0)
            truths.append(Truth(ids[who], start, end, kind))
        cues.frame(t, {ids[name]: {"s": ss[ptr[name]].speaking, "f": ss[ptr[name]].look == "robot",
                                   "h": visible[name]} for name, ss in segs.items()})
        while ends and ends[0][1] <= t:
            given.append(ids[ends.pop(0)[0]])
        for name, ss in segs.items():
            seg, pos = ss[ptr[name]], where[name]
            dist = math.hypot(pos[0], pos[1])
            if seg.speaking and rng.random() >= n.speech_miss_prob + n.speech_miss_per_m * max(0.0, dist - 1):
                sounds.append(_sound(rng, ep, pos, rng.uniform(0.5, 1.0)))
            if not visible[name] or dropped:
                continue
            if t < dropout_until[name]:
                continue
            if rng.random() < n.dropout_rate_hz * period:
                mean = n.dropout_mean_s
                dropout_until[name] = t + (rng.expovariate(1.0 / mean) if mean > 0 else 0.0)
                continue
            if any(o != name and visible[o] and math.hypot(q[0], q[1]) < dist - 0.3
                   and abs(bearing(q) - bearing(pos)) < math.degrees(math.atan2(0.25, math.hypot(q[0], q[1])))
                   for o, q in where.items()) and rng.random() < n.occlusion_prob:
                continue
            s = n.position_sigma_m
            position = (round(pos[0] + rng.gauss(0, s), 3), round(pos[1] + rng.gauss(0, s), 3),
                        round(pos[2] + rng.gauss(0, s), 3))
            yaw, pitch = true_yaw(seg, pos, t, where, rng)
            a = agents[name]
            if abs(yaw) < 90.0 and rng.random() >= n.face_miss_prob + n.face_miss_per_m * max(0.0, dist - 1):
                my = yaw + rng.gauss(0.0, n.yaw_sigma_deg)
                mp = pitch + n.pitch_bias_deg + rng.gauss(0.0, n.pitch_sigma_deg)
                if a.face == "flag":
                    frontal = abs(my) <= a.flag_yaw_deg and abs(mp) <= 25.0
                    if rng.random() < n.flag_flip_prob:
                        frontal = not frontal
                    persons.append(Person(ids[name], position, frontal=frontal))
                else:
                    persons.append(Person(ids[name], position, yaw_deg=round(my, 1), pitch_deg=round(mp, 1)))
            else:
                persons.append(Person(ids[name], position))
        for src in w.sources:
            if any(a <= t < b for a, b in src.on) and rng.random() >= n.source_miss_prob:
                sounds.append(_sound(rng, ep, src.place, rng.uniform(0.4, 1.0)))
        if rng.random() < n.false_sound_rate_hz * period:
            sounds.append(Sound(azimuth_deg=round(rng.uniform(-180.0, 180.0), 1), power=0.2))
        t_last = t
        if dropped:
            continue
        if given:
            yield t, persons, sounds, {"e": given}
            given = []
        else:
            yield t, persons, sounds
    for who, start, end, kind in pending:
        truths.append(Truth(ids[who], start, end, kind))
    ep.cue_truths = cues.close()
