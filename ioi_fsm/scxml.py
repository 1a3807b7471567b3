"""SCXML (W3C State Chart XML) export of a spec, and a structural check of SCXML text.

The timed machine maps onto SCXML with the ECMAScript data model:

* one event, ``observe``, carries a frame: ``_event.data`` = ``{t, s, f, h, e}``
  (an absent input takes its default). A targetless internal transition on the
  wrapping compound state copies the inputs into the data model and brings the
  timers up to date;
* timers are **data-model guards**, not ``<send delay>``: each timer has
  ``NAME_start`` (null while stopped) and ``NAME`` (its value, seconds), kept in
  step with the frame time ``now``; a state's ``onentry`` restarts the timers
  that list it in ``reset_on_enter``. Delayed events would need a wall clock
  inside the interpreter, while the engine's time is the observation's;
* every spec transition is an eventless transition with the guard as ``cond``,
  so SCXML's macrostep takes the chain of transitions of one step; entering the
  initial state clears ``step_open``, which every transition out of the initial
  state requires, so (as in the engine) entering it ends the step;
* each transition logs its name (``<log label="transition">``) so an
  interpreter reports the same events as the engine.

The export is deterministic. :func:`check_scxml` validates the structure
(namespace and version, unique ids, every target exists, one initial state at
each level, every ``cond`` non-empty); the test suite also runs the export on a
small SCXML interpreter against the engine.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from xml.dom import minidom

from . import expr as ex
from .spec import Spec

__all__ = ["to_scxml", "check_scxml", "ecmascript", "SCXML_NS", "WRAPPER"]

SCXML_NS = "http://www.w3.org/2005/07/scxml"
WRAPPER = "machine"


def ecmascript(e: ex.Expr) -> str:
    """A guard in the ECMAScript data model (inputs and timers are data ids)."""
    if isinstance(e, ex.Const):
        return "true" if e.value else "false"
    if isinstance(e, ex.Var):
        return e.name
    if isinstance(e, ex.Cmp):
        return f"{e.timer} {e.op} ({e.label})" if " " in e.label else f"{e.timer} {e.op} {e.label}"
    if isinstance(e, ex.Not):
        return f"!({ecmascript(e.item)})"
    joiner = " && " if isinstance(e, ex.And) else " || "
    return "(" + joiner.join(ecmascript(i) for i in e.items) + ")"


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrs.items()})


def to_scxml(spec: Spec) -> str:
    """The spec as an SCXML document (UTF-8 text)."""
    ET.register_namespace("", SCXML_NS)
    root = ET.Element("scxml", {"xmlns": SCXML_NS, "version": "1.0", "datamodel": "ecmascript",
                                "name": spec.name, "initial": WRAPPER})
    dm = _sub(root, "datamodel")
    _sub(dm, "data", id="now", expr="0")
    _sub(dm, "data", id="step_open", expr="false")
    for i in spec.inputs:
        _sub(dm, "data", id=i.name, expr="true" if i.default else "false")
    for p in spec.parameters:
        _sub(dm, "data", id=p.name, expr=repr(p.value))
    for tm in spec.timers:
        _sub(dm, "data", id=f"{tm.name}_start", expr="null")
        _sub(dm, "data", id=tm.name, expr="0")

    machine = _sub(root, "state", id=WRAPPER, initial=spec.initial.name)
    observe = _sub(machine, "transition", event="observe", type="internal")
    _sub(observe, "assign", location="now", expr="_event.data.t")
    for i in spec.inputs:
        expr = f"_event.data.{i.name} !== false" if i.default else f"_event.data.{i.name} === true"
        _sub(observe, "assign", location=i.name, expr=expr)
    for tm in spec.timers:
        cond = _sub(observe, "if", cond=ecmascript(tm.runs_while))
        start = _sub(cond, "if", cond=f"{tm.name}_start === null")
        _sub(start, "assign", location=f"{tm.name}_start", expr="now")
        _sub(cond, "assign", location=tm.name, expr=f"now - {tm.name}_start")
        _sub(cond, "else")
        _sub(cond, "assign", location=f"{tm.name}_start", expr="null")
        _sub(cond, "assign", location=tm.name, expr="0")
    _sub(observe, "assign", location="step_open", expr="true")

    for s in spec.states:
        st = _sub(machine, "state", id=s.name)
        restarts = [tm for tm in spec.timers if s.name in tm.reset_on_enter]
        if restarts or s.initial:
            entry = _sub(st, "onentry")
            for tm in restarts:
                running = _sub(entry, "if", cond=f"{tm.name}_start !== null")
                _sub(running, "assign", location=f"{tm.name}_start", expr="now")
                _sub(running, "assign", location=tm.name, expr="0")
            if s.initial:
                _sub(entry, "assign", location="step_open", expr="false")
        for t in spec.transitions_from(s.name):
            guard = ecmascript(t.guard)
            tr = _sub(st, "transition", cond=f"step_open && {guard}" if s.initial else guard,
                      target=t.target)
            _sub(tr, "log", label="transition", expr=f"'{t.name}'")
    body = ET.tostring(root, encoding="unicode")
    pretty = minidom.parseString(body).toprettyxml(indent="  ")
    lines = [ln for ln in pretty.splitlines() if ln.strip()]
    # an XML comment may not hold "--" (nor end in "-"): the name and source are made safe for it
    def safe(text: str) -> str:
        return text.replace("--", "- -").replace("--", "- -")
    header = (f"<!-- SCXML export of spec {safe(spec.name)} ({safe(str(spec.source))}), "
              f"digest {spec.digest[:16]}; "
              f"send one 'observe' event per frame with data {{t, "
              f"{', '.join(i.name for i in spec.inputs)}}} -->")
    return "\n".join([lines[0].replace('<?xml version="1.0" ?>',
                                       '<?xml version="1.0" encoding="UTF-8"?>'), header, *lines[1:]]) + "\n"


def check_scxml(text: str) -> list[str]:
    """Structural problems of an SCXML document (an empty list: it is well-formed and consistent)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        return [f"not well-formed XML: {exc}"]
    q = f"{{{SCXML_NS}}}"
    problems: list[str] = []
    if root.tag != q + "scxml":
        return [f"root element is {root.tag}, not {{{SCXML_NS}}}scxml"]
    if root.get("version") != "1.0":
        problems.append("scxml version must be 1.0")
    states = [el for el in root.iter() if el.tag in (q + "state", q + "final", q + "parallel")]
    ids = [el.get("id") for el in states]
    for i in ids:
        if not i:
            problems.append("a state without an id")
    seen: set[str] = set()
    for i in ids:
        if i and i in seen:
            problems.append(f"duplicate state id {i!r}")
        seen.add(i or "")
    children = [el for el in root if el.tag in (q + "state", q + "final", q + "parallel")]
    init = root.get("initial")
    if init is None:
        if not children:
            problems.append("no states")
    elif init not in {el.get("id") for el in children}:
        problems.append(f"initial {init!r} is not a top-level state")
    for el in states:
        kids = [c for c in el if c.tag in (q + "state", q + "final", q + "parallel")]
        if kids and el.tag == q + "state":
            ini = el.get("initial")
            if ini is not None and ini not in {c.get("id") for c in kids}:
                problems.append(f"state {el.get('id')!r}: initial {ini!r} is not a child")
    for tr in root.iter(q + "transition"):
        for target in (tr.get("target") or "").split():
            if target not in seen:
                problems.append(f"transition to unknown state {target!r}")
        if tr.get("cond") is not None and not tr.get("cond", "").strip():
            problems.append("a transition with an empty cond")
        if tr.get("type") not in (None, "internal", "external"):
            problems.append(f"transition type {tr.get('type')!r}")
    return problems
