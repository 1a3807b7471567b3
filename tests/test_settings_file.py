"""Settings files: perception settings and spec parameters from one YAML file (--settings)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ioi_fsm.cli import main
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.frontend.config import PerceptionConfig
from ioi_fsm.perception.frontend.settings_file import Settings

GOOD = """format: ioi-settings
version: 1
perception:
  metric: cosine
  s_on: 0.2
spec:
  delta_t1: 2.5
"""


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("settings") / "suite"
    assert main(["simulate", "-o", str(root), "--sessions", "2", "--per-type", "1"]) == 0
    return root


def evaluate(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    capsys.readouterr()
    assert main(["eval", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_a_settings_file_equals_the_same_options(tmp_path: Path, suite: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(GOOD)
    s = Settings.load(path)
    assert (s.perception.metric, s.perception.s_on, s.spec_params) == ("cosine", 0.2, {"delta_t1": 2.5})
    from_file = evaluate(capsys, str(suite), "--settings", str(path))
    by_hand = evaluate(capsys, str(suite), "--set", "metric=cosine", "--set", "s_on=0.2",
                       "--param", "delta_t1=2.5")
    assert from_file == by_hand != evaluate(capsys, str(suite))
    # --set and --param override the file
    d = PerceptionConfig()
    assert evaluate(capsys, str(suite), "--settings", str(path), "--set", f"s_on={d.s_on}",
                    "--set", f"metric={d.metric}", "--param", "delta_t1=2") == evaluate(capsys, str(suite))
    capsys.readouterr()
    assert main(["compare", str(suite), "--settings", str(path), "--json"]) == 0
    assert main(["demo", "--settings", str(path)]) == 0


@pytest.mark.parametrize("text, line, why", [
    ("format: ioi-settings\nversion: 1\nperception:\n  metrc: cosine\n", 4, "perception.metrc: unknown"),
    ("format: ioi-settings\nversion: 1\nperception:\n  s_on: fast\n", 4,
     "perception.s_on: 'fast' is not a number"),
    ("format: ioi-settings\nversion: 1\nperception:\n  metric: euclid\n", 4, "perception.metric: must be"),
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_t1: [1]\n", 4, "spec.delta_t1: a single value"),
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_t1: .inf\n", 4, "a finite number"),
    ("format: ioi-settings\nversion: 2\n", 2, "must begin with format: ioi-settings and version: 1"),
    ("format: ioi-settings\nversion: 1\nperceptoin: {}\n", 3, "perceptoin: unknown key"),
    ("format: ioi-settings\nversion: 1\nperception: [1, 2]\n", 3, "perception must be a mapping"),
    ("format: ioi-settings\nversion: 1\nperception:\n  s_on: 0.1\n  s_on: 0.2\n", 5, "given twice"),
    ("format: [ioi\n", 2, "not valid YAML"),  # where YAML finds the problem: the end
    # a number in quotes is YAML's text, as the spec's loader says too
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_close: \"3\"\n", 4, "'3' as a text"),
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_close: !!str 3\n", 4, "'3' as a text"),
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_close: |\n    30\n", 4, "as a text"),
    ("format: ioi-settings\nversion: 1\nperception:\n  metric: 'cosine'\n  f_on: '0.5'\n", 5,
     "perception.f_on: a number is written plain"),
    ("format: ioi-settings\nversion: 1\nperception:\n  metric: '1'\n", 4, "perception.metric: must be"),
    ("format: ioi-settings\nversion: 1\nspec:\n  delta_close: 1\n  delta_close: 2\n", 5,
     "spec.delta_close: a key given twice"),
])
def test_a_bad_settings_file_names_file_line_and_key(tmp_path: Path, text: str, line: int, why: str,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SettingError) as exc:
        Settings.load(path)
    assert str(exc.value).startswith(f"{path}:{line}") and why in str(exc.value), str(exc.value)
    assert main(["eval", str(path), "--settings", str(path)]) == 2
    assert f"{path}:{line}" in capsys.readouterr().err


def test_a_spec_parameter_the_spec_does_not_have_is_refused(tmp_path: Path, suite: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("format: ioi-settings\nversion: 1\nspec:\n  delta_nope: 1\n")
    assert main(["eval", str(suite), "--settings", str(path)]) == 2
    assert "delta_nope" in capsys.readouterr().err
    assert main(["eval", str(suite), "--settings", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_a_setting_that_is_off_is_written_as_off_and_read_back(tmp_path: Path) -> None:
    """f_lead_on off (None) differs from its default (0.6): the file must say so, or reading it
    back would give the default; delta_l_deg None is its default (the spec's) and is left out."""
    s = Settings(PerceptionConfig(f_lead_on=None), {}, None)
    for full in (False, True):
        text = s.to_text(full=full)
        assert "  f_lead_on: off" in text and "delta_l_deg" not in text
        (tmp_path / "s.yaml").write_text(text)
        assert Settings.load(tmp_path / "s.yaml").perception == s.perception
    assert "f_lead_on" not in Settings(PerceptionConfig(), {}, None).to_text()
    assert PerceptionConfig.paper().f_lead_on is None
