"""State diagrams from the spec: one diagram model, several renderers.

``diagram(spec)`` builds a :class:`Diagram` (states in columns, transitions with
readable guards, the IoI path each belongs to, timers and parameters); the
renderers turn it into Graphviz DOT (and SVG/PNG through the ``dot`` program),
Mermaid ``stateDiagram-v2``, PlantUML, or a Markdown transition table. Nothing
here runs a machine: the spec is the single source of truth.

Layout follows the paper's Fig. 3, left to right: the initial state, then the
states one transition away (vocal and visual attention), then the goal (IoI).
The audio path is drawn dashed, the vision-only path solid and bold, and the
transitions back toward the initial state dotted.
"""

from __future__ import annotations

import hashlib
import html
import json
import re
import shutil
import subprocess
from collections import deque
from dataclasses import dataclass

from . import expr as ex
from .errors import IoIError
from .spec import Spec

__all__ = ["Diagram", "DiagramState", "DiagramTransition", "DiagramError", "ToolMissingError",
           "diagram", "pretty", "to_dot", "to_mermaid", "to_plantuml", "to_table", "render_graphviz",
           "FORMATS"]

FORMATS = ("dot", "svg", "png", "mermaid", "plantuml", "scxml", "table")
PATH_STYLE = {  # path -> (colour, DOT style, PlantUML style)
    "audio": ("#d95f02", "dashed", "dashed"),
    "vision": ("#1f78b4", "bold", "bold"),
}
OTHER_PATH = ("#6a3d9a", "solid", "plain")
RETURN = ("#7f7f7f", "dotted", "dotted")
HIGHLIGHT = "#ffe08a"


class DiagramError(IoIError):
    """A diagram cannot be made (unknown state to highlight, ``dot`` failed, ...)."""


class ToolMissingError(DiagramError):
    """An external program the output needs (Graphviz's ``dot``) is not installed."""


@dataclass(frozen=True)
class DiagramState:
    name: str
    doc: str
    initial: bool
    goal: bool
    column: int                  # 0 = initial; distance from it in transitions
    restarts: tuple[str, ...]    # timers restarted on entering it
    line: int | None


@dataclass(frozen=True)
class DiagramTransition:
    name: str
    source: str
    target: str
    guard: str                   # as written in the spec (canonical form)
    guard_pretty: str            # with logic symbols, for pictures
    path: str | None
    returning: bool              # goes back toward the initial state (or sideways)
    doc: str
    paper: str
    line: int | None


@dataclass(frozen=True)
class Diagram:
    name: str
    doc: str
    source: str
    states: tuple[DiagramState, ...]
    transitions: tuple[DiagramTransition, ...]
    timers: tuple[tuple[str, str, tuple[str, ...], str], ...]   # name, runs_while, resets, doc
    parameters: tuple[tuple[str, float, str, str], ...]         # name, value, unit, doc
    inputs: tuple[tuple[str, str], ...]                          # name, doc
    paths: tuple[str, ...]
    highlight: str | None = None

    def columns(self) -> list[list[DiagramState]]:
        cols: dict[int, list[DiagramState]] = {}
        for s in self.states:
            cols.setdefault(s.column, []).append(s)
        return [cols[k] for k in sorted(cols)]


def diagram(spec: Spec, *, highlight: str | None = None) -> Diagram:
    """The diagram model of a spec; ``highlight`` marks one state (the robot-level view)."""
    names = [s.name for s in spec.states]
    if highlight is not None and highlight not in names:
        raise DiagramError(f"cannot highlight {highlight!r}: spec {spec.name!r} has states "
                           f"{', '.join(names)}")
    dist = {spec.initial.name: 0}
    queue = deque([spec.initial.name])
    while queue:
        n = queue.popleft()
        for t in spec.transitions_from(n):
            if t.target not in dist:
                dist[t.target] = dist[n] + 1
                queue.append(t.target)
    states = tuple(DiagramState(s.name, s.doc, s.initial, s.goal, dist[s.name],
                                tuple(tm.name for tm in spec.timers if s.name in tm.reset_on_enter),
                                s.line) for s in spec.states)
    transitions = tuple(DiagramTransition(
        t.name, t.source, t.target, ex.to_text(t.guard), pretty(t.guard), t.path,
        dist[t.target] <= dist[t.source], t.doc, t.paper, t.line) for t in spec.transitions)
    paths: list[str] = []
    for t in spec.transitions:
        if t.path is not None and t.path not in paths:
            paths.append(t.path)
    return Diagram(spec.name, spec.doc, spec.source, states, transitions,
                   tuple((tm.name, tm.runs_while_text, tm.reset_on_enter, tm.doc) for tm in spec.timers),
                   tuple((p.name, p.value, p.unit, p.doc) for p in spec.parameters),
                   tuple((i.name, " ".join(i.doc.split())) for i in spec.inputs),
                   tuple(paths), highlight)


