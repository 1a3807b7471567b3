"""The scenario family (``ioi simulate --family home``): every episode draws its own world.

The paper's experiment (``simulator.py``) is one living room with two people at six fixed
places. A detector tuned there may fail on any other robot's room, so this family draws
each episode's world from broad ranges (:class:`Ranges`, documented in
docs/simulation.md) and each scene's behaviour from a mix that includes the hard cases a
deployed robot meets: people who turn to the robot and then speak, or speak and then
turn, people standing a few degrees apart, head sweeps through frontal while talking to
someone else, passers-by who face the robot, a TV or radio beside or behind a person,
and people who initiate again a few seconds after an interaction ended (by the
application's ``e`` or by looking away).

An :class:`Episode` holds the true world and behaviour; ``family_render`` turns it into
frames with the sensor noise of one named level (:data:`NOISE`). Every draw comes from a
``random.Random`` seeded by the episode's seed: a seed gives the same trace everywhere.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from typing import Any

from ..errors import SettingError
from ..frame import CueTruth, Person, Sound, Truth

__all__ = ["Ranges", "Noise", "NOISE", "World", "Episode", "make_episode", "make_family",
           "BEHAVIOURS", "FAMILIES"]

FAMILIES = ("paper", "home")   # "paper": simulator.py's one world; "home": this family
Point = tuple[float, float, float]
ROBOT: Point = (0.0, 0.0, 1.0)   # the camera and the microphones; where people look at the robot


@dataclass(frozen=True)
class Ranges:
    """Where each episode's world is drawn from (uniform unless named otherwise)."""
    people: tuple[int, int] = (1, 4)              # people in the room (a passer-by is one of them)
    distance_m: tuple[float, float] = (0.8, 4.5)  # from the robot
    min_separation_deg: float = 8.0               # the closest two people stand in bearing
    seated_head_m: tuple[float, float] = (1.0, 1.25)
    standing_head_m: tuple[float, float] = (1.45, 1.8)
    standing_prob: float = 0.4
    half_fov_deg: tuple[float, float] = (30.0, 60.0)   # the camera's half field of view
    rate_hz: tuple[float, float] = (5.0, 30.0)         # frame rate
    flag_face_prob: float = 0.4        # a person's face comes as a detector's frontal flag
    flag_yaw_deg: tuple[float, float] = (15.0, 35.0)   # that detector's own frontal limit
    elevation_prob: float = 0.5        # the localizer gives an elevation
    app_end_prob: float = 0.5          # the application ends interactions (input e)
    sources: tuple[int, int] = (0, 2)  # radios and TVs
    source_near_person_prob: float = 0.4   # a source within 3-15 deg of a person (behind or beside)
    tv_prob: float = 0.5               # a source is a TV (it talks) rather than a radio (music)
    duration_s: tuple[float, float] = (90.0, 150.0)


@dataclass(frozen=True)
class Noise:
    """The sensor noise of one level; each episode scales it by a factor drawn in ``spread``."""
    position_sigma_m: float = 0.05
    dropout_rate_hz: float = 0.04       # track dropouts per person per second
    dropout_mean_s: float = 0.35        # mean length (exponential)
    id_switch_rate_per_h: float = 6.0
    occlusion_prob: float = 0.6         # a person hidden behind a nearer one is missed, per frame
    face_miss_prob: float = 0.05        # at 1 m
    face_miss_per_m: float = 0.03
    yaw_sigma_deg: float = 6.0
    pitch_sigma_deg: float = 6.0
    pitch_bias_deg: float = 4.0
    flag_flip_prob: float = 0.04        # a frontal flag wrong, per frame
    speech_miss_prob: float = 0.1       # at 1 m
    speech_miss_per_m: float = 0.06
    doa_sigma_deg: float = 5.0
    elevation_sigma_deg: float = 6.0
    doa_outlier_prob: float = 0.03
    false_sound_rate_hz: float = 0.15
    source_miss_prob: float = 0.15      # a frame of radio or TV not detected
    jitter: float = 0.15                # frame time noise, a fraction of the period
    frame_drop_prob: float = 0.03
    spread: tuple[float, float] = (0.6, 1.4)

    def scaled(self, k: float) -> Noise:
        """Every noise figure times ``k`` (probabilities capped at 0.95, jitter at 0.45)."""
        from .simulator import scale_noise
        out: Noise = scale_noise(self, k, keep=("spread",), caps={"jitter": 0.45})
        return out


