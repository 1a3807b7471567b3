"""Specs with up to 16 inputs (the documented maximum) load, run and are analysed exactly.

Issue 12: a spec with 12-16 inputs never finished loading. Load-time analysis now works on
sets of input valuations (``ioi_fsm.spec.bitsets``) and the engine's tables are built by
substituting one input at a time; these tests check both against naive loops over every
valuation (the old way). Times are measured by ``bench/bench_load.py``, not here.
"""

from __future__ import annotations

import itertools
import random
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ioi_fsm import expr as ex
from ioi_fsm.cli import main
from ioi_fsm.engine import Program
from ioi_fsm.errors import OverlapError
from ioi_fsm.spec import parse_spec, region_values, runs_mask, timer_constants, timer_valuations
from ioi_fsm.spec.bitsets import input_sets, primes

ROOT = Path(__file__).resolve().parents[1]


def wide_spec_text(extra: int, seed: int) -> str:
    """``spec/ioi.yaml`` with ``extra`` more inputs ``x0...``, each forward guard (one that
    needs the person tracked) also requiring a random DNF of them (2-5 terms of 3 literals).
    Guards that release a person are left alone, so the spec stays valid."""
    rnd = random.Random(seed)
    text = (ROOT / "spec" / "ioi.yaml").read_text()
    decl = "".join(f"  x{i}:\n    doc: extra input {i}\n" for i in range(extra))
    text = text.replace("\nparameters:", decl + "\nparameters:", 1)

    def dnf() -> str:
        terms = []
        for _ in range(rnd.randint(2, 5)):
            lits = rnd.sample(range(extra), 3)
            terms.append("(" + " and ".join(("not " if rnd.random() < 0.5 else "") + f"x{i}"
                                            for i in lits) + ")")
        return "(" + " or ".join(terms) + ")"

    def sub(m: re.Match[str]) -> str:
        g = m.group(1)
        if "not h" in g or "not (" in g and "h)" in g:
            return m.group(0)
        return f"guard: {g} and {dnf()}"
    return re.sub(r"guard: (.*)", sub, text) if extra >= 3 else text


@pytest.fixture(scope="module")
def wide():
    return parse_spec(wide_spec_text(12, 0), source="wide.yaml")


def test_a_sixteen_input_spec_loads_and_its_stay_counts_match_a_naive_count(wide) -> None:
    assert len(wide.inputs) == 16
    consts = timer_constants(wide)
    regions = {t.name: region_values(consts[t.name]) for t in wide.timers}
    run = runs_mask(wide)
    guards = [ex.compile_values(t.guard) for t in wide.transitions]
    for s in wide.states:
        trs = wide.transitions_from(s.name)
        used = sorted({a.index for t in trs for a in ex.atoms(t.guard)})
        total = staying = 0
        for bits in range(1 << 16):
            for vals in timer_valuations(wide, used, regions, run[bits]):
                total += 1
                staying += not any(guards[t.index](bits, vals) for t in trs)
        assert wide.analysis.stay_counts[s.name] == (staying, total), s.name


def test_a_sixteen_input_program_matches_naive_specialization(wide) -> None:
    prog = Program(wide)
    rnd = random.Random(1)
    for bits in [0, (1 << 16) - 1, *rnd.sample(range(1 << 16), 300)]:
        for k, s in enumerate(wide.states):
            cands = [t.index for t in wide.transitions_from(s.name)
                     if ex.specialize(t.guard, bits) != ex.FALSE]
            entry = prog.table[k][bits]
            got = [] if entry is None else [entry] if isinstance(entry, int) else [i for _, i in entry]
            assert got == cands, (s.name, bits)


def test_an_overlap_in_a_sixteen_input_spec_names_the_first_valuation() -> None:
    text = wide_spec_text(12, 3).replace("guard: h and not e and ta >= delta_away",
                                         "guard: h and x11 and ta >= delta_away")
    with pytest.raises(OverlapError) as err:
        parse_spec(text, source="o.yaml")
    msg = str(err.value)
    # the first valuation (in bit order) where both hold: h, e and x11 set, all else 0
    assert "'interaction_ended'" in msg and "'looked_away'" in msg
    assert "s=0 f=0 h=1 e=1 x0=0" in msg and "x11=1" in msg and "ta=2" in msg


