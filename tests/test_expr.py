"""The guard language: what it accepts, what it refuses, and that compiled closures are right."""

from __future__ import annotations

import os
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ioi_fsm import expr as ex
from ioi_fsm.errors import GuardError

INPUTS = ("s", "f", "h", "e")
TIMERS = ("t1", "t2")
PARAMS = {"delta_t1": 2.0, "delta_t2": 3.0}


def parse(text: object) -> ex.Expr:
    return ex.parse_expr(text, inputs=INPUTS, timers=TIMERS, params=PARAMS, source="x.yaml",
                         line=7, where="transition 'x'")


@pytest.mark.parametrize("text, bits, values, expected", [
    ("s and f and h", 0b0111, (0, 0), True),
    ("s and f and h", 0b0011, (0, 0), False),
    ("not s or f", 0b0000, (0, 0), True),
    ("t1 >= delta_t1", 0, (2.0, 0), True),
    ("t1 >= delta_t1", 0, (1.999, 0), False),
    ("2 < t2", 0, (0, 2.5), True),               # constant on the left flips
    ("0 < t2 < delta_t1 + 1", 0, (0, 2.5), True),  # chains split, constants add
    ("0 < t2 < delta_t1 + 1", 0, (0, 3.0), False),
    ("t2 >= delta_t2 - delta_t1", 0, (0, 1.0), True),
    ("t1 == 0", 0, (0.0, 0), True),
    ("t1 != 0", 0, (0.0, 0), False),
    ("true", 0, (0, 0), True),
    ("False", 0, (0, 0), False),
    (True, 0, (0, 0), True),                       # an unquoted YAML boolean
    ("t1 >= -1", 0, (0, 0), True),
])
def test_accepts_the_language(text: object, bits: int, values: tuple[float, float],
                              expected: bool) -> None:
    e = parse(text)
    assert ex.evaluate(e, bits, values) is expected
    assert ex.compile_values(e)(bits, values) is expected


UNSAFE = [
    ("__import__('os').system('touch /tmp/ioi-pwned')", "function calls"),
    ("os.system", "attribute access"),
    ("s.__class__", "attribute access"),
    ("(lambda: 1)()", "function calls"),
    ("lambda: s", "lambdas"),
    ("[x for x in ()]", "comprehensions"),
    ("any(x for x in (s,))", "function calls"),
    ("{x for x in ()}", "comprehensions"),
    ("s[0]", "subscripts"),
    ("'a' == 'a'", "a comparison needs one timer"),
    ("(y := 1)", "assignment expressions"),
    ("s if f else h", "conditional expressions"),
    ("f'{s}'", "f-strings"),
    ("open('/etc/passwd')", "function calls"),
]


@pytest.mark.parametrize("text, what", UNSAFE)
def test_refuses_code(text: str, what: str) -> None:
    with pytest.raises(GuardError) as info:
        parse(text)
    msg = str(info.value)
    assert what in msg
    assert msg.startswith("x.yaml:7: transition 'x': ")  # says where
    assert not os.path.exists("/tmp/ioi-pwned")


@pytest.mark.parametrize("text, what", [
    ("t1", "must be compared with a constant"),
    ("t1 >= t2", "two timers cannot be compared"),
    ("s >= 1", "is a boolean"),
    ("t1 >= s", "is a boolean"),
    ("delta_t1", "is a number, not a condition"),
    ("t1 >= nope", "unknown parameter 'nope'"),
    ("tt1 >= delta_t1", "unknown parameter 'tt1' (nor a timer) in a comparison"),   # a misspelled timer
    ("delta_t1 < tt1", "known timers: t1"),
    ("tt1 >= t1", "unknown parameter 'tt1' (nor a timer)"),
    ("tt1 + 1 >= delta_t1", "unknown parameter 'tt1' (nor a timer)"),
    ("1 <= 2 <= tt1", "unknown parameter 'tt1' (nor a timer)"),
    ("zz and s", "unknown name 'zz'"),
    ("t1 >= 2 * delta_t1", "only + and -"),
    ("t1 >= 'a'", "is not a number"),
    ("s and", "syntax error"),
    ("", "non-empty"),
    ("1", "is not a condition"),
    ("-s", "a number is not a condition"),
    ("t1 in (1, 2)", "operator In is not allowed"),
    ("s is f", "operator Is is not allowed"),
])
def test_refuses_nonsense_with_a_reason(text: str, what: str) -> None:
    with pytest.raises(GuardError, match=re.escape(what)):
        parse(text)


