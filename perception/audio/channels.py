"""The microphones themselves: their gains equalized over the stream (eq. S0), and a
microphone that has failed, found from its level against the array's and left out (eq. C1).

Eq. S0 (``Localizer(equalize="running")``, :class:`GainEqualizer`): each microphone's STFT
frames are scaled by

    L_k(m, c) = ln P_k(m, c) - mean_m' ln P_k(m', c),   P_k(m, c) = sum_b sum_{f in c} |X_m,b(f)|^2
    g(m) = exp(-median_c median_k L_k(m, c) / 2)                                      (S0)

with c the groups of ``EQ_GROUP`` (8) adjacent bins of the band (250 Hz at the defaults) and k
the stream's last ``EQ_BLOCKS`` blocks (this one included; a block where a microphone has no
power in c does not count for c). A compact array hears nearly one level at every microphone,
so a lasting difference is the microphone's gain, which the localizer's steering vectors take
to be equal. The geometric mean makes a constant gain per microphone cancel exactly; the median
over the blocks lets a knock on one microphone pass (it is a few blocks), the median over the
groups a tone heard by one microphone (a fan's whine: one group or two); the window forgets a
microphone that dropped out and came back.

A failed microphone (eq. C1, :class:`ChannelWatch`). The steering vectors of every method take
each microphone to hear the field at its place. A microphone that has died (a broken wire, a
loose connector: digital zeros or its amplifier's hiss alone) or that hears what the others do
not (a crackle, a covered port, a tapping finger) breaks that, and costs the localizer most of
its detections (a dead microphone of seven: a review's rooms 87 -> 68 % of speech blocks). On
an array a few centimetres across every microphone hears nearly one level, within the
microphones' tolerances (about 1 dB for MEMS parts), so a level far from the others' is the
microphone's fault, not the room's.

Per block, each microphone m's level in each group c of adjacent bins of the band (the groups
of eq. S0: 250 Hz at the defaults) against the median over the array, and the median of that
over the groups:

    d(m, c) = 10 log10( P(m, c) / median_m' P(m', c) ),   P(m, c) = sum_b sum_{f in c} |X_m,b(f)|^2
    D(m) = median_c d(m, c)    (over the groups whose median is not 0)                  (C1)

The median over the groups lets a tone heard by one microphone pass (a fan's whine fills a
group or two; leaving the microphone out for it cost the default 6 points of recall in the
training rooms where the broadband level was compared), where a dead or hissing microphone is
off in every group.

A microphone in use has **failed** once |D(m)| >= ``limit_db`` (20 dB: far beyond the MEMS
parts' 1 dB and the 3 dB gain spread this project measured a localizer through) in ``persist``
blocks (4: about one second at the defaults) with no block within ``back_db`` (6 dB) of the
array's between them: a knock of half a second, followed by the microphone's usual level, does
not count, and a level in between changes nothing (in a quiet room's pause a dead
microphone's own noise may come within 10 dB of the others'; speech in bursts still counts).
D = -inf (no power at all while the others hear something) is ``silent``, another level below
the array's ``quiet``, above it ``loud``. A failed microphone is left out of the localization
(``drop``) when that leaves at least ``min_kept`` (the localizer's sources + 2, so MUSIC's
noise subspace keeps two dimensions, as ``detection.default_subspace`` asks; three for SRP),
else it is reported and kept, and left out later when another comes back. It is **back** once
|D(m)| <= ``back_db`` in ``persist`` blocks with none beyond ``limit_db`` between them. A block
in which every group's median is 0 decides nothing: the array hears nothing, or fewer than
half its microphones do (``unjudged`` counts those with some sound).

The median is over all M microphones, those left out included, so it holds while fewer than
half have failed; with more, nothing is told, and ``unjudged`` says so. Nothing here depends
on the level itself (only on ratios): a quiet float recording is judged as a loud one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SettingError

__all__ = ["ChannelEvent", "ChannelWatch", "GainEqualizer", "EQ_BLOCKS", "EQ_GROUP", "FAULTY", "LIMIT_DB",
           "BACK_DB", "PERSIST", "group_power", "mic_note", "parse_channels"]

FAULTY = ("drop", "keep")   # a failed microphone: left out of the localization, or only reported
EQ_BLOCKS, EQ_GROUP = 120, 8     # eq. S0's window (blocks: 31 s at the defaults) and bins per group
LIMIT_DB = 20.0
BACK_DB = 6.0
PERSIST = 4


@dataclass(frozen=True)
class ChannelEvent:
    """What eq. C1 decided of microphone ``channel`` (0-based) at the ``block``-th block the
    watch saw (0-based; muted blocks are not seen): ``action`` is ``left out``, ``kept`` (failed
    but still used, ``because`` ``--faulty-mics keep`` or ``too few left``), ``taken back`` (it
    was left out) or ``recovered`` (it had failed and was kept); ``why`` it failed (``silent``:
    no power; ``quiet``; ``loud``) or ``back``; ``level_db`` is the median of D (eq. C1) over the
    blocks that decided (-inf: no power)."""
    block: int
    channel: int
    action: str
    why: str
    level_db: float
    because: str = ""

    def to_json(self) -> dict[str, object]:
        return {"channel": self.channel, "action": self.action, "why": self.why,
                "level_db": None if math.isinf(self.level_db) else round(self.level_db, 1),
                "because": self.because or None}


class ChannelWatch:
    """Eq. C1 block by block for one stream of ``m`` microphones (the module's text).

    Parameters
    ----------
    m : int
        The array's microphones.
    drop : bool
        Leave a failed microphone out (``out``); False: report it only (``action`` "kept").
    min_kept : int
        The fewest microphones to localize with: the localizer gives 3 (MUSIC and NormMUSIC
        then take K at most those in use less two, so the noise subspace keeps two
        dimensions, as ``detection.default_subspace`` asks) and the learned method sources + 2.
    fixed : tuple of int
        Microphones left out from the start and for good (the user's list).
    """

    def __init__(self, m: int, *, drop: bool = True, min_kept: int = 3, fixed: tuple[int, ...] = (),
                 limit_db: float = LIMIT_DB, back_db: float = BACK_DB, persist: int = PERSIST) -> None:
        if not 0 < back_db < limit_db:
            raise SettingError(f"0 < back_db < limit_db expected, got {back_db}, {limit_db}")
        if persist < 1:
            raise SettingError(f"persist must be at least 1 block, got {persist}")
        self.m, self.drop, self.min_kept = m, drop, min_kept
        self.fixed = frozenset(fixed)
        self.limit, self.back, self.persist = limit_db, back_db, persist
        self._hi, self._lo = 10.0 ** (limit_db / 10.0), 10.0 ** (-limit_db / 10.0)
        self.reset()

    def reset(self) -> None:
        """A new stream: every microphone but the fixed ones in use, nothing counted."""
        self.out: frozenset[int] = self.fixed
        # failed (left out or kept): why, D, and the array's level in the blocks that decided
        self.failed: dict[int, tuple[str, float, float]] = {}
        # (D, the array's level) of the blocks towards a change, per microphone
        self._votes: list[list[tuple[float, float]]] = [[] for _ in range(self.m)]
        self._blocks = 0
        self.unjudged = 0     # blocks with sound in which no group's median had any: nothing told
        self.events: list[ChannelEvent] = []

    def observe(self, power: np.ndarray) -> list[ChannelEvent]:
        """One block's power per microphone and group (M, groups; or (M,): one group): the
        changes it makes (also in ``events``)."""
        block = self._blocks
        self._blocks += 1
        p = power if power.ndim == 2 else power.reshape(self.m, -1)
        ref = _median(p, axis=0)
        if not ref.min() > 0.0:
            heard = ref > 0.0
            if not heard.any():          # the array hears nothing: no verdict either way
                self.unjudged += bool(p.max() > 0.0)     # ... or fewer than half of it does
                return []
            p, ref = p[:, heard], ref[heard]
        # eq. C1 as a ratio (the median of the dB is the dB of the median): 10^(D / 10)
        r = _median(p / ref, axis=1)
        if not self.failed and self._lo < r.min() and r.max() < self._hi and not any(self._votes):
            return []                    # the usual block: nothing failed, nothing counting
        with np.errstate(divide="ignore"):
            d = 10.0 * np.log10(r)
        loudness = float(ref.sum())      # the array's level in this block (its groups' medians)
        new: list[ChannelEvent] = []
        for ch in range(self.m):
            if ch in self.fixed:
                continue
            failed, a = ch in self.failed, abs(float(d[ch]))
            votes = self._votes[ch]
            # towards a change: far (in use) or near (failed); the other side starts again, a
            # level in between (a quiet room's pause, for a dead microphone) changes nothing
            if failed:
                # back: near the array in a block heard at most 20 dB below the blocks that
                # failed it (in a quiet room's pause a dead capsule's own noise is the room's)
                toward = a <= self.back and loudness * self._hi >= self.failed[ch][2]
                away = a >= self.limit
            else:
                toward, away = a >= self.limit, a <= self.back
            if away:
                votes.clear()
            if not toward:
                continue
            votes.append((float(d[ch]), loudness))
            if len(votes) < self.persist:
                continue
            level = float(np.median([v[0] for v in votes])) + 0.0      # (+ 0.0: no -0.0)
            level_heard = float(np.median([v[1] for v in votes]))
            votes.clear()
            if failed:
                del self.failed[ch]
                if ch in self.out:
                    self.out = self.out - {ch}
                    new.append(ChannelEvent(block, ch, "taken back", "back", level))
                else:
                    new.append(ChannelEvent(block, ch, "recovered", "back", level))
                continue
            why = "silent" if level == -math.inf else "quiet" if level < 0 else "loud"
            self.failed[ch] = (why, level, level_heard)
            new.append(self._leave_out(block, ch, why, level))
        if new and self.drop:            # a failed microphone kept for want of others, when room is made
            for ch in sorted(set(self.failed) - self.out):
                if self.m - len(self.out) - 1 >= self.min_kept:
                    why, level, _heard = self.failed[ch]
                    new.append(self._leave_out(block, ch, why, level, "another is back"))
        self.events.extend(new)
        return new

    def _leave_out(self, block: int, ch: int, why: str, level: float, because: str = "") -> ChannelEvent:
        if not self.drop:
            return ChannelEvent(block, ch, "kept", why, level, "--faulty-mics keep")
        if self.m - len(self.out) - 1 < self.min_kept:
            return ChannelEvent(block, ch, "kept", why, level, "too few left")
        self.out = self.out | {ch}
        return ChannelEvent(block, ch, "left out", why, level, because)


class GainEqualizer:
    """Eq. S0 (the module's text) for one stream: the band's STFT frames (B, M, F) of each block
    in, the same with each microphone scaled by its gain g(m) out."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """A new stream (or other microphones): the window of blocks starts empty."""
        self._log: np.ndarray | None = None     # the last blocks' L (blocks, M, groups)
        self._at = 0                             # blocks seen

    def __call__(self, spec: np.ndarray) -> np.ndarray:
        _frames, m, f = spec.shape
        groups = -(-f // EQ_GROUP)
        pw = (spec.real ** 2 + spec.imag ** 2).sum(axis=0)                 # (M, F)
        p = np.add.reduceat(pw, np.arange(0, f, EQ_GROUP), axis=1)         # (M, groups)
        with np.errstate(divide="ignore", invalid="ignore"):   # a microphone without power: -inf
            lp = np.log(p)
            ok: np.ndarray = np.asarray(np.isfinite(lp).all(axis=0))        # every microphone heard c
            level = np.where(ok[None, :], lp - lp.mean(axis=0, keepdims=True), np.nan)
        if self._log is None or self._log.shape[1:] != (m, groups):
            self._log, self._at = np.full((EQ_BLOCKS, m, groups), np.nan), 0
        self._log[self._at % EQ_BLOCKS] = level
        self._at += 1
        seen = self._log[: min(self._at, EQ_BLOCKS)]
        heard = ~np.isnan(seen[:, 0, :])                                   # (blocks, groups)
        if not heard.any():
            return spec
        cols = heard.any(axis=0)
        if heard.all():                      # the usual case, without nanmedian's cost
            per_group = np.median(seen, axis=0)                            # (M, groups)
        else:
            with np.errstate(all="ignore"):
                per_group = np.nanmedian(seen[:, :, cols], axis=0)         # (M, groups heard)
        gain = np.exp(-0.5 * np.median(per_group, axis=1))                 # (M,): over the groups
        out: np.ndarray = spec * gain[None, :, None]
        return out


def group_power(spec: np.ndarray, group: int) -> np.ndarray:
    """Each microphone's power in each group of ``group`` adjacent bins, over a block's STFT
    frames (frames, microphones, bins) -> (microphones, groups): eq. C1's P(m, c)."""
    v = spec.transpose(2, 0, 1)                  # (F, B, M): contiguous as the localizer slices it
    if not v.flags.c_contiguous:
        v = np.ascontiguousarray(v)
    f = v.view(np.float64)                       # (F, B, 2M): re, im
    q = np.einsum("fbk,fbk->kf", f, f)           # (2M, F)
    out: np.ndarray = np.add.reduceat(q[0::2] + q[1::2], np.arange(0, q.shape[1], group), axis=1)
    return out


def _median(a: np.ndarray, *, axis: int) -> np.ndarray:
    """``np.median`` of a 2-D array along ``axis`` by a sort (a few times faster on these small
    arrays)."""
    s = np.sort(a, axis=axis)
    n = a.shape[axis]
    if axis == 0:
        lo, hi = s[(n - 1) // 2], s[n // 2]
    else:
        lo, hi = s[:, (n - 1) // 2], s[:, n // 2]
    out: np.ndarray = lo if n % 2 else (lo + hi) / 2.0
    return out


def parse_channels(text: str | None, m: int | None = None, *, field: str = "--drop-mics") -> tuple[int, ...]:
    """``--drop-mics``' list: 0-based channel numbers separated by commas, each below ``m``
    (None: none); a SettingError names the option ``field``."""
    if text is None:
        return ()
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not (part.isascii() and part.isdigit()):
            raise SettingError(f"{text!r}: expected channel numbers from 0, separated by commas, "
                               "e.g. 3 or 1,5", field=field)
        ch = int(part)
        if m is not None and ch >= m:
            raise SettingError(f"{text!r}: channel {ch} does not exist (the array has {m} microphones, "
                               f"0-{m - 1})", field=field)
        if ch in out:
            raise SettingError(f"{text!r}: channel {ch} is listed twice", field=field)
        out.append(ch)
    return tuple(out)


def mic_note(t: float, e: ChannelEvent, n_mics: int) -> str:
    """One line on what eq. C1 decided, at block time ``t`` (seconds; the time of the decision,
    about a second after the change)."""
    level = ("no power while the others hear sound" if e.level_db == -math.inf
             else f"{e.level_db:+.1f} dB against the array's median")
    if e.action == "taken back":
        return f"at {t:.2f} s microphone {e.channel} is back ({level}) and is used again"
    if e.action == "recovered":
        return f"at {t:.2f} s microphone {e.channel} is back ({level})"
    what = f"at {t:.2f} s microphone {e.channel} of 0-{n_mics - 1} has failed, {e.why} ({level})"
    if e.action == "left out" and e.because:
        return (f"at {t:.2f} s microphone {e.channel}, failed before ({e.why}, {level}), is now left out "
                f"of the localization ({e.because})")
    if e.action == "left out":
        return f"{what}: it is left out of the localization"
    if e.because == "too few left":
        return (f"{what}: it is still used, as leaving it out would leave too few for the localization "
                "(--drop-mics leaves it out with fewer sources)")
    return f"{what}: it is still used ({e.because})"
