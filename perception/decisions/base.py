"""The decision layer's seam: a strategy turns each track's raw cues into the machine's inputs.

A :class:`DecisionStrategy` is bound once to a detector's cue layout; the bound strategy
makes one track (a ``frontend.tracks.Track`` subclass holding the decision state) per
person id. Per frame, the detector gives each track's
decision the raw cue bits of that frame (``seen``: the person is in view; a track out of
view has no observation of its ``unobserved`` cues) and gets back the decided bits: 0 when
the presence cue is decided off (the person is not given to the machine), otherwise the
presence bit with the decided cues that are on. ``present`` is the track table's absence
policy (``frontend.tracks``): whether a track out of view is kept.

Strategies: ``decisions.debounce.Debounced`` (hysteresis times, the paper's deterministic
detector) and ``decisions.bayes_filter.BayesFiltered`` (per-cue HMM filters with a
hysteresis on the belief). Both decide every cue the same way; the machine downstream is
unchanged, so the core's proved invariants hold whatever the strategy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from ..frontend.config import PerceptionConfig
from ..frontend.cues import CueLayout
from ..frontend.tracks import Track

__all__ = ["DecisionStrategy"]


class DecisionStrategy(Protocol):
    """A per-cue decision strategy."""

    needs_dt: bool  # whether decide() uses dt (the detector computes it once per frame if so)
    counts: bool    # whether its tracks count the decisions the front end skips (Track.repeats)

    def bind(self, layout: CueLayout, config: PerceptionConfig) -> Callable[[str], Track]:
        """A maker of fresh tracks (given the person id) for this layout (a SettingError or ParamsError
        when the strategy cannot decide one of its cues)."""
        ...
