"""Bad inputs found by a hostile review of the restructured perception: each is a clear error
(exit 2, a message that says where), refused before any work, and changes nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from ioi_fsm import builtin_spec
from ioi_fsm.cli import main
from ioi_fsm.perception.detectors.detector import Detector
from ioi_fsm.perception.detectors.params import DEFAULT_PARAMS, FilterParams
from ioi_fsm.perception.errors import FrameError, ParamsError
from ioi_fsm.perception.frame import Truth
from ioi_fsm.perception.io.trace import TraceWriter

FULL = builtin_spec("ioi")
ANN = {"id": "ann", "position": [2.0, 0.5, 1.2], "yaw_deg": 3.0, "pitch_deg": -4.0}


def test_application_inputs_are_checked_before_the_frame_changes_anything() -> None:
    d, fresh = Detector(FULL), Detector(FULL)
    for k in range(5):
        d.step(k / 10, [ANN])
        fresh.step(k / 10, [ANN])
    carl = dict(ANN, id="carl")
    for bad, why in (({"given": {"zz": {"ann"}}}, "no application-given input 'zz'"),
                     ({"end": "ann"}, "a collection of person ids"), ({"end": 5}, "a collection"),
                     ({"given": "e"}, "must map input names")):
        with pytest.raises(FrameError, match=why):
            d.step(0.5, [ANN, carl], [{"azimuth_deg": 14.0}], **bad)
    assert set(d.tracks) == {"ann"} and d.t == 0.4
    for k in range(5, 12):  # the same events at the same times as a detector that saw no bad frame
        sound = [{"azimuth_deg": 14.0}]
        assert d.step(k / 10, [ANN], sound) == fresh.step(k / 10, [ANN], sound)
    assert d.step(1.2, None, None) == fresh.step(1.2, None, None)  # null persons and sounds: none


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("bad")
    assert main(["simulate", "-o", str(root / "suite"), "--sessions", "1", "--per-type", "1"]) == 0
    return root / "suite" / "session_00.jsonl"


@pytest.mark.parametrize("args, why", [
    (["fit", "{trace}", "-o", "{tmp}"], "is a folder; give a file name"),
    (["fit", "{trace}", "-o", "{tmp}/missing/p.yaml"], "does not exist"),
    (["simulate", "-o", "{trace}"], "exists and is not a folder"),
    (["compare", "--sweep", "--levels", "0", "--sessions", "1", "--plots", "{trace}"], "is not a folder"),
    (["compare", "{trace}", "--plots", "{tmp}/plots"], "go with --sweep"),
    (["ssl", "x.wav", "--array", "{tmp}/none.json"], "cannot read the array file"),
    (["ssl", "x.wav", "--array", "{tmp}"], "cannot read the array file"),
    (["ssl", "x.wav", "--array", "{tmp}/bad.yaml"], "an array file is"),
    (["eval", "{trace}", "--set", "=1"], "expected NAME=VALUE"),
])
def test_refused_with_a_message(args: list[str], why: str, trace: Path, tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "bad.yaml").write_text("mics: [[0, 0, 0], [0.1, 0\n")
    code = main([a.format(trace=trace, tmp=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert code == 2 and why in err and "Traceback" not in err, err


def test_a_noise_level_beyond_reason_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--sweep", "--levels", "1e308"])
    assert exc.value.code == 2 and "at most 100" in capsys.readouterr().err


def test_filter_parameters_are_checked(tmp_path: Path, trace: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    good = DEFAULT_PARAMS.to_dict()
    path = tmp_path / "p.yaml"
    DEFAULT_PARAMS.save(path)
    text = path.read_text()
    on = f"\n  'on': {DEFAULT_PARAMS.on}\n"
    assert on in text   # the thresholds' (the holds' are indented further)
    path.write_text(text.replace(on, "\n  on: 0.85\n"))  # YAML 1.1 reads an unquoted on as true
    assert FilterParams.load(path).on == 0.85
    import copy

    for edit, why in ((lambda d: d["joint"]["rates_per_s"][0].__setitem__(1, -1.0), "finite rate >= 0"),
                      (lambda d: d["joint"]["emit"]["s"].__setitem__(0, 1.5), "in (0, 1)"),
                      (lambda d: d["thresholds"].__setitem__("off", 0.95), "0 < off < on < 1"),
                      (lambda d: d["joint"].pop("rates_per_s"), "missing key 'rates_per_s'"),
                      (lambda d: d["cues"]["f"].__setitem__("dwell_on", float("inf")),
                       "cues.f: dwell times must be finite and > 0"),
                      (lambda d: d["cues"]["s"].pop("hit"), "cues.s: missing key 'hit'"),
                      (lambda d: d["cues"]["h"].__setitem__("hit", "abc"), "cues.h.hit: a number expected"),
                      (lambda d: d["thresholds"].__setitem__("on", "high"),
                       "thresholds.on: a number expected"),
                      (lambda d: d.__setitem__("notes", "hello"), "notes: a mapping expected"),
                      (lambda d: d.__setitem__("cues", [1, 2]), "cues: a mapping of cue names"),
                      (lambda d: d["joint"]["emit"].pop("s"), "emit: no emissions for cue 's'")):
        data = copy.deepcopy(good)
        edit(data)
        with pytest.raises(ParamsError, match=why.replace("(", r"\(").replace(")", r"\)")):
            FilterParams.load(_dump(tmp_path / "q.yaml", data))
        assert main(["compare", str(trace), "--params", str(tmp_path / "q.yaml")]) == 2
        assert f"{tmp_path / 'q.yaml'}: not a valid ioi-filter-params file" in capsys.readouterr().err


def _dump(path: Path, data: dict) -> Path:
    import yaml
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_truth_that_could_not_be_read_back_is_not_written(tmp_path: Path) -> None:
    out = tmp_path / "t.jsonl"
    with TraceWriter(out) as w:
        for bad in (Truth("a", 2.0, 1.0, "look"), Truth("a", 0.0, 1.0, "wave"),
                    Truth("a", float("nan"), 1.0, "look")):
            with pytest.raises(FrameError, match="truth of 'a'"):
                w.truth(bad)
        w.truth(Truth("a", 0.0, 1.0, "look"))
    assert out.read_text().count('"truth"') == 1


def test_ssl_and_fit_say_which_option_or_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import wave

    import numpy as np

    pair = tmp_path / "pair.json"
    pair.write_text('{"name": "pair", "mics": [[0, 0, 0], [0.1, 0, 0]]}')
    wav = tmp_path / "pair.wav"
    x = (np.random.default_rng(0).standard_normal((2, 16000)) * 1000).astype("<i2")
    with wave.open(str(wav), "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(x.T.tobytes())
    assert main(["ssl", str(wav), "--array", str(pair), "--sources", "2"]) == 2
    assert "--sources: sources must be between 1 and 1" in capsys.readouterr().err
    assert main(["ssl", str(wav), "--array", str(pair), "-o", str(tmp_path / "pair.jsonl")]) == 0  # K = 1
    assert main(["ssl", str(wav), "--array", str(pair), "--sources", "1", "--nfft", "8",
                 "--band", "3000,3100"]) == 2
    assert "--band/--nfft: no STFT bin" in capsys.readouterr().err
    still = tmp_path / "still.jsonl"  # every frame at one time
    still.write_text('{"format": "ioi-trace", "version": 1}\n'
                     + '{"t": 1.0, "persons": [{"id": "a", "position": [1, 0, 0]}]}\n' * 5)
    assert main(["fit", str(still), "-o", str(tmp_path / "p.yaml")]) == 2
    assert "traces: the traces' frames come with no time between them" in capsys.readouterr().err


@pytest.mark.parametrize("frame, why", [
    ({"persons": ["nan"]}, r"persons\[0\]: Expected a number, got NaN - at `\$.position\[0\]`"),
    ({"persons": ["inf"]}, r"persons\[0\]: Expected a finite number - at `\$.position\[0\]`"),
    ({"persons": ["yaw"]}, r"persons\[0\]: Expected `float` <= 180.0 - at `\$.yaw_deg`"),
    ({"sounds": ["prob"]}, r"sounds\[0\]: Expected `float` <= 1.0 - at `\$.speech_prob`"),
])
def test_person_and_sound_objects_are_checked_as_trace_lines_are(frame: dict, why: str,
                                                                tmp_path: Path) -> None:
    """A frame of Person and Sound objects (the Python API, a ROS node) gets the checks of a
    trace line: msgspec alone would pass the objects through; a writer refuses them too."""
    import math

    from ioi_fsm.perception.frame import Person, Sound, check_frame
    made = {"nan": Person("p", (math.nan, 0.0, 1.0)), "inf": Person("p", (math.inf, 0.0, 1.0)),
            "yaw": Person("p", (2.0, 0.0, 1.0), yaw_deg=500.0),
            "prob": Sound(azimuth_deg=10.0, speech_prob=2.0)}
    obj = {"t": 1.0, **{k: [made[v] for v in vs] for k, vs in frame.items()}}
    with pytest.raises(FrameError, match=why):
        check_frame(obj)
    det = Detector(builtin_spec("ioi"))
    with pytest.raises(FrameError, match=why):
        det.step(1.0, obj.get("persons", []), obj.get("sounds", []))
    out = tmp_path / "t.jsonl"
    with pytest.raises(FrameError, match=why.split(" - at ")[0].split(": ", 1)[1]), TraceWriter(out) as w:
        w.frame(1.0, obj.get("persons", []), obj.get("sounds", []))
    assert not out.exists()


def test_numpy_values_in_person_and_sound_objects_are_taken_and_checked() -> None:
    """numpy arrays and scalars (what a perception stack hands over) are numbers to the check;
    a NaN among them is refused as any other, and a value that is no number by its type."""
    import numpy as np

    from ioi_fsm.perception.frame import Person, Sound
    det = Detector(builtin_spec("ioi"))
    ok = Person("p", np.array([1.5, 0.0, 1.2]), yaw_deg=np.float32(2.0), frontal=np.bool_(True))
    assert det.step(0.0, [ok], [Sound(azimuth_deg=np.float64(1.0))]) == []
    with pytest.raises(FrameError, match=r"persons\[0\]: Expected a number, got NaN"):
        det.step(0.1, [Person("p", np.array([np.nan, 0.0, 1.2]))], [])
    with pytest.raises(FrameError, match=r"persons\[0\]: a value of type object is not a number"):
        det.step(0.1, [Person("p", object())], [])   # type: ignore[arg-type]
    assert det.step(0.1, [ok], []) == []            # the refused frames changed nothing
