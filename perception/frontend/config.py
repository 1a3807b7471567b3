"""The perception settings (``--set NAME=VALUE``): eq. (1), the frontal-face decision and the
debounce times, with their defaults and the reasons for them.

Defaults, and why (all are fields of :class:`PerceptionConfig`). They were chosen by
``bench/choose_defaults.py``: on the home family's training seeds (101-200) at every noise
level, the setting of ``ioi tune``'s grid whose *worst* level scores best (F1); held-out
seeds 1-20 give the figures in docs/perception.md. ``PerceptionConfig.paper()`` (``--preset
paper``) is the Table 1 reproduction instead.

* ``delta_l_deg``: unset by default, so the detector takes the spec's ``delta_l`` (12 deg in
  the shipped specs, which the search chose; the paper's typical 15 deg is the paper
  preset's; 15 when a spec has none). With the cosine metric the sound goes to the person
  nearest its direction; delta_l only rejects sounds far from everyone.
* ``metric = "cosine"``: the argmax of the cosine (the smallest angle) rather than of eq. (1)'s
  raw dot product <X_i, S>, which grows with distance and so gives a near speaker's speech
  to a farther person a few degrees off the sound, whom the delta_l check then rejects
  (``"dot"``, the paper preset): on the home family at no noise, s then hits 15 % of the true
  speech frames, against more than 95 % with cosine.
* ``yaw_max_deg = 15``, ``pitch_max_deg = 25``: a face counts as frontal when the (smoothed)
  head is turned at most this far from the line of sight to the robot. The yaw keeps out
  most heads that sweep past the robot while their owner talks to someone else (the
  ``f_on`` delay drops the rest); pitch is looser because its estimate carries a
  model-dependent bias and seated or standing people look up or down at the robot. A
  detector's own ``frontal`` verdict, when given, is used as is.
* ``pose_tau_s = 0.3``, ``gaze_target = "nearest"``, ``address_hold_s = 0`` (``gaze``): head
  poses are smoothed per track with a 0.3 s time constant before that check (a head-pose
  estimator's noise of several degrees per frame breaks up a held face), and a head counts
  as toward the robot only when it points nearer the robot than any other person in the
  frame (someone who looks at a person standing near the robot's direction is talking to
  them); no face is held back after a look at someone else (the search did not take it).
* debouncing (seconds; a cue switches on after its raw detection has held ``*_on`` and off
  after it has been absent ``*_off``; with a gap ``*_gap``, absences up to that long do not
  restart the on-delay): ``h_off = 1.5`` bridges track dropouts and occlusions of up to
  1.5 s; ``f_on = 1.0`` with ``f_gap = 0.2``: a face must be held for a second, through
  breaks of up to 0.2 s that pose noise makes, which drops the glances at the robot of a
  speaker in a conversation (0.3-1 s in the family) and heads that sweep through frontal;
  ``f_off = 0.5`` bridges missed faces without resetting the gaze timers; ``s_on = 0.15``
  with ``s_gap = 0.6`` drops a one- or two-frame spurious sound but keeps a speech whose
  detections break up (at the high noise level a distant speaker's sound is missed in up to
  half the frames); ``s_off = 1.2`` holds a speech through one turn's pauses and missed
  detections (a turn after a longer pause is a new onset). ``h_on = 0``: a tracked person
  counts at once. ``f_lead_on = 0.2``: a face held before the person starts to speak needs
  0.2 s of it, not 1 s, once the speech switches on (a person who turns to the robot and
  then speaks addresses it; a glance mid-sentence has no speech onset inside it): the audio
  path's median latency from the evidence is 0.21-0.35 s at the three lower noise levels
  and 0.75 s at the highest (docs/perception.md). ``f_lead_slack = 0``: the face's run must
  begin before the speech's for the rule (a slack lets it begin up to that much later, as a
  smoothed pose does, though never after the speech switches on; the search kept 0: the
  latency it buys is paid in glances).
* ``min_speech_prob = 0.3``: eq. (1) gives a person only the sounds at least this likely
  speech (``speech_prob``, from ``ioi ssl``'s voice-activity judge; a sound without one is
  taken as speech, so traces without it are read as before). Chosen by
  ``bench/e2e_audio.py`` on training seeds 101-120 of both worlds heard in rooms of the room
  family (the best mean F1 of 0, 0.3, 0.5, 0.7 and 0.9), again with the localizer's
  frequency smoothing (0.5 from the subspace of three until then, 0.3 before; the choices
  differ by a few thousandths to a hundredth of F1, docs/ssl.md): it keeps music and most of a radio from
  someone's s; a TV that talks is speech and is left to eq. (1) and the face.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from ..errors import SettingError

__all__ = ["PerceptionConfig", "WORDS", "OPTIONAL", "OFF"]

# the settings whose values are words, not numbers, and their words (``ioi tune --grid`` too)
WORDS = {"metric": ("dot", "cosine"), "gaze_target": ("limits", "nearest")}
# the settings that may be None (a word on a command line or in a file: off)
OPTIONAL = frozenset({"delta_l_deg", "f_lead_on"})
OFF = ("off", "none", "null", "~", "")
MAX_TIME_S = 3600.0   # a debounce or smoothing time longer than an hour is a typing mistake


@dataclass(frozen=True)
class PerceptionConfig:
    delta_l_deg: float | None = None  # None: the spec's delta_l (else 15)
    metric: str = "cosine"         # "cosine", or "dot" (eq. 1 as written)
    yaw_max_deg: float = 15.0
    pitch_max_deg: float = 25.0
    h_on: float = 0.0
    h_off: float = 1.5
    f_on: float = 1.0
    f_off: float = 0.5
    s_on: float = 0.15
    s_off: float = 1.2
    f_gap: float = 0.2             # gaps up to this long in the raw face do not restart f's on-delay
    s_gap: float = 0.6             # the same for the speech
    f_lead_on: float | None = 0.2   # f's on-delay when the face leads the speech (None: f_on always)
    f_lead_slack: float = 0.0      # a face run that began up to this long after the speech's still leads it
    min_speech_prob: float = 0.3   # eq. (1) takes only sounds this likely speech (0: every sound)
    pose_tau_s: float = 0.3        # head poses smoothed with this time constant (0: as they come)
    gaze_target: str = "nearest"   # the robot must be the nearest target of the head ("limits": any)
    address_hold_s: float = 0.0    # a face toward the robot this soon after one toward a person is held back

    def __post_init__(self) -> None:
        for name, words in WORDS.items():
            if getattr(self, name) not in words:
                raise SettingError(f"must be {' or '.join(repr(w) for w in words)}, "
                                   f"got {getattr(self, name)!r}", field=name)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in WORDS or (f.name in OPTIONAL and v is None):
                continue
            if f.name == "min_speech_prob" and not (isinstance(v, int | float) and not isinstance(v, bool)
                                                    and 0 <= v <= 1):
                raise SettingError(f"a probability between 0 and 1, got {v!r}", field=f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0 or math.isinf(v):
                raise SettingError(f"must be a finite number >= 0, got {v!r}", field=f.name)
            if f.name.endswith("_deg") and v > 180:
                raise SettingError(f"an angle of at most 180 deg, got {v!r}", field=f.name)
            if f.name.endswith(("_on", "_off", "_gap", "_slack", "_s")) and v > MAX_TIME_S:
                raise SettingError(f"a time of at most {MAX_TIME_S:g} s (an hour), got {v!r}", field=f.name)

    def inert(self) -> list[str]:
        """The settings given a value that has no effect beside the others (a note for the
        user, not an error: a tuner's grid or a shared settings file may hold them)."""
        notes = []
        if self.f_lead_slack > 0 and self.f_lead_on is None:
            notes.append(f"f_lead_slack={self.f_lead_slack:g} has no effect while f_lead_on is off")
        return notes

    @classmethod
    def paper(cls) -> PerceptionConfig:
        """The settings of the Table 1 reproduction (``--preset paper``): eq. (1) as written
        (the raw dot product, delta_l 15 deg), faces frontal within 20 deg of yaw and 25 of
        pitch, the debounce times this reproduction has always used with them, and every sound
        heard as speech (the paper has no voice-activity judge)."""
        return cls(delta_l_deg=15.0, metric="dot", yaw_max_deg=20.0, pitch_max_deg=25.0, h_on=0.0,
                   h_off=0.5, f_on=0.0, f_off=0.3, s_on=0.15, s_off=0.5, f_gap=0.0, s_gap=0.0,
                   f_lead_on=None, f_lead_slack=0.0, min_speech_prob=0.0,
                   pose_tau_s=0.0, gaze_target="limits", address_hold_s=0.0)

    def with_values(self, values: Mapping[str, str | float]) -> PerceptionConfig:
        """A copy with fields set from ``name=value`` pairs (as given on a command line)."""
        known = {f.name: f for f in fields(self)}
        changes: dict[str, Any] = {}
        for k, v in values.items():
            if k not in known:
                raise SettingError(f"unknown perception setting; known: {', '.join(known)}", field=k)
            if k in WORDS:
                changes[k] = str(v)
            elif k in OPTIONAL and (v is None or str(v).strip().lower() in OFF):
                changes[k] = None
            else:
                try:
                    changes[k] = float(v)
                except (TypeError, ValueError):
                    raise SettingError(f"{v!r} is not a number" + (" (or off)" if k in OPTIONAL else ""),
                                       field=k) from None
        return replace(self, **changes)
