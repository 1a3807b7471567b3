"""The track table: the people a detector follows, and the one rule for when to forget them.

A *track* here is the detector's memory of one person id from the upstream tracker (the
ids of ``Person.id``): the last position (a candidate for eq. (1) while the person is out
of view), when it was last seen, and the per-track state of the detector's decision layer
(debouncers, Bayes filters or an intent filter). Sound sources kept across audio blocks
are ``audio.tracker``'s business, not this table's.

Absence policy (one for every detector): a track out of view is kept, at its last
position, for as long as its decision state says the person may still be there
(:meth:`TrackState.present`), and forgotten at the first frame at which it does not.
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["Track", "TrackState", "TrackTable"]


class TrackState(Protocol):
    """The decision layer's state for one track (see ``decisions.base``)."""

    def present(self, t: float, last_seen: float) -> bool:
        """Whether a track out of view at ``t`` (last seen at ``last_seen``) is still kept."""
        ...


class Track:
    """One person id: last position (m, robot frame), last time seen (s), decision state."""

    __slots__ = ("pos", "last_seen", "state")

    def __init__(self, state: TrackState, pos: tuple[float, float, float], t: float) -> None:
        self.state = state
        self.pos = pos
        self.last_seen = t


class TrackTable(dict[str, Track]):
    """Tracks by person id, in the order they began (deterministic: eq. (1) breaks ties in
    this order). A dict, so that the per-frame code reads it at C speed."""

    def out_of_view(self, here: dict[str, int] | set[str]) -> list[tuple[str, Track]]:
        """The tracks whose id is not in ``here`` (the ids in view), in table order."""
        return [(pid, tr) for pid, tr in self.items() if pid not in here]

    def forget_absent(self, absent: list[tuple[str, Track]], t: float) -> None:
        """The absence policy, applied to tracks out of view at ``t``: forget those whose
        state no longer holds them present."""
        for pid, tr in absent:
            if not tr.state.present(t, tr.last_seen):
                del self[pid]
