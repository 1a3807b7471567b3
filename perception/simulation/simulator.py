"""A simulator of the paper's experiment (Section V-A), writing ``ioi-trace`` files with ground truth.

The world: a living room seen from the robot at the origin (x forward, y left). Two
people sit at, stand at and walk between places inside the camera's field of view
(+-37.5 deg, the Azure Kinect's narrow depth mode); a radio stands at a fixed place
outside it. A session is a sequence of *scenes*; each scene is one of the paper's four
representative situations or an ordinary non-IoI behaviour:

============== ============================================================ ==========
scene          what happens                                                 truth
============== ============================================================ ==========
speak          one person turns to the robot and speaks while looking       speak_and_look
look           one person looks at the robot silently for 5-8 s             look
glance         one person faces the robot for 0.4-1.5 s while looking around  (none)
radio          the radio plays, nobody speaks; one person glances once      (none)
conversation   the two talk to each other; a speaker may glance at the      (none)
               robot mid-sentence (probability ``glance_while_talking``)
walk           one person walks to another place, head turned where going   (none)
============== ============================================================ ==========

Every session holds each scene type ``per_type`` times in a random order. A truth
interval starts when the person turns to the robot and ends when they stop speaking
(speak) or stop looking (look); after it they look away, so the machine's IoI ends.

What the sensors report is modelled by :class:`SensorModel` (named parameters, below),
on top of the true scene: track dropouts and id switches, position noise, a face seen
only when turned less than 90 deg from the robot and missed more often far away, yaw and
pitch noise (and a pitch bias), speech detected per frame with a miss probability that
grows with distance (the paper's small voices far away), DOA noise and outliers, the
radio detected most frames, and spurious sound detections. ``NOISE_LEVELS`` names three
settings: ``none`` (perfect sensors), ``paper`` (the defaults) and ``high`` (every noise
parameter at 2.5 times its default). Everything is drawn from one seeded
``random.Random``, so a seed gives the same files on every machine.
"""

from __future__ import annotations

import json
import math
import random
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from ..errors import SettingError
from ..frame import CueTruth, Person, Sound, Truth
from ..io.trace import TraceWriter
from .cue_log import CueLog

__all__ = ["SensorModel", "NOISE_LEVELS", "SCENE_TYPES", "Session", "SessionSource", "make_session",
           "make_suite", "write_suite", "PLACES", "RADIO", "scale_noise"]

SCENE_TYPES = ("speak", "look", "glance", "radio", "conversation", "walk")
FOV_DEG = 37.5
# (x, y, head height) in metres, robot frame; all inside the camera's field of view
PLACES = {
    "sofa_left": (3.4, 0.9, 1.1), "sofa_right": (3.4, -0.5, 1.1), "armchair": (2.3, -1.4, 1.1),
    "table": (2.0, 1.3, 1.1), "window": (4.3, -2.0, 1.65), "shelf": (4.6, 1.6, 1.65),
}
RADIO = (1.0, 2.4, 0.8)            # bearing about 67 deg: outside the field of view
LOOK_TARGETS = {"tv": (5.2, 0.2, 1.0), "window": (4.8, -2.8, 1.4), "door": (1.2, 3.2, 1.7),
                "radio": RADIO, "floor": (2.8, 0.2, 0.0), "kitchen": (2.5, -3.5, 1.2)}
ROBOT = (0.0, 0.0, 1.0)            # where people look when they look at the robot


@dataclass(frozen=True)
class SensorModel:
    """How imperfect the robot's perception is. Probabilities are per frame unless named as rates."""
    rate_hz: float = 10.0              # frames per second
    position_sigma_m: float = 0.05     # tracked position noise, each axis
    dropout_rate_hz: float = 0.03      # track dropouts per person per second
    dropout_mean_s: float = 0.3        # mean dropout length (exponential)
    id_switch_rate_per_h: float = 4.0  # track id switches per person per hour
    face_miss_prob: float = 0.05       # a visible face not detected, at 1 m
    face_miss_per_m: float = 0.03      # more per metre beyond 1 m
    yaw_sigma_deg: float = 6.0         # head-pose yaw noise
    pitch_sigma_deg: float = 6.0       # head-pose pitch noise
    pitch_bias_deg: float = 4.0        # the pose model's pitch bias
    speech_miss_prob: float = 0.08     # a frame of speech not detected, at 1 m
    speech_miss_per_m: float = 0.06    # more per metre beyond 1 m (small voices far away)
    doa_sigma_deg: float = 4.0         # direction-of-arrival noise
    doa_outlier_prob: float = 0.02     # a detection at a uniformly random bearing
    false_sound_rate_hz: float = 0.1   # spurious sound detections per second
    radio_miss_prob: float = 0.15      # a frame of radio not detected

    def scaled(self, k: float) -> SensorModel:
        """Every noise parameter (all but the frame rate) times ``k``; probabilities capped at 0.95."""
        out: SensorModel = scale_noise(self, k, keep=("rate_hz",))
        return out


