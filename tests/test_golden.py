"""Byte-identical outputs on the documented suites (issue 10's done-when).

The files under ``tests/golden/`` were written by the commands below before the
perception package was restructured; a change of behaviour anywhere between the trace
reader and the JSON printer shows up here as a diff. Regenerate them only for a change
that is meant to change results, and say so in the commit.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from ioi_fsm.cli import main

GOLDEN = Path(__file__).resolve().parent / "golden"
# 2026-12-24: the spec's goodbye time added a timer (tc) to every transition event; with it
# removed the log hashes to the earlier a00bdab22b4f3620c946258ba5c5cc19ec91a1c4b9a316eb1f08bb1960669524
EVENTS_SHA256 = "e08430aabe517cbcaa49d664b97c84feb3d1ad813039b9db9258baeecb15c5a3"


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    code = main(list(args))
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def suites(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("golden")
    assert main(["simulate", "-o", str(root / "suite"), "--json"]) == 0
    assert main(["simulate", "-o", str(root / "high"), "--noise", "high", "--seed", "3", "--json"]) == 0
    return {"suite": root / "suite", "high": root / "high", "root": root}


# Issue 11 changed the defaults; ``--preset paper`` is the settings these files were written
# with, so the outputs under it must not have changed at all (paper-table uses it by default).
CASES = {
    "eval.json": ("eval", "{suite}", "--json", "--preset", "paper"),
    "eval_av.json": ("eval", "{suite}", "--spec", "av_ioi", "--json", "--preset", "paper"),
    "eval_cos.json": ("eval", "{suite}", "--json", "--preset", "paper", "--set", "metric=cosine"),
    "compare.json": ("compare", "{suite}", "--json", "--preset", "paper"),
    "compare_high.json": ("compare", "{high}", "--json", "--preset", "paper"),
    "paper.json": ("paper-table", "--json"),
    "sweep.json": ("compare", "--sweep", "--json", "--preset", "paper"),
    "scripted.json": ("demo", "--scripted", "--json", "--preset", "paper"),
    "demo.txt": ("demo", "--preset", "paper"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_output_is_unchanged(name: str, suites: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    args = [a.format(suite=suites["suite"], high=suites["high"]) for a in CASES[name]]
    assert _run(capsys, *args) == (GOLDEN / name).read_text(encoding="utf-8")


def test_fit_and_compare_with_fitted_params_are_unchanged(suites: dict[str, Path],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    params = suites["root"] / "fit.yaml"
    out = _run(capsys, "fit", str(suites["suite"]), "-o", str(params), "--json", "--preset", "paper")
    assert out == (GOLDEN / "fit.json").read_text(encoding="utf-8")
    out = _run(capsys, "compare", str(suites["suite"]), "--params", str(params), "--json",
               "--preset", "paper")
    assert out == (GOLDEN / "compare_fit.json").read_text(encoding="utf-8")


def test_event_log_is_unchanged(suites: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    log = suites["root"] / "events.jsonl"
    _run(capsys, "eval", str(suites["suite"]), "--events", str(log), "--json", "--preset", "paper")
    assert hashlib.sha256(log.read_bytes()).hexdigest() == EVENTS_SHA256
