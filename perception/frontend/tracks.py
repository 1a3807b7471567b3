"""The track table: the people a detector follows, and the one rule for when to forget them.

A *track* here is the detector's memory of one person id from the upstream tracker (the
ids of ``Person.id``): the last position (a candidate for eq. (1) while the person is out
of view), when it was last seen, and the per-track state of the detector's decision layer
(debouncers, Bayes filters or an intent filter: each a :class:`Track` subclass). Sound
sources kept across audio blocks are ``audio.tracker``'s business, not this table's.

Absence policy (one for every detector): a track out of view is kept, at its last
position, for as long as its decision state says the person may still be there
(:meth:`Track.present`), and forgotten at the first frame at which it does not.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["Track", "TrackTable", "TRACK_SLOTS"]

# The fields every track has; each concrete Track class lists them in its own __slots__ (so
# that a track can also be a filter with slots of its own, as the intent detector's are)
TRACK_SLOTS = ("pos", "last_seen", "raw", "decided", "repeats")


class Track:
    """One person id: last position (m, robot frame); for a track out of view, the time of the
    last frame it was in view (``last_seen``, s; set when it leaves the view); the raw cue bits
    of its last decision in view (-1 after one out of view) with what that decision gave;
    subclasses (in ``decisions``) add the decision state."""

    # (no __slots__ here: a track that is also a slotted filter needs a base without a layout;
    # every concrete track lists TRACK_SLOTS in its own __slots__, for speed)
    pos: tuple[float, float, float]
    last_seen: float
    raw: int
    decided: Any
    repeats: int
    # True promises: deciding the same raw bits in view again, after the same elapsed time,
    # changes nothing but what ``repeats`` counts (the front end then skips the call)
    settled = False

    def __init__(self) -> None:
        self.pos = (0.0, 0.0, 0.0)
        self.last_seen = -math.inf
        self.raw = -1
        self.decided = 0
        self.repeats = 0   # decisions skipped since the last one made (see ``settled``)

    def decide(self, dt: float | None, bits: int, t: float, seen: bool) -> Any:
        """The decision for the raw cue bits ``bits`` of the frame at ``t``: for the machine's
        inputs, the decided bits (0: not given to the machine); ``dt`` the seconds since the
        detector's last frame (None for a track's first frame, or when the strategy needs
        none), ``seen`` whether the person is in view."""
        raise NotImplementedError

    def present(self, t: float) -> bool:
        """Whether the track, out of view at ``t``, is still kept (the absence policy)."""
        raise NotImplementedError

    def flush(self) -> None:
        """Bring the state up to date with the skipped decisions (``repeats``): for states
        that count something per step (a filter's evidence). Called before it is read."""


class TrackTable(dict[str, Track]):
    """Tracks by person id, in the order they began (deterministic: eq. (1) breaks ties in
    this order). A dict, so that the per-frame code reads it at C speed."""

    def forget_absent(self, absent: list[tuple[str, Track]], t: float) -> None:
        """The absence policy, applied to tracks out of view at ``t``."""
        for pid, tr in absent:
            if not tr.present(t):
                del self[pid]