def scale_noise(model: Any, k: float, *, keep: tuple[str, ...], caps: dict[str, float] | None = None) -> Any:
    """A copy of the dataclass ``model`` with every field but ``keep`` times ``k``: fields named
    ``*_prob`` capped at 0.95, and those in ``caps`` at their cap (the noise models' scaling)."""
    if not (math.isfinite(k) and k >= 0):
        raise SettingError(f"a noise level must be a finite number >= 0, got {k}")
    changes: dict[str, Any] = {}
    for f in fields(model):
        if f.name in keep:
            continue
        v = getattr(model, f.name) * k
        cap = 0.95 if f.name.endswith("_prob") else (caps or {}).get(f.name, math.inf)
        changes[f.name] = min(v, cap)
    return replace(model, **changes)


NOISE_LEVELS = {"none": SensorModel().scaled(0.0), "paper": SensorModel(),
                "high": SensorModel().scaled(2.5)}


@dataclass
class _Seg:
    t0: float
    t1: float
    place0: tuple[float, float, float]
    place1: tuple[float, float, float]   # differs from place0 while walking
    look: str                            # "robot", "other", "ahead" or a LOOK_TARGETS key
    speaking: bool = False


@dataclass
class Session:
    """One simulated session: the true scene plus the truths; ``frames()`` renders the sensors."""
    seed: int
    sensors: SensorModel
    segments: dict[str, list[_Seg]]
    truths_true: list[tuple[str, float, float, str]]   # (true person, start, end, kind)
    radio: list[tuple[float, float]]
    scenes: list[tuple[str, float, float, str]]        # (type, start, end, main person)
    duration: float
    truths: list[Truth] | None = None                  # with track ids, after frames() ran
    cue_truths: list[CueTruth] | None = None           # each cue's true state, after frames() ran

    def frames(self) -> Iterator[tuple[float, list[Person], list[Sound]]]:
        """The sensor view, frame by frame; fills ``self.truths`` with track ids as it goes, and
        ``self.cue_truths`` (speaking, looking at the robot, in view: always) at the end."""
        return _render(self)


# --------------------------------------------------------------------------- scenes

def _bearing(p: tuple[float, float, float]) -> float:
    return math.degrees(math.atan2(p[1], p[0]))


def _yaw_towards(me: tuple[float, float, float], target: tuple[float, float, float]) -> float:
    """Signed horizontal angle between my line of sight to the robot and my look direction."""
    to_robot = math.atan2(ROBOT[1] - me[1], ROBOT[0] - me[0])
    to_target = math.atan2(target[1] - me[1], target[0] - me[0])
    d = math.degrees(to_target - to_robot)
    return (d + 180.0) % 360.0 - 180.0