NOISE = {"none": Noise().scaled(0.0), "low": Noise().scaled(0.5), "mid": Noise(),
         "high": Noise().scaled(2.0)}

# behaviour -> weight in an episode's scene mix; see docs/simulation.md for each
BEHAVIOURS = {"turn_then_speak": 3, "speak_then_turn": 2, "long_look": 2, "reinitiate": 2,
              "glance": 3, "conversation": 3, "passer_by": 2, "idle": 1}


@dataclass(frozen=True)
class Agent:
    """One person of the world: where they are, how their face reaches the robot."""
    name: str
    place: Point
    face: str            # "pose" (yaw/pitch) or "flag" (a detector's frontal verdict)
    flag_yaw_deg: float


@dataclass(frozen=True)
class NoiseSource:
    kind: str            # "radio" or "tv"
    place: Point
    on: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class World:
    half_fov_deg: float
    rate_hz: float
    elevation: bool
    app_ends: bool
    agents: tuple[Agent, ...]
    sources: tuple[NoiseSource, ...]
    duration: float


@dataclass
class Seg:
    """What one person does from t0 to t1: where (moving from pos0 to pos1), where they look
    ("robot", "away" with a yaw, "person" with a name, "sweep" from yaw0 to yaw1), speaking."""
    t0: float
    t1: float
    pos0: Point
    pos1: Point
    look: str
    arg: Any = None
    speaking: bool = False
    visible: bool = True


@dataclass
class Episode:
    """One episode: world, behaviour, truths and the application's ends of interaction."""
    seed: int
    family: str
    level: str
    noise: Noise
    world: World
    segs: dict[str, list[Seg]]
    truths_true: list[tuple[str, float, float, str]]
    ends_true: list[tuple[str, float]]           # (person, t): the application gives e
    scenes: list[tuple[str, float, float, str]]
    truths: list[Truth] | None = None
    cue_truths: list[CueTruth] | None = None     # each cue's true state, after frames() ran

    @property
    def duration(self) -> float:
        return self.world.duration

    def frames(self) -> Iterator[tuple[float, list[Person], list[Sound]] |
                                 tuple[float, list[Person], list[Sound], dict[str, list[str]]]]:
        """The sensor view, frame by frame (with ``{"e": ids}`` where the application ends an
        interaction); fills ``self.truths`` with track ids as it goes, and ``self.cue_truths``
        at the end."""
        from .family_render import render
        return render(self)

    def meta(self) -> dict[str, Any]:
        w = self.world
        return {"simulator": __name__, "family": self.family, "seed": self.seed, "noise": self.level,
                "sensors": {k: round(v, 4) for k, v in asdict(self.noise).items() if k != "spread"},
                "world": {"half_fov_deg": round(w.half_fov_deg, 2), "rate_hz": round(w.rate_hz, 2),
                          "elevation": w.elevation, "app_ends": w.app_ends,
                          "people": [{"name": a.name, "place": [round(c, 3) for c in a.place],
                                      "face": a.face} for a in w.agents],
                          "sources": [{"kind": s.kind, "place": [round(c, 3) for c in s.place]}
                                      for s in w.sources]},
                "duration_s": round(w.duration, 3),
                "scenes": [{"type": k, "start": round(a, 3), "end": round(b, 3), "person": p}
                           for k, a, b, p in self.scenes]}


def bearing(p: Point) -> float:
    return math.degrees(math.atan2(p[1], p[0]))


