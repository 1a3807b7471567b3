"""Loading and validating a machine spec (``spec/*.yaml``).

A spec is data: it is read with :func:`yaml.compose` under the safe loader
(nothing is constructed but plain scalars), guards go through
:mod:`ioi_fsm.expr`, and the whole machine is validated when it is loaded:

* one initial state and one goal state; every target known; no self-loops;
* every state reachable from the initial state and able to return to it (no trap);
* every guard satisfiable, and for each source state the guards mutually exclusive
  over every valuation of the inputs and every region of the timers, so the
  order of transitions never decides (staying put is the only default);
* a step always ends (no chain of transitions within one step revisits a state);
* a person who is lost returns to the initial state in one step, so the robot
  can release them.

The file format is described in ``docs/spec-format.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import keyword
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from . import expr as ex
from .errors import GuardError, LivelockError, OverlapError, SpecError, SpecFormatError, StructureError

__all__ = ["Spec", "Input", "Parameter", "Timer", "State", "Transition", "Invariant",
           "Analysis", "load_spec", "parse_spec", "builtin_spec", "BUILTIN_SPECS", "INVARIANT_KINDS"]

FORMAT = "ioi-spec"
VERSION = 1
INVARIANT_KINDS = ("on_enter", "while_in", "from", "response")


@dataclass(frozen=True)
class Input:
    name: str
    index: int
    doc: str
    default: bool
    presence: bool
    line: int | None


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    unit: str
    doc: str
    line: int | None


@dataclass(frozen=True)
class Timer:
    """Time for which ``runs_while`` has held, restarted on entering any of ``reset_on_enter``.

    Its value is 0 while ``runs_while`` is false.
    """
    name: str
    index: int
    runs_while: ex.Expr
    runs_while_text: str
    reset_on_enter: tuple[str, ...]
    doc: str
    line: int | None


@dataclass(frozen=True)
class State:
    name: str
    index: int
    doc: str
    initial: bool
    goal: bool
    line: int | None


@dataclass(frozen=True)
class Transition:
    name: str
    index: int
    source: str
    target: str
    guard: ex.Expr
    guard_text: str
    path: str | None
    doc: str
    paper: str
    line: int | None


@dataclass(frozen=True)
class Invariant:
    """A property the model checker proves; see docs/spec-format.md for the four kinds."""
    name: str
    kind: str
    doc: str
    line: int | None
    state: str | None = None          # on_enter / while_in / from
    path: str | None = None           # on_enter: only transitions with this path
    requires: ex.Expr | None = None   # on_enter / while_in
    when: ex.Expr | None = None       # from
    goes_to: str | None = None        # from
    holding: ex.Expr | None = None    # response
    within: float | None = None       # response
    within_label: str = ""            # response
    reaches: str | None = None        # response
    text: str = ""                    # the condition as written


@dataclass(frozen=True)
class Analysis:
    """What load-time validation proved about the spec."""
    max_chain: int                          # most transitions one step can take
    stay_put: dict[str, list[str]]          # per state, when it stays (readable)
    stay_counts: dict[str, tuple[int, int]]  # per state, (valuations staying, valuations)
    regions: dict[str, tuple[float, ...]]   # per timer, the representative values used


@dataclass(frozen=True)
class Spec:
    name: str
    doc: str
    source: str
    inputs: tuple[Input, ...]
    parameters: tuple[Parameter, ...]
    timers: tuple[Timer, ...]
    states: tuple[State, ...]
    transitions: tuple[Transition, ...]
    invariants: tuple[Invariant, ...]
    digest: str = ""
    analysis: Analysis | None = field(default=None, compare=False)

    @property
    def initial(self) -> State:
        return next(s for s in self.states if s.initial)

    @property
    def goal(self) -> State:
        return next(s for s in self.states if s.goal)

    @property
    def presence(self) -> Input | None:
        return next((i for i in self.inputs if i.presence), None)

    def state(self, name: str) -> State:
        for s in self.states:
            if s.name == name:
                return s
        raise KeyError(name)

    def transitions_from(self, name: str) -> tuple[Transition, ...]:
        return tuple(t for t in self.transitions if t.source == name)

    def param(self, name: str) -> float:
        for p in self.parameters:
            if p.name == name:
                return p.value
        raise KeyError(name)

    def encode(self, values: Mapping[str, object] | None = None, /, **kw: object) -> int:
        """Input values (by name) to the bit mask the engine uses; unnamed inputs take defaults."""
        merged = {**(values or {}), **kw}
        bits = 0
        for i in self.inputs:
            v = merged.pop(i.name, i.default)
            if v:
                bits |= 1 << i.index
        if merged:
            raise KeyError(f"unknown inputs {sorted(merged)}; spec inputs: "
                           f"{[i.name for i in self.inputs]}")
        return bits

    def decode(self, bits: int) -> dict[str, bool]:
        return {i.name: bool((bits >> i.index) & 1) for i in self.inputs}

    @property
    def absent_bits(self) -> int:
        """Inputs of a person who is not seen: defaults, with the presence input false."""
        pres = self.presence
        bits = self.encode()
        return bits & ~(1 << pres.index) if pres else bits


# =========================================================================== YAML with lines

@dataclass
class _Y:
    value: Any
    line: int | None


_STD_TAGS = {"tag:yaml.org,2002:" + t for t in ("map", "seq", "str", "int", "float", "bool", "null")}


def _to_y(node: yaml.Node, source: str) -> _Y:
    line = node.start_mark.line + 1
    if node.tag not in _STD_TAGS:
        raise SpecFormatError(f"unsupported YAML tag {node.tag!r}: a spec holds plain data only",
                              source=source, line=line)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Y] = {}
        for knode, vnode in node.value:
            key = _to_y(knode, source)
            if not isinstance(key.value, str):
                raise SpecFormatError(f"keys must be strings, got {key.value!r}",
                                      source=source, line=key.line)
            if key.value in out:
                raise SpecFormatError(f"duplicate key {key.value!r} (first on line "
                                      f"{out[key.value].line})", source=source, line=key.line)
            item = _to_y(vnode, source)
            item.key_line = key.line  # type: ignore[attr-defined]
            out[key.value] = item
        return _Y(out, line)
    if isinstance(node, yaml.SequenceNode):
        return _Y([_to_y(n, source) for n in node.value], line)
    if isinstance(node, yaml.ScalarNode):
        value = yaml.constructor.SafeConstructor().construct_object(node)
        if not isinstance(value, str | int | float | bool | type(None)):
            raise SpecFormatError(f"unsupported value {node.value!r} (tag {node.tag})",
                                  source=source, line=line)
        return _Y(value, line)
    raise SpecFormatError("aliases and tags are not supported", source=source, line=line)


class _Reader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, cls: type[SpecError], problem: str, line: int | None, where: str = "") -> SpecError:
        return cls(problem, source=self.source, line=line, where=where)

    def mapping(self, y: _Y, what: str, where: str = "") -> dict[str, _Y]:
        if y.value is None:
            return {}
        if not isinstance(y.value, dict):
            raise self.fail(SpecFormatError, f"{what} must be a mapping", y.line, where)
        return y.value

    def keys(self, m: dict[str, _Y], allowed: Iterable[str], where: str) -> None:
        allowed = tuple(allowed)
        for k, v in m.items():
            if k not in allowed:
                hint = difflib.get_close_matches(k, allowed, n=1)
                more = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(allowed)}"
                raise self.fail(SpecFormatError, f"unknown key {k!r}{more}",
                                getattr(v, "key_line", v.line), where)

    def get(self, m: dict[str, _Y], key: str, kind: type | tuple[type, ...], where: str,
            line: int | None, default: Any = ..., ) -> Any:
        if key not in m or m[key].value is None and default is not ...:
            if default is ...:
                raise self.fail(SpecFormatError, f"missing required key {key!r}", line, where)
            return default
        v = m[key].value
        kinds = kind if isinstance(kind, tuple) else (kind,)
        ok = isinstance(v, kinds) and not (isinstance(v, bool) and bool not in kinds)
        if not ok:
            names = " or ".join(k.__name__ for k in kinds)
            raise self.fail(SpecFormatError, f"{key!r} must be {names}, got {v!r}", m[key].line, where)
        return v

    def name(self, n: str, line: int | None, where: str) -> str:
        if not n.isidentifier() or keyword.iskeyword(n) or n in ("true", "false"):
            raise self.fail(SpecFormatError, f"{n!r} is not a valid name (use letters, digits, _)",
                            line, where)
        return n


def parse_spec(text: str, *, source: str = "<string>",
               params: Mapping[str, float] | None = None) -> Spec:
    """Parse and validate a spec from YAML text; ``params`` override parameter values."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise SpecFormatError(f"not valid YAML: {getattr(exc, 'problem', exc)}",
                              source=source, line=line) from None
    if node is None:
        raise SpecFormatError("the spec is empty", source=source, line=1)
    r = _Reader(source)
    top = r.mapping(_to_y(node, source), "the spec")
    r.keys(top, ("format", "version", "name", "doc", "inputs", "parameters", "timers",
                 "states", "transitions", "invariants"), "")
    fmt = r.get(top, "format", str, "", 1)
    if fmt != FORMAT:
        raise r.fail(SpecFormatError, f"format must be {FORMAT!r}, got {fmt!r}", top["format"].line)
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
        raise r.fail(StructureError, "a spec needs at least one input", top["inputs"].line)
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
        if n in overrides:
            given = overrides.pop(n)
            try:
                value = float(given)
            except (TypeError, ValueError):
                raise r.fail(SpecFormatError, f"override {n}={given!r} is not a number",
                             line, where) from None
        if not math.isfinite(value):
            raise r.fail(SpecFormatError, f"value {value!r} is not finite", line, where)
        parameters.append(Parameter(n, value, r.get(m, "unit", str, where, line, ""),
                                    r.get(m, "doc", str, where, line, ""), line))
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
        if not isinstance(n, str) or n not in state_names:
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
        rw_text = rw_y.value if isinstance(rw_y.value, str) else str(rw_y.value).lower()
        try:
            rw = ex.parse_expr(rw_y.value, inputs=input_names, timers=(), params=pvals,
                               source=source, line=rw_y.line, where=where + " runs_while")
        except GuardError as exc:
            if rw_y.value in timer_names or any(t in str(rw_y.value) for t in timer_names):
                raise r.fail(GuardError, f"runs_while may use inputs only: {exc.problem}",
                             rw_y.line, where) from None
            raise
        resets_y = m.get("reset_on_enter", _Y([], y.line))
        raw = resets_y.value if isinstance(resets_y.value, list) else [resets_y]
        resets = tuple(known_state(v.value, v.line, where, "state in reset_on_enter") for v in raw)
        timers.append(Timer(n, i, rw, rw_text, resets, r.get(m, "doc", str, where, y.line, ""),
                            y.line))

    def parse(text: object, line: int | None, where: str, *, with_timers: bool = True) -> ex.Expr:
        return ex.parse_expr(text, inputs=input_names, timers=timer_names if with_timers else (),
                             params=pvals, source=source, line=line, where=where)

    # transitions
    transitions: list[Transition] = []
    names_seen: dict[str, int | None] = {}
    ty = section("transitions", list)
    for i, y in enumerate(ty.value):
        m = r.mapping(y, "a transition", f"transition #{i + 1}")
        label = m["name"].value if "name" in m and isinstance(m["name"].value, str) else f"#{i + 1}"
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
        guard = parse(gy.value, gy.line, where)
        path = r.get(m, "path", str, where, y.line, None)
        if path is not None:
            r.name(path, m["path"].line, where)
        transitions.append(Transition(tname, i, src, dst, guard,
                                      gy.value if isinstance(gy.value, str) else str(gy.value).lower(),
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
        label = m["name"].value if "name" in m else f"#{i + 1}"
        where = f"invariant {label!r}"
        r.keys(m, ("name", "doc", "on_enter", "path", "requires", "while_in", "from", "when",
                   "goes_to", "holding", "within", "reaches"), where)
        iname = r.name(r.get(m, "name", str, where, y.line), y.line, where)
        idoc = r.get(m, "doc", str, where, y.line, "")
        kinds = [k for k in ("on_enter", "while_in", "from", "holding") if k in m]
        if len(kinds) != 1:
            raise r.fail(SpecFormatError, "an invariant needs exactly one of 'on_enter', "
                         "'while_in', 'from' or 'holding' (response)", y.line, where)
        kind = kinds[0]
        allowed = {"on_enter": ("on_enter", "path", "requires"), "while_in": ("while_in", "requires"),
                   "from": ("from", "when", "goes_to"), "holding": ("holding", "within", "reaches")}
        extra = set(m) - {"name", "doc", *allowed[kind]}
        if extra:
            raise r.fail(SpecFormatError, f"key(s) {', '.join(sorted(extra))} do not belong "
                         f"to a '{kind}' invariant", y.line, where)
        for key in allowed[kind]:
            if key not in m and key != "path":
                raise r.fail(SpecFormatError, f"missing required key {key!r}", y.line, where)

        def cond(key: str) -> tuple[ex.Expr, str]:
            return parse(m[key].value, m[key].line, where), str(m[key].value)

        def state(key: str) -> str:
            return known_state(m[key].value, m[key].line, where, "state")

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
        wy = m["within"]
        within = ex.parse_constant(wy.value, params=pvals, source=source, line=wy.line, where=where)
        if within < 0:
            raise r.fail(SpecFormatError, f"'within' must be >= 0, got {within:g}", wy.line, where)
        return Invariant(iname, "response", idoc, y.line, holding=hold, within=within,
                         within_label=str(wy.value), reaches=state("reaches"), text=txt)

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


# =========================================================================== structure

def _check_structure(spec: Spec, r: _Reader) -> None:
    names = [s.name for s in spec.states]
    succ: dict[str, set[str]] = {n: set() for n in names}
    pred: dict[str, set[str]] = {n: set() for n in names}
    for t in spec.transitions:
        succ[t.source].add(t.target)
        pred[t.target].add(t.source)

    def closure(start: str, edges: dict[str, set[str]]) -> set[str]:
        seen, todo = {start}, [start]
        while todo:
            for n in edges[todo.pop()]:
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        return seen

    init = spec.initial.name
    reach = closure(init, succ)
    for s in spec.states:
        if s.name not in reach:
            raise r.fail(StructureError, f"unreachable: no path of transitions leads from the "
                         f"initial state {init!r} to it", s.line, f"state {s.name!r}")
    back = closure(init, pred)
    for s in spec.states:
        if not succ[s.name]:
            raise r.fail(StructureError, "trap state: it has no outgoing transition", s.line,
                         f"state {s.name!r}")
        if s.name not in back:
            raise r.fail(StructureError, f"trap state: no path leads from it back to the initial "
                         f"state {init!r}", s.line, f"state {s.name!r}")
    used: set[str] = set()
    for t in spec.transitions:
        used |= ex.timers_of(t.guard)
    for inv in spec.invariants:
        for e in (inv.requires, inv.when, inv.holding):
            if e is not None:
                used |= ex.timers_of(e)
    for tm in spec.timers:
        if tm.name not in used:
            raise r.fail(StructureError, "timer is never read by a guard or an invariant",
                         tm.line, f"timer {tm.name!r}")


# =========================================================================== analysis

def timer_constants(spec: Spec) -> dict[str, set[float]]:
    """Every constant each timer is compared with, in guards and invariants."""
    consts: dict[str, set[float]] = {t.name: set() for t in spec.timers}
    exprs: list[ex.Expr] = [t.guard for t in spec.transitions]
    for inv in spec.invariants:
        exprs += [e for e in (inv.requires, inv.when, inv.holding) if e is not None]
    for e in exprs:
        for a in ex.atoms(e):
            consts[a.timer].add(a.value)
    return consts


def region_values(constants: Iterable[float]) -> tuple[float, ...]:
    """One value from each region a timer's comparisons can tell apart (values are >= 0)."""
    pts = sorted({0.0, *(c for c in constants if c >= 0)})
    reps: list[float] = []
    for a, b in zip(pts, pts[1:]):
        reps += [a, (a + b) / 2]
    reps += [pts[-1], pts[-1] + 1.0]
    return tuple(reps)


def runs_mask(spec: Spec) -> list[int]:
    """For each input valuation, the bit mask of timers that run."""
    fs = [ex.compile_values(t.runs_while) for t in spec.timers]
    return [sum(1 << i for i, f in enumerate(fs) if f(b, ())) for b in range(1 << len(spec.inputs))]


def timer_valuations(spec: Spec, timers: Sequence[int], regions: Mapping[str, tuple[float, ...]],
                     running: int) -> Iterator[list[float]]:
    """Every consistent assignment of region values to the given timers (others 0)."""
    choices = []
    for i in timers:
        running_i = (running >> i) & 1
        choices.append(regions[spec.timers[i].name] if running_i else (0.0,))
    base = [0.0] * len(spec.timers)
    for combo in itertools.product(*choices):
        vals = list(base)
        for i, v in zip(timers, combo):
            vals[i] = v
        yield vals


def _bits_text(spec: Spec, bits: int) -> str:
    return " ".join(f"{i.name}={(bits >> i.index) & 1}" for i in spec.inputs)


def _vals_text(spec: Spec, vals: Sequence[float], timers: Iterable[int]) -> str:
    return ", ".join(f"{spec.timers[i].name}={vals[i]:g}" for i in timers)


def _analyse(spec: Spec, r: _Reader) -> Analysis:
    consts = timer_constants(spec)
    regions = {t.name: region_values(consts[t.name]) for t in spec.timers}
    run = runs_mask(spec)
    guards = [ex.compile_values(t.guard) for t in spec.transitions]
    out: dict[str, list[Transition]] = {s.name: [] for s in spec.states}
    for t in spec.transitions:
        out[t.source].append(t)
    n_bits = 1 << len(spec.inputs)
    ever_true = [False] * len(spec.transitions)
    stay_put: dict[str, list[str]] = {}
    stay_counts: dict[str, tuple[int, int]] = {}

    for s in spec.states:
        trs = out[s.name]
        used = sorted({a.index for t in trs for a in ex.atoms(t.guard)})
        stays: dict[int, list[tuple[float, ...]]] = {}
        total = staying = 0
        for bits in range(n_bits):
            for vals in timer_valuations(spec, used, regions, run[bits]):
                total += 1
                on = [t for t in trs if guards[t.index](bits, vals)]
                for t in on:
                    ever_true[t.index] = True
                if len(on) > 1:
                    a, b = on[0], on[1]
                    raise OverlapError(
                        f"transitions {a.name!r} (line {a.line}) and {b.name!r} (line {b.line}) "
                        f"are both enabled when {_bits_text(spec, bits)}"
                        + (f", {_vals_text(spec, vals, used)}" if used else "")
                        + ": guards from one state must be mutually exclusive",
                        source=spec.source, line=b.line, where=f"state {s.name!r}")
                if not on:
                    staying += 1
                    stays.setdefault(bits, []).append(tuple(vals[i] for i in used))
        stay_counts[s.name] = (staying, total)
        stay_put[s.name] = _describe_stays(spec, stays, used, regions, run)

    for t in spec.transitions:
        if not ever_true[t.index]:
            raise GuardError(f"guard {t.guard_text!r} can never be true", source=spec.source,
                             line=t.line, where=f"transition {t.name!r}")

    # A step follows enabled transitions until none is enabled or it enters the initial
    # state. Prove by enumeration that it never revisits a state, so it ends.
    init = spec.initial.name
    all_timers = sorted({a.index for t in spec.transitions for a in ex.atoms(t.guard)})
    resets = {s.name: [tm.index for tm in spec.timers if s.name in tm.reset_on_enter]
              for s in spec.states}
    max_chain = 0
    pres = spec.presence
    absent = spec.absent_bits
    for s in spec.states:
        for bits in range(n_bits):
            for vals in timer_valuations(spec, all_timers, regions, run[bits]):
                chain = _chain(spec, s.name, bits, vals, out, guards, resets)
                if chain is None:
                    raise LivelockError(
                        f"a step can loop forever starting here when {_bits_text(spec, bits)}, "
                        f"{_vals_text(spec, vals, all_timers)}: transitions within one step "
                        f"must not revisit a state (entering {init!r} ends a step)",
                        source=spec.source, line=s.line, where=f"state {s.name!r}")
                max_chain = max(max_chain, len(chain))
                if pres is not None and bits == absent and s.name != init:
                    end = chain[-1].target if chain else s.name
                    if end != init:
                        raise StructureError(
                            f"when the person is lost ({_bits_text(spec, bits)}"
                            + (f", {_vals_text(spec, vals, all_timers)}" if all_timers else "")
                            + f") this state does not return to {init!r} in one step, so a lost "
                            f"person could never be released", source=spec.source, line=s.line,
                            where=f"state {s.name!r}")
    if pres is not None:
        _check_release(spec, r, run, absent)
    return Analysis(max_chain, stay_put, stay_counts, regions)


def _chain(spec: Spec, start: str, bits: int, vals: list[float], out: Mapping[str, list[Transition]],
           guards: Sequence[ex.ValuesFn], resets: Mapping[str, list[int]]) -> list[Transition] | None:
    """Transitions one step takes from ``start``; None if it would revisit a state."""
    vals = list(vals)
    state, seen = start, {start}
    taken: list[Transition] = []
    init = spec.initial.name
    while True:
        nxt = next((t for t in out[state] if guards[t.index](bits, vals)), None)
        if nxt is None:
            return taken
        taken.append(nxt)
        state = nxt.target
        if state == init:
            return taken
        if state in seen:
            return None
        seen.add(state)
        for i in resets[state]:
            vals[i] = 0.0


def live_timers(spec: Spec, *, include_invariants: bool = True) -> dict[str, set[int]]:
    """Per state, the timers whose present value can still be read before they are reset."""
    reads: dict[str, set[int]] = {s.name: set() for s in spec.states}
    for t in spec.transitions:
        reads[t.source] |= {a.index for a in ex.atoms(t.guard)}
    if include_invariants:
        for inv in spec.invariants:
            if inv.kind == "response":
                assert inv.holding is not None
                for s in reads:
                    reads[s] |= {a.index for a in ex.atoms(inv.holding)}
            elif inv.kind == "on_enter":
                assert inv.requires is not None
                for t in spec.transitions:
                    if t.target == inv.state:
                        reads[t.source] |= {a.index for a in ex.atoms(inv.requires)}
            else:
                e = inv.requires if inv.kind == "while_in" else inv.when
                assert e is not None and inv.state is not None
                reads[inv.state] |= {a.index for a in ex.atoms(e)}
                if inv.kind == "while_in":  # read after steps ending there: live in its sources
                    for t in spec.transitions:
                        if t.target == inv.state:
                            reads[t.source] |= {a.index for a in ex.atoms(e)}
    live = {s: set(v) for s, v in reads.items()}
    changed = True
    while changed:
        changed = False
        for t in spec.transitions:
            reset_here = {tm.index for tm in spec.timers if t.target in tm.reset_on_enter}
            add = (live[t.target] - reset_here) - live[t.source]
            if add:
                live[t.source] |= add
                changed = True
    return live


def _check_release(spec: Spec, r: _Reader, run: Sequence[int], absent: int) -> None:
    """Releasing a lost person (and later starting afresh) must not change behaviour."""
    live = live_timers(spec, include_invariants=False)[spec.initial.name]
    for i in sorted(live):
        if (run[absent] >> i) & 1:
            tm = spec.timers[i]
            raise r.fail(StructureError, f"timer runs while the person is absent and is read in "
                         f"the initial state {spec.initial.name!r}: releasing lost persons would "
                         f"change behaviour (make it run only while the presence input holds)",
                         tm.line, f"timer {tm.name!r}")


def _describe_stays(spec: Spec, stays: Mapping[int, list[tuple[float, ...]]], used: Sequence[int],
                    regions: Mapping[str, tuple[float, ...]], run: Sequence[int]) -> list[str]:
    """Readable lines: input cubes, with the timer regions in which the state stays."""
    n = len(spec.inputs)
    patterns: dict[object, set[int]] = {}
    for bits in range(1 << n):
        got = stays.get(bits, [])
        if not got:
            continue
        possible = [regions[spec.timers[i].name] if (run[bits] >> i) & 1 else (0.0,) for i in used]
        if len(got) == math.prod(len(p) for p in possible):
            key: object = "always"
        else:
            key = (tuple(sorted(got)), tuple(possible))
        patterns.setdefault(key, set()).add(bits)
    lines = []
    for key, bitset in patterns.items():
        for cube in _cubes(bitset):
            conds = " ".join(f"{i.name}={(cube[1] >> i.index) & 1}" for i in spec.inputs
                             if not (cube[0] >> i.index) & 1) or "any inputs"
            if key == "always":
                lines.append(conds)
            else:
                assert isinstance(key, tuple)
                lines.append(f"{conds} and {_timer_text(spec, key[0], key[1], used)}")
    return lines


def _cubes(bitset: set[int]) -> list[tuple[int, int]]:
    """Merge valuations into cubes (don't-care mask, value); a small Quine-McCluskey pass."""
    cubes = {(0, b) for b in bitset}
    while True:
        merged, used = set(), set()
        lst = sorted(cubes)
        for a, b in itertools.combinations(lst, 2):
            if a[0] == b[0]:
                diff = a[1] ^ b[1]
                if diff and diff & (diff - 1) == 0:
                    merged.add((a[0] | diff, a[1] & ~diff))
                    used |= {a, b}
        if not merged:
            break
        cubes = (cubes - used) | merged
    # drop cubes covered by others
    final = [c for c in cubes if not any(o != c and (c[0] | o[0]) == o[0]
                                         and (c[1] & ~o[0]) == o[1] for o in cubes)]
    return sorted(final, key=lambda c: (-bin(c[0]).count("1"), c[1]))


def _timer_text(spec: Spec, tuples: tuple[tuple[float, ...], ...],
                possible: tuple[tuple[float, ...], ...], used: Sequence[int]) -> str:
    per = [sorted({t[k] for t in tuples}) for k in range(len(used))]
    keep = [k for k in range(len(used)) if len(per[k]) != len(possible[k])]
    if len(tuples) == math.prod(len(p) for p in per):
        parts = [_ranges(spec.timers[used[k]].name, per[k], possible[k]) for k in keep]
        return " and ".join(parts) if parts else "any timers"
    return " or ".join("(" + ", ".join(f"{spec.timers[used[k]].name}~{t[k]:g}" for k in keep)
                       + ")" for t in sorted(set(tuple(t[k] for k in range(len(used)))
                                                     for t in tuples)))


def _ranges(name: str, chosen: Sequence[float], reps: Sequence[float]) -> str:
    """Text for a union of regions; reps alternate point, open interval, ..., point, beyond."""
    pts = reps[0::2]  # 0, c1, c2, ..., last (reps[-1] is the region beyond the last point)
    idx = sorted(reps.index(v) for v in chosen)
    runs: list[list[int]] = []
    for i in idx:
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    parts = []
    last = len(reps) - 1
    for run_ in runs:
        lo, hi = run_[0], run_[-1]
        # lower bound: none from 0; "c <=" from a point; "c <" from an open interval
        low = "" if lo == 0 else f"{pts[lo // 2]:g} {'<=' if lo % 2 == 0 else '<'} "
        # upper bound: none to infinity; "<= c" to a point; "< next c" to an open interval
        high = "" if hi == last else (f" <= {pts[hi // 2]:g}" if hi % 2 == 0
                                      else f" < {pts[hi // 2 + 1]:g}")
        if lo == hi and lo % 2 == 0 and lo != last:
            parts.append(f"{name} == {pts[lo // 2]:g}")
        elif low and not high:
            parts.append(f"{name} {'>=' if lo % 2 == 0 else '>'} {pts[lo // 2]:g}")
        else:
            parts.append(f"{low}{name}{high}" if low or high else f"any {name}")
    return parts[0] if len(parts) == 1 else "(" + " or ".join(parts) + ")"
