"""Speaker localization, eq. (1): which tracked person a sound comes from.

    X_hat = argmax_i <X_i, S>,  rejected when angle(X_hat, S) > delta_l              (eq. 1)

over the people in view and those still tracked through a dropout (at their last
position); each sound goes to at most one person, and a sound no person is near (a radio,
a TV) is rejected and sets nobody's speech cue.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from ..frame import Person, Sound

__all__ = ["Association", "Hearing", "associate", "candidates", "localize", "sound_vector"]


def sound_vector(sound: Sound) -> tuple[float, float, float, bool]:
    """(x, y, z, planar) unit direction of a sound; planar when it has no elevation (a horizontal
    bearing only: localization then compares bearings in the horizontal plane)."""
    az = sound.azimuth_deg
    if az is not None:
        el = sound.elevation_deg
        a = math.radians(az)
        if el is None:
            return math.cos(a), math.sin(a), 0.0, True
        e = math.radians(el)
        return math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e), False
    assert sound.direction is not None
    x, y, z = sound.direction
    n = math.sqrt(x * x + y * y + z * z)
    return x / n, y / n, z / n, False


class Association(NamedTuple):
    """Where one sound went: ``person`` (None: rejected), the angle to the best candidate."""
    person: str | None
    candidate: str | None   # the argmax of eq. (1), even when rejected
    angle_deg: float        # angle between the candidate and the sound (nan: nobody to pick)


def localize(positions: Sequence[tuple[str, float, float, float]], sound: Sound,
             delta_l_deg: float = 15.0, metric: str = "dot", min_speech: float = 0.0) -> Association:
    """Eq. (1): X_hat = argmax_i <X_i, S>, rejected when angle(X_hat, S) > delta_l.

    ``positions`` are (id, x, y, z) in the robot frame. Each sound goes to at most one person.
    A sound whose ``speech_prob`` is below ``min_speech`` is rejected too (a sound without
    one is taken as speech): the candidate is still given."""
    sx, sy, sz, planar = sound_vector(sound)
    best: str | None = None
    best_score = -math.inf
    best_cos = 0.0
    for pid, x, y, z in positions:
        if planar:
            z = 0.0
        norm = math.sqrt(x * x + y * y + z * z)
        if norm == 0.0:
            continue  # a person at the robot's own position has no direction
        dot = x * sx + y * sy + z * sz                  # <X_i, S>, |S| = 1
        score = dot if metric == "dot" else dot / norm  # eq. (1), or its cosine variant
        if score > best_score:
            best, best_score, best_cos = pid, score, dot / norm
    if best is None:
        return Association(None, None, math.nan)
    angle = math.degrees(math.acos(max(-1.0, min(1.0, best_cos))))
    speech = sound.speech_prob is None or sound.speech_prob >= min_speech
    return Association(best if angle <= delta_l_deg and speech else None, best, angle)


def candidates(tracks: Mapping[str, Any], persons: Sequence[Person]
               ) -> tuple[list[tuple[str, float, float, float]], set[str]]:
    """The candidates of eq. (1) as (id, x, y, z): the people in view, then the tracks in a
    dropout at their last position (``tracks[id].pos``, in the order the tracks began:
    deterministic); and the ids in view."""
    where = [(p.id, p.position[0], p.position[1], p.position[2]) for p in persons]
    here = {w[0] for w in where}
    if not here.issuperset(tracks):
        where += [(pid, tr.pos[0], tr.pos[1], tr.pos[2]) for pid, tr in tracks.items() if pid not in here]
    return where, here


def associate(tracks: Mapping[str, Any], persons: Sequence[Person], sounds: Sequence[Sound],
              delta_l: float, metric: str, min_speech: float = 0.0) -> tuple[list[Association], set[str]]:
    """Eq. (1) for every sound, over the people in view and those still tracked in a dropout
    (at their last position, ``tracks[id].pos``): (associations, ids with speech)."""
    where, _ = candidates(tracks, persons)
    found = [localize(where, s, delta_l, metric, min_speech) for s in sounds]
    return found, {a.person for a in found if a.person is not None}


class Hearing:
    """Step 3 of the contract: eq. (1) for each frame's sounds, remembering the last frame.

    Detectors that run in lockstep on the same frames (as in ``ioi compare``) may share one
    (``Detector(..., hearing=h)``): a frame (the same ``t`` and the same lists, not changed
    while the detectors step through it) is then associated once for all of them whenever
    their candidates agree (no track in a dropout, or the same ones at the same places);
    otherwise it is associated anew. Either way the result is :func:`associate`'s."""

    __slots__ = ("delta_l", "metric", "min_speech", "_frame", "_here", "_where", "_result")

    def __init__(self, delta_l: float, metric: str, min_speech: float = 0.0) -> None:
        self.delta_l, self.metric, self.min_speech = delta_l, metric, min_speech
        self._frame: tuple[float, Sequence[Person], Sequence[Sound]] | None = None
        self._here: set[str] = set()
        self._where: list[tuple[str, float, float, float]] = []
        self._result: tuple[list[Association], set[str]] = ([], set())

    def __call__(self, t: float, tracks: Mapping[str, Any], persons: Sequence[Person],
                 sounds: Sequence[Sound]) -> tuple[list[Association], set[str]]:
        """(associations, ids with speech) for the sounds of the frame at ``t``."""
        frame = self._frame
        if frame is not None and frame[0] == t and frame[1] is persons and frame[2] is sounds:
            # the frame seen last: the answer holds when the candidates are the same
            if len(self._where) == len(persons) and self._here.issuperset(tracks):
                return self._result  # nobody in a dropout, for this detector or the last
            where, here = candidates(tracks, persons)
            if where == self._where:
                return self._result
        else:
            where, here = candidates(tracks, persons)
        found = [localize(where, s, self.delta_l, self.metric, self.min_speech) for s in sounds]
        self._frame, self._here, self._where = (t, persons, sounds), here, where
        self._result = found, {a.person for a in found if a.person is not None}
        return self._result
