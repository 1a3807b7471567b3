"""Extending perception without editing it (issue 10): a new frame source (a made-up CSV
format) and a new cue (proximity, a made-up spec input ``n``), each one module with one
registration (tests/plugins/), then ``ioi eval`` on them."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import pytest

from conftest import edit, spec_text
from ioi_fsm.cli import main
from ioi_fsm.perception.frontend import cues
from ioi_fsm.perception.io import sources

PLUGINS = Path(__file__).resolve().parent / "plugins"


@pytest.fixture()
def plugins(monkeypatch: pytest.MonkeyPatch):
    """Import the two plugin modules (their registrations run), and undo them afterwards."""
    monkeypatch.setattr(cues, "CUES", dict(cues.CUES))
    monkeypatch.setattr(sources, "SOURCES", dict(sources.SOURCES))
    monkeypatch.syspath_prepend(str(PLUGINS.parent))
    for name in ("plugins.csv_frames", "plugins.proximity_cue"):
        sys.modules.pop(name, None)
        importlib.import_module(name)
    yield
    for name in ("plugins.csv_frames", "plugins.proximity_cue"):
        sys.modules.pop(name, None)


def write_csv(path: Path) -> Path:
    """alice, 1.5 m away, and bob, 3 m away, both face the robot for 7 s at 10 Hz; only alice
    is labelled as initiating (she is near)."""
    rows = ["t,id,x,y,z,yaw,pitch,sound_az"]
    for k in range(90):
        t = k / 10
        yaw = 2.0 if 1.0 <= t < 8.0 else 60.0
        rows.append(f"{t},alice,1.5,0.3,1.2,{yaw},-3.0,")
        rows.append(f"{t},bob,3.0,-1.0,1.2,{yaw},-3.0,")
    rows.append("truth,alice,1.0,8.0,look")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def near_spec(tmp_path: Path) -> Path:
    """ioi.yaml with the input n, and the gaze timer running only while the person is near."""
    near = "  n:\n    doc: the person is near the robot\n"
    text = edit(spec_text(), "  e:\n    doc: >", near + "  e:\n    doc: >")
    text = edit(text, "  t1:\n    runs_while: f and h\n", "  t1:\n    runs_while: f and h and n\n")
    path = tmp_path / "near.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def evaluate(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    code = main(["eval", *args, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_a_new_source_and_a_new_cue_each_one_module(plugins, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    csv_file = write_csv(tmp_path / "scene.csv")
    spec = near_spec(tmp_path)
    # the shipped spec knows nothing of proximity: bob's gaze is a false alarm
    plain = evaluate(capsys, str(csv_file), "--format", "csv-frames")
    assert (plain["tp"], plain["fp"], plain["fn"]) == (1, 1, 0)
    assert plain["frames"] == 90 and plain["person_frames"] == 180
    # the spec that names n gets it from the registered extractor: only alice, who is near
    near = evaluate(capsys, str(csv_file), "--spec", str(spec))  # the format from the suffix
    assert (near["tp"], near["fp"], near["fn"]) == (1, 0, 0)
    # a folder stands for its files of every registered format
    assert evaluate(capsys, str(tmp_path), "--spec", str(spec))["traces"] == 1


def test_a_spec_input_without_an_extractor_is_a_clear_error(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    csv_file = tmp_path / "x.jsonl"
    csv_file.write_text('{"format": "ioi-trace", "version": 1}\n{"t": 0.0}\n')
    code = main(["eval", str(csv_file), "--spec", str(near_spec(tmp_path))])
    err = capsys.readouterr().err
    assert code == 2 and "names the input(s) ['n']" in err and "no cue extractor is registered" in err
    code = main(["eval", str(csv_file), "--format", "nope"])
    assert code == 2 and "unknown source format 'nope'" in capsys.readouterr().err


def test_frames_from_a_registered_source_are_validated(plugins, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A source that does not validate its frames gets them checked as they are read."""
    from ioi_fsm.perception.frame import Person

    class Bad:
        meta: dict = {}
        truths: list = []
        skipped: list = []
        name = "bad-source"
        duration = 1.0

        def __init__(self, path, **_):
            self.rows = {"dup.bad": [(0.0, [Person(id="a", position=(1.0, 0.0, 0.0))] * 2, [])],
                         "back.bad": [(1.0, [], []), (0.5, [], [])],
                         "dict.bad": [(0.0, [{"id": "a", "position": [1, 0, 0]}], [])],
                         "pair.bad": [(0.0, [])],
                         "nosound.bad": [(0.0, [], [{}])]}[Path(path).name]

        def __iter__(self):
            yield from self.rows

    sources.register_source("bad", Bad, suffixes=(".bad",))
    for name, why in (("dup.bad", "frame 1 (t=0.0): persons[1]: id 'a' appears twice"),
                      ("back.bad", "frame 2 (t=0.5): time went backwards"),
                      ("pair.bad", "frame 1: a frame is (t, persons, sounds)"),
                      ("nosound.bad", "frame 1 (t=0.0): sounds[0] needs 'azimuth_deg' or 'direction'")):
        (tmp_path / name).write_text("x")
        for command in ("eval", "compare", "fit"):
            extra = ["-o", str(tmp_path / "p.yaml")] if command == "fit" else []
            assert main([command, str(tmp_path / name), *extra]) == 2, (name, command)
            err = capsys.readouterr().err
            assert f"bad-source: {why}" in err, (name, command, err)
    (tmp_path / "dict.bad").write_text("x")  # plain dicts are converted, as Detector.step does
    assert main(["eval", str(tmp_path / "dict.bad"), "--json"]) == 0


def test_an_extractor_of_the_wrong_shape_is_refused_at_load(plugins) -> None:
    from ioi_fsm import builtin_spec
    from ioi_fsm.perception.detectors.detector import Detector
    from ioi_fsm.perception.errors import SettingError

    class Frameish:  # says "frame" but takes one person
        kind, absent, debounce = "frame", "off", (0.0, 0.0)

        def __init__(self, config, **_):
            pass

        def __call__(self, p):
            return ()

    class BoolDebounce(Frameish):
        kind, debounce = "person", (True, False)

    for factory, why in ((Frameish, r"must take \(t, persons, sounds, tracks\)"),
                         (BoolDebounce, "debounce must be")):
        with pytest.raises(SettingError, match=why):
            Detector(builtin_spec("ioi"), cues={"s": factory})
