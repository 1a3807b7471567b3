"""What the robot's array hears in a simulated session (``ioi simulate --audio``).

A session of the paper's room (``simulator.Session``) or an episode of the home family
(``family.Episode``) is rendered in a room whose acoustics are drawn from the ranges of the
room family (``room_family``, issue 13), per session seed:

* RT60 0.2-0.9 s, white sensor noise at SNR 0-30 dB (against the reverberant mixture),
  the array 0.6-1.3 m above the floor;
* a shoebox that holds the robot, the people and the session's radios and TVs, with
  0.5-2 m more on every side (2.4-3 m high);
* the session's own interferers where they stand and while they play: a radio plays music
  (``room_family.music``), a TV talks (speech band-limited to 300-3400 Hz), at -6 to +3 dB
  against the speakers; and in a quarter of the sessions a fan (low-passed noise) at -15 to
  -5 dB, 1.5-4 m away;
* every utterance at its speaker's mouth (a walking speaker in 0.5 s pieces along the way).

The room impulse responses come from pyroomacoustics' image-source method (imported only
here, when a session is rendered); each signal is convolved over its own span only, so an
episode of two minutes renders in seconds. Positions are in the robot frame (x forward, y
left, z up from the floor under the robot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .room_family import band_limit, fan_noise, music
from .rooms import speech

__all__ = ["Acoustics", "draw_acoustics", "render_session"]

Point = tuple[float, float, float]


@dataclass(frozen=True)
class Acoustics:
    """The room a session is heard in (module text: the ranges)."""
    rt60: float
    snr_db: float
    array_height: float
    margins: tuple[float, float, float, float]     # beyond the scene: -x, +x, -y, +y (m)
    height: float
    interferer_db: float                           # a radio's or TV's level against a speaker
    fan: tuple[float, float] | None                # (azimuth deg, distance m) or none
    fan_db: float

    def describe(self) -> dict[str, Any]:
        return {"rt60_s": round(self.rt60, 3), "snr_db": round(self.snr_db, 1),
                "array_height_m": round(self.array_height, 2),
                "fan": None if self.fan is None else {"azimuth_deg": round(self.fan[0], 1),
                                                      "distance_m": round(self.fan[1], 2),
                                                      "level_db": round(self.fan_db, 1)},
                "interferer_db": round(self.interferer_db, 1)}


def _base(seed: int) -> int:
    """A session seed as a non-negative integer for numpy's generators (any int is a seed)."""
    return int(seed) % 2**31


def draw_acoustics(seed: int) -> Acoustics:
    """The acoustics of the session with this seed (independent of its behaviour's draws)."""
    rng = np.random.default_rng([13, _base(seed)])
    rt60 = float(rng.uniform(0.2, 0.9))
    snr = float(rng.uniform(0.0, 30.0))
    height = float(rng.uniform(0.6, 1.3))
    margins = tuple(float(m) for m in rng.uniform(0.5, 2.0, size=4))
    top = float(rng.uniform(2.4, 3.0))
    level = float(rng.uniform(-6.0, 3.0))
    fan = (float(rng.uniform(-180, 180)), float(rng.uniform(1.5, 4.0))) if rng.random() < 0.25 else None
    return Acoustics(rt60, snr, height, margins, top, level, fan,  # type: ignore[arg-type]
                     float(rng.uniform(-15.0, -5.0)))


@dataclass(frozen=True)
class _Piece:
    """A stretch of one signal at one place: speech of a person, or an interferer."""
    t0: float
    t1: float
    at: Point
    kind: str            # "speech", "radio", "tv" or "fan"


def _speech_pieces(session: Any) -> list[_Piece]:
    """Every utterance of the session, where it is said (a walk in 0.5 s pieces)."""
    segments = session.segments if hasattr(session, "segments") else session.segs
    out = []
    for segs in segments.values():
        for seg in segs:
            if not seg.speaking or seg.t1 <= seg.t0:
                continue
            p0 = getattr(seg, "place0", None) or seg.pos0
            p1 = getattr(seg, "place1", None) or getattr(seg, "pos1", p0)
            n = 1 if p0 == p1 else max(1, math.ceil((seg.t1 - seg.t0) / 0.5))
            for i in range(n):
                a = seg.t0 + (seg.t1 - seg.t0) * i / n
                b = seg.t0 + (seg.t1 - seg.t0) * (i + 1) / n
                w = (i + 0.5) / n
                at = tuple(float(u + (v - u) * w) for u, v in zip(p0, p1))
                out.append(_Piece(a, b, at, "speech"))  # type: ignore[arg-type]
    return out


