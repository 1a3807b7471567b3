"""The ``ioi`` command: verify and demo, exit codes, JSON output."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, drop_transition, edit, spec_text
from ioi_fsm.cli import main


def run(*args: str, capsys) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_verify_passes_on_shipped_specs(capsys) -> None:
    code, out, _ = run("verify", str(ROOT / "spec/ioi.yaml"), str(ROOT / "spec/av_ioi.yaml"),
                       capsys=capsys)
    assert code == 0
    assert out.count("verified: all invariants hold") == 2
    assert "mutually exclusive" in out and "visual_attention (28/110 valuations):" in out
    assert "s=0 f=1 h=1 and t2 < 2" in out


def test_verify_json(capsys) -> None:
    code, out, _ = run("verify", "ioi", "--json", capsys=capsys)
    data = json.loads(out)
    assert code == 0 and data["ok"] is True and data["spec"] == "ioi"
    assert {i["name"] for i in data["invariants"]} >= {"no_ioi_without_frontal_face",
                                                       "sustained_gaze_reaches_ioi"}
    assert data["load_time"]["max_transitions_per_step"] == 4   # the goodbye time stops a chain in closing
    assert "paths" not in data


def test_verify_fails_with_counterexample_and_exit_1(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "no_face.yaml"
    text = edit(spec_text(), "    target: visual_attention\n    guard: s and f and h\n    path: audio",
                "    target: ioi\n    guard: s and h\n    path: audio")
    bad.write_text(drop_transition(text, "no_frontal_face"))
    code, out, _ = run("verify", str(bad), capsys=capsys)
    assert code == 1
    assert "FAIL no_ioi_without_frontal_face" in out
    assert "shortest counterexample:" in out and "FAILED: " in out


def test_verify_refuses_unsafe_spec_with_exit_2(tmp_path: Path, capsys) -> None:
    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.yaml"
    bad.write_text(edit(spec_text(), "guard: h and e", f"guard: __import__('os').system('touch {marker}')"))
    code, out, err = run("verify", str(bad), capsys=capsys)
    assert code == 2 and out == ""
    assert f"{bad}:" in err and "function calls are not allowed" in err
    assert not marker.exists()


def test_param_override_and_bad_param(capsys) -> None:
    code, out, _ = run("verify", "ioi", "--param", "delta_v=0.5", capsys=capsys)
    assert code == 0 and "transitions fired: 13/13 (100%)" in out
    code, _, err = run("verify", "ioi", "--param", "delta_v", capsys=capsys)
    assert code == 2 and "NAME=VALUE" in err


def test_paths_listing(capsys) -> None:
    code, out, _ = run("verify", "av_ioi", "--paths", capsys=capsys)
    assert code == 0 and "shortest frame sequence firing each transition:" in out
    assert "looked_away (22 frames)" in out  # delta_away = 2 s at 10 Hz


def test_scripted_demo_prints_transitions_and_detections(capsys) -> None:
    code, out, _ = run("demo", "--scripted", capsys=capsys)
    assert code == 0
    assert "alice  visual_attention -> ioi [gaze_ioi]   IoI detected (vision path)" in out
    assert "bob    vocal_attention -> visual_attention [speaker_localized]" in out
    assert "bob    visual_attention -> ioi [audio_ioi]   IoI detected (audio path)" in out
    assert "bob    vocal_attention -> monitoring [no_frontal_face]" in out
    assert "2 IoI detection(s):" in out


def test_scripted_demo_av_ioi_misses_the_silent_gazer(capsys) -> None:
    code, out, _ = run("demo", "--scripted", "--spec", "av_ioi", "--json", capsys=capsys)
    lines = [json.loads(ln) for ln in out.splitlines()]
    summary = lines[-1]["summary"]["detections"]
    assert code == 0 and [(d["person"], d["path"]) for d in summary] == [("bob", "audio")]


def test_main_job_runs_the_simulated_scene(capsys) -> None:
    code, out, _ = run("demo", capsys=capsys)
    assert code == 0
    assert "IoI detection on a simulated living room" in out
    assert re.search(r"IoI  person p\d \((audio|vision) path\) - inside a (look|speak_and_look)", out)
    assert "evaluation (tolerance 1 s):" in out and "precision" in out and "recall" in out


def test_paper_table_prints_both_rows(capsys) -> None:
    code, out, _ = run("paper-table", "--sessions", "2", "--seeds", "1-3", capsys=capsys)
    assert code == 0 and "mean +- sd over the 3 seed(s)" in out
    pm = r"\d+\.\d \+- \d+\.\d %"
    assert re.search(rf"^AV-IoI +{pm} +{pm} +{pm} +82\.35 / 70 / 75\.68 %$", out, re.M), out
    assert re.search(r"^Full-IoI .* 86\.36 / 95 / 90\.48 %$", out, re.M)
    code, out, _ = run("paper-table", "--sessions", "2", "--seeds", "4,9", "--json", capsys=capsys)
    data = json.loads(out)
    assert set(data["rows"]) == {"AV-IoI", "Full-IoI"} and data["paper"]["AV-IoI"]["recall"] == 70.0
    assert [r["seed"] for r in data["per_seed"]] == [4, 9] and data["suite"]["seeds"] == [4, 9]
    f1 = [r["rows"]["Full-IoI"]["f1"] for r in data["per_seed"]]
    assert data["summary"]["Full-IoI"]["f1"]["mean"] == pytest.approx(sum(f1) / 2)
    for bad in ("3-1", "1,1", "x"):
        with pytest.raises(SystemExit):
            main(["paper-table", "--seeds", bad])


def test_simulate_then_eval_a_folder(tmp_path: Path, capsys) -> None:
    code, out, _ = run("simulate", "-o", str(tmp_path), "--sessions", "2", "--json", capsys=capsys)
    assert code == 0 and json.loads(out)["sessions"] == 2
    events = tmp_path / "events.jsonl"
    code, out, _ = run("eval", str(tmp_path), "--events", str(events), "--json", capsys=capsys)
    data = json.loads(out)
    assert code == 0 and data["traces"] == 2 and data["tp"] > 0
    lines = [json.loads(x) for x in events.read_text().splitlines()]
    assert lines[0]["format"] == "ioi-events"
    assert sum(1 for x in lines[1:] if x.get("detected")) == data["tp"] + data["fp"]
    code, _, err = run("eval", str(tmp_path), "--set", "metric=euclid", capsys=capsys)
    assert code == 2 and "metric" in err


def test_console_script_help_and_usage_errors() -> None:
    exe = Path(sys.executable).parent / "ioi"
    if not exe.exists():
        pytest.skip("console script not installed in this environment")
    r = subprocess.run([str(exe), "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "verify" in r.stdout and "demo" in r.stdout
    r = subprocess.run([str(exe), "verify", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--dt" in r.stdout
    r = subprocess.run([str(exe), "frobnicate"], capture_output=True, text=True)
    assert r.returncode == 2
    r = subprocess.run([str(exe), "verify", "/nonexistent.yaml"], capture_output=True, text=True)
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("argv, option, why", [
    (["simulate", "-o", "out", "--sessions", "0"], "--sessions", "at least 1"),
    (["simulate", "-o", "out", "--per-type", "two"], "--per-type", "not a whole number"),
    (["eval", "x.jsonl", "--tolerance", "-1"], "--tolerance", "at least 0"),
    (["compare", "--sweep", "--levels", "0,abc"], "--levels", "'abc' is not a number"),
    (["compare", "--sweep", "--levels", "-0.5"], "--levels", "at least 0"),
    (["compare", "--sweep", "--levels", "1,nan"], "--levels", "finite"),
    (["compare", "--sweep", "--levels", "1,1"], "--levels", "repeated"),
    (["fit", "x.jsonl", "-o", "p.yaml", "--starts", "0"], "--starts", "at least 1"),
    (["verify", "ioi", "--dt", "0"], "--dt", "greater than 0"),
    (["ssl", "x.wav", "--step", "-1"], "--step", "greater than 0"),
])
def test_bad_numbers_are_usage_errors_that_name_the_option(argv, option, why, capsys) -> None:
    """Refused before anything runs (exit 2), naming the option and what is wrong."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and f"argument {option}" in err and why in err
