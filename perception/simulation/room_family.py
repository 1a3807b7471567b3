"""A family of rooms for validating sound source localization (issue 13).

Every scene draws its room from broad documented ranges, so that localization is judged on
rooms it was not tuned on (``bench/validate_ssl.py --family``):

* a shoebox 4-8 x 3.5-7 x 2.4-3 m, RT60 0.2-0.9 s, white sensor noise at SNR 0-30 dB
  (relative to the reverberant mixture);
* the robot's array 0.6-1.3 m high, at least 1 m from every wall;
* 1-3 speakers and 0-2 silent persons, 1-4 m away (inside the room), at least 20 deg apart in
  azimuth, mouths at seated (1.05-1.25 m) or standing (1.45-1.75 m) heights; each speaker
  talks in turns of 1-2.5 s with pauses of 0.3-1.5 s, independently (so they overlap);
* one interferer or none, each a quarter of the scenes: radio music, a talking TV (speech,
  band-limited to 300-3400 Hz), or a fan (low-passed noise), 1.5-4 m away and at least 25 deg
  from every person (12.5 deg in a room that has no such place: 72 of the seeds 0-20000, none
  of 1-160); the radio and the TV at -6 to +3 dB, the fan at -15 to -5 dB, against one
  speaker.

The truth of each block: which speakers are talking (their dry signal's level above half its
level while talking) and which are silent (below 5 % of it), every person's and the
interferer's azimuth and elevation in the array's frame. pyroomacoustics is imported only
when a scene is rendered.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .rooms import speech

__all__ = ["RoomSource", "RoomScene", "draw_room", "render_room", "music", "fan_noise", "band_limit",
           "INTERFERERS"]

INTERFERERS = ("none", "radio", "tv", "fan")


@dataclass(frozen=True)
class RoomSource:
    """A person or an interferer: ``kind`` is ``speaker``, ``silent``, ``radio``, ``tv`` or ``fan``;
    position in the array's frame (metres: x forward, y left, z up)."""
    kind: str
    position: tuple[float, float, float]

    @property
    def azimuth_deg(self) -> float:
        return math.degrees(math.atan2(self.position[1], self.position[0]))

    @property
    def elevation_deg(self) -> float:
        x, y, z = self.position
        return math.degrees(math.atan2(z, math.hypot(x, y)))


@dataclass(frozen=True)
class RoomScene:
    seed: int
    room: tuple[float, float, float]
    rt60: float
    snr_db: float
    array_at: tuple[float, float, float]          # the array's centre in room coordinates
    sources: tuple[RoomSource, ...]
    talk: tuple[tuple[tuple[float, float], ...], ...]   # per speaker, its turns (start, end) in s
    level_db: float                                # the interferer's level against one speaker
    seconds: float

    @property
    def speakers(self) -> list[RoomSource]:
        return [s for s in self.sources if s.kind == "speaker"]

    @property
    def interferer(self) -> str:
        return next((s.kind for s in self.sources if s.kind in INTERFERERS), "none")


def draw_room(seed: int, *, seconds: float = 6.0) -> RoomScene:
    """One scene of the family (the module's text gives the ranges)."""
    rng = np.random.default_rng(seed)
    room = (float(rng.uniform(4, 8)), float(rng.uniform(3.5, 7)), float(rng.uniform(2.4, 3.0)))
    centre = (float(rng.uniform(1, room[0] - 1)), float(rng.uniform(1, room[1] - 1)),
              float(rng.uniform(0.6, 1.3)))
    taken: list[float] = []

    def place(kind: str, near: tuple[float, float], height: tuple[float, float], gap: float) -> RoomSource:
        # a small room with its array near a wall may have no place at this distance and gap
        # (seeds 1649 and 1882 of 900 drawn): then half the gap, then none, then the nearest
        # distance the room allows; a scene that drew a place at once is as before
        d_lo = near[0]
        for gap_now, lo in ((gap, d_lo), (gap / 2, d_lo), (0.0, d_lo), (0.0, 0.5)):
            for _ in range(1000):
                az = float(rng.uniform(-180, 180))
                d = float(rng.uniform(lo, near[1]))
                x, y = centre[0] + d * math.cos(math.radians(az)), centre[1] + d * math.sin(math.radians(az))
                if not (0.3 < x < room[0] - 0.3 and 0.3 < y < room[1] - 0.3):
                    continue
                if all(abs((az - a + 180) % 360 - 180) >= gap_now for a in taken):
                    taken.append(az)
                    z = float(rng.uniform(*height)) - centre[2]
                    return RoomSource(kind, (x - centre[0], y - centre[1], z))
        raise RuntimeError(f"room seed {seed}: no place for a {kind}")  # pragma: no cover

    def person_height() -> tuple[float, float]:
        return (1.05, 1.25) if rng.random() < 0.5 else (1.45, 1.75)

    n_speakers, n_silent = int(rng.integers(1, 4)), int(rng.integers(0, 3))
    sources = [place("speaker", (1.0, 4.0), person_height(), 20.0) for _ in range(n_speakers)]
    sources += [place("silent", (1.0, 4.0), person_height(), 20.0) for _ in range(n_silent)]
    kind = INTERFERERS[int(rng.integers(len(INTERFERERS)))]
    level = 0.0
    if kind != "none":
        sources.append(place(kind, (1.5, 4.0), (0.3, 1.5), 25.0))
        level = float(rng.uniform(-15, -5) if kind == "fan" else rng.uniform(-6, 3))
    talk = []
    for _ in range(n_speakers):
        turns, t = [], float(rng.uniform(0, 1.0))
        while t < seconds - 0.5:
            end = min(seconds, t + float(rng.uniform(1.0, 2.5)))
            turns.append((t, end))
            t = end + float(rng.uniform(0.3, 1.5))
        talk.append(tuple(turns))
    return RoomScene(seed, room, float(rng.uniform(0.2, 0.9)), float(rng.uniform(0, 30)), centre,
                     tuple(sources), tuple(talk), level, seconds)