def _interferer_pieces(session: Any, acoustics: Acoustics) -> list[_Piece]:
    """The session's radios and TVs while they play, and the drawn fan (all the time)."""
    from .simulator import RADIO
    out = []
    if hasattr(session, "radio"):        # the paper's room: one radio at a fixed place
        out += [_Piece(a, b, RADIO, "radio") for a, b in session.radio]
    else:
        for src in session.world.sources:
            out += [_Piece(a, b, src.place, src.kind) for a, b in src.on]
    if acoustics.fan is not None:
        az, d = acoustics.fan
        out.append(_Piece(0.0, float(session.duration), (d * math.cos(math.radians(az)),
                                                         d * math.sin(math.radians(az)), 0.4), "fan"))
    return out


def render_session(session: Any, array_xyz: np.ndarray, *, fs: int = 16000, max_order: int = 12
                   ) -> tuple[np.ndarray, dict[str, Any]]:
    """(channels x samples, a description of the room and the signals) for one session.

    ``array_xyz`` (M x 3, metres) is the array's geometry around its centre; ``max_order`` caps
    the image-source order (the RT60 still sets the walls' absorption)."""
    import pyroomacoustics as pra
    from scipy.signal import fftconvolve

    ac = draw_acoustics(int(session.seed))
    base = _base(session.seed)
    speech_parts = _speech_pieces(session)
    noise_parts = _interferer_pieces(session, ac)
    parts = speech_parts + noise_parts
    mouth = (0.0, 0.0, ac.array_height)
    xs = [p.at[0] for p in parts] + [mouth[0]]
    ys = [p.at[1] for p in parts] + [mouth[1]]
    lo = (min(xs) - ac.margins[0], min(ys) - ac.margins[2])
    size = [max(xs) + ac.margins[1] - lo[0], max(ys) + ac.margins[3] - lo[1],
            max(ac.height, max(p.at[2] for p in parts) + 0.4 if parts else ac.height)]

    def room_xyz(p: Sequence[float]) -> list[float]:
        return [p[0] - lo[0], p[1] - lo[1], min(max(p[2], 0.1), size[2] - 0.1)]

    try:
        absorption, order = pra.inverse_sabine(ac.rt60, size)
    except ValueError:   # a big room cannot be that dry: the walls absorb all they can
        absorption, order = 0.99, 1
    room = pra.ShoeBox(size, fs=fs, materials=pra.Material(float(absorption)),
                       max_order=min(order, max_order))
    places = sorted({p.at for p in parts})
    for p in places:
        room.add_source(room_xyz(p))
    centre = np.asarray(room_xyz(mouth))
    room.add_microphone_array(pra.MicrophoneArray((centre[None, :] + array_xyz).T, fs))
    n = int(float(session.duration) * fs)
    m = len(array_xyz)
    x = np.zeros((m, n))
    kinds: set[str] = set()
    if not parts:
        rng = np.random.default_rng([13, base, 1])
        return rng.standard_normal((m, n)) * 1e-3, {**ac.describe(), "speech": "none",
                                                     "room_m": [round(s, 2) for s in size]}
    room.compute_rir()
    index = {p: i for i, p in enumerate(places)}
    voice_level: list[float] = []

    def add(signal: np.ndarray, t0: float, at: Point) -> None:
        start = int(t0 * fs)
        j = index[at]
        for mic in range(m):
            y = fftconvolve(signal, np.asarray(room.rir[mic][j]))[: n - start]
            x[mic, start:start + len(y)] += y

    for k, piece in enumerate(sorted(speech_parts, key=lambda p: (p.t0, p.at))):
        voice, kind = speech(piece.t1 - piece.t0, fs, seed=base * 1000 + k)
        kinds.add(kind)
        voice_level.append(float(np.sqrt(np.mean(voice ** 2))) if voice.size else 0.0)
        add(voice, piece.t0, piece.at)
    ref = float(np.median(voice_level)) if voice_level else 0.3
    for k, piece in enumerate(noise_parts):
        seconds = piece.t1 - piece.t0
        seed = base * 1000 + 900 + k
        if piece.kind == "radio":
            sig, db = music(seconds, fs, seed=seed), ac.interferer_db
        elif piece.kind == "tv":
            voice, kind = speech(seconds, fs, seed=seed)
            kinds.add(kind)
            sig, db = band_limit(voice, fs, 300.0, 3400.0), ac.interferer_db
        else:
            sig, db = fan_noise(seconds, fs, seed=seed), ac.fan_db
        sig = sig / (np.sqrt(np.mean(sig ** 2)) + 1e-12) * ref * 10 ** (db / 20)
        add(sig, piece.t0, piece.at)
    rng = np.random.default_rng([13, base, 2])
    level = float(x.std()) or 1e-3
    x += rng.standard_normal(x.shape) * level * 10 ** (-ac.snr_db / 20)
    return x, {**ac.describe(), "speech": ", ".join(sorted(kinds)) or "none",
               "room_m": [round(s, 2) for s in size]}
