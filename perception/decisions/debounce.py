"""Hysteresis debouncing: the deterministic per-cue decision.

A debounced cue switches on after its raw detection has held ``on`` seconds and off after
it has been absent ``off`` seconds (docs/perception.md gives the defaults and why). With a
``gap`` (``<cue>_gap``), the on-delay counts through absences of the raw detection up to
``gap`` seconds long (from the first frame without it to the next frame with it): a face that
a noisy head pose breaks up for a frame or two still switches on after ``on`` seconds, where
the plain hysteresis restarts its delay at every broken frame. With the face-leads-speech
rule (``f_lead_on``), a face held since before the person began to speak (or since less than
``f_lead_slack`` after, and before the speech switches on) needs only ``f_lead_on`` once the
speech switches on (docs/perception.md).
"""

from __future__ import annotations

from collections.abc import Callable

from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueLayout, lead_rule
from ..frontend.tracks import TRACK_SLOTS, Track

__all__ = ["debounce", "Debounce", "Debounced"]

# an absence of exactly ``gap`` seconds is bridged whatever the rounding of the frame times
# (at 10 Hz, 0.3 - 0.2 is 0.09999999999999998 and 0.7 - 0.6 is 0.09999999999999998, but
# 1.3 - 1.2 is 0.10000000000000009); the batch kernel uses the same value
GAP_SLACK = 1e-9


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

    Times come from the settings (``PerceptionConfig`` fields ``<cue>_on``, ``<cue>_off`` and
    ``<cue>_gap``, e.g. ``s_on``; a cue without a ``_gap`` field has no gap) and, for a cue
    the settings do not name, from its extractor's ``debounce`` default. The presence cue is
    decided first; while it is off, the other cues wait (their debouncers do not step). A cue
    with no observation (a face while out of view) holds."""

    needs_dt = False
    counts = False

    def bind(self, layout: CueLayout, config: PerceptionConfig) -> Callable[[str], _DebouncedTrack]:
        cues = []
        for name in layout.decided:
            on_d, off_d = layout.extractors[name].debounce
            cues.append((layout.bits[name], getattr(config, f"{name}_on", on_d),
                         getattr(config, f"{name}_off", off_d)))
        gaps = tuple(float(getattr(config, f"{name}_gap", 0.0)) for name in layout.decided)
        # every gap 0: None (as in the snapshots of detectors from before the gaps existed)
        rule = lead_rule(layout.decided, cues, getattr(config, "f_lead_on", None),
                         float(getattr(config, "f_lead_slack", 0.0)))
        # the rule without its slack (the form of the snapshots from before the slack), and the slack
        spec = (tuple(cues), layout.presence_bit, layout.unobserved_absent, gaps if any(gaps) else None,
                rule[:5] if rule is not None else None, rule[5] if rule is not None else 0.0)
        return lambda _pid: _DebouncedTrack(*spec)


class _DebouncedTrack(Track):
    """The debouncers of one track, on bit masks: ``out`` the decided bits, ``pending`` the cues
    whose raw value differs from their output (since ``since[i]``); with gaps, ``absent[i]``
    the first frame of the current absence in a pending switch-on (None: none); with the
    face-leads-speech rule (``lead``), ``lead_run`` the start of the pending face run the
    speech began in (None: none), ``lead_slack`` how long after the speech's run it may begin."""

    __slots__ = TRACK_SLOTS + ("cues", "presence", "unobserved", "out", "pending", "since", "settled",
                               "gaps", "absent", "lead", "lead_run", "lead_slack")
    SETTINGS_SLOTS = ("cues", "presence", "unobserved", "gaps", "lead", "lead_slack")   # made by the settings
    TIME_SLOTS = ("since", "absent")                               # snapshots: times or None
    TIME_SCALAR_SLOTS = ("lead_run",)

    def __init__(self, cues: tuple[tuple[int, float, float], ...], presence: int, unobserved: int,
                 gaps: tuple[float, ...] | None = None,
                 lead: tuple[int, int, int, int, float] | None = None, lead_slack: float = 0.0) -> None:
        super().__init__()
        self.cues, self.presence, self.unobserved = cues, presence, unobserved
        self.out = self.pending = 0
        self.since: list[float | None] = [None] * len(cues)
        self.settled = False  # nothing pending: the same raw cues again give the same output
        self.gaps = gaps      # None: every cue's gap is 0
        self.absent: list[float | None] = [None] * len(cues)
        self.lead = lead      # lead_rule(): None, or (i_f, f bit, i_s, s bit, f_lead_on)
        self.lead_run: float | None = None
        self.lead_slack = lead_slack

    def decide(self, dt: float | None, obs: int, t: float, seen: bool) -> int:
        """The hysteresis of :func:`debounce` per cue, with gaps: a pending switch-on survives
        an absence of the raw detection that ends (the raw detection back) within ``gap``
        seconds of its first frame; the on-delay still counts from the first frame of the
        detection. With every gap 0 this is the plain hysteresis (tested against it).

        The face-leads-speech rule (``lead``, setting ``f_lead_on``): when the speech cue
        switches on while a face switch-on is pending whose run began before the speech's (or
        less than ``lead_slack`` seconds after it: the head pose's smoothing delays the face;
        the face must still be pending at that switch-on), the
        face needs only ``f_lead_on`` seconds of that run (a person who turns to the robot and
        then speaks addresses it; a glance in the middle of a sentence does not lead it)."""
        out, pending = self.out, self.pending
        todo = (obs ^ out) | pending
        if not seen:
            todo &= ~self.unobserved
        if todo:
            since, absent, gaps = self.since, self.absent, self.gaps
            out0, lead = out, self.lead
            s_run = since[lead[2]] if lead is not None else None
            for i, (bit, on, off) in enumerate(self.cues):
                if bit & todo:
                    r = obs & bit
                    gap = gaps[i] if gaps is not None else 0.0
                    if (out & bit) == r:
                        s0 = since[i]
                        if r or gap <= 0 or s0 is None:        # nothing pending to bridge
                            since[i] = absent[i] = None
                            pending &= ~bit
                        else:                                  # an absence in a pending switch-on
                            a0 = absent[i]
                            if a0 is None:
                                absent[i] = t
                            elif t - a0 > gap + GAP_SLACK:  # too long: the delay restarts
                                since[i] = absent[i] = None
                                pending &= ~bit
                    else:
                        s0 = since[i]
                        if not r:                              # a pending switch-off
                            absent[i] = None
                        elif absent[i] is not None:            # back from an absence
                            if t - absent[i] > gap + GAP_SLACK:   # type: ignore[operator]
                                s0 = None
                            absent[i] = None
                        if s0 is None:
                            s0 = since[i] = t
                            pending |= bit
                        if t - s0 >= (on if r else off):      # the hysteresis of debounce()
                            out ^= bit
                            since[i] = None
                            pending &= ~bit
                if not i and not out & bit:
                    break  # not present: the other cues wait
            if lead is not None and out & self.presence:
                i_f, fbit, _i_s, sbit, lead_on = lead
                f0 = since[i_f]
                if out & fbit or f0 is None or (self.lead_run is not None and self.lead_run != f0):
                    self.lead_run = None                       # no pending face run, or another one
                elif (self.lead_run is None and out & sbit and not out0 & sbit
                      and f0 < (s_run if s_run is not None else t) + self.lead_slack):
                    self.lead_run = f0                         # the speech began in this face run
                if self.lead_run is not None and todo & obs & fbit and t - f0 >= lead_on:  # type: ignore[operator]
                    out |= fbit
                    since[i_f] = absent[i_f] = self.lead_run = None
                    pending &= ~fbit
            self.out, self.pending = out, pending
        self.settled = not pending
        return out if out & self.presence else 0

    def present(self, t: float) -> bool:
        return bool(self.out & self.presence)
