"""The ioi-trace v1 format: a hand-written trace is read and evaluated; every malformed case
stops with its line number, or is skipped and counted with --skip-bad-lines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ioi_fsm.cli import main
from ioi_fsm.perception.errors import TraceError
from ioi_fsm.perception.frame import Person, Sound, Truth
from ioi_fsm.perception.io.trace import TraceReader, TraceWriter

HAND_WRITTEN = """\
{"format": "ioi-trace", "version": 1, "meta": {"room": "lab", "written": "by hand"}}
{"t": 0.0, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2]}, {"id": "bo", "position": [1.5, -1.0, 1.1], "frontal": false}], "sounds": []}
{"t": 0.1, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "yaw_deg": 5.0, "pitch_deg": -3.0}, {"id": "bo", "position": [1.5, -1.0, 1.1], "yaw_deg": 70.0}], "future_key": 1}
{"truth": {"person": "ann", "start": 0.1, "end": 1.5, "kind": "speak_and_look"}}

{"t": 0.2, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "frontal": true}, {"id": "bo", "position": [1.5, -1.0, 1.1], "yaw_deg": null}], "sounds": [{"azimuth_deg": 14.5, "power": 0.8}]}
{"t": 0.3, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "frontal": true}], "sounds": [{"azimuth_deg": 14.0, "elevation_deg": 30.2}]}
{"t": 0.4, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "frontal": true}], "sounds": [{"direction": [2.0, 0.5, 1.2]}]}
{"t": 0.5, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "frontal": true}], "sounds": [{"azimuth_deg": 14.0}]}
{"t": 0.6, "persons": [{"id": "ann", "position": [2.0, 0.5, 1.2], "frontal": true}]}
{"t": 0.7}
"""


def write(tmp_path: Path, text: str, name: str = "t.jsonl") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_hand_written_trace_is_read(tmp_path: Path) -> None:
    r = TraceReader(write(tmp_path, HAND_WRITTEN))
    frames = list(r)
    assert [t for t, _, _ in frames] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert r.meta == {"room": "lab", "written": "by hand"}
    assert r.truths == [Truth("ann", 0.1, 1.5, "speak_and_look", 4)]
    _, persons, sounds = frames[2]
    assert persons[0] == Person("ann", (2.0, 0.5, 1.2), frontal=True)
    assert persons[1].yaw_deg is None and sounds == [Sound(azimuth_deg=14.5, power=0.8)]
    assert frames[4][2][0].direction == (2.0, 0.5, 1.2)
    assert frames[7][1] == [] and frames[7][2] == []
    assert r.frames_read == 8 and r.duration == pytest.approx(0.7)


def test_hand_written_trace_is_evaluated(tmp_path: Path, capsys) -> None:
    path = write(tmp_path, HAND_WRITTEN)
    # (the face is held 0.5 s: shorter than the default f_on of 1 s, so a shorter one here)
    assert main(["eval", str(path), "--json", "--set", "f_on=0.3"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("precision", "recall", "f1", "tp", "fp", "fn", "latency_median_s",
                "latency_p90_s", "false_alarms_per_hour"):
        assert key in out
    # ann faces the robot and speaks from 0.2 s (a bearing, a bearing with elevation, then a
    # direction vector, all toward her head); s is on after 0.15 s: one true positive
    assert (out["tp"], out["fp"], out["fn"]) == (1, 0, 0)
    assert 0.2 <= out["latency_median_s"] <= 0.4


BAD = [
    ('{"t": 0.5, "persons": [}', "bad JSON"),
    ('{"persons": []}', "missing 't'"),
    ('{"t": NaN}', "bad JSON"),
    ('{"t": 1e999}', "Number out of range"),
    ('{"t": 0.05}', "time went backwards: t=0.05 after t=0.1"),
    ('{"t": 0.5, "persons": [{"id": "a", "position": [1, 2]}]}', "$.persons[0].position"),
    ('{"t": 0.5, "persons": [{"id": "a", "position": [1, 2, "x"]}]}', "$.persons[0].position[2]"),
    ('{"t": 0.5, "persons": [{"id": "a"}]}', "missing required field `position`"),
    ('{"t": 0.5, "persons": [{"id": "a", "position": [1, 2, 3]}, {"id": "a", "position": [1, 2, 3]}]}',
     "appears twice"),
    ('{"t": 0.5, "sounds": [{"power": 1.0}]}', "needs 'azimuth_deg' or 'direction'"),
    ('{"t": 0.5, "persons": [{"id": "a", "position": [1, 2, 3], "frontal": "yes"}]}', "$.persons[0].frontal"),
    ('{"truth": {"person": "a", "start": 2, "end": 1, "kind": "look"}}', "before 'start'"),
    ('{"truth": {"person": "a", "start": 1, "end": 2, "kind": "wave"}}', "$.truth.kind"),
    ('"just a string"', "Expected `object`"),
]


@pytest.mark.parametrize("line, problem", BAD, ids=[b[1] for b in BAD])
def test_each_malformed_line_names_its_line(tmp_path: Path, line: str, problem: str) -> None:
    text = '{"format": "ioi-trace", "version": 1}\n{"t": 0.0}\n{"t": 0.1}\n' + line + '\n{"t": 0.6}\n'
    path = write(tmp_path, text)
    reader = TraceReader(path)
    seen = []
    with pytest.raises(TraceError) as info:
        for t, _p, _s in reader:
            seen.append(t)
    assert info.value.line == 4 and problem in info.value.problem
    assert str(info.value).startswith(f"{path}:4: ")
    assert seen == [0.0, 0.1]  # nothing already read is lost
    skipping = TraceReader(path, skip_bad_lines=True)
    assert [t for t, _, _ in skipping] == [0.0, 0.1, 0.6]
    assert len(skipping.skipped) == 1 and skipping.skipped[0][0] == 4


def test_header_problems(tmp_path: Path) -> None:
    for text, problem in [("", "empty trace"), ('{"t": 0}\n', "header"),
                          ('{"format": "ioi-trace", "version": 2}\n', "unsupported ioi-trace version 2"),
                          ('{"format": "other", "version": 1}\n', "got format 'other'")]:
        with pytest.raises(TraceError, match=problem) as info:
            list(TraceReader(write(tmp_path, text)))
        assert info.value.line == 1
    with pytest.raises(TraceError, match="cannot open"):
        list(TraceReader(tmp_path / "missing.jsonl"))


def test_skip_bad_lines_reports_the_count(tmp_path: Path, capsys) -> None:
    text = HAND_WRITTEN + '{"t": "later"}\n{"t": 0.8, "persons": [{"id": "ann", "position": [1, 2]}]}\n'
    path = write(tmp_path, text)
    assert main(["eval", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:12:" in err and "Traceback" not in err
    assert main(["eval", str(path), "--skip-bad-lines"]) == 0
    assert "skipped 2 bad line(s)" in capsys.readouterr().out
    assert main(["eval", str(path), "--skip-bad-lines", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["skipped_lines"] == 2


def test_writer_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "w.jsonl"
    with TraceWriter(path, meta={"k": 1}) as w:
        w.frame(0.0, [{"id": "a", "position": [1.0, 2.0, 3.0], "yaw_deg": 2.0}], [{"azimuth_deg": 10.0}])
        w.frame(0.1, [Person("a", (1.0, 2.0, 3.0), frontal=True)], [Sound(direction=(1.0, 0.0, 0.0))])
        w.truth(Truth("a", 0.0, 0.1, "look"))
        with pytest.raises(ValueError, match="time went backwards"):
            w.frame(0.05, [])
        with pytest.raises(ValueError, match="position"):
            w.frame(0.2, [{"id": "a", "position": [1.0, 2.0]}])
    r = TraceReader(path)
    frames = list(r)
    assert frames[0][1][0] == Person("a", (1.0, 2.0, 3.0), yaw_deg=2.0)
    assert frames[1][2][0] == Sound(direction=(1.0, 0.0, 0.0))
    assert r.meta == {"k": 1} and r.truths[0].kind == "look"
    assert len(path.read_text().splitlines()) == 5  # nothing unreadable was written (and the end record)


def test_reading_streams_in_bounded_memory(tmp_path: Path) -> None:
    """A long trace is read a line at a time: memory does not grow with the file."""
    import tracemalloc
    path = tmp_path / "long.jsonl"
    line = '{"t":%0.1f,"persons":[{"id":"a","position":[2.0,0.0,1.0],"yaw_deg":3.0}],"sounds":[]}\n'
    with open(path, "w") as fh:
        fh.write('{"format":"ioi-trace","version":1}\n')
        fh.writelines(line % (k * 0.1) for k in range(100_000))
    assert path.stat().st_size > 7_000_000
    tracemalloc.start()
    n = sum(1 for _ in TraceReader(path))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert n == 100_000 and peak < 1_000_000, peak


def test_a_stream_whose_reader_has_gone_raises_broken_pipe() -> None:
    """Written to a pipe whose reader has closed (``ioi ssl ... | head``), the writer lets
    BrokenPipeError through, which the command line ends quietly on, rather than an output
    error (exit 4)."""
    import contextlib
    import os
    r, w = os.pipe()
    os.close(r)
    fh = os.fdopen(w, "w")
    with pytest.raises(BrokenPipeError), TraceWriter(fh, meta={}) as tw:
        for i in range(20000):
            tw.frame(i * 0.1, [], [])
    with contextlib.suppress(BrokenPipeError):
        fh.close()
    # the same through a path that names the pipe (``-o /dev/stdout | head``)
    r, w = os.pipe()
    os.close(r)
    try:
        with pytest.raises(BrokenPipeError), TraceWriter(f"/dev/fd/{w}", meta={}) as tw:
            for i in range(20000):
                tw.frame(i * 0.1, [], [])
    finally:
        os.close(w)
