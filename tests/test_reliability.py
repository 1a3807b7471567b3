"""Nothing lost, no tracebacks (issue 12, first part): atomic outputs, cut traces told from
complete ones, an output that is an input refused, and one error path for interrupts and I/O."""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

import pytest

from ioi_fsm import cli
from ioi_fsm.cli import main
from ioi_fsm.perception.errors import TraceError
from ioi_fsm.perception.io.trace import TraceReader, TraceWriter
from ioi_fsm.perception.simulation.simulator import make_suite, write_suite


def _frames(w: TraceWriter, n: int) -> None:
    for k in range(n):
        w.frame(k / 10, [{"id": "a", "position": [2.0, 0.0, 1.2], "frontal": True}])


def test_a_trace_appears_only_when_complete(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    path.write_text("the old file\n")
    with pytest.raises(RuntimeError), TraceWriter(path) as w:
        _frames(w, 3)
        raise RuntimeError("the writer's caller fails half-way")
    assert path.read_text() == "the old file\n"                 # the old file is kept whole
    assert [p.name for p in tmp_path.iterdir()] == ["t.jsonl"]   # and no temporary file is left
    with TraceWriter(path) as w:
        _frames(w, 3)
    r = TraceReader(path)
    assert len(list(r)) == 3 and r.frames_read == 3


def test_a_cut_trace_is_an_error_naming_the_file_or_a_counted_skip(tmp_path: Path) -> None:
    path = tmp_path / "t.jsonl"
    with TraceWriter(path) as w:
        _frames(w, 5)
    lines = path.read_text().splitlines(True)
    cut = tmp_path / "cut.jsonl"
    cut.write_text("".join(lines[:4]))                           # the end record and a frame lost
    with pytest.raises(TraceError, match=r"cut.jsonl:4: the trace ends without its end record: it was cut"):
        list(TraceReader(cut))
    r = TraceReader(cut, skip_bad_lines=True)
    assert len(list(r)) == 3 and len(r.skipped) == 1
    holed = tmp_path / "holed.jsonl"
    holed.write_text("".join(lines[:2] + lines[3:]))             # a frame lost in the middle
    with pytest.raises(TraceError, match="the end record counts 5 frames, the trace has 4"):
        list(TraceReader(holed))
    twice = tmp_path / "twice.jsonl"
    twice.write_text("".join(lines + lines[1:2]))
    with pytest.raises(TraceError, match="a frame after the end record"):
        list(TraceReader(twice))
    third = tmp_path / "theirs.jsonl"                            # a trace from another writer: no trailer
    third.write_text('{"format": "ioi-trace", "version": 1}\n{"t": 0}\n')
    assert len(list(TraceReader(third))) == 1


def test_eval_of_a_cut_trace_fails_and_leaves_no_event_log(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "s", make_suite(1, sessions=1))
    trace = tmp_path / "s" / "session_00.jsonl"
    trace.write_text("".join(trace.read_text().splitlines(True)[:-30]))
    log = tmp_path / "events.jsonl"
    assert main(["eval", str(trace), "--events", str(log)]) == 2
    err = capsys.readouterr().err
    assert "session_00.jsonl" in err and "cut short" in err and "Traceback" not in err
    assert not log.exists()
    assert main(["eval", str(trace), "--skip-bad-lines", "--json"]) == 0


def test_an_output_that_is_an_input_is_refused(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "s", make_suite(1, sessions=2))
    a, b = tmp_path / "s" / "session_00.jsonl", tmp_path / "s" / "session_01.jsonl"
    before = a.read_bytes()
    for argv in (["merge", str(a), str(b), "-o", str(a)], ["eval", str(a), "--events", str(a)]):
        assert main(argv) == 2
        assert "never overwrites an input" in capsys.readouterr().err
        assert a.read_bytes() == before


def test_simulate_replaces_an_earlier_suite_whole(tmp_path: Path) -> None:
    out = tmp_path / "s"
    assert main(["simulate", "-o", str(out), "--sessions", "3"]) == 0
    assert main(["simulate", "-o", str(out), "--sessions", "1", "--seed", "2"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["session_00.jsonl", "suite.json"]


def test_interrupts_and_io_errors_are_one_line_with_their_exit_codes(monkeypatch, capsys) -> None:
    def interrupted(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    def disk_full(args: argparse.Namespace) -> int:
        raise OSError(28, "No space left on device", "/tmp/out.jsonl")

    class Parser:
        def __init__(self, func) -> None:  # type: ignore[no-untyped-def]
            self.func = func

        def parse_args(self, argv):  # type: ignore[no-untyped-def]
            return argparse.Namespace(command="verify", func=self.func)

    for func, code, said in ((interrupted, 130, "ioi verify: interrupted"),
                             (disk_full, 4, "ioi verify: error: /tmp/out.jsonl: No space left on device")):
        monkeypatch.setattr(cli, "build_parser", lambda f=func: Parser(f))
        assert main(["verify", "ioi"]) == code
        err = capsys.readouterr().err
        assert said in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_is_a_message(tmp_path: Path, capsys) -> None:
    write_suite(tmp_path / "s", make_suite(1, sessions=1))
    a = tmp_path / "s" / "session_00.jsonl"
    assert main(["merge", str(a), str(a), "-o", "/dev/full"]) == 4
    assert "/dev/full" in capsys.readouterr().err


def _strict(text: str):  # type: ignore[no-untyped-def]
    import json

    def refuse(name: str) -> None:
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_output_is_strict(tmp_path: Path, capsys) -> None:
    """A value that is not a finite number is written as null (JSON has no NaN or Infinity)."""
    from ioi_fsm.cli import strict_json
    got = strict_json({"a": [1.0, float("inf"), (float("nan"), 2)], "b": "x"})
    assert got == {"a": [1.0, None, [None, 2]], "b": "x"}
    path = tmp_path / "one.jsonl"
    with TraceWriter(path) as w:                 # one frame: no time, so no rate per hour
        _frames(w, 1)
    assert main(["eval", str(path), "--json"]) == 0
    _strict(capsys.readouterr().out)
    assert main(["compare", str(path), "--json"]) == 0
    _strict(capsys.readouterr().out)


def test_a_robot_step_with_one_bad_observation_changes_nothing() -> None:
    from ioi_fsm import Robot, builtin_spec
    from ioi_fsm.errors import ObservationError
    good = {"s": True, "f": True, "h": True}
    r, twin = Robot(builtin_spec("ioi")), Robot(builtin_spec("ioi"))
    for robot in (r, twin):
        robot.step(0.0, {"a": {"h": True}})
    with pytest.raises(ObservationError, match="person 'b': unknown input"):
        r.step(0.5, {"a": good, "b": {"zz": True}})
    with pytest.raises(TypeError, match="person ids must be strings"):
        r.step(0.5, {"a": good, 7: good})  # type: ignore[dict-item]
    assert r.t == 0.0 and set(r._machines) == {"a"}
    assert r.step(0.5, {"a": good}) == twin.step(0.5, {"a": good})   # the retry is the step it was
    assert r.focus == twin.focus == "a"


@pytest.mark.parametrize("sound, problem", [
    ({"direction": [1e-200, 0, 0]}, "'direction' must not be (nearly) all 0"),
    ({"azimuth_deg": 10, "direction": [0, 1, 0]}, "give 'azimuth_deg' or 'direction', not both"),
])
def test_a_sound_that_cannot_be_localized_is_refused(tmp_path: Path, sound: dict, problem: str) -> None:
    import json
    path = tmp_path / "t.jsonl"
    frame = json.dumps({"t": 0, "sounds": [sound]})
    path.write_text('{"format": "ioi-trace", "version": 1}\n' + frame + "\n")
    with pytest.raises(TraceError, match=re.escape(problem)):
        list(TraceReader(path))


def test_a_head_pose_out_of_range_is_refused_and_a_huge_gap_is_fine(tmp_path: Path, capsys) -> None:
    path = tmp_path / "yaw.jsonl"
    path.write_text('{"format": "ioi-trace", "version": 1}\n'
                    '{"t": 0, "persons": [{"id": "a", "position": [2, 0, 1.2], "yaw_deg": 360}]}\n')
    with pytest.raises(TraceError, match=r"<= 180.0 - at `\$.persons\[0\].yaw_deg`"):
        list(TraceReader(path))
    gap = tmp_path / "gap.jsonl"
    person = '"persons": [{"id": "a", "position": [2, 0, 1.2], "frontal": true}]'
    gap.write_text('{"format": "ioi-trace", "version": 1}\n'
                   f'{{"t": 0, {person}, "sounds": [{{"azimuth_deg": 0}}]}}\n{{"t": 1e300, {person}}}\n')
    assert main(["compare", str(gap), "--json"]) == 0
    _strict(capsys.readouterr().out)


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [*{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}]\n"
    for k in range(8))


@pytest.mark.parametrize("argv, name", [
    (["verify", "{f}"], "spec.yaml"),
    (["eval", "{trace}", "--settings", "{f}"], "settings.yaml"),
    (["compare", "{trace}", "--params", "{f}"], "params.yaml"),
])
def test_yaml_aliases_are_refused_at_parse_time(tmp_path: Path, capsys, argv: list, name: str) -> None:
    """A nine-level alias bomb (4^8 x 9 leaves) is refused as it is composed, in milliseconds."""
    import time
    f = tmp_path / name
    f.write_text(BOMB)
    trace = tmp_path / "t.jsonl"
    with TraceWriter(trace) as w:
        _frames(w, 2)
    t0 = time.perf_counter()
    code = main([a.format(f=f, trace=trace) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and "aliases (*name) are not supported" in err and name in err, err
    assert time.perf_counter() - t0 < 5


def test_an_array_file_with_aliases_and_an_endless_line_are_refused(tmp_path: Path) -> None:
    from ioi_fsm.perception.audio.arrays import MicArray
    from ioi_fsm.perception.errors import AudioError
    f = tmp_path / "arr.yaml"
    f.write_text("name: x\nmics: &m [[0, 0, 0], [0.1, 0, 0]]\nmore: *m\n")
    with pytest.raises(AudioError, match="aliases"):
        MicArray.load(f)
    long = tmp_path / "long.jsonl"
    long.write_bytes(b'{"format": "ioi-trace", "version": 1}\n' + b" " * (5 << 20))
    with pytest.raises(TraceError, match="long.jsonl:2: a line longer than 4,194,304 bytes"):
        list(TraceReader(long, skip_bad_lines=True))


def test_ssl_refuses_a_grid_it_could_not_hold_before_allocating() -> None:
    from ioi_fsm.perception.audio.arrays import PRESETS
    from ioi_fsm.perception.audio.localizer import Localizer
    from ioi_fsm.perception.errors import SettingError
    for kw in ({"nfft": 1_000_000}, {"azimuth_step_deg": 0.001}):
        with pytest.raises(SettingError, match="the steering vectors would take"):
            Localizer(PRESETS["kinect7"], fs=16000, **kw)


def test_verify_refuses_an_exploration_past_its_limit(capsys) -> None:
    assert main(["verify", "ioi", "--param", "delta_t1=1e308"]) == 2    # refused as a duration
    assert "a duration (unit s) of at most 3600 s" in capsys.readouterr().err
    assert main(["verify", "ioi", "--param", "delta_t1=3600", "--dt", "0.001"]) == 2
    assert "a time of 3,602,000 frames at dt=0.001 s: the exploration would pass 200,000 states" in \
        capsys.readouterr().err
    assert main(["verify", "ioi", "--dt", "0.01", "--max-states", "3000"]) == 2
    assert "the exploration passed 3,000 states at dt=0.01 s (--max-states raises" in capsys.readouterr().err
    assert main(["verify", "av_ioi"]) == 0


def test_a_wav_cut_inside_a_sample_is_an_error_naming_it(tmp_path: Path, capsys) -> None:
    import wave

    import numpy as np
    x = (np.random.default_rng(0).standard_normal((7, 8000)) * 3000).astype("<i2")
    path = tmp_path / "room.wav"
    with wave.open(str(path), "wb") as w:
        w.setnchannels(7)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(x.T.tobytes())
    cut = tmp_path / "cut.wav"
    cut.write_bytes(path.read_bytes()[:-3])
    out = tmp_path / "o.jsonl"
    assert main(["ssl", str(cut), "--array", "kinect7", "-o", str(out)]) == 2
    assert "cut.wav: the WAV data ends inside a sample" in capsys.readouterr().err
    assert not out.exists()
    assert main(["ssl", str(path), "--array", "kinect7", "-o", str(path)]) == 2
    assert "never overwrites an input" in capsys.readouterr().err


def test_a_spec_name_with_quotes_and_dashes_gives_valid_dot_and_scxml(tmp_path: Path) -> None:
    import shutil
    import subprocess
    import xml.dom.minidom

    from ioi_fsm.diagram import diagram, to_dot
    from ioi_fsm.scxml import to_scxml
    from ioi_fsm.spec import load_spec
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    path = tmp_path / "q.yaml"
    lines = ['name: "a\\"b--c-"' if x.startswith("name:") else x for x in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    spec = load_spec(path)
    assert spec.name == 'a"b--c-'
    xml.dom.minidom.parseString(to_scxml(spec))          # a "--" in a comment is not XML
    dot = to_dot(diagram(spec))
    assert 'digraph "a\\"b--c-"' in dot
    if shutil.which("dot"):
        subprocess.run(["dot", "-Tsvg"], input=dot, text=True, check=True, capture_output=True)


def test_compare_reports_the_lines_it_skipped(tmp_path: Path, capsys) -> None:
    path = tmp_path / "t.jsonl"
    with TraceWriter(path) as w:
        _frames(w, 3)
    path.write_text(path.read_text() + "not json\n")
    assert main(["compare", str(path), "--skip-bad-lines"]) == 0
    assert "skipped 1 bad line(s)" in capsys.readouterr().out


@pytest.mark.parametrize("key, value, problem", [
    ("t", float("nan"), "is not a finite time"), ("t", True, "is not a finite time"),
    ("t", float("inf"), "is not a finite time"), ("inputs", {"h": "no"}, "input 'h' must be a boolean"),
    ("inputs", {"zz": True}, "unknown input(s) ['zz']"),
])
def test_a_snapshot_is_validated_as_strictly_as_a_trace(key: str, value: object, problem: str) -> None:
    from ioi_fsm import Machine, Program, builtin_spec
    from ioi_fsm.errors import SnapshotError
    p = Program(builtin_spec("ioi"))
    m = Machine(p)
    m.step(0.0, {"h": True})
    snap = m.snapshot()
    assert Machine.restore(p, snap).snapshot() == snap
    with pytest.raises(SnapshotError, match=re.escape(problem)):
        Machine.restore(p, {**snap, key: value})
    first = next(iter(snap["timers"]))
    with pytest.raises(SnapshotError, match="is not a time at or before"):
        Machine.restore(p, {**snap, "timers": {**snap["timers"], first: float("nan")}})


def test_the_batch_path_refuses_frames_out_of_time_order() -> None:
    pytest.importorskip("numba")
    from ioi_fsm.perception.errors import FrameError
    from ioi_fsm.perception.evaluation import batch
    from ioi_fsm.perception.frame import Person
    frames = [(1.0, [Person("a", (2.0, 0.0, 1.2), frontal=True)], []), (0.5, [], [])]
    with pytest.raises(FrameError, match="frame 2: time went backwards: t=0.5 after t=1.0"):
        batch.pack(frames)


def test_a_guard_nested_too_deeply_is_a_guard_error_in_the_python_api_too() -> None:
    from ioi_fsm import expr as ex
    from ioi_fsm.errors import GuardError
    with pytest.raises(GuardError, match="nested too deeply"):
        ex.parse_expr("t1 > " + "-" * 1990 + "1", inputs=("s",), timers=("t1",))
    with pytest.raises(GuardError, match="nested too deeply"):
        ex.parse_constant("-" * 1990 + "1")


def test_mermaid_and_plantuml_titles_of_a_name_with_a_colon_and_a_newline(tmp_path: Path) -> None:
    import shutil
    import subprocess

    import yaml

    from ioi_fsm.diagram import diagram, to_mermaid, to_plantuml
    from ioi_fsm.spec import load_spec
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    path = tmp_path / "c.yaml"
    lines = ['name: "home: robot\\nv2 \\"x\\""' if x.startswith("name:") else x for x in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    d = diagram(load_spec(path))
    mermaid = to_mermaid(d)
    front = mermaid.split("---\n")[1]
    assert yaml.safe_load(front) == {"title": 'home: robot v2 "x"'}   # one line, parses as YAML
    assert mermaid.splitlines()[3] == "stateDiagram-v2"
    uml = to_plantuml(d)
    assert uml.splitlines()[1].startswith('title home: robot v2 "x" (')
    if shutil.which("plantuml"):
        (tmp_path / "c.puml").write_text(uml)
        subprocess.run(["plantuml", "-tsvg", "-failfast2", str(tmp_path / "c.puml")], check=True,
                       capture_output=True, timeout=120)


def test_a_long_guard_is_quoted_in_part_with_its_length(tmp_path: Path, capsys) -> None:
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    long_guard = " and ".join(["s"] * 300) + " and zz"      # under the 2000-character cap
    bad = tmp_path / "g.yaml"
    bad.write_text(text.replace("guard: s and h and ts == 0\n", f"guard: {long_guard}\n"))
    never = tmp_path / "n.yaml"
    never.write_text(text.replace("guard: h and e\n", "guard: h and e and " + " and ".join(["f"] * 300)
                                  + " and not f\n"))
    for path, problem, near in ((bad, "unknown name 'zz'", "and zz'"), (never, "can never be true", None)):
        assert main(["verify", str(path)]) == 2
        err = capsys.readouterr().err
        assert len(err) < 400 and problem in err and "characters)" in err, err
        if near:
            assert near in err      # the excerpt is taken around the error's column


FULL_DISK = [
    ["verify", "ioi"], ["diagram", "ioi"], ["demo"], ["paper-table", "--seeds", "1", "--sessions", "1"],
    ["eval", "{trace}"], ["compare", "{trace}"], ["simulate", "-o", "{tmp}/s", "--sessions", "1"],
    ["ssl", "{wav}", "--array", "kinect7"], ["fit", "{trace}", "--no-calibrate", "-o", "/dev/full"],
    ["ssl", "{wav}", "--array", "kinect7", "-o", "/dev/full"], ["eval", "{trace}", "--events", "/dev/full"],
    ["diagram", "ioi", "-o", "/dev/full"],
]


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("argv", FULL_DISK, ids=[" ".join(a[:2]) + (" -o" if "/dev/full" in a else "")
                                                 for a in FULL_DISK])
def test_a_full_disk_behind_stdout_or_an_output_is_one_message(tmp_path: Path, argv: list) -> None:
    """Every command, with standard output or its output file on a full disk (/dev/full):
    exit 4, one message, no traceback."""
    import struct

    import numpy as np
    trace = tmp_path / "t.jsonl"
    with TraceWriter(trace) as w:
        _frames(w, 20)
    wav = tmp_path / "a.wav"
    pcm = np.random.default_rng(1).normal(0, 2000, (9600, 7)).astype("<i2").tobytes()
    wav.write_bytes(b"RIFF" + struct.pack("<I", 36 + len(pcm)) + b"WAVEfmt "
                    + struct.pack("<IHHIIHH", 16, 1, 7, 16000, 16000 * 14, 14, 16)
                    + b"data" + struct.pack("<I", len(pcm)) + pcm)
    import subprocess
    import sys
    args = [a.format(trace=trace, wav=wav, tmp=tmp_path) for a in argv]
    with open("/dev/full", "w") as full:
        got = subprocess.run([sys.executable, "-m", "ioi_fsm.cli", *args], stdout=full,
                             stderr=subprocess.PIPE, text=True, timeout=300)
    err = got.stderr
    assert "Traceback" not in err, err
    assert got.returncode == 4, (got.returncode, err)
    assert err.strip().count("\n") <= 1 and "error:" in err, err     # one message (a progress line aside)


def test_an_interrupted_simulation_leaves_only_whole_sessions(tmp_path: Path) -> None:
    """A real Ctrl-C (SIGINT) half-way through ``ioi simulate``: exit 130 with one line, and
    the folder holds only complete sessions (each with its end record), no temporary file and
    no index."""
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "suite"
    proc = subprocess.Popen([sys.executable, "-m", "ioi_fsm.cli", "simulate", "-o", str(out),
                             "--sessions", "200"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("session_*.jsonl"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip() == "ioi simulate: interrupted"
    names = sorted(p.name for p in out.iterdir())
    assert names and all(re.fullmatch(r"session_\d+\.jsonl", n) for n in names), names
    for p in out.iterdir():
        r = TraceReader(p)
        list(r)                      # complete: a cut one would raise
        assert r.frames_read > 0


@pytest.mark.parametrize("change, problem", [
    (lambda s: s.update(t=float("nan")), "is not a finite time"),
    (lambda s: s.update(t=True), "is not a finite time"),
    (lambda s: s.update(t=0.5), "after the robot's t=0.5"),
    (lambda s: s.update(path_priority="vision"), "is not a list of path names"),
    (lambda s: s.update(focus=["a"]), "is not a person in the goal state"),
    (lambda s: s["persons"][0].update(first_seen="0"), "first_seen '0' is not a time"),
    (lambda s: s["persons"][0].update(entered=[float("inf"), "vision"]),
     "is not [time at or before t, path]"),
    (lambda s: s["persons"].append(s["persons"][0]), "appears twice"),
    (lambda s: s["persons"][1].update(entered=[1.0, "vision"]), "is not in the goal state"),
])
def test_a_robot_snapshot_is_validated_as_strictly_as_a_machine_one(change, problem: str) -> None:
    import copy

    from ioi_fsm import Program, Robot, builtin_spec
    from ioi_fsm.errors import SnapshotError
    p = Program(builtin_spec("ioi"))
    r = Robot(p)
    for k in range(60):
        r.step(k / 10, {"a": {"h": True, "f": True}, "b": {"h": True}})
    snap = r.snapshot()
    assert snap["persons"][0]["entered"] is not None and snap["focus"] == "a"
    assert Robot.restore(p, copy.deepcopy(snap)).snapshot() == snap
    bad = copy.deepcopy(snap)
    change(bad)
    with pytest.raises(SnapshotError, match=re.escape(problem)):
        Robot.restore(p, bad)


@pytest.mark.parametrize("decision", ["debounced", "filtered", "joint"])
def test_a_detector_step_with_one_bad_person_changes_nothing(decision: str) -> None:
    """The detectors check the whole frame before any track or machine moves: after a refused
    frame, the next good frame gives what it gives to a twin that never saw the bad one."""
    from ioi_fsm import Program, builtin_spec
    from ioi_fsm.perception.decisions.bayes_filter import BayesFiltered
    from ioi_fsm.perception.detectors.detector import Detector
    from ioi_fsm.perception.detectors.joint import JointDetector
    from ioi_fsm.perception.detectors.params import DEFAULT_PARAMS
    from ioi_fsm.perception.errors import FrameError
    p = Program(builtin_spec("ioi"))

    def make():  # type: ignore[no-untyped-def]
        if decision == "joint":
            return JointDetector(p)
        return Detector(p, decision=BayesFiltered(DEFAULT_PARAMS) if decision == "filtered" else None)
    a, b = make(), make()

    def good(k: int) -> list:
        return [{"id": "a", "position": [2.0, 0.0, 1.2], "frontal": k >= 25},
                {"id": "b", "position": [1.5, -1.0, 1.1], "frontal": False}]
    sound = [{"azimuth_deg": -33.7}]        # b speaks, not facing the robot
    for k in range(30):
        assert a.step(k / 10, good(k), sound) == b.step(k / 10, good(k), sound)
    bad = [good(30)[0], {"id": "b", "position": [1.5, -1.0, float("nan")], "frontal": True}]
    with pytest.raises((FrameError, ValueError)):
        a.step(3.0, bad, sound)
    assert a.t == b.t == 2.9
    seen = []
    for k in range(30, 100):
        got = a.step(k / 10, good(k), [])
        assert got == b.step(k / 10, good(k), []), k
        if decision == "joint":          # its frame-level scores, which its events come from
            assert dict(a.frame_scores()) == dict(b.frame_scores()), k
            got = got or [s for s in a.frame_scores().values() if s > 0.5]
        seen += got
    assert seen                             # a's gaze since 2.5 s reaches an IoI after the bad frame


def test_review_finds_numbers_snapshots_titles_and_seeds(tmp_path: Path, capsys) -> None:
    """What the hostile review of issue 12 found (docs/reliability.md): a guard constant beyond
    a float, a YAML integer of 4,301 digits, a robot snapshot that is not a mapping, a huge
    integer time, a Mermaid title YAML reads as null, and a list of 10,001 seeds."""
    import yaml

    from ioi_fsm import Machine, Program, Robot, builtin_spec
    from ioi_fsm.diagram import diagram, to_mermaid
    from ioi_fsm.errors import SnapshotError
    from ioi_fsm.spec import load_spec
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    cases = {"inf": (text.replace("guard: h and e\n", "guard: h and e and t1 < 1e309\n"),
                     "is not a finite number"),
             "big": (text.replace("guard: h and e\n", "guard: h and e and t1 < 1" + "0" * 309 + "\n"),
                     "is not a finite number"),
             "digits": (text.replace("version: 1\n", "version: 1" + "0" * 4300 + "\n"), "cannot be read")}
    for name, (body, problem) in cases.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(body)
        assert main(["verify", str(path)]) == 2
        err = capsys.readouterr().err
        assert problem in err and len(err) < 600, err
    p = Program(builtin_spec("ioi"))
    for bad in (None, [], "x"):
        with pytest.raises(SnapshotError):
            Robot.restore(p, bad)  # type: ignore[arg-type]
    m = Machine(p)
    m.step(0.0, {"h": True})
    with pytest.raises(SnapshotError, match="is not a finite time"):
        Machine.restore(p, {**m.snapshot(), "t": 10 ** 400})
    named = tmp_path / "null.yaml"
    named.write_text(text.replace("name: ioi\n", "name: 'null'\n"))
    front = to_mermaid(diagram(load_spec(named))).split("---\n")[1]
    assert yaml.safe_load(front) == {"title": "null"}
    with pytest.raises(SystemExit):
        main(["paper-table", "--seeds", ",".join(str(i) for i in range(10_001))])
    assert "10,001 seeds: at most 10,000" in capsys.readouterr().err


def test_diagram_output_is_atomic_and_never_its_input(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text((Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text())
    before = spec.read_bytes()
    link = tmp_path / "link.yaml"
    link.symlink_to(spec)
    for out in (spec, link):
        assert main(["diagram", str(spec), "-o", str(out)]) == 2
        assert "an output never overwrites an input" in capsys.readouterr().err
    assert spec.read_bytes() == before
    keep = tmp_path / "keep.dot"
    assert main(["diagram", "ioi", "-o", str(keep)]) == 0
    old = keep.read_bytes()
    assert main(["diagram", str(tmp_path / "missing.yaml"), "-o", str(keep)]) == 2
    assert keep.read_bytes() == old and f", {len(old)} bytes)" in capsys.readouterr().err
    if Path("/dev/full").exists():
        assert main(["diagram", "ioi", "-o", "/dev/full"]) == 4
        assert "/dev/full: No space left on device" in capsys.readouterr().err


@pytest.mark.parametrize("name, code", [('"\\ud800"', "U+D800"), ('"a\\x01b"', "U+0001"),
                                        ('"a\\x85b"', "U+0085")])
def test_a_spec_string_that_is_not_text_is_refused_at_load(tmp_path: Path, capsys, name: str,
                                                            code: str) -> None:
    """A lone surrogate or a control character in a spec's strings would break every output
    (an encoding error, DOT that Graphviz refuses, an SCXML parse error): refused at load."""
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    path = tmp_path / "n.yaml"
    path.write_text(text.replace("name: ioi\n", f"name: {name}\n"))
    for argv in (["verify", str(path)], ["diagram", str(path), "-f", "scxml"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "n.yaml:6: " in err and code in err and "is not text" in err
    raw = tmp_path / "emoji.yaml"
    raw.write_text(text.replace("name: ioi\n", 'name: "\U0001F600 robot"\n'), encoding="utf-8")
    assert main(["diagram", str(raw), "-f", "scxml", "-o", str(tmp_path / "e.scxml")]) == 0


def test_a_response_invariant_with_a_huge_bound_gives_a_bounded_counterexample(tmp_path: Path,
                                                                               capsys) -> None:
    text = (Path(__file__).resolve().parents[1] / "spec" / "ioi.yaml").read_text()
    path = tmp_path / "r.yaml"
    path.write_text(text + "  - name: never_reached\n    holding: h and not f\n    within: 1000000\n"
                           "    reaches: ioi\n")
    assert main(["verify", str(path)]) == 1
    out = capsys.readouterr().out
    assert "held for 10,000,001 frames (the first 10,000 of them shown)" in out and len(out) < 100_000