_OPS = {">=": "≥", "<=": "≤", "!=": "≠", "==": "=", "<": "<", ">": ">"}


def pretty(e: ex.Expr) -> str:
    """A guard with logic symbols: ``not s and f and t1 >= delta_t1`` -> ``¬s ∧ f ∧ t1 ≥ δ_t1``."""
    def name(n: str) -> str:
        return "δ_" + n[6:] if n.startswith("delta_") else n

    def const(label: str) -> str:
        return " ".join(name(w) for w in label.split())

    def go(x: ex.Expr, prec: int) -> str:
        if isinstance(x, ex.Const):
            return "true" if x.value else "false"
        if isinstance(x, ex.Var):
            return x.name
        if isinstance(x, ex.Cmp):
            return f"{x.timer} {_OPS[x.op]} {const(x.label)}"
        if isinstance(x, ex.Not):
            inner = go(x.item, 3)
            return "¬" + (inner if isinstance(x.item, ex.Var | ex.Const) else f"({inner})"
                          if not inner.startswith("(") else inner)
        if isinstance(x, ex.And):
            s = " ∧ ".join(go(i, 2) for i in x.items)
            return s if prec <= 2 else f"({s})"
        s = " ∨ ".join(go(i, 3) for i in x.items)  # (a ∧ b) ∨ c: brackets for readers
        return s if prec <= 1 else f"({s})"
    return go(e, 0)


def _style(t: DiagramTransition) -> tuple[str, str, str]:
    if t.returning:
        return RETURN
    if t.path is None:
        return ("#333333", "solid", "plain")
    return PATH_STYLE.get(t.path, OTHER_PATH)


def _fmt(v: float) -> str:
    return f"{v:g}"


# =========================================================================== DOT

def _dot_id(name: str) -> str:
    """A DOT quoted id (a quote or backslash in a name is escaped)."""
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_dot(d: Diagram) -> str:
    """Graphviz DOT source; deterministic for a given spec."""
    e = html.escape
    out = [f"digraph {_dot_id(d.name)} {{",
           '  graph [rankdir=LR, fontname="Helvetica", fontsize=10, nodesep=0.9, ranksep=1.6, '
           f'labelloc=b, labeljust=l, label={_dot_legend(d)}];',
           '  node [shape=box, style="rounded,filled", fillcolor="#f4f4f4", color="#444444", '
           'fontname="Helvetica", fontsize=12, margin="0.25,0.12"];',
           '  edge [fontname="Helvetica", fontsize=9, arrowsize=0.8];',
           '  "__start" [shape=point, width=0.14, label="", id="start"];']
    for s in d.states:
        fill = HIGHLIGHT if s.name == d.highlight else ("#e8f1e4" if s.goal else "#f4f4f4")
        extra = "<br/>".join([f'<font point-size="9">restarts {", ".join(s.restarts)}</font>']
                             if s.restarts else [])
        label = f"<b>{e(s.name)}</b>" + (f"<br/>{extra}" if extra else "")
        periph = ", peripheries=2" if s.goal else ""
        out.append(f'  {_dot_id(s.name)} [id="state_{s.name}", label=<{label}>, '
                   f'fillcolor="{fill}"{periph}];')
    initial = next(s for s in d.states if s.initial)
    out.append(f'  "__start" -> {_dot_id(initial.name)};')
    for col in d.columns():
        if len(col) > 1:
            out.append("  { rank=same; " + " ".join(_dot_id(s.name) + ";" for s in col) + " }")
    for t in d.transitions:
        colour, style, _ = _style(t)
        label = (f'<font color="{colour}"><b>{e(t.name)}</b></font><br/>{e(t.guard_pretty)}')
        attrs = [f'id="tr_{t.name}"', f"label=<{label}>", f'color="{colour}"', f'style="{style}"']
        if t.returning:
            attrs.append("constraint=false")
        out.append(f"  {_dot_id(t.source)} -> {_dot_id(t.target)} [{', '.join(attrs)}];")
    out.append("}")
    return "\n".join(out) + "\n"