def music(seconds: float, fs: int = 16000, *, seed: int = 0) -> np.ndarray:
    """Radio music: chords of harmonic notes changing every 0.25-0.5 s over a beat of noise
    bursts (a stand-in; no audio ships with the project)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    out = np.zeros(n)
    t = 0
    while t < n:
        dur = int(rng.uniform(0.25, 0.5) * fs)
        tt = np.arange(min(dur, n - t)) / fs
        for f0 in 110.0 * 2 ** (rng.integers(0, 24, size=3) / 12):
            for h in range(1, 6):
                out[t:t + len(tt)] += np.sin(2 * np.pi * f0 * h * tt + rng.uniform(0, 6.3)) / h
        out[t:t + len(tt)] *= np.exp(-tt * 3.0)
        t += dur
    beat = int(0.5 * fs)
    for s in range(0, n, beat):
        k = min(int(0.04 * fs), n - s)
        out[s:s + k] += rng.standard_normal(k) * np.exp(-np.arange(k) / (0.01 * fs)) * 2
    peak: float = float(np.abs(out).max()) or 1.0
    y: np.ndarray = out / peak
    return y


def fan_noise(seconds: float, fs: int = 16000, *, seed: int = 0) -> np.ndarray:
    """A fan: white noise low-passed (most energy under about 1 kHz) with a faint hum."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / fs)
    x = np.fft.irfft(spec / (1 + (f / 800.0) ** 2), n=n) + 0.05 * np.sin(2 * np.pi * 120 * np.arange(n) / fs)
    y: np.ndarray = x / (np.abs(x).max() + 1e-12)
    return y


def band_limit(x: np.ndarray, fs: int, lo: float, hi: float) -> np.ndarray:
    """``x`` with only its spectrum between ``lo`` and ``hi`` Hz (a TV's loudspeaker)."""
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), 1 / fs)
    out: np.ndarray = np.fft.irfft(spec * ((f >= lo) & (f <= hi)), n=len(x))
    return out


def render_room(scene: RoomScene, array_xyz: np.ndarray, *, fs: int = 16000, max_order: int = 12
                ) -> tuple[np.ndarray, list[np.ndarray], str]:
    """What the array hears: (channels x samples, each speaker's dry signal, the speech kind).

    ``max_order`` caps the image-source order (the RT60 still sets the walls' absorption)."""
    import pyroomacoustics as pra

    n = int(scene.seconds * fs)
    absorption, order = pra.inverse_sabine(scene.rt60, list(scene.room))
    room = pra.ShoeBox(list(scene.room), fs=fs, materials=pra.Material(absorption),
                       max_order=min(order, max_order))
    centre = np.asarray(scene.array_at)
    dry: list[np.ndarray] = []
    kinds = set()
    for k, (src, turns) in enumerate(zip(scene.speakers, scene.talk)):
        sig = np.zeros(n)
        for j, (a, b) in enumerate(turns):
            voice, kind = speech(b - a, fs, seed=scene.seed * 100 + 10 * k + j)
            kinds.add(kind)
            i = int(a * fs)
            sig[i:i + len(voice)] = voice[: n - i]
        dry.append(sig)
        room.add_source((centre + np.asarray(src.position)).tolist(), signal=sig)
    for src in scene.sources:
        if src.kind in ("radio", "tv", "fan"):
            if src.kind == "radio":
                sig = music(scene.seconds, fs, seed=scene.seed)
            elif src.kind == "tv":
                voice, kind = speech(scene.seconds, fs, seed=scene.seed * 100 + 99)
                kinds.add(kind)
                sig = band_limit(voice, fs, 300.0, 3400.0)
            else:
                sig = fan_noise(scene.seconds, fs, seed=scene.seed)
            ref = max(float(np.sqrt(np.mean(d[d != 0] ** 2))) if np.any(d) else 0.0 for d in dry) or 0.3
            sig = sig / (np.sqrt(np.mean(sig ** 2)) + 1e-12) * ref * 10 ** (scene.level_db / 20)
            room.add_source((centre + np.asarray(src.position)).tolist(), signal=sig)
    room.add_microphone_array(pra.MicrophoneArray((centre[None, :] + array_xyz).T, fs))
    room.simulate()
    x = np.asarray(room.mic_array.signals, dtype=float)[:, :n]
    rng = np.random.default_rng(scene.seed)
    x = x + rng.standard_normal(x.shape) * x.std() * 10 ** (-scene.snr_db / 20)
    return x, dry, ", ".join(sorted(kinds))


def active_blocks(dry: Sequence[np.ndarray], starts: Sequence[int], size: int, *, above: float = 0.5
                  ) -> list[list[bool]]:
    """Per block (by start sample) and per speaker: is the speaker's level in the block above
    ``above`` times its level while talking (0.5: talking in it; 0.05: audible at all, so
    that below it the speaker is silent there, reverberation tails aside)."""
    out = []
    levels = [float(np.sqrt(np.mean(d[d != 0] ** 2))) if np.any(d) else 0.0 for d in dry]
    for s in starts:
        row = []
        for d, lv in zip(dry, levels):
            seg = d[s:s + size]
            row.append(bool(lv > 0 and seg.size and np.sqrt(np.mean(seg ** 2)) > above * lv))
        out.append(row)
    return out
