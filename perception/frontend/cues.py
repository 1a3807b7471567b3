"""The cue set as data: which extractor computes each input a spec names.

A spec's inputs (``s``, ``f``, ``h``, ``e`` in the shipped specs) are the machine's view of a
person; the *cue extractors* registered here compute them from a frame. Four kinds:

* ``presence``: on for every person in view, off for a track out of view (the tracker's
  verdict; the spec marks this input ``presence: true``) - :class:`Tracked` (``h``);
* ``person``: a function of one person's own detection; a track out of view has no
  observation of it (``absent = "unobserved"``: the decision layer holds or predicts it) or
  reads off (``absent = "off"``) - :class:`FrontalFace` (``f``);
* ``frame``: the ids for which the cue holds in the whole frame, tracks out of view
  included - :class:`Speech` (``s``: eq. (1) over the frame's sounds; ``needs_sounds``: it is
  not called for a frame without sounds);
* ``given``: supplied by the application with each frame (``Detector.step(..., given=...)``),
  passed to the machine without a decision - :class:`EndOfInteraction` (``e``).

Adding a cue that a spec names (a proximity, a gaze flag from an eye tracker) is one class
with a ``kind`` and one :func:`register_cue` call; the detectors, the decision strategies
and the learning code take the cue set from the spec and this registry.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol

from ..errors import SettingError
from ..frame import Person, Sound
from .association import Association, Hearing
from .config import PerceptionConfig
from .face import FrontalFace

__all__ = ["CueExtractor", "CueLayout", "CUES", "register_cue", "cue_layout", "lead_rule", "Tracked",
           "FrontalFace", "Speech", "EndOfInteraction", "Kind"]

Kind = Literal["presence", "person", "frame", "given"]
KINDS = ("presence", "person", "frame", "given")


class CueExtractor(Protocol):
    """What every extractor declares; ``person`` and ``frame`` extractors are also callable
    (``extract(person) -> bool`` and ``extract(t, persons, sounds, tracks) -> ids``)."""
    kind: ClassVar[Kind]
    absent: ClassVar[Literal["off", "unobserved"]]
    debounce: ClassVar[tuple[float, float]]   # default (on, off) seconds for the debounce decision


# A factory: (settings, objects shared between detectors in lockstep, e.g. "hearing") -> extractor
CueFactory = Callable[..., Any]
CUES: dict[str, CueFactory] = {}


def register_cue(name: str, factory: CueFactory) -> None:
    """Register the extractor ``factory(config, **shared)`` for the spec input ``name``."""
    if not name.isidentifier():
        raise SettingError("a cue name is a spec input name (an identifier)", field=repr(name))
    CUES[name] = factory


class Tracked:
    """``h``: the person is tracked (in view in this frame)."""
    kind: ClassVar[Kind] = "presence"
    absent: ClassVar[Literal["off", "unobserved"]] = "off"
    debounce: ClassVar[tuple[float, float]] = (0.0, 0.5)

    def __init__(self, config: PerceptionConfig, **_: Any) -> None:
        pass


class Speech:
    """``s``: a sound associated with the person by eq. (1) (``frontend.association``), over
    the people in view and the tracks out of view at their last position."""
    kind: ClassVar[Kind] = "frame"
    absent: ClassVar[Literal["off", "unobserved"]] = "off"
    debounce: ClassVar[tuple[float, float]] = (0.15, 0.5)
    needs_sounds: ClassVar[bool] = True  # nobody speaks in a frame without sounds: not called then

    __slots__ = ("hearing", "last_associations", "_hear")

    def __init__(self, config: PerceptionConfig, *, hearing: Hearing | None = None, **_: Any) -> None:
        dl = config.delta_l_deg
        assert dl is not None  # resolved from the spec by cue_layout()
        mine = (dl, config.metric, config.min_speech_prob)
        if hearing is None:
            hearing = Hearing(*mine)
        elif (hearing.delta_l, hearing.metric, hearing.min_speech) != mine:
            raise SettingError(f"the shared eq. (1) front end has delta_l {hearing.delta_l} deg, metric "
                               f"{hearing.metric!r} and min_speech_prob {hearing.min_speech}, this detector "
                               f"{dl} deg, {config.metric!r} and {config.min_speech_prob}", field="hearing")
        self.hearing = hearing
        self._hear = hearing.__call__  # (a bound method: CPython calls it faster than the instance)
        self.last_associations: list[Association] = []

    def __call__(self, t: float, persons: Sequence[Person], sounds: Sequence[Sound],
                 tracks: Mapping[str, Any]) -> Collection[str]:
        self.last_associations, speaking = self._hear(t, tracks, persons, sounds)
        return speaking


class EndOfInteraction:
    """``e``: the application ends the interaction (``Detector.step(..., end=ids)``)."""
    kind: ClassVar[Kind] = "given"
    absent: ClassVar[Literal["off", "unobserved"]] = "off"
    debounce: ClassVar[tuple[float, float]] = (0.0, 0.0)

    def __init__(self, config: PerceptionConfig, **_: Any) -> None:
        pass


register_cue("h", Tracked)
register_cue("f", FrontalFace)
register_cue("s", Speech)
register_cue("e", EndOfInteraction)


@dataclass(frozen=True)
class CueLayout:
    """The cue set of one detector: each spec input's extractor and bit (the spec's own
    encoding, ``Program.encode``), grouped by kind; the presence cue first of the decided."""
    names: tuple[str, ...]                     # every input, in the spec's order
    bits: Mapping[str, int]                    # input -> its bit in the machine's input mask
    extractors: Mapping[str, Any]
    presence: str                              # the presence input (h)
    person: tuple[tuple[int, Any], ...]        # (bit, extractor) of the person cues
    frame: tuple[tuple[int, Any], ...]         # (bit, extractor) of the frame cues
    given: tuple[tuple[str, int], ...]         # (name, bit) of the inputs the application gives
    decided: tuple[str, ...]                   # presence, then the person and frame cues, spec order
    unobserved_absent: int                     # bits with no observation for a track out of view
    config: PerceptionConfig

    @property
    def presence_bit(self) -> int:
        return self.bits[self.presence]

    def speech(self) -> Any | None:
        """The frame cue that keeps eq. (1)'s ``last_associations`` (``Speech``), or None."""
        return next((x for x in self.extractors.values() if x.kind == "frame"
                     and hasattr(x, "last_associations")), None)