class _Builder:
    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.t = 0.0
        self.seat = {"A": "sofa_left", "B": "sofa_right"}
        self.segs: dict[str, list[_Seg]] = {"A": [], "B": []}
        self.truths: list[tuple[str, float, float, str]] = []
        self.radio: list[tuple[float, float]] = []
        self.scenes: list[tuple[str, float, float, str]] = []

    def place(self, who: str) -> tuple[float, float, float]:
        return PLACES[self.seat[who]]

    def add(self, who: str, t0: float, t1: float, look: str, speaking: bool = False) -> None:
        if t1 > t0:
            p = self.place(who)
            self.segs[who].append(_Seg(t0, t1, p, p, look, speaking))

    def idle(self, who: str, t0: float, t1: float) -> None:
        """Looking around (never at the robot): a new target every 2-5 s."""
        t = t0
        me = self.place(who)
        while t < t1:
            while True:
                target = self.rng.choice([*LOOK_TARGETS, "other"])
                if target == "other" or abs(_yaw_towards(me, LOOK_TARGETS[target])) > 40:
                    break
            end = min(t1, t + self.rng.uniform(2.0, 5.0))
            self.add(who, t, end, target)
            t = end

    def scene(self, kind: str) -> None:
        r = self.rng
        a, b = ("A", "B") if r.random() < 0.5 else ("B", "A")
        t0 = self.t
        if kind == "speak":
            pre, u, utt, post = r.uniform(2, 4), r.uniform(0.2, 0.6), r.uniform(1.2, 3.0), r.uniform(0.5, 1.5)
            turn = t0 + pre
            self.idle(a, t0, turn)
            self.add(a, turn, turn + u, "robot")
            self.add(a, turn + u, turn + u + utt, "robot", speaking=True)
            self.add(a, turn + u + utt, turn + u + utt + post, "robot")
            end = turn + u + utt + post + r.uniform(4.5, 6.0)
            self.idle(a, turn + u + utt + post, end)
            self.truths.append((a, turn, turn + u + utt, "speak_and_look"))
        elif kind == "look":
            pre, dur = r.uniform(2, 4), r.uniform(5.0, 8.0)
            turn = t0 + pre
            self.idle(a, t0, turn)
            self.add(a, turn, turn + dur, "robot")
            end = turn + dur + r.uniform(4.5, 6.0)
            self.idle(a, turn + dur, end)
            self.truths.append((a, turn, turn + dur, "look"))
        elif kind in ("glance", "radio"):
            end = t0 + r.uniform(10, 16)
            n = r.randint(1, 3) if kind == "glance" else 1
            t = t0 + r.uniform(1, 3)
            last = t0
            for _ in range(n):
                g = r.uniform(0.4, 1.5)
                if t + g > end - 1:
                    break
                self.idle(a, last, t)
                self.add(a, t, t + g, "robot")
                last = t + g
                t = last + r.uniform(2.0, 4.0)
            self.idle(a, last, end)
            if kind == "radio":
                self.radio.append((t0, end))
        elif kind == "conversation":
            end_goal = t0 + r.uniform(10, 18)
            t, speaker, listener = t0, a, b
            while t < end_goal:
                utt = r.uniform(1.0, 3.5)
                if r.random() < GLANCE_WHILE_TALKING:
                    g0 = t + r.uniform(0.2, max(0.3, utt - 1.0))
                    g1 = min(t + utt, g0 + r.uniform(0.5, 1.0))
                    self.add(speaker, t, g0, "other", speaking=True)
                    self.add(speaker, g0, g1, "robot", speaking=True)
                    self.add(speaker, g1, t + utt, "other", speaking=True)
                else:
                    self.add(speaker, t, t + utt, "other", speaking=True)
                gap = r.uniform(0.2, 0.8)
                self.add(listener, t, t + utt + gap, "other")
                self.add(speaker, t + utt, t + utt + gap, "other")
                t += utt + gap
                speaker, listener = listener, speaker
            end = t
            b = a  # both people take part
        elif kind == "walk":
            free = [p for p in PLACES if p not in self.seat.values()]
            dest = r.choice(free)
            p0, p1 = self.place(a), PLACES[dest]
            pre = r.uniform(1, 2)
            self.idle(a, t0, t0 + pre)
            dist = math.dist(p0[:2], p1[:2])
            walk = dist / r.uniform(0.6, 1.0)
            self.segs[a].append(_Seg(t0 + pre, t0 + pre + walk, p0, p1, "ahead"))
            self.seat[a] = dest
            end = t0 + pre + walk + r.uniform(2, 4)
            self.idle(a, t0 + pre + walk, end)
        else:
            raise SettingError(f"unknown scene type {kind!r}")
        if kind != "conversation":
            self.idle(b, t0, end)
        self.scenes.append((kind, t0, end, a))
        self.t = end


GLANCE_WHILE_TALKING = 0.05  # a speaker glances at the robot mid-sentence (a realistic false alarm)


def make_session(seed: int, *, sensors: SensorModel | None = None, per_type: int = 2) -> Session:
    """A session with each scene type ``per_type`` times, in an order drawn from ``seed``."""
    rng = random.Random(seed)
    kinds = [k for k in SCENE_TYPES for _ in range(per_type)]
    rng.shuffle(kinds)
    b = _Builder(rng)
    b.idle("A", 0.0, 2.0)
    b.idle("B", 0.0, 2.0)
    b.t = 2.0
    for k in kinds:
        b.scene(k)
    return Session(seed, sensors or SensorModel(), b.segs, b.truths, b.radio, b.scenes, b.t)