def test_specialize_and_text() -> None:
    e = parse("not s and f and h and t1 >= delta_t1")
    assert ex.to_text(e) == "not s and f and h and t1 >= delta_t1"
    assert ex.specialize(e, 0b0110) == ex.Cmp("t1", 0, ">=", 2.0, "delta_t1")
    assert ex.specialize(e, 0b0111) == ex.FALSE
    assert ex.to_text(parse("not (s and h) or f")) == "not (s and h) or f"
    assert ex.timers_of(e) == {"t1"} and ex.inputs_of(e) == {"s", "f", "h"}


# ---- compiled closures against the reference interpreter, on random expressions

def exprs() -> st.SearchStrategy[ex.Expr]:
    leaves = st.one_of(
        st.sampled_from([ex.Var(n, i) for i, n in enumerate(INPUTS)]),
        st.builds(lambda t, op, c: ex.Cmp(TIMERS[t], t, op, c, str(c)),
                  st.integers(0, 1), st.sampled_from(ex.OPS),
                  st.sampled_from([-1.0, 0.0, 0.5, 2.0, 3.0])),
        st.sampled_from([ex.TRUE, ex.FALSE]),
    )
    return st.recursive(leaves, lambda kids: st.one_of(
        st.builds(lambda xs: ex.And(tuple(xs)), st.lists(kids, min_size=2, max_size=3)),
        st.builds(lambda xs: ex.Or(tuple(xs)), st.lists(kids, min_size=2, max_size=3)),
        st.builds(ex.Not, kids)), max_leaves=8)


values = st.tuples(*[st.sampled_from([0.0, 0.25, 0.5, 1.0, 2.0, 2.5, 3.0, 7.0])] * 2)


@given(exprs(), st.integers(0, 15), values)
def test_compiled_equals_reference(e: ex.Expr, bits: int, vals: tuple[float, float]) -> None:
    assert ex.compile_values(e)(bits, vals) == ex.evaluate(e, bits, vals)


@given(exprs(), st.integers(0, 15), values, st.floats(0, 100))
def test_residual_equals_reference(e: ex.Expr, bits: int, vals: tuple[float, float], t: float) -> None:
    """specialize + compile_timed (the engine's path) agrees with the plain walk."""
    starts = [t - v if v > 0 else None for v in vals]  # a stopped timer reads 0
    exact = [0.0 if s is None else t - s for s in starts]
    res = ex.specialize(e, bits)
    assert not ex.inputs_of(res)
    assert ex.compile_timed(res)(t, starts) == ex.evaluate(e, bits, exact)


@given(exprs())
def test_text_round_trips(e: ex.Expr) -> None:
    """Rendering then parsing gives an equivalent expression."""
    text = ex.to_text(e)
    labels = {a.label: a.value for a in ex.atoms(e)}
    if any(not lbl.replace(".", "").replace("-", "").isdigit() for lbl in labels):
        return
    again = ex.parse_expr(text, inputs=INPUTS, timers=TIMERS)
    for bits in range(16):
        for vals in [(0.0, 0.0), (0.5, 2.0), (2.0, 3.0), (3.0, 0.5), (7.0, 7.0)]:
            assert ex.evaluate(again, bits, vals) == ex.evaluate(e, bits, vals)