def cue_layout(spec: Any, input_names: Sequence[str], config: PerceptionConfig | None = None, *,
               cues: Mapping[str, CueFactory] | None = None, **shared: Any) -> CueLayout:
    """The layout for a spec: an extractor for each of its inputs, from ``cues`` (overrides) or
    the registry; ``config.delta_l_deg`` unset takes the spec's parameter ``delta_l`` (15 deg
    when it has none)."""
    cfg = config or PerceptionConfig()
    if not isinstance(cfg, PerceptionConfig):
        raise SettingError(f"must be a PerceptionConfig (e.g. PerceptionConfig().with_values({{...}})), "
                           f"got {type(cfg).__name__}", field="config")
    if cfg.delta_l_deg is None:
        params = {p.name: p.value for p in spec.parameters}
        cfg = cfg.with_values({"delta_l_deg": params.get("delta_l", 15.0)})
    table = {**CUES, **(cues or {})}
    missing = [n for n in input_names if n not in table]
    if missing:
        raise SettingError(f"spec {spec.name!r} names the input(s) {missing}, for which no cue extractor is "
                           f"registered (known: {sorted(table)}); see ioi_fsm.perception.frontend.cues",
                           field="cues")
    extractors = {}
    for n in input_names:
        try:
            extractors[n] = x = table[n](cfg, **shared)
        except SettingError:
            raise
        except Exception as exc:  # an extension's factory: say which, no traceback
            raise SettingError(f"the cue extractor for {n!r} could not be made: {type(exc).__name__}: {exc}",
                               field="cues") from None
        missing_attrs = [a for a in ("kind", "absent", "debounce") if not hasattr(x, a)]
        if missing_attrs:
            raise SettingError(f"the cue extractor for {n!r} ({type(x).__name__}) lacks {missing_attrs}",
                               field="cues")
        if x.kind not in KINDS:
            raise SettingError(f"cue {n!r}: kind must be one of {list(KINDS)}, got {x.kind!r}", field="cues")
    bits = {n: 1 << k for k, n in enumerate(input_names)}
    presence = [n for n in input_names if extractors[n].kind == "presence"]
    declared = [i.name for i in spec.inputs if getattr(i, "presence", False)]
    if len(presence) != 1:
        raise SettingError(f"spec {spec.name!r}: exactly one input must be the tracker's presence cue "
                           f"(an extractor of kind 'presence', such as h); found {presence}", field="cues")
    if declared and declared != presence:
        raise SettingError(f"spec {spec.name!r} marks {declared} as presence but the presence cue's "
                           f"extractor is registered for {presence}", field="cues")
    order = [presence[0]] + [n for n in input_names if extractors[n].kind in ("person", "frame")]
    for n in input_names:
        x = extractors[n]
        if x.kind in ("person", "frame"):
            if not callable(x):
                raise SettingError(f"the {x.kind} cue extractor for {n!r} is not callable", field="cues")
            want = 1 if x.kind == "person" else 4  # (person) or (t, persons, sounds, tracks)
            try:
                inspect.signature(x).bind(*range(want))
            except TypeError:
                raise SettingError(f"the {x.kind} cue extractor for {n!r} must take "
                                   f"{'(person)' if want == 1 else '(t, persons, sounds, tracks)'}",
                                   field="cues") from None
            except ValueError:
                pass  # no signature to check (a builtin)
        if x.absent not in ("off", "unobserved"):
            raise SettingError(f"cue {n!r}: absent must be 'off' or 'unobserved'", field="cues")
        deb = x.debounce
        if not (isinstance(deb, tuple) and len(deb) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in deb)
                and all(math.isfinite(v) and v >= 0 for v in deb)):
            raise SettingError(f"cue {n!r}: debounce must be (on, off) seconds, finite and >= 0, got {deb!r}",
                               field="cues")
    return CueLayout(
        names=tuple(input_names), bits=bits, extractors=extractors, presence=presence[0],
        person=tuple((bits[n], extractors[n]) for n in input_names if extractors[n].kind == "person"),
        frame=tuple((bits[n], extractors[n]) for n in input_names if extractors[n].kind == "frame"),
        given=tuple((n, bits[n]) for n in input_names if extractors[n].kind == "given"),
        decided=tuple(order),
        unobserved_absent=sum(bits[n] for n in order if extractors[n].absent == "unobserved"),
        config=cfg)


def lead_rule(decided: tuple[str, ...], cues: list[tuple[int, float, float]], lead_on: float | None,
              slack: float = 0.0) -> tuple[int, int, int, int, float, float] | None:
    """The face-leads-speech rule of the settings (``f_lead_on``, ``f_lead_slack``) as (index of
    f, its bit, index of s, its bit, the shortened on-delay, the slack), or None when it cannot
    shorten anything (no setting, no f or s cue, or a delay not below f's)."""
    if lead_on is None or "f" not in decided or "s" not in decided:
        return None
    i_f, i_s = decided.index("f"), decided.index("s")
    if lead_on >= cues[i_f][1]:
        return None
    return (i_f, cues[i_f][0], i_s, cues[i_s][0], float(lead_on), float(slack))
