"""The parameters of the probabilistic detectors (per-cue HMMs, the joint intent model, the
decision thresholds), and their file format ``ioi-filter-params`` (YAML, written by ``ioi fit``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..decisions.bayes_filter import CueModel
from ..errors import OutputError, ParamsError
from .intent_model import STATES, JointModel

__all__ = ["FilterParams", "DEFAULT_PARAMS"]


@dataclass(frozen=True)
class FilterParams:
    """Everything the probabilistic detectors need; saved to and loaded from a YAML file."""
    cues: dict[str, CueModel]
    joint: JointModel
    on: float = 0.7          # per-cue decision layer: on at P >= on, off at P <= off
    off: float = 0.3
    joint_on: float = 0.97   # joint detector: IoI when P(initiating) >= joint_on ...
    joint_off: float = 0.3   # ... re-armed once it falls to joint_off
    source: str = "defaults"
    notes: dict[str, Any] = field(default_factory=dict)
    hold: dict[str, tuple[float, float]] = field(default_factory=dict)  # cue -> (on, off) s after the belief
    path: str | None = field(default=None, compare=False)   # the file it was loaded from

    def __post_init__(self) -> None:
        for cue, pair in self.hold.items():
            if not (isinstance(pair, tuple) and len(pair) == 2 and all(
                    isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                    for v in pair)):
                raise ParamsError(f"hold.{cue}: (on, off) seconds, finite and >= 0, expected, got {pair!r}",
                                  field="hold")

    def to_dict(self) -> dict[str, Any]:
        return {"format": "ioi-filter-params", "version": 1, "source": self.source,
                "thresholds": {"on": self.on, "off": self.off, "joint_on": self.joint_on,
                               "joint_off": self.joint_off},
                "cues": {k: asdict(v) for k, v in self.cues.items()},
                "hold": {k: {"on": v[0], "off": v[1]} for k, v in self.hold.items()},
                "joint": {"states": list(STATES),
                          "rates_per_s": [list(r) for r in self.joint.rates],
                          "emit": {k: list(v) for k, v in self.joint.emit.items()}},
                "notes": self.notes}

    def save(self, path: str | Path) -> None:
        """Write the file atomically (whole or not at all)."""
        import yaml

        from ..io.atomic import write_text_atomic
        try:
            write_text_atomic(path, yaml.safe_dump(self.to_dict(), sort_keys=False))
        except OSError as exc:
            raise OutputError(f"cannot write: {exc.strerror or exc}", source=str(path)) from None

    @classmethod
    def load(cls, path: str | Path) -> FilterParams:
        import yaml

        from ioi_fsm.spec.yaml_source import load_data
        try:
            data = load_data(Path(path).read_text(encoding="utf-8"))
            return replace(cls.from_dict(data), path=str(path))
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, ValueError) as exc:
            if isinstance(exc, ParamsError):
                problem = exc.problem if exc.field is None else f"{exc.field}: {exc.problem}"
            elif isinstance(exc, KeyError):
                problem = f"missing key {exc}"
            elif isinstance(exc, OSError):
                problem = f"cannot read: {exc.strerror or exc}"
            else:
                problem = " ".join(str(exc).split())  # YAML's multi-line messages on one line
            raise ParamsError(f"not a valid ioi-filter-params file: {problem}", source=str(path)) from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FilterParams:
        """Parameters from a parsed file; a :class:`ParamsError` names what is wrong. The cue
        names are the spec's inputs (s, f, h for the shipped specs): a detector checks that
        every cue it decides has a model."""
        if not isinstance(data, Mapping) or data.get("format") != "ioi-filter-params" \
                or data.get("version") != 1:
            raise ParamsError("format must be ioi-filter-params, version 1")
        raw = data["cues"]
        if not isinstance(raw, Mapping):
            raise ParamsError(f"a mapping of cue names to models expected, got {raw!r:.60}", field="cues")
        cues = {}
        for k, v in raw.items():
            if not isinstance(v, Mapping):
                raise ParamsError(f"a model (dwell_on, dwell_off, hit, false_alarm) expected, got {v!r:.60}",
                                  field=f"cues.{k}")
            gone = [f for f in _CUE_FIELDS if f not in v]
            if gone:
                raise ParamsError(f"missing key {gone[0]!r}", field=f"cues.{k}")
            try:
                cues[str(k)] = CueModel(**{f: _number(v[f], f"cues.{k}.{f}") for f in _CUE_FIELDS})
            except ParamsError as exc:
                raise ParamsError(exc.problem, field=exc.field or f"cues.{k}") from None
        if not cues:
            raise ParamsError("cues: a model for each cue is needed (s, f and h for the shipped specs)",
                              field="cues")
        j = data["joint"]
        rates = tuple(tuple(float(x) for x in row) for row in j["rates_per_s"])
        emit = {k: tuple(float(x) for x in v) for k, v in j["emit"].items()}
        if len(rates) != 3 or any(len(r) != 3 for r in rates) or not emit \
                or any(len(v) != 3 for v in emit.values()):
            raise ParamsError("3x3 rates and, for each cue, one emission per intent expected", field="joint")
        lacking = [c for c in cues if c not in emit]
        if lacking:
            raise ParamsError(f"emit: no emissions for cue {lacking[0]!r} (each cue with a model needs them)",
                              field="joint")
        for i, row in enumerate(rates):
            for k, r in enumerate(row):
                if i != k and not (math.isfinite(r) and r >= 0):
                    raise ParamsError(f"rates_per_s[{i}][{k}] must be a finite rate >= 0, got {r}",
                                      field="joint")
        for cue, ps in emit.items():
            if not all(0 < p < 1 for p in ps):
                raise ParamsError(f"emit.{cue}: probabilities must be in (0, 1), got {list(ps)}",
                                  field="joint")
        th = dict(data.get("thresholds") or {})
        # YAML 1.1 reads an unquoted key on/off as true/false: take them as written
        for word, value in ((True, "on"), (False, "off")):
            if word in th:
                th.setdefault(value, th.pop(word))
        on, off = _number(th.get("on", 0.7), "thresholds.on"), _number(th.get("off", 0.3), "thresholds.off")
        joint_on = _number(th.get("joint_on", 0.97), "thresholds.joint_on")
        joint_off = _number(th.get("joint_off", 0.3), "thresholds.joint_off")
        for lo, hi, what in ((off, on, "off < on"), (joint_off, joint_on, "joint_off < joint_on")):
            if not 0 < lo < hi < 1:
                raise ParamsError(f"must be 0 < {what} < 1, got {lo} and {hi}", field="thresholds")
        hold = _holds(data.get("hold"))
        notes = data.get("notes") or {}
        if not isinstance(notes, Mapping):
            raise ParamsError(f"a mapping expected, got {notes!r:.60}", field="notes")
        return cls(cues, JointModel(rates, emit), on, off, joint_on, joint_off,  # type: ignore[arg-type]
                   str(data.get("source", "")), dict(notes), hold)


_CUE_FIELDS = ("dwell_on", "dwell_off", "hit", "false_alarm")


def _number(x: Any, where: str) -> float:
    """A number of the file (not a bool, not a string), as a float; else a ParamsError there."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise ParamsError(f"a number expected, got {x!r:.60}", field=where)
    return float(x)