def make_suite(seed: int = 1, *, sessions: int = 10, per_type: int = 2,
               sensors: SensorModel | None = None) -> list[Session]:
    """The documented suite: ``sessions`` sessions, seeds ``seed * 1000 + i``."""
    return [make_session(seed * 1000 + i, sensors=sensors, per_type=per_type) for i in range(sessions)]


# --------------------------------------------------------------------------- sensors

def _render(s: Session) -> Iterator[tuple[float, list[Person], list[Sound]]]:
    sm = s.sensors
    rng = random.Random(s.seed * 7919 + 17)
    dt = 1.0 / sm.rate_hz
    ptr = {w: 0 for w in s.segments}
    ids = {"A": "p1", "B": "p2"}
    next_id = 3
    dropout_until = {"A": -1.0, "B": -1.0}
    pending = sorted(s.truths_true, key=lambda x: x[1])
    truths: list[Truth] = []
    s.truths = truths
    cues = CueLog()
    radio = sorted(s.radio)
    k = 0
    while (t := round(k * dt, 6)) < s.duration:
        k += 1
        persons: list[Person] = []
        sounds: list[Sound] = []
        true_pos: dict[str, tuple[float, float, float]] = {}
        states: dict[str, dict[str, bool]] = {}
        for who, segs in s.segments.items():
            while ptr[who] < len(segs) - 1 and segs[ptr[who]].t1 <= t:
                ptr[who] += 1
            seg = segs[ptr[who]]
            frac = 0.0 if seg.t1 <= seg.t0 else min(1.0, max(0.0, (t - seg.t0) / (seg.t1 - seg.t0)))
            p0, p1 = seg.place0, seg.place1
            pos = (p0[0] + (p1[0] - p0[0]) * frac, p0[1] + (p1[1] - p0[1]) * frac,
                   p0[2] + (p1[2] - p0[2]) * frac)
            true_pos[who] = pos
            if rng.random() < sm.id_switch_rate_per_h / 3600 * dt:
                ids[who] = f"p{next_id}"
                next_id += 1
            while pending and pending[0][1] <= t:
                person, start, end, kind = pending.pop(0)
                truths.append(Truth(ids[person], start, end, kind))
            states[ids[who]] = {"s": seg.speaking, "f": seg.look == "robot", "h": True}
            if t < dropout_until[who]:
                continue
            if rng.random() < sm.dropout_rate_hz * dt:
                mean = sm.dropout_mean_s
                dropout_until[who] = t + rng.expovariate(1.0 / mean) if mean > 0 else t
                continue
            x, y, z = pos
            dist = math.hypot(x, y)
            other = true_pos.get("B" if who == "A" else "A") or _other_place(s, who, t)
            if seg.look == "robot":
                yaw, pitch = rng.gauss(0.0, 3.0), _pitch_to_robot(pos) + rng.gauss(0.0, 2.0)
            elif seg.look == "other":
                yaw, pitch = _yaw_towards(pos, other), 0.0
            elif seg.look == "ahead":
                yaw, pitch = _yaw_towards(pos, seg.place1) if seg.place1 != seg.place0 else 90.0, 0.0
            else:
                yaw, pitch = _yaw_towards(pos, LOOK_TARGETS[seg.look]), -10.0
            position = (round(x + rng.gauss(0, sm.position_sigma_m), 3),
                        round(y + rng.gauss(0, sm.position_sigma_m), 3),
                        round(z + rng.gauss(0, sm.position_sigma_m), 3))
            miss = sm.face_miss_prob + sm.face_miss_per_m * max(0.0, dist - 1.0)
            if abs(yaw) < 90.0 and rng.random() >= miss:
                persons.append(Person(ids[who], position,
                                      yaw_deg=round(yaw + rng.gauss(0, sm.yaw_sigma_deg), 1),
                                      pitch_deg=round(pitch + sm.pitch_bias_deg
                                                      + rng.gauss(0, sm.pitch_sigma_deg), 1)))
            else:
                persons.append(Person(ids[who], position))
            if seg.speaking:
                miss = sm.speech_miss_prob + sm.speech_miss_per_m * max(0.0, dist - 1.0)
                if rng.random() >= miss:
                    sounds.append(_sound(rng, sm, _bearing(pos)))
        if any(a <= t < b for a, b in radio) and rng.random() >= sm.radio_miss_prob:
            sounds.append(_sound(rng, sm, _bearing(RADIO)))
        if rng.random() < sm.false_sound_rate_hz * dt:
            sounds.append(Sound(azimuth_deg=round(rng.uniform(-90, 90), 1), power=0.2))
        cues.frame(t, states)
        yield t, persons, sounds
    for person, start, end, kind in pending:
        truths.append(Truth(ids[person], start, end, kind))
    s.cue_truths = cues.close()


