"""The per-frame front end shared by every detector: track table, eq. (1), raw cues.

For each validated frame (``t``, persons, sounds) it

1. computes the frame cues (speech: eq. (1) for every sound, over the people in view and
   the tracks out of view at their last position);
2. updates the track table (a new id begins a track whose decision state comes from the
   detector's strategy; a seen one takes its new position and time);
3. returns the raw cue bits of everyone in view (the presence bit always set), in the
   frame's order; :meth:`FrontEnd.out_of_view` gives those of the tracks out of view
   (presence off, the frame cues that name them, no person cue).

What happens next (decisions, the machine, forgetting tracks) is the detector's.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence

from ..frame import Person, Sound
from .association import Association
from .cues import CueLayout
from .tracks import Track, TrackState, TrackTable

__all__ = ["FrontEnd"]


class FrontEnd:
    """The front end of one detector (its own track table) over a cue layout."""

    __slots__ = ("layout", "tracks", "new_state", "_presence", "_person", "_frame", "_frame_ids",
                 "_speech")

    def __init__(self, layout: CueLayout, new_state: Callable[[], TrackState]) -> None:
        self.layout = layout
        self.tracks = TrackTable()
        self.new_state = new_state
        self._presence = layout.presence_bit
        self._person = layout.person
        self._frame = layout.frame
        self._frame_ids: list[tuple[int, Collection[str]]] = []
        self._speech = layout.extractor("frame")

    @property
    def last_associations(self) -> list[Association]:
        """Where each sound of the last frame went (eq. 1)."""
        return self._speech.last_associations if self._speech is not None else []

    def observe(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound]) -> dict[str, int]:
        """Steps 1-3 for one frame: person id -> raw cue bits, for everyone in view."""
        tracks = self.tracks
        fids = self._frame_ids = [(bit, ids) for bit, x in self._frame
                                  if (ids := x(t, persons, sounds, tracks))]
        base = self._presence
        person_cues = self._person
        new = self.new_state
        raw: dict[str, int] = {}
        for p in persons:
            pid = p.id
            tr = tracks.get(pid)
            if tr is None:
                tracks[pid] = Track(new(), p.position, t)
            else:
                tr.pos = p.position
                tr.last_seen = t
            bits = base
            for bit, x in person_cues:
                if x(p):
                    bits |= bit
            for bit, ids in fids:
                if pid in ids:
                    bits |= bit
            raw[pid] = bits
        return raw

    def out_of_view(self, here: dict[str, int]) -> list[tuple[str, Track, int]]:
        """(id, track, raw bits) of every track not in ``here`` (the ids in view), in table
        order: presence off, the frame cues of the last :meth:`observe`."""
        fids = self._frame_ids
        out = []
        for pid, tr in self.tracks.items():
            if pid not in here:
                bits = 0
                for bit, ids in fids:
                    if pid in ids:
                        bits |= bit
                out.append((pid, tr, bits))
        return out