def _polar(r: float, az_deg: float, z: float) -> Point:
    a = math.radians(az_deg)
    return (r * math.cos(a), r * math.sin(a), z)


def _draw_world(rng: random.Random, rg: Ranges) -> World:
    fov = rng.uniform(*rg.half_fov_deg)
    n = rng.randint(*rg.people)
    agents: list[Agent] = []
    bearings: list[float] = []
    while len(agents) < n:
        for _ in range(200):   # rejection: people at least min_separation apart in bearing
            az = rng.uniform(-fov + 3.0, fov - 3.0)
            if all(abs(az - b) >= rg.min_separation_deg for b in bearings):
                break
        else:
            break
        # one pair in three stands as close as the ranges allow
        if bearings and rng.random() < 0.33:
            near = rng.choice(bearings)
            az2 = near + rng.choice((-1, 1)) * rng.uniform(rg.min_separation_deg, 14.0)
            if abs(az2) < fov - 2.0 and all(abs(az2 - b) >= rg.min_separation_deg for b in bearings):
                az = az2
        standing = rng.random() < rg.standing_prob
        z = rng.uniform(*(rg.standing_head_m if standing else rg.seated_head_m))
        face = "flag" if rng.random() < rg.flag_face_prob else "pose"
        agents.append(Agent("ABCD"[len(agents)], _polar(rng.uniform(*rg.distance_m), az, z), face,
                            rng.uniform(*rg.flag_yaw_deg)))
        bearings.append(az)
    duration = rng.uniform(*rg.duration_s)
    sources: list[NoiseSource] = []
    for _ in range(rng.randint(*rg.sources)):
        if agents and rng.random() < rg.source_near_person_prob:
            a = rng.choice(agents)
            az = bearing(a.place) + rng.choice((-1, 1)) * rng.uniform(3.0, 15.0)
            r = math.hypot(a.place[0], a.place[1]) + rng.uniform(-0.5, 2.0)   # beside or behind
        else:
            az, r = rng.uniform(-180.0, 180.0), rng.uniform(1.0, 5.0)
        on: list[tuple[float, float]] = []
        t = rng.uniform(0.0, 30.0)
        while t < duration:
            length = rng.uniform(10.0, 60.0)
            on.append((round(t, 3), round(min(duration, t + length), 3)))
            t += length + rng.uniform(5.0, 40.0)
        kind = "tv" if rng.random() < rg.tv_prob else "radio"
        sources.append(NoiseSource(kind, _polar(max(0.8, r), az, rng.uniform(0.4, 1.2)), tuple(on)))
    return World(fov, rng.uniform(*rg.rate_hz), rng.random() < rg.elevation_prob,
                 rng.random() < rg.app_end_prob, tuple(agents), tuple(sources), duration)


def make_episode(seed: int, *, level: str = "mid", ranges: Ranges | None = None,
                 noise: Noise | None = None) -> Episode:
    """One episode of the home family: its world, its scenes and its sensors' noise level."""
    if level not in NOISE and noise is None:
        raise SettingError(f"unknown noise level {level!r}; the family's levels: {', '.join(NOISE)}",
                           field="noise")
    from .family_behaviour import Script
    rng = random.Random(seed)
    world = _draw_world(rng, ranges or Ranges())
    base = noise or NOISE[level]
    k = rng.uniform(*base.spread)
    script = Script(rng, world)
    script.run()
    world = replace(world, duration=script.t)
    return Episode(seed, "home", level, base.scaled(k), world, script.segs, script.truths,
                   script.ends, script.scenes)


def make_family(seed: int = 1, *, episodes: int = 10, level: str = "mid",
                ranges: Ranges | None = None) -> list[Episode]:
    """A suite of the family: ``episodes`` episodes with seeds ``seed * 1000 + i``."""
    return [make_episode(seed * 1000 + i, level=level, ranges=ranges) for i in range(episodes)]