def _dot_legend(d: Diagram) -> str:
    """The graph's label: title, line styles, timers and parameters, as an HTML table."""
    e = html.escape
    rows = [f'<tr><td colspan="2" align="left"><font point-size="13"><b>{e(d.name)}</b></font>'
            f'  ({e(d.source)})</td></tr>']
    for p in d.paths:
        colour, style, _ = PATH_STYLE.get(p, OTHER_PATH)
        rows.append(f'<tr><td align="left"><font color="{colour}">{style} line</font></td>'
                    f'<td align="left">{e(p)} path</td></tr>')
    rows.append(f'<tr><td align="left"><font color="{RETURN[0]}">dotted line</font></td>'
                '<td align="left">back toward the initial state</td></tr>')
    for name, doc in d.inputs:
        rows.append(f'<tr><td align="left">{e(name)}</td><td align="left">{e(doc)}</td></tr>')
    for name, runs, resets, _doc in d.timers:
        restart = f"; 0 on entering {', '.join(resets)}" if resets else ""
        rows.append(f'<tr><td align="left">{e(name)}</td><td align="left">how long {e(runs)} has '
                    f'held{e(restart)}</td></tr>')
    for name, value, unit, _doc in d.parameters:
        pname = "δ_" + name[6:] if name.startswith("delta_") else name
        rows.append(f'<tr><td align="left">{e(pname)}</td><td align="left">{_fmt(value)} {e(unit)}'
                    "</td></tr>")
    return ('<<table border="0" cellborder="0" cellspacing="0" cellpadding="1">'
            + "".join(rows) + "</table>>")


def render_graphviz(dot: str, fmt: str) -> bytes:
    """Run Graphviz's ``dot`` to make SVG or PNG; a clear error when it is not installed."""
    exe = shutil.which("dot")
    if exe is None:
        raise ToolMissingError("the 'dot' program of Graphviz is needed for SVG and PNG output and "
                           "is not installed: 'apt-get install graphviz' (Debian, Ubuntu), "
                           "'brew install graphviz' (macOS), or use --format dot/mermaid/"
                           "plantuml, which need nothing")
    r = subprocess.run([exe, f"-T{fmt}"], input=dot.encode(), capture_output=True, check=False)
    if r.returncode != 0:
        raise DiagramError(f"dot failed: {r.stderr.decode(errors='replace').strip()}")
    if fmt == "svg":  # record which source this picture was drawn from (docs staleness test)
        digest = hashlib.sha256(dot.encode()).hexdigest()
        text = r.stdout.decode()
        text = text.replace("<svg ", f"<!-- drawn from DOT sha256 {digest} -->\n<svg ", 1)
        return text.encode()
    return r.stdout


# =========================================================================== Mermaid

def to_mermaid(d: Diagram) -> str:
    """Mermaid ``stateDiagram-v2``; renders on GitHub and most Markdown viewers."""
    # the title is YAML front matter: on one line, and a double-quoted (JSON) string unless
    # it is plain words that YAML reads as written
    title = _one_line(d.name)
    plain = re.fullmatch(r"[A-Za-z_][A-Za-z0-9_ .()-]*", title) and title.lower() not in _YAML_WORDS
    if not plain:
        title = json.dumps(title)
    out = ["---", f"title: {title}", "---", "stateDiagram-v2", "    direction LR"]
    for s in d.states:
        lines = [s.name, *(["goal (IoI detected)"] if s.goal else []),
                 *(["initial"] if s.initial else []),
                 *([f"restarts {', '.join(s.restarts)}"] if s.restarts else [])]
        out.append(f"    {s.name} : " + "<br/>".join(_mermaid_text(x) for x in lines))
    initial = next(s for s in d.states if s.initial)
    out.append(f"    [*] --> {initial.name}")
    for t in d.transitions:
        tag = f" ({t.path})" if t.path else (" (back)" if t.returning else "")
        out.append(f"    {t.source} --> {t.target} : {t.name}{tag}<br/>{_mermaid_text(t.guard_pretty)}")
    out.append("    classDef goal fill:#e8f1e4,stroke:#444")
    goal = next(s for s in d.states if s.goal)
    out.append(f"    class {goal.name} goal")
    if d.highlight:
        out.append(f"    classDef highlight fill:{HIGHLIGHT},stroke:#444")
        out.append(f"    class {d.highlight} highlight")
    return "\n".join(out) + "\n"


