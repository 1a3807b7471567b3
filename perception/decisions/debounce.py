"""Hysteresis debouncing: the deterministic per-cue decision.

A debounced cue switches on after its raw detection has held ``on`` seconds and off after
it has been absent ``off`` seconds (docs/perception.md gives the defaults and why).
"""

from __future__ import annotations

from collections.abc import Callable

from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueLayout
from ..frontend.tracks import TRACK_SLOTS, Track

__all__ = ["debounce", "Debounce", "Debounced"]


def debounce(out: bool, since: float | None, raw: bool, t: float, on: float, off: float
             ) -> tuple[bool, float | None]:
    """One step of the hysteresis filter: (output, time the raw value began to differ from it).

    The output follows ``raw`` once ``raw`` has differed from it for ``on`` seconds (to switch
    on) or ``off`` seconds (to switch off)."""
    if raw is out:
        return out, None
    if since is None:
        since = t
    if t - since >= (on if raw else off):
        return raw, None
    return out, since


class Debounce:
    """The hysteresis filter of :func:`debounce` as an object."""

    __slots__ = ("on", "off", "out", "since")

    def __init__(self, on: float, off: float, *, initial: bool = False) -> None:
        self.on, self.off = on, off
        self.out = initial
        self.since: float | None = None

    def update(self, t: float, raw: bool) -> bool:
        self.out, self.since = debounce(self.out, self.since, raw, t, self.on, self.off)
        return self.out


class Debounced:
    """The debounce strategy: each decided cue through :func:`debounce` with its own times.

    Times come from the settings (``PerceptionConfig`` fields ``<cue>_on`` and ``<cue>_off``,
    e.g. ``s_on``) and, for a cue the settings do not name, from its extractor's
    ``debounce`` default. The presence cue is decided first; while it is off, the other cues
    wait (their debouncers do not step). A cue with no observation (a face while out of
    view) holds."""

    needs_dt = False
    counts = False

    def bind(self, layout: CueLayout, config: PerceptionConfig) -> Callable[[str], _DebouncedTrack]:
        cues = []
        for name in layout.decided:
            on_d, off_d = layout.extractors[name].debounce
            cues.append((layout.bits[name], getattr(config, f"{name}_on", on_d),
                         getattr(config, f"{name}_off", off_d)))
        spec = (tuple(cues), layout.presence_bit, layout.unobserved_absent)
        return lambda _pid: _DebouncedTrack(*spec)


class _DebouncedTrack(Track):
    """The debouncers of one track, on bit masks: ``out`` the decided bits, ``pending`` the cues
    whose raw value differs from their output (since ``since[i]``)."""

    __slots__ = TRACK_SLOTS + ("cues", "presence", "unobserved", "out", "pending", "since", "settled")

    def __init__(self, cues: tuple[tuple[int, float, float], ...], presence: int, unobserved: int) -> None:
        super().__init__()
        self.cues, self.presence, self.unobserved = cues, presence, unobserved
        self.out = self.pending = 0
        self.since: list[float | None] = [None] * len(cues)
        self.settled = False  # nothing pending: the same raw cues again give the same output

    def decide(self, dt: float | None, obs: int, t: float, seen: bool) -> int:
        out, pending = self.out, self.pending
        todo = (obs ^ out) | pending  # the cues whose obs value differs, or did until now
        if not seen:
            todo &= ~self.unobserved  # no observation: the cue holds, a pending change waits
        if todo:
            since = self.since
            for i, (bit, on, off) in enumerate(self.cues):
                if bit & todo:
                    r = obs & bit
                    if (out & bit) == r:
                        since[i] = None
                        pending &= ~bit
                    else:
                        s0 = since[i]
                        if s0 is None:
                            s0 = since[i] = t
                            pending |= bit
                        if t - s0 >= (on if r else off):      # the hysteresis of debounce()
                            out ^= bit
                            since[i] = None
                            pending &= ~bit
                if not i and not out & bit:
                    break  # not present: the other cues wait
            self.out, self.pending = out, pending
        self.settled = not pending
        return out if out & self.presence else 0

    def present(self, t: float) -> bool:
        return bool(self.out & self.presence)