def _holds(raw: Any) -> dict[str, tuple[float, float]]:
    """The ``hold:`` mapping: cue -> {on: seconds, off: seconds} (a key left out is 0 s)."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise ParamsError(f"a mapping of cue names to {{on: s, off: s}} expected, got {raw!r:.60}",
                          field="hold")
    out = {}
    for cue, v in raw.items():
        if not isinstance(v, Mapping):
            raise ParamsError(f"a mapping with 'on' and/or 'off' seconds expected, got {v!r:.60}",
                              field=f"hold.{cue}")
        times = {"on": 0.0, "off": 0.0}
        for key, x in v.items():
            name = {True: "on", False: "off"}.get(key, key) if isinstance(key, bool) else key
            if name not in times:
                raise ParamsError(f"unknown key {key!r}: the keys are 'on' and 'off'", field=f"hold.{cue}")
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) or x < 0:
                raise ParamsError(f"a number of seconds, finite and >= 0, expected, got {x!r:.60}",
                                  field=f"hold.{cue}.{name}")
            times[name] = float(x)
        out[str(cue)] = (times["on"], times["off"])
    return out


# The per-cue models were counted (``learning.fit.count_cue``) against the cue truths of the
# training traces of both worlds (seeds 101-120, two episodes each): the home family's four
# noise levels through the default front end and the paper's room at none, paper and high
# noise through ``--preset paper``'s, pooled; the decision (thresholds, holds) was chosen on the
# same traces for the worst slack to issue 11's targets (the filter's F1 at least 0.05 above
# the deterministic detector's at the high levels, at most 0.01 below elsewhere):
# ``bench/choose_filter_params.py`` (its output, to the last digit; chosen again on 2026-12-24
# with the deterministic defaults of the goodbye time). The joint model was
# counted (``count_joint``, as ``ioi fit`` does) on a training suite that the evaluations never
# use: ``ioi simulate --seed 2`` (10 sessions, 'paper' noise), rounded to 4 decimals (a test
# recounts it), and its thresholds calibrated there too.
DEFAULT_PARAMS = FilterParams(
    cues={
        "h": CueModel(dwell_on=242.02405790216443, dwell_off=20564.39750294107,
                      hit=0.9667728147343458, false_alarm=2.8844794812552103e-06),
        "f": CueModel(dwell_on=3.2478272779224, dwell_off=33.94743229296001,
                      hit=0.8443132700167603, false_alarm=0.02441314356988724),
        "s": CueModel(dwell_on=2.137842419987598, dwell_off=24.558758515057946,
                      hit=0.6563593587938173, false_alarm=0.03232011290044006),
    },
    joint=JointModel(
        rates=((0.0, 0.1307, 0.0139), (2.6307, 0.0, 0.0033), (0.116, 0.116, 0.0)),
        emit={"s": (0.046, 0.1978, 0.1148), "f": (0.0001, 0.9993, 0.8455),
              "h": (0.9385, 0.9993, 0.9733)}),
    on=0.5, off=0.3,
    source="built in: cue models and decision from both worlds' training seeds; joint model "
           "counted on seed 2",
    hold={"h": (0.0, 2.0), "s": (0.0, 2.0), "f": (1.0, 0.5)},
)