# words YAML 1.1 reads as something other than a string (a plain title must stay a string)
_YAML_WORDS = frozenset({"null", "true", "false", "yes", "no", "on", "off", "y", "n", "nan", "inf"})


def _one_line(s: str) -> str:
    """A title on one line: newlines and other runs of white space become one space."""
    return " ".join(s.split())


def _mermaid_text(s: str) -> str:
    # ':' would end the label, ';' ends a statement, '#' starts an entity
    return s.replace("#", "#35;").replace(";", "#59;").replace(":", "#58;")


# =========================================================================== PlantUML

def to_plantuml(d: Diagram) -> str:
    out = ["@startuml", f"title {_one_line(d.name)} ({_one_line(d.source)})", "left to right direction",
           "hide empty description", "skinparam state {", "  BackgroundColor #f4f4f4",
           "  BorderColor #444444", "}"]
    for s in d.states:
        colour = f" {HIGHLIGHT}" if s.name == d.highlight else (" #e8f1e4" if s.goal else "")
        out.append(f"state {s.name}{colour}")
        if s.restarts:
            out.append(f"{s.name} : restarts {', '.join(s.restarts)}")
    initial = next(s for s in d.states if s.initial)
    out.append(f"[*] --> {initial.name}")
    for t in d.transitions:
        colour, _, style = _style(t)
        arrow = f"-[{colour},{style}]->"
        out.append(f"{t.source} {arrow} {t.target} : **{t.name}**\\n{t.guard_pretty}")
    out.append("legend right")
    for p in d.paths:
        _c, _s, style = PATH_STYLE.get(p, OTHER_PATH)
        out.append(f"  {style} line: {p} path")
    out.append("  dotted line: back toward the initial state")
    for name, doc in d.inputs:
        out.append(f"  {name}: {doc}")
    for name, runs, resets, _doc in d.timers:
        restart = f"; 0 on entering {', '.join(resets)}" if resets else ""
        out.append(f"  {name}: how long {runs} has held{restart}")
    for name, value, unit, _doc in d.parameters:
        out.append(f"  {name} = {_fmt(value)} {unit}".rstrip())
    out += ["endlegend", "@enduml"]
    return "\n".join(out) + "\n"


# =========================================================================== Markdown table

def to_table(d: Diagram) -> str:
    """The transition table in Markdown, with the spec line of every row."""
    def cell(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    src = d.source
    out = [f"### {_one_line(d.name)} (`{_one_line(src)}`)", "",
           "| transition | from | to | guard | path | spec | paper |",
           "|---|---|---|---|---|---|---|"]
    for t in d.transitions:
        out.append(f"| `{t.name}` | {t.source} | {t.target} | `{cell(t.guard)}` | "
                   f"{t.path or ('back' if t.returning else '')} | {src}:{t.line} | {cell(t.paper)} |")
    out += ["", "| state | | restarts | spec |", "|---|---|---|---|"]
    for s in d.states:
        role = "initial" if s.initial else ("goal" if s.goal else "")
        out.append(f"| {s.name} | {role} | {', '.join(s.restarts)} | {src}:{s.line} |")
    out += ["", "| timer | runs while | restarted on entering |", "|---|---|---|"]
    for name, runs, resets, _doc in d.timers:
        out.append(f"| `{name}` | `{cell(runs)}` | {', '.join(resets)} |")
    if d.parameters:
        out += ["", "| parameter | value | unit |", "|---|---|---|"]
        for name, value, unit, _doc in d.parameters:
            out.append(f"| `{name}` | {_fmt(value)} | {unit} |")
    return "\n".join(out) + "\n"