def _qm(minterms: set[int]) -> set[tuple[int, int]]:
    """Naive Quine-McCluskey: every prime implicant, as (don't-care mask, value)."""
    cubes = {(0, b) for b in minterms}
    primes_: set[tuple[int, int]] = set()
    while cubes:
        merged, used = set(), set()
        for a, b in itertools.combinations(sorted(cubes), 2):
            diff = a[1] ^ b[1]
            if a[0] == b[0] and diff and diff & (diff - 1) == 0:
                merged.add((a[0] | diff, a[1] & ~diff))
                used |= {a, b}
        primes_ |= cubes - used
        cubes = merged
    return primes_


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 6).flatmap(lambda n: st.tuples(st.just(n), st.sets(st.integers(0, (1 << n) - 1)))))
def test_primes_are_those_of_quine_mccluskey(case) -> None:
    n, minterms = case
    f = sum(1 << b for b in minterms)
    assert set(primes(f, n)) == _qm(minterms)


def test_input_sets_are_the_valuations_with_the_input_set() -> None:
    for n in (1, 3, 7):
        x = input_sets(n)
        for i in range(n):
            assert x[i] == sum(1 << b for b in range(1 << n) if (b >> i) & 1)


def test_verify_refuses_a_sixteen_input_spec_before_it_starts(tmp_path: Path, capsys) -> None:
    path = tmp_path / "wide.yaml"
    path.write_text(wide_spec_text(12, 0))
    assert main(["verify", str(path)]) == 2
    err = capsys.readouterr().err
    assert "16 inputs (65,536 input valuations per state)" in err and "--max-edges raises" in err
    # a 4-input spec is not refused by the step limit at the default frame period
    assert main(["verify", "ioi", "--max-edges", "2000"]) == 2
    assert "would pass 2,000 steps" in capsys.readouterr().err


def test_the_shipped_specs_analyse_as_before(ioi_spec) -> None:
    # recorded before the change to sets of valuations (commit f109907)
    a = ioi_spec.analysis
    # (with the goodbye time of 2026-12-24: its state)
    assert a.max_chain == 4
    assert a.stay_counts == {"monitoring": (18, 38), "closing": (16, 40), "vocal_attention": (0, 20),
                             "visual_attention": (28, 110), "ioi": (6, 28)}
    assert a.stay_put["ioi"] == ["f=0 h=1 e=0 and ta < 2", "f=1 h=1 e=0"]


def test_a_spec_whose_proofs_would_take_long_is_refused_with_the_limit() -> None:
    """Load-time proofs enumerate the timers' regions: too many is a message, not a hang
    (the review of issue 12: four timers of ten regions each took 28 s to load)."""
    from ioi_fsm.errors import StructureError
    from ioi_fsm.spec.analysis import MAX_ANALYSIS_WORK
    text = (ROOT / "spec" / "ioi.yaml").read_text()

    def with_timers(k: int) -> str:
        timers = "".join(f"  y{i}: {{runs_while: h}}\n" for i in range(k))
        t = text.replace("\nstates:", timers + "\nstates:", 1)
        extra = " and ".join(f"(y{i} < 1 or y{i} < 2 or y{i} < 3 or y{i} < 4 or y{i} >= 4)" for i in range(k))
        return t.replace("guard: h and not e and ta >= delta_away",
                         f"guard: h and not e and ta >= delta_away and {extra}", 1)
    # (with the goodbye time's timer tc, of 4 regions, since 2026-12-24: two such timers no
    # longer load, 102,400 timer valuations)
    parse_spec(with_timers(1), source="one.yaml")           # 10,240 timer valuations: loads
    with pytest.raises(StructureError, match=f"at most {MAX_ANALYSIS_WORK:,}") as err:
        parse_spec(with_timers(4), source="four.yaml")
    assert "y3: 10" in str(err.value) and "four.yaml:1" in str(err.value)