def _other_place(s: Session, who: str, t: float) -> tuple[float, float, float]:
    other = "B" if who == "A" else "A"
    for seg in s.segments[other]:
        if seg.t0 <= t < seg.t1:
            return seg.place0
    return s.segments[other][-1].place1


def _pitch_to_robot(pos: tuple[float, float, float]) -> float:
    return math.degrees(math.atan2(ROBOT[2] - pos[2], math.hypot(pos[0], pos[1])))


def _sound(rng: random.Random, sm: SensorModel, bearing: float) -> Sound:
    if rng.random() < sm.doa_outlier_prob:
        az = rng.uniform(-90, 90)
    else:
        az = bearing + rng.gauss(0, sm.doa_sigma_deg)
    return Sound(azimuth_deg=round(az, 1), power=round(rng.uniform(0.5, 1.0), 2))


# --------------------------------------------------------------------------- files

def write_suite(directory: str | Path, suite: Sequence[Any], *, noise: str = "custom") -> list[Path]:
    """Write every session (of this world, or episodes of the home family) as
    ``session_NN.jsonl`` plus ``suite.json`` describing the suite. Each file appears only
    when complete (``io.atomic``), the index last; the sessions of an earlier, larger suite
    in the folder beyond this one's are removed after it (they would be read with it)."""
    from ..io.atomic import write_text_atomic
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, s in enumerate(suite):
        path = out / f"session_{i:02d}.jsonl"
        if isinstance(s, Session):
            meta = {"simulator": "ioi_fsm.perception.simulation.simulator", "seed": s.seed, "noise": noise,
                    "sensors": asdict(s.sensors), "duration_s": round(s.duration, 3),
                    "scenes": [{"type": k, "start": round(a, 3), "end": round(b, 3), "person": w}
                               for k, a, b, w in s.scenes]}
        else:
            meta = s.meta()
        with TraceWriter(path, meta=meta) as w:
            for frame in s.frames():
                w.frame(*frame)
            assert s.truths is not None and s.cue_truths is not None
            for tr in s.truths:
                w.truth(tr)
            for cue in s.cue_truths:
                w.cue_truth(cue)
        paths.append(path)
    if suite and not isinstance(suite[0], Session):
        from .family import BEHAVIOURS, NOISE, Ranges
        level = suite[0].level
        about: dict[str, Any] = {
            "sessions": len(suite), "family": suite[0].family, "noise": level,
            "seeds": [s.seed for s in suite], "ranges": asdict(Ranges()),
            "sensors": {k: v for k, v in asdict(NOISE[level]).items()} if level in NOISE else {},
            "behaviours": dict(BEHAVIOURS)}
    else:
        about = {"sessions": len(suite), "noise": noise, "seeds": [s.seed for s in suite],
                 "sensors": asdict(suite[0].sensors) if suite else {},
                 "scene_types": list(SCENE_TYPES)}
    write_text_atomic(out / "suite.json", json.dumps(about, indent=2) + "\n")
    mine = {p.name for p in paths}
    for old in out.glob("session_*.jsonl"):
        if old.name not in mine and old.name[8:-6].isdigit():
            old.unlink()
            old.with_suffix(".wav").unlink(missing_ok=True)
    return paths


class SessionSource:
    """A simulated session as a FrameSource (``io.sources``): its frames rendered on the fly,
    its ground truth complete once they have been read."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.meta: dict[str, Any] = {"simulator": __name__, "seed": session.seed}
        self.truths: list[Truth] = []
        self.cue_truths: list[CueTruth] = []
        self.skipped: list[tuple[int, str]] = []

    @property
    def name(self) -> str:
        return f"simulated session (seed {self.session.seed})"

    @property
    def duration(self) -> float:
        return self.session.duration

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Sound]]]:
        yield from self.session.frames()
        self.truths = list(self.session.truths or [])
        self.cue_truths = list(self.session.cue_truths or [])
