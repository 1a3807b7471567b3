"""SCXML export: structurally valid, and it behaves like the engine when interpreted.

The interpreter below implements the part of the W3C SCXML algorithm the export uses
(compound and atomic states, an internal targetless event transition, eventless
transitions taken to completion in document order, onentry, <assign>, <if>/<else>,
<log>), with the ECMAScript expressions of the export evaluated by a small
whitelisted evaluator. Nothing is passed to eval.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import SPECS
from ioi_fsm import Machine, Program, load_spec
from ioi_fsm.scxml import SCXML_NS, check_scxml, ecmascript, to_scxml

Q = f"{{{SCXML_NS}}}"
SPEC_LIST = [load_spec(SPECS / "ioi.yaml"), load_spec(SPECS / "av_ioi.yaml"),
             load_spec(SPECS / "ioi.yaml", params={"delta_v": 0.3})]


def js_to_python(js: str) -> ast.Expression:
    """Translate the ECMAScript subset of the export to a Python expression tree."""
    py = re.sub(r"_event\.data\.(\w+)", r"__ev_\1", js)
    py = py.replace("===", "==").replace("!==", "!=").replace("&&", " and ").replace("||", " or ")
    py = re.sub(r"!(?!=)", " not ", py)
    py = re.sub(r"\bnull\b", "None", py)
    py = re.sub(r"\btrue\b", "True", py)
    py = re.sub(r"\bfalse\b", "False", py)
    py = re.sub(r"^'(\w+)'$", r"'\1'", py)
    return ast.parse(py.strip(), mode="eval")


def evaluate(node: ast.AST, env: dict[str, Any]) -> Any:
    if isinstance(node, ast.Expression):
        return evaluate(node.body, env)
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        return env[node.id]
    if isinstance(node, ast.BoolOp):
        vals = (evaluate(v, env) for v in node.values)
        return all(vals) if isinstance(node.op, ast.And) else any(vals)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return not evaluate(node.operand, env)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -evaluate(node.operand, env)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add | ast.Sub):
        a, b = evaluate(node.left, env), evaluate(node.right, env)
        return a + b if isinstance(node.op, ast.Add) else a - b
    if isinstance(node, ast.Compare) and len(node.ops) == 1:
        a, b = evaluate(node.left, env), evaluate(node.comparators[0], env)
        op = type(node.ops[0])
        if a is None or b is None:
            return {ast.Eq: a is b, ast.NotEq: a is not b}[op]
        return {ast.Eq: a == b, ast.NotEq: a != b, ast.Lt: a < b, ast.LtE: a <= b,
                ast.Gt: a > b, ast.GtE: a >= b}[op]
    raise AssertionError(f"expression outside the export's subset: {ast.dump(node)}")


class MiniSCXML:
    def __init__(self, text: str) -> None:
        self.root = ET.fromstring(text)
        self.env: dict[str, Any] = {}
        for d in self.root.find(Q + "datamodel"):
            self.env[d.get("id")] = self.ev(d.get("expr"))
        self.parent: dict[str, ET.Element] = {}
        self.by_id: dict[str, ET.Element] = {}
        for el in self.root.iter(Q + "state"):
            self.by_id[el.get("id")] = el
            for c in el.findall(Q + "state"):
                self.parent[c.get("id")] = el
        self.log: list[str] = []
        top = self.by_id[self.root.get("initial")]
        self.active = top.get("initial")
        self.enter(self.active)
        self.settle()

    def ev(self, js: str) -> Any:
        return evaluate(js_to_python(js), self.env)

    def run(self, block: ET.Element) -> None:
        """Executable content: assign, log, if / else (an <else/> splits the branches)."""
        for el in block:
            if el.tag == Q + "assign":
                self.env[el.get("location")] = self.ev(el.get("expr"))
            elif el.tag == Q + "log":
                self.log.append(self.ev(el.get("expr")))
            elif el.tag == Q + "if":
                branch, rest = [], []
                kids = list(el)
                split = next((i for i, k in enumerate(kids) if k.tag == Q + "else"), len(kids))
                branch, rest = kids[:split], kids[split + 1:]
                chosen = branch if self.ev(el.get("cond")) else rest
                holder = ET.Element("block")
                holder.extend(chosen)
                self.run(holder)

    def enter(self, sid: str) -> None:
        entry = self.by_id[sid].find(Q + "onentry")
        if entry is not None:
            self.run(entry)

    def settle(self) -> None:
        for _ in range(100):
            tr = next((t for t in self.by_id[self.active].findall(Q + "transition")
                       if t.get("event") is None and self.ev(t.get("cond"))), None)
            if tr is None:
                return
            self.run(tr)
            self.active = tr.get("target")
            self.enter(self.active)
        raise AssertionError("eventless transitions did not settle")

    def observe(self, data: dict[str, Any]) -> list[str]:
        self.log = []
        for k, v in data.items():
            self.env[f"__ev_{k}"] = v
        for k in ("s", "f", "h", "e"):
            self.env.setdefault(f"__ev_{k}", None)
        handler = next(t for t in self.parent[self.active].findall(Q + "transition")
                       if t.get("event") == "observe")
        self.run(handler)
        self.settle()
        for k in data:
            del self.env[f"__ev_{k}"]
        return self.log


@pytest.mark.parametrize("spec", SPEC_LIST, ids=["ioi", "av_ioi", "ioi_delta_v"])
def test_export_is_structurally_valid(spec) -> None:
    text = to_scxml(spec)
    assert check_scxml(text) == []
    root = ET.fromstring(text)
    atomic = {el.get("id") for el in root.iter(Q + "state") if el.find(Q + "state") is None}
    assert atomic == {s.name for s in spec.states}
    assert len(list(root.iter(Q + "log"))) == len(spec.transitions)


def test_check_scxml_finds_problems() -> None:
    good = to_scxml(SPEC_LIST[1])
    assert check_scxml("<scxml") and "not well-formed" in check_scxml("<scxml")[0]
    assert any("unknown state 'nowhere'" in p for p in
               check_scxml(good.replace('target="ioi"', 'target="nowhere"', 1)))
    assert any("initial" in p for p in check_scxml(good.replace('initial="machine"', 'initial="x"')))
    assert any("duplicate" in p for p in
               check_scxml(good.replace('<state id="ioi">', '<state id="monitoring">')))
    assert any("version" in p for p in check_scxml(good.replace('version="1.0"', 'version="2"')))


def test_guard_translation() -> None:
    spec = SPEC_LIST[0]
    g = {t.name: ecmascript(t.guard) for t in spec.transitions}
    assert g["gaze_held"] == "(f && h && t1 >= delta_t1 && !((s && ts == 0)))"
    assert g["person_lost"] == "!(h)"


stream = st.lists(st.tuples(st.sampled_from([0.0, 0.125, 0.25, 0.5, 1.0, 2.0]),
                            st.integers(0, 15), st.integers(1, 30)), min_size=1, max_size=30)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(range(len(SPEC_LIST))), stream)
def test_interpreted_scxml_matches_the_engine(which: int, segments) -> None:
    spec = SPEC_LIST[which]
    sc = MiniSCXML(to_scxml(spec))
    m = Machine(Program(spec))
    t = 0.0
    for gap, bits, n in segments:
        for _ in range(n):
            t += gap
            data = {"t": t, **{k: v for k, v in spec.decode(bits).items() if v}}
            assert sc.observe(data) == [e.transition for e in m.step(t, bits)]
            assert sc.active == m.state
