"""The guard language: a safe boolean language over inputs, timers and parameters.

A guard is a string such as ``"not s and f and h and t1 >= delta_t1"``. It is
parsed with :mod:`ast` and checked against a whitelist, then turned into a
small tree (:class:`Expr`) and compiled once into closures. Nothing in a spec
is ever evaluated as Python: names are looked up in the spec's own tables,
and every node outside the whitelist is refused with a :class:`GuardError`.

The language:

* inputs (booleans, e.g. ``s``), ``true``/``false``, ``and``, ``or``, ``not``, parentheses;
* comparisons of one timer with a constant: ``t1 >= delta_t1``, ``ts == 0``,
  ``2 < t2``, chains such as ``0 < t2 < delta_t2``;
* constants: numbers, parameter names, and ``+``/``-`` between them
  (``delta_t1 + delta_t2``).

Timers are compared only with constants, never with each other or with inputs,
which is what makes the model checker's discretization exact (docs/verification.md).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from .errors import GuardError, excerpt

__all__ = [
    "Expr",
    "Const",
    "Var",
    "Cmp",
    "And",
    "Or",
    "Not",
    "compare",
    "parse_expr",
    "parse_constant",
    "specialize",
    "compile_values",
    "compile_timed",
    "evaluate",
    "atoms",
    "inputs_of",
    "timers_of",
    "to_text",
]

OPS = ("<", "<=", ">", ">=", "==", "!=")
_AST_OPS: dict[type, str] = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=",
                             ast.Eq: "==", ast.NotEq: "!="}
_FLIP = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
_BOOL_NAMES = {"true": True, "false": False, "True": True, "False": False}

# Plain words for the nodes people try to smuggle in, for the error message.
_FORBIDDEN = {
    ast.Call: "function calls", ast.Attribute: "attribute access", ast.Lambda: "lambdas",
    ast.ListComp: "comprehensions", ast.SetComp: "comprehensions",
    ast.DictComp: "comprehensions", ast.GeneratorExp: "comprehensions",
    ast.Subscript: "subscripts", ast.Starred: "starred expressions",
    ast.NamedExpr: "assignment expressions", ast.IfExp: "conditional expressions",
    ast.JoinedStr: "f-strings", ast.List: "lists", ast.Tuple: "tuples",
    ast.Dict: "dicts", ast.Set: "sets", ast.Await: "await",
}


@dataclass(frozen=True)
class Const:
    value: bool


@dataclass(frozen=True)
class Var:
    """A boolean input, by name and bit index."""
    name: str
    index: int


@dataclass(frozen=True)
class Cmp:
    """``timer op value``; ``label`` is the constant as written (e.g. ``delta_t1``)."""
    timer: str
    index: int
    op: str
    value: float
    label: str


@dataclass(frozen=True)
class And:
    items: tuple[Expr, ...]


@dataclass(frozen=True)
class Or:
    items: tuple[Expr, ...]


@dataclass(frozen=True)
class Not:
    item: Expr


Expr = Const | Var | Cmp | And | Or | Not
TRUE = Const(True)
FALSE = Const(False)


# --------------------------------------------------------------------------- parsing

class _Parser:
    def __init__(self, text: str, inputs: Sequence[str], timers: Sequence[str],
                 params: Mapping[str, float], *, source: str, line: int | None,
                 where: str, states: Sequence[str] = ()) -> None:
        self.text = text
        self.states = frozenset(states)
        self.inputs = {n: i for i, n in enumerate(inputs)}
        self.timers = {n: i for i, n in enumerate(timers)}
        self.params = params
        self.source, self.line, self.where = source, line, where

    def fail(self, node: ast.AST | None, problem: str) -> GuardError:
        col = getattr(node, "col_offset", None)
        at = f" (at column {col + 1})" if col is not None else ""
        return GuardError(f"guard {excerpt(self.text, col)}: {problem}{at}", source=self.source,
                          line=self.line, where=self.where)

    def forbidden(self, node: ast.AST) -> GuardError:
        what = _FORBIDDEN.get(type(node))
        if what is None:
            what = f"{type(node).__name__} expressions"
        return self.fail(node, f"{what} are not allowed in the guard language")

    # boolean context
    def boolean(self, node: ast.AST) -> Expr:
        if isinstance(node, ast.BoolOp):
            items = tuple(self.boolean(v) for v in node.values)
            return And(items) if isinstance(node.op, ast.And) else Or(items)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.Not):
                return Not(self.boolean(node.operand))
            raise self.fail(node, "a number is not a condition")
        if isinstance(node, ast.Compare):
            return self.compare(node)
        if isinstance(node, ast.Name):
            if node.id in _BOOL_NAMES:
                return Const(_BOOL_NAMES[node.id])
            if node.id in self.inputs:
                return Var(node.id, self.inputs[node.id])
            if node.id in self.timers:
                raise self.fail(node, f"timer {node.id!r} must be compared with a constant,"
                                      f" e.g. '{node.id} >= ...'")
            if node.id in self.params:
                raise self.fail(node, f"parameter {node.id!r} is a number, not a condition")
            if node.id in self.states:
                raise self.state_name(node)
            raise self.fail(node, f"unknown name {node.id!r}; known inputs: "
                                  f"{', '.join(self.inputs) or 'none'}")
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return Const(node.value)
            raise self.fail(node, f"constant {node.value!r} is not a condition")
        if isinstance(node, ast.BinOp):
            raise self.fail(node, "arithmetic is allowed only between constants inside a comparison")
        raise self.forbidden(node)

    def compare(self, node: ast.Compare) -> Expr:
        operands = [node.left, *node.comparators]
        for sub in (x for side in operands for x in ast.walk(side)):   # a misspelling, named first
            if (isinstance(sub, ast.Name) and sub.id not in self.params and sub.id not in self.timers
                    and sub.id not in self.inputs):
                raise self.unknown_name(sub)
        parts: list[Expr] = []
        for (a, b), op in zip(zip(operands, operands[1:]), node.ops):
            sym = _AST_OPS.get(type(op))
            if sym is None:
                raise self.fail(node, f"operator {type(op).__name__} is not allowed; use "
                                      + " ".join(OPS))
            ta, tb = self.timer_ref(a), self.timer_ref(b)
            if ta is not None and tb is not None:
                raise self.fail(node, "two timers cannot be compared with each other")
            if ta is None and tb is None:
                raise self.fail(node, "a comparison needs one timer on one side")
            if ta is not None:
                value, label = self.constant(b)
                parts.append(Cmp(ta, self.timers[ta], sym, value, label))
            else:
                assert tb is not None
                value, label = self.constant(a)
                parts.append(Cmp(tb, self.timers[tb], _FLIP[sym], value, label))
        return parts[0] if len(parts) == 1 else And(tuple(parts))

    def unknown_name(self, node: ast.Name) -> GuardError:
        """A name in a comparison that is neither a timer nor a parameter (a misspelling of either:
        ``tcc >= tc`` or ``t1 >= delta_closs``), or a state's name."""
        if node.id in self.states:
            return self.state_name(node)
        return self.fail(node, f"unknown parameter {node.id!r} (nor a timer) in a comparison; known "
                               f"parameters: {', '.join(self.params) or 'none'}; known timers: "
                               f"{', '.join(self.timers) or 'none'}")

    def state_name(self, node: ast.Name) -> GuardError:
        """A state's name in a guard: the machine's state is where a transition starts (its
        ``source``), not a value a guard can read."""
        if "runs_while" in self.where:
            return self.fail(node, f"{node.id!r} is a state: runs_while reads inputs only, not the "
                                   "machine's state")
        transition = self.where.startswith("transition")
        where = " (the transition's source says where it applies)" if transition else ""
        return self.fail(node, f"{node.id!r} is a state: a guard reads inputs, timers and parameters, "
                               f"not the machine's state{where}")

    def timer_ref(self, node: ast.AST) -> str | None:
        if isinstance(node, ast.Name) and node.id in self.timers:
            return node.id
        if isinstance(node, ast.Name) and node.id in self.inputs:
            raise self.fail(node, f"input {node.id!r} is a boolean: use it directly"
                                  f" ('{node.id}' or 'not {node.id}'), not in a comparison")
        return None

    def constant(self, node: ast.AST) -> tuple[float, str]:
        value = self.number(node)
        label = ast.get_source_segment(self.text, node) or ast.unparse(node)
        return value, label

    def number(self, node: ast.AST) -> float:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise self.fail(node, f"{excerpt(repr(node.value))} is not a number")
            try:
                value = float(node.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise self.fail(node, f"{excerpt(repr(node.value))} is not a finite number")
            return value
        if isinstance(node, ast.Name):
            if node.id in self.params:
                return float(self.params[node.id])
            raise self.unknown_name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            v = self.number(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add | ast.Sub):
            a, b = self.number(node.left), self.number(node.right)
            return a + b if isinstance(node.op, ast.Add) else a - b
        if isinstance(node, ast.BinOp):
            raise self.fail(node, "only + and - are allowed between constants")
        raise self.forbidden(node)


def parse_expr(text: object, *, inputs: Sequence[str], timers: Sequence[str] = (),
               params: Mapping[str, float] | None = None, source: str = "<spec>",
               line: int | None = None, where: str = "", states: Sequence[str] = ()) -> Expr:
    """Parse and check one guard; raise :class:`GuardError` naming the place on any problem.

    A YAML boolean (``true``/``false`` unquoted) is accepted as a constant. ``states``: the
    spec's state names, only to say so when a guard names one.
    """
    params = params or {}
    if isinstance(text, bool):
        return Const(text)
    p = _Parser(str(text), inputs, timers, params, source=source, line=line, where=where, states=states)
    if not isinstance(text, str) or not text.strip():
        raise p.fail(None, "a guard must be a non-empty string")
    if len(text) > 2000:
        raise p.fail(None, "guard longer than 2000 characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
        p.text = text.strip()
        return _simplify(p.boolean(tree.body))
    except SyntaxError as exc:
        raise p.fail(None, f"syntax error: {exc.msg}") from None
    except RecursionError:   # e.g. hundreds of unary minus signs in a row
        raise p.fail(None, "nested too deeply (operators or parentheses in a row)") from None


def parse_constant(text: object, *, params: Mapping[str, float] | None = None,
                   source: str = "<spec>", line: int | None = None, where: str = "") -> float:
    """A number, or a constant expression of parameters such as ``delta_t1 + delta_t2``."""
    p = _Parser(str(text), (), (), params or {}, source=source, line=line, where=where)
    if isinstance(text, bool) or not isinstance(text, str | int | float):
        raise p.fail(None, "expected a number or a constant expression of parameters")
    if isinstance(text, int | float):
        return float(text)
    try:
        tree = ast.parse(text.strip(), mode="eval")
        p.text = text.strip()
        return p.number(tree.body)
    except SyntaxError as exc:
        raise p.fail(None, f"syntax error: {exc.msg}") from None
    except RecursionError:
        raise p.fail(None, "nested too deeply (operators or parentheses in a row)") from None


# --------------------------------------------------------------------------- transforms

def _simplify(e: Expr) -> Expr:
    if isinstance(e, And | Or):
        unit = isinstance(e, And)  # And: True is neutral, False absorbs
        items: list[Expr] = []
        for it in (_simplify(i) for i in e.items):
            if isinstance(it, Const):
                if it.value is unit:
                    continue
                return Const(not unit)
            if type(it) is type(e):
                items.extend(it.items)
            else:
                items.append(it)
        if not items:
            return Const(unit)
        if len(items) == 1:
            return items[0]
        return And(tuple(items)) if unit else Or(tuple(items))
    if isinstance(e, Not):
        inner = _simplify(e.item)
        if isinstance(inner, Const):
            return Const(not inner.value)
        if isinstance(inner, Not):
            return inner.item
        return Not(inner)
    return e


def specialize(e: Expr, bits: int, mask: int = -1) -> Expr:
    """Substitute the inputs' values (bit i = input i) and simplify: a residual over timers.

    With ``mask``, only the inputs whose bit is set in it are substituted.
    """
    def sub(x: Expr) -> Expr:
        if isinstance(x, Var):
            if not (mask >> x.index) & 1:
                return x
            return Const(bool((bits >> x.index) & 1))
        if isinstance(x, And):
            return And(tuple(sub(i) for i in x.items))
        if isinstance(x, Or):
            return Or(tuple(sub(i) for i in x.items))
        if isinstance(x, Not):
            return Not(sub(x.item))
        return x
    return _simplify(sub(e))


def atoms(e: Expr) -> set[Cmp]:
    """Every timer comparison in the expression."""
    if isinstance(e, Cmp):
        return {e}
    if isinstance(e, And | Or):
        return set().union(*(atoms(i) for i in e.items))
    if isinstance(e, Not):
        return atoms(e.item)
    return set()


def inputs_of(e: Expr) -> set[str]:
    if isinstance(e, Var):
        return {e.name}
    if isinstance(e, And | Or):
        return set().union(*(inputs_of(i) for i in e.items))
    if isinstance(e, Not):
        return inputs_of(e.item)
    return set()


def timers_of(e: Expr) -> set[str]:
    return {a.timer for a in atoms(e)}


def compare(op: str, a: float, b: float) -> bool:
    """``a op b`` for a comparison operator of the guard language."""
    if op == "<":
        return a < b
    if op == "<=":
        return a <= b
    if op == ">":
        return a > b
    if op == ">=":
        return a >= b
    if op == "==":
        return a == b
    return a != b


def evaluate(e: Expr, bits: int, values: Sequence[float]) -> bool:
    """Reference evaluation (a plain recursive walk), used to test the compiled closures."""
    if isinstance(e, Const):
        return e.value
    if isinstance(e, Var):
        return bool((bits >> e.index) & 1)
    if isinstance(e, Cmp):
        return compare(e.op, values[e.index], e.value)
    if isinstance(e, And):
        return all(evaluate(i, bits, values) for i in e.items)
    if isinstance(e, Or):
        return any(evaluate(i, bits, values) for i in e.items)
    return not evaluate(e.item, bits, values)


# --------------------------------------------------------------------------- compilation

ValuesFn = Callable[[int, Sequence[float]], bool]
TimedFn = Callable[[float, Sequence["float | None"]], bool]


def _combine(kind: type, fs: list[Callable[..., bool]]) -> Callable[..., bool]:
    if kind is And:
        if len(fs) == 2:
            f0, f1 = fs
            return lambda a, b: f0(a, b) and f1(a, b)
        return lambda a, b: all(f(a, b) for f in fs)
    if len(fs) == 2:
        f0, f1 = fs
        return lambda a, b: f0(a, b) or f1(a, b)
    return lambda a, b: any(f(a, b) for f in fs)


def compile_values(e: Expr) -> ValuesFn:
    """Closure ``f(bits, timer_values) -> bool``."""
    if isinstance(e, Const):
        v = e.value
        return lambda b, tv: v
    if isinstance(e, Var):
        m = 1 << e.index
        return lambda b, tv: (b & m) != 0
    if isinstance(e, Cmp):
        i, c, op = e.index, e.value, e.op
        if op == ">=":
            return lambda b, tv: tv[i] >= c
        if op == ">":
            return lambda b, tv: tv[i] > c
        if op == "<":
            return lambda b, tv: tv[i] < c
        if op == "<=":
            return lambda b, tv: tv[i] <= c
        if op == "==":
            return lambda b, tv: tv[i] == c
        return lambda b, tv: tv[i] != c
    if isinstance(e, And | Or):
        return _combine(type(e), [compile_values(i) for i in e.items])
    f = compile_values(e.item)
    return lambda b, tv: not f(b, tv)


def compile_timed(e: Expr) -> TimedFn:
    """Closure ``f(t, starts) -> bool`` for an input-free residual guard.

    A timer's value is ``t - starts[i]`` while it runs and 0 while it is stopped
    (``starts[i] is None``).
    """
    if isinstance(e, Const):
        v = e.value
        return lambda t, st: v
    if isinstance(e, Var):
        raise ValueError("compile_timed needs a residual without inputs; specialize first")
    if isinstance(e, Cmp):
        i, c, op = e.index, e.value, e.op

        def val(t: float, st: Sequence[float | None]) -> float:
            s = st[i]
            return 0.0 if s is None else t - s
        if op == ">=":
            if c <= 0:
                return lambda t, st: True
            return lambda t, st: st[i] is not None and t - st[i] >= c  # type: ignore[operator]
        if op == ">":
            return lambda t, st: val(t, st) > c
        if op == "<":
            return lambda t, st: val(t, st) < c
        if op == "<=":
            return lambda t, st: val(t, st) <= c
        if op == "==":
            return lambda t, st: val(t, st) == c
        return lambda t, st: val(t, st) != c
    if isinstance(e, And | Or):
        return _combine(type(e), [compile_timed(i) for i in e.items])
    f = compile_timed(e.item)
    return lambda t, st: not f(t, st)


# --------------------------------------------------------------------------- rendering

def to_text(e: Expr) -> str:
    """Canonical text of an expression, with constants as written in the spec."""
    def go(x: Expr, prec: int) -> str:
        if isinstance(x, Const):
            return "true" if x.value else "false"
        if isinstance(x, Var):
            return x.name
        if isinstance(x, Cmp):
            return f"{x.timer} {x.op} {x.label}"
        if isinstance(x, Not):
            s = "not " + go(x.item, 3)
            return s if prec <= 3 else f"({s})"
        if isinstance(x, And):
            s = " and ".join(go(i, 2) for i in x.items)
            return s if prec <= 2 else f"({s})"
        s = " or ".join(go(i, 3) for i in x.items)  # (a and b) or c: brackets for readers
        return s if prec <= 1 else f"({s})"
    return go(e, 0)
