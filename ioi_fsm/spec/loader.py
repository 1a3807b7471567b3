"""Building a :class:`~ioi_fsm.spec.model.Spec` from YAML: :func:`parse_spec`,
:func:`load_spec` and :func:`builtin_spec`.

The fields are read and type-checked here, names resolved (inputs, parameters, timers
and states share one namespace; every state reference must be known), guards parsed by
:mod:`ioi_fsm.expr`, and then the structure and behaviour of the whole machine is
proved by :mod:`ioi_fsm.spec.analysis` before the spec is returned with its digest.
The file format is described in ``docs/spec-format.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from collections.abc import Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from .. import expr as ex
from ..errors import GuardError, SpecFormatError, StructureError, excerpt
from .analysis import _analyse, _check_structure
from .model import FORMAT, VERSION, Input, Invariant, Parameter, Spec, State, Timer, Transition
from .yaml_source import _Y, _read_yaml, _Reader

__all__ = ["parse_spec", "load_spec", "builtin_spec", "BUILTIN_SPECS"]

MAX_DURATION_S = 3600.0   # a parameter with unit s longer than an hour is a typing mistake


def parse_spec(text: str, *, source: str = "<string>",
               params: Mapping[str, float] | None = None) -> Spec:
    """Parse and validate a spec from YAML text; ``params`` override parameter values."""
    root = _read_yaml(text, source)
    r = _Reader(source)
    top = r.mapping(root, "the spec")
    r.keys(top, ("format", "version", "name", "doc", "inputs", "parameters", "timers",
                 "states", "transitions", "invariants"), "")
    fmt = r.get(top, "format", str, "", 1)
    if fmt != FORMAT:
        raise r.fail(SpecFormatError, f"format must be {FORMAT!r}, got {excerpt(fmt)}", top["format"].line)
    version = r.get(top, "version", int, "", 1)
    if version != VERSION:
        raise r.fail(SpecFormatError, f"unsupported version {version}; this reader knows {VERSION}",
                     top["version"].line)
    name = r.get(top, "name", str, "", 1)
    doc = r.get(top, "doc", str, "", 1, "")

    def section(key: str, kind: type) -> _Y:
        if key not in top:
            raise r.fail(SpecFormatError, f"missing required section {key!r}", 1)
        y = top[key]
        if not isinstance(y.value, kind):
            raise r.fail(SpecFormatError, f"section {key!r} must be a "
                         f"{'mapping' if kind is dict else 'list'}", y.line)
        return y

    taken: dict[str, tuple[str, int | None]] = {}

    def claim(n: str, what: str, line: int | None, where: str) -> None:
        r.name(n, line, where)
        if n in taken:
            kind, first = taken[n]
            raise r.fail(SpecFormatError, f"the name {n!r} is already taken by the {kind} on line "
                         f"{first}", line, where)
        taken[n] = (what, line)

    def entries(key: str, what: str, allowed: tuple[str, ...], short: str | None = None
                ) -> Iterator[tuple[int, str, int | None, dict[str, _Y], str]]:
        """(index, name, line, fields, where) of each entry of a named section; a bare
        scalar value stands for the field ``short`` (e.g. ``s: "doc text"``)."""
        items = section(key, dict).value.items() if key in top else ()
        for i, (n, y) in enumerate(items):
            where = f"{what} {n!r}"
            line = getattr(y, "key_line", y.line)
            claim(n, what, line, where)
            scalar = y.value is not None and not isinstance(y.value, dict | list)
            m = {short: y} if short and scalar else r.mapping(y, f"a {what}", where)
            r.keys(m, allowed, where)
            yield i, n, line, m, where

    # inputs
    inputs: list[Input] = []
    for i, n, line, m, where in entries("inputs", "input", ("doc", "default", "presence"), "doc"):
        inputs.append(Input(n, i, r.get(m, "doc", str, where, line, ""),
                            r.get(m, "default", bool, where, line, False),
                            r.get(m, "presence", bool, where, line, False), line))
    if not inputs:
        raise r.fail(StructureError, "a spec needs at least one input",
                     top["inputs"].line if "inputs" in top else 1)
    if len(inputs) > 16:
        raise r.fail(StructureError, "at most 16 inputs are supported", top["inputs"].line)
    pres = [i for i in inputs if i.presence]
    if len(pres) > 1:
        raise r.fail(StructureError, f"only one input can be the presence input; "
                     f"{', '.join(i.name for i in pres)} all are", pres[1].line)
    input_names = [i.name for i in inputs]

    # parameters
    overrides = dict(params or {})
    parameters: list[Parameter] = []
    for _i, n, line, m, where in entries("parameters", "parameter", ("value", "unit", "doc"), "value"):
        value = float(r.get(m, "value", (int, float), where, line))
        overridden = n in overrides
        if overridden:
            given = overrides.pop(n)
            try:
                value = float(given)
            except (TypeError, ValueError):
                raise r.fail(SpecFormatError, f"override {n}={excerpt(given)} is not a number",
                             line, where) from None
        what = f"override {n}={excerpt(value)}" if overridden else f"value {excerpt(value)}"
        if not math.isfinite(value):
            raise r.fail(SpecFormatError, f"{what} is not finite", line, where)
        unit = r.get(m, "unit", str, where, line, "")
        if unit == "s" and value < 0:   # a duration, compared with timers that start at 0
            raise r.fail(SpecFormatError, f"{what}: a duration (unit s) cannot be negative", line, where)
        if unit == "s" and value > MAX_DURATION_S:
            raise r.fail(SpecFormatError, f"{what}: a duration (unit s) of at most {MAX_DURATION_S:g} s "
                         "(an hour)", line, where)
        if unit == "deg" and not 0 <= value <= 180:   # an angle between two directions
            raise r.fail(SpecFormatError, f"{what}: an angle (unit deg) lies between 0 and 180", line, where)
        parameters.append(Parameter(n, value, unit, r.get(m, "doc", str, where, line, ""), line))
    if overrides:
        known = ", ".join(p.name for p in parameters) or "none"
        raise SpecFormatError(f"unknown parameter(s) {', '.join(sorted(overrides))} given as "
                              f"override; known: {known}", source=source)
    pvals = {p.name: p.value for p in parameters}

    # states
    states: list[State] = []
    sy = section("states", dict)
    for i, n, line, m, where in entries("states", "state", ("doc", "initial", "goal"), "doc"):
        states.append(State(n, i, r.get(m, "doc", str, where, line, ""),
                            r.get(m, "initial", bool, where, line, False),
                            r.get(m, "goal", bool, where, line, False), line))
    state_names = [s.name for s in states]
    for flag in ("initial", "goal"):
        marked = [s for s in states if getattr(s, flag)]
        if not marked:
            raise r.fail(StructureError, f"no {flag} state: mark exactly one state with "
                         f"'{flag}: true'", sy.line)
        if len(marked) > 1:
            raise r.fail(StructureError, f"more than one {flag} state: "
                         f"{', '.join(repr(s.name) for s in marked)}", marked[1].line,
                         f"state {marked[1].name!r}")

    def known_state(n: object, line: int | None, where: str, what: str) -> str:
        if not isinstance(n, str):
            raise r.fail(SpecFormatError, f"the {what} must be one state's name, got a "
                         f"{'list' if isinstance(n, list) else type(n).__name__}", line, where)
        if n not in state_names:
            hint = difflib.get_close_matches(str(n), state_names, n=1)
            more = f"; did you mean {hint[0]!r}?" if hint else f"; states: {', '.join(state_names)}"
            raise r.fail(StructureError, f"unknown {what} {n!r}{more}", line, where)
        return n

    # timers
    timers: list[Timer] = []
    timer_items = list(section("timers", dict).value.items()) if "timers" in top else []
    for n, y in timer_items:
        y.line = getattr(y, "key_line", y.line)
        claim(n, "timer", y.line, f"timer {n!r}")
    timer_names = [n for n, _ in timer_items]
    for i, (n, y) in enumerate(timer_items):
        where = f"timer {n!r}"
        m = r.mapping(y, "a timer", where)
        r.keys(m, ("runs_while", "reset_on_enter", "doc"), where)
        rw_y = m.get("runs_while", _Y(True, y.line))
        rw_value = rw_y.as_guard()
        rw_text = rw_value if isinstance(rw_value, str) else str(rw_value).lower()
        try:
            rw = ex.parse_expr(rw_value, inputs=input_names, timers=(), params=pvals,
                               source=source, line=rw_y.line, where=where + " runs_while",
                               states=state_names)
        except GuardError as exc:
            if "is a state" not in exc.problem and (
                    rw_value in timer_names or any(t in str(rw_value) for t in timer_names)):
                raise r.fail(GuardError, f"runs_while may use inputs only: {exc.problem}",
                             rw_y.line, where) from None
            raise
        resets_y = m.get("reset_on_enter", _Y([], y.line))
        raw = resets_y.value if isinstance(resets_y.value, list) else [resets_y]
        resets = tuple(known_state(v.as_text(), v.line, where, "state in reset_on_enter") for v in raw)
        timers.append(Timer(n, i, rw, rw_text, resets, r.get(m, "doc", str, where, y.line, ""),
                            y.line))

    def parse(text: object, line: int | None, where: str, *, with_timers: bool = True) -> ex.Expr:
        return ex.parse_expr(text, inputs=input_names, timers=timer_names if with_timers else (),
                             params=pvals, source=source, line=line, where=where, states=state_names)

    # transitions
    transitions: list[Transition] = []
    names_seen: dict[str, int | None] = {}
    ty = section("transitions", list)
    for i, y in enumerate(ty.value):
        m = r.mapping(y, "a transition", f"transition #{i + 1}")
        written = m["name"].as_text() if "name" in m else None
        label = written if isinstance(written, str) else f"#{i + 1}"
        where = f"transition {label!r}"
        r.keys(m, ("name", "source", "target", "guard", "path", "doc", "paper"), where)
        tname = r.name(r.get(m, "name", str, where, y.line), m["name"].line, where)
        if tname in names_seen:
            raise r.fail(SpecFormatError, f"duplicate transition name (first on line "
                         f"{names_seen[tname]})", m["name"].line, where)
        names_seen[tname] = y.line
        src = known_state(r.get(m, "source", str, where, y.line), m["source"].line, where, "source")
        dst = known_state(r.get(m, "target", str, where, y.line), m["target"].line, where, "target")
        if src == dst:
            raise r.fail(StructureError, f"self-loop on {src!r}: staying put is the default, "
                         "a transition must change state", y.line, where)
        if "guard" not in m:
            raise r.fail(SpecFormatError, "missing required key 'guard'", y.line, where)
        gy = m["guard"]
        gv = gy.as_guard()
        guard = parse(gv, gy.line, where)
        path = r.get(m, "path", str, where, y.line, None)
        if path is not None:
            r.name(path, m["path"].line, where)
        transitions.append(Transition(tname, i, src, dst, guard,
                                      gv if isinstance(gv, str) else str(gv).lower(),
                                      path, r.get(m, "doc", str, where, y.line, ""),
                                      r.get(m, "paper", str, where, y.line, ""), y.line))
    goal = next(s for s in states if s.goal)
    for t in transitions:
        if t.target == goal.name and t.path is None:
            raise r.fail(StructureError, f"a transition into the goal state {goal.name!r} must "
                         "say which path produced it ('path: audio', 'path: vision', ...)",
                         t.line, f"transition {t.name!r}")

    # invariants
    def invariant(i: int, y: _Y) -> Invariant:
        m = r.mapping(y, "an invariant", f"invariant #{i + 1}")
        label = m["name"].as_text() if "name" in m else f"#{i + 1}"
        where = f"invariant {label!r}"
        r.keys(m, ("name", "doc", "on_enter", "path", "requires", "while_in", "from", "when",
                   "goes_to", "holding", "within", "reaches", "after_leaving", "for", "avoids"), where)
        iname = r.name(r.get(m, "name", str, where, y.line), y.line, where)
        idoc = r.get(m, "doc", str, where, y.line, "")
        kinds: list[str] = [k for k in ("on_enter", "while_in", "from", "after_leaving") if k in m]
        if not kinds and "holding" in m:
            kinds = ["holding"]
        if len(kinds) != 1:
            raise r.fail(SpecFormatError, "an invariant needs exactly one of 'on_enter', "
                         "'while_in', 'from', 'holding' (response) or 'after_leaving' (fresh evidence)",
                         y.line, where)
        kind = kinds[0]
        allowed = {"on_enter": ("on_enter", "path", "requires"), "while_in": ("while_in", "requires"),
                   "from": ("from", "when", "goes_to"), "holding": ("holding", "within", "reaches"),
                   "after_leaving": ("after_leaving", "holding", "for", "avoids")}
        extra = set(m) - {"name", "doc", *allowed[kind]}
        if extra:
            raise r.fail(SpecFormatError, f"key(s) {', '.join(sorted(extra))} do not belong "
                         f"to a '{kind}' invariant", y.line, where)
        for key in allowed[kind]:
            if key not in m and key != "path":
                raise r.fail(SpecFormatError, f"missing required key {key!r}", y.line, where)

        def cond(key: str) -> tuple[ex.Expr, str]:
            value = m[key].as_guard()
            return parse(value, m[key].line, where), str(value)

        def state(key: str) -> str:
            return known_state(m[key].as_text(), m[key].line, where, "state")

        if kind == "on_enter":
            st = state("on_enter")
            req, txt = cond("requires")
            ipath = r.get(m, "path", str, where, y.line, None)
            if ipath is not None and not any(t.path == ipath and t.target == st for t in transitions):
                raise r.fail(StructureError, f"no transition into {st!r} has path {ipath!r}",
                             m["path"].line, where)
            return Invariant(iname, "on_enter", idoc, y.line, state=st, path=ipath, requires=req,
                             text=txt)
        if kind == "while_in":
            req, txt = cond("requires")
            return Invariant(iname, "while_in", idoc, y.line, state=state("while_in"), requires=req,
                             text=txt)
        if kind == "from":
            when, txt = cond("when")
            return Invariant(iname, "from", idoc, y.line, state=state("from"), when=when,
                             goes_to=state("goes_to"), text=txt)
        hold, txt = cond("holding")
        key = "within" if kind == "holding" else "for"
        wy = m[key]
        within = ex.parse_constant(wy.as_text(), params=pvals, source=source, line=wy.line,
                                   where=where)
        if not (within >= 0 and math.isfinite(within)):
            raise r.fail(SpecFormatError, f"{key!r} must be a finite number >= 0, got {within:g}"
                         f" ({wy.as_text()} with the parameters given)", wy.line, where)
        if kind == "holding":
            return Invariant(iname, "response", idoc, y.line, holding=hold, within=within,
                             within_label=str(wy.as_text()), reaches=state("reaches"), text=txt)
        return Invariant(iname, "fresh", idoc, y.line, state=state("after_leaving"), holding=hold,
                         within=within, within_label=str(wy.as_text()), reaches=state("avoids"), text=txt)

    invariants: list[Invariant] = []
    for i, y in enumerate(top["invariants"].value if "invariants" in top else []):
        inv = invariant(i, y)
        if any(o.name == inv.name for o in invariants):
            raise r.fail(SpecFormatError, "duplicate invariant name", y.line,
                         f"invariant {inv.name!r}")
        invariants.append(inv)

    spec = Spec(name, doc, source, tuple(inputs), tuple(parameters), tuple(timers),
                tuple(states), tuple(transitions), tuple(invariants))
    _check_structure(spec, r)
    analysis = _analyse(spec, r)
    digest = hashlib.sha256(json.dumps(_canonical(spec), sort_keys=True).encode()).hexdigest()
    return Spec(name, doc, source, tuple(inputs), tuple(parameters), tuple(timers),
                tuple(states), tuple(transitions), tuple(invariants), digest, analysis)


def load_spec(path: str | Path, *, params: Mapping[str, float] | None = None) -> Spec:
    """Read, parse and validate a spec file; every problem is a :class:`SpecError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecFormatError("no such file", source=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecFormatError(f"cannot read: {exc}", source=str(path)) from None
    return parse_spec(text, source=str(path), params=params)


BUILTIN_SPECS = ("ioi", "av_ioi")


def builtin_spec(name: str, *, params: Mapping[str, float] | None = None) -> Spec:
    """A spec shipped with the package: ``"ioi"`` (Full-IoI) or ``"av_ioi"`` (AV-IoI)."""
    if name not in BUILTIN_SPECS:
        raise SpecFormatError(f"no built-in spec {name!r}; built-in: {', '.join(BUILTIN_SPECS)}",
                              source=name)
    ref = resources.files("ioi_fsm.specs").joinpath(f"{name}.yaml")
    return parse_spec(ref.read_text(encoding="utf-8"), source=f"spec/{name}.yaml", params=params)


def _canonical(spec: Spec) -> dict[str, Any]:
    return {
        "name": spec.name,
        "inputs": [[i.name, i.default, i.presence] for i in spec.inputs],
        "parameters": [[p.name, p.value] for p in spec.parameters],
        "timers": [[t.name, ex.to_text(t.runs_while), list(t.reset_on_enter)] for t in spec.timers],
        "states": [[s.name, s.initial, s.goal] for s in spec.states],
        "transitions": [[t.name, t.source, t.target, ex.to_text(t.guard), t.path]
                        for t in spec.transitions],
    }
