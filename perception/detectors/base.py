"""What every detector on the front end shows: the time, the tracks, eq. (1)'s associations,
the shareable eq. (1) front end, and frame-by-frame and offline stepping. A detector sets
``front`` (its ``frontend.front_end.FrontEnd``) and ``process`` (the front end's pipeline into what
it decides); nothing here steps anything itself."""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from typing import Any

from ..frame import Person, Sound, check_frame
from ..frontend.association import Association, Hearing
from ..frontend.front_end import FrontEnd, Pipeline

__all__ = ["FrontEndDetector"]


class FrontEndDetector:
    front: FrontEnd
    process: Pipeline  # (t, persons, sounds, **options) -> events: one frame already validated

    @property
    def t(self) -> float:
        """The time of the last frame (-inf before the first)."""
        return self.front.t

    @property
    def tracks(self) -> Collection[str]:
        """The ids of the tracks kept (in view, or out of view within the absence policy)."""
        return self.front.tracks.keys()

    @property
    def last_associations(self) -> list[Association]:
        """Where each sound of the last frame went (eq. 1)."""
        return self.front.last_associations

    @property
    def hearing(self) -> Hearing | None:
        """The eq. (1) front end, to share with detectors in lockstep (``hearing=``)."""
        speech = self.front.layout.speech()
        return speech.hearing if speech is not None else None

    def step(self, t: float, persons: Sequence[Mapping[str, Any] | Person] = (),
             sounds: Sequence[Mapping[str, Any] | Sound] = (), **options: Any) -> list[Any]:
        """One frame, persons and sounds as in ``ioi-trace`` (dicts, or Person/Sound values),
        validated first (a FrameError, a ValueError, names the problem, and nothing changes);
        ``options`` as ``process`` takes them (``end=``, ``given=``)."""
        frame = {"t": t, "persons": persons, "sounds": sounds}  # null persons or sounds: none
        t, ps, ss = check_frame(frame, self.t)
        events: list[Any] = self.process(t, ps, ss, **options)
        return events

    def run(self, frames: Iterable[tuple[Any, ...]]) -> Iterator[tuple[float, list[Any]]]:
        """Offline: (t, events) for every frame of a validated stream (e.g. a TraceReader);
        a frame ``(t, persons, sounds, given)`` gives the application's inputs too."""
        process = self.process
        for frame in frames:
            if len(frame) == 3:
                yield frame[0], process(*frame)
            else:
                yield frame[0], process(frame[0], frame[1], frame[2], given=frame[3])
