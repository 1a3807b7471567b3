"""The simulators' record of each cue's true state, as the intervals of ``cue`` truth lines.

Per rendered frame a simulator says, for every person it simulates, which spec inputs
truly hold (``s``: the person speaks; ``f``: the person looks at the robot; ``h``: the
person is within the camera's view), under the track id the tracker gives the person then.
:class:`CueLog` turns these per-frame states into intervals (``frame.CueTruth``), from the
first frame at which an input holds to the last, closed when it stops holding or the
person's id changes. ``ioi fit`` counts the detectors' errors against them.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..frame import CueTruth

__all__ = ["CueLog", "CUE_INPUTS"]

CUE_INPUTS = ("s", "f", "h")


class CueLog:
    """Open intervals per (id, input), closed into ``truths`` as states change."""

    def __init__(self) -> None:
        self.truths: list[CueTruth] = []
        self._open: dict[tuple[str, str], tuple[float, float]] = {}   # (id, input) -> (start, last t)

    def frame(self, t: float, states: Mapping[str, Mapping[str, bool]]) -> None:
        """The true states at ``t``: track id -> input -> holds."""
        now = {(pid, name) for pid, st in states.items() for name, on in st.items() if on}
        for key in [k for k in self._open if k not in now]:
            self._close(key)
        for key in now:
            start, _ = self._open.get(key, (t, t))
            self._open[key] = (start, t)

    def close(self) -> list[CueTruth]:
        """Every interval (those still open end at their last frame), in order of start."""
        for key in list(self._open):
            self._close(key)
        return sorted(self.truths, key=lambda c: (c.start, c.person, c.input))

    def _close(self, key: tuple[str, str]) -> None:
        start, last = self._open.pop(key)
        self.truths.append(CueTruth(key[0], key[1], start, last))
