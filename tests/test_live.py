"""Live input (``ioi ssl --device``) through a virtual ALSA device, and the robot's own speech.

The virtual device is ALSA's ``file`` plugin over its ``null`` device, defined in a private
``.asoundrc`` (HOME points at a temporary folder): it records the samples of a raw file, so
a live run can be compared with the same samples read from a WAV. It needs sounddevice and
the PortAudio library (``make sysdeps`` installs Debian's libportaudio2 as root); without
them the device tests are skipped with the reason.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_ssl import FS, plane_waves, write_wav

from ioi_fsm.cli import main
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.device import sounddevice_missing
from ioi_fsm.perception.audio.self_speech import SpeechIntervals
from ioi_fsm.perception.errors import AudioError

IOI = [sys.executable, "-m", "ioi_fsm.cli"]


def _virtual_device(tmp: Path, x: np.ndarray) -> dict[str, str]:
    """An environment whose ALSA has a capture device ``ioi_test`` recording ``x`` (16-bit),
    then silence."""
    raw = tmp / "in.raw"
    raw.write_bytes((np.clip(x, -1, 1) * 32767).astype("<i2").T.tobytes())
    home = tmp / "home"
    home.mkdir()
    (home / ".asoundrc").write_text(
        'pcm.ioi_test {\n  type file\n  slave.pcm "null"\n  file "/dev/null"\n'
        f'  infile "{raw}"\n  format "raw"\n}}\n')
    return {**os.environ, "HOME": str(home), "PYTHONPATH": os.pathsep.join(sys.path)}


def _needs_device(env: dict[str, str]) -> None:
    why = sounddevice_missing()
    if why is not None:
        pytest.skip(why)
    out = subprocess.run(IOI + ["ssl", "--list-devices", "--json"], env=env, capture_output=True, text=True)
    if out.returncode != 0 or "ioi_test" not in out.stdout:
        pytest.skip(f"ALSA's virtual device did not appear through PortAudio: {out.stdout} {out.stderr}")


def _signal(seconds: float) -> np.ndarray:
    arr = PRESETS["kinect7"]
    x = plane_waves(arr, [(40.0, 1.0)], int(FS * seconds), seed=3)
    return 0.5 * x / np.abs(x).max()


def test_a_device_gives_the_trace_of_the_same_samples_in_a_file(tmp_path: Path) -> None:
    x = _signal(4.0)
    env = _virtual_device(tmp_path, x)
    _needs_device(env)
    wav = tmp_path / "same.wav"
    write_wav(wav, x)
    live, file = tmp_path / "live.jsonl", tmp_path / "file.jsonl"
    out = subprocess.run(IOI + ["ssl", "--device", "ioi_test", "--duration", "3", "--vad", "spectral",
                                "-o", str(live), "--json"], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["source"] == "device ioi_test" and summary["overflows"] == 0
    assert main(["ssl", str(wav), "--duration", "3", "--vad", "spectral", "-o", str(file)]) == 0
    lines_live = live.read_text().splitlines()
    lines_file = file.read_text().splitlines()
    assert lines_live[1:] == lines_file[1:]             # the same blocks, sounds and times
    assert len(lines_live) - 2 == summary["blocks"] >= 10   # (the header and the trailer)
    frames = [json.loads(s) for s in lines_live[1:-1]]
    assert frames[-1]["t"] + 0.128 <= 3.0 + 1e-6          # every block ends by --duration
    found = [s["azimuth_deg"] for f in frames for s in f.get("sounds", [])]
    assert found and all(abs(a - 40.0) <= 5.0 for a in found)


def test_ctrl_c_stops_a_live_run_and_keeps_its_blocks(tmp_path: Path) -> None:
    env = _virtual_device(tmp_path, _signal(2.0))
    _needs_device(env)
    live = tmp_path / "live.jsonl"
    proc = subprocess.Popen(IOI + ["ssl", "--device", "ioi_test", "--vad", "none", "-o", str(live)],
                            env=env, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)   # the virtual device is not paced: many blocks are done by then
    assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
    lines = live.read_text().splitlines()
    assert json.loads(lines[-1]).get("end") or len(lines) > 10   # a whole, readable trace
    assert main(["eval", str(live)]) == 0   # readable (it has no ground truth to score)
    assert not list(tmp_path.glob(".live.jsonl.*"))   # no temporary file left


def test_device_errors_name_the_option(tmp_path: Path, capsys) -> None:
    env = _virtual_device(tmp_path, _signal(1.0))
    _needs_device(env)
    out = subprocess.run(IOI + ["ssl", "--device", "no_such_card", "-o", str(tmp_path / "o.jsonl")],
                         env=env, capture_output=True, text=True)
    assert out.returncode == 2
    assert "--device" in out.stderr and "no such input device" in out.stderr and "ioi_test" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "o.jsonl").exists()


@pytest.mark.parametrize("argv, words", [
    (["ssl"], "one of them"),
    (["ssl", "x.wav", "--device", "0"], "one of them"),
    (["ssl", "--list-devices", "x.wav"], "drop a WAV file"),
    (["ssl", "x.wav", "--json"], "--json prints a summary"),
    (["ssl", "x.wav", "--robot-speech-tail", "1", "-o", "y.jsonl"], "goes with --robot-speech"),
])
def test_ssl_option_errors(argv: list[str], words: str | None, capsys, tmp_path: Path) -> None:
    os.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and (words is None or words in err)


def test_robot_speech_intervals(tmp_path: Path) -> None:
    f = tmp_path / "tts.txt"
    f.write_text("# when the robot spoke\n5 6.5\n\n1,2  # a greeting\n6.0 7\n")
    r = SpeechIntervals.load(f, tail=0.3)
    assert (r.starts, r.ends) == ((1.0, 5.0), (2.0, 7.0))   # sorted, overlaps merged
    assert r(0.5, 1.1) and r(2.2, 2.4) and not r(2.31, 2.6) and not r(3.0, 4.9) and r(4.9, 5.1)
    assert r(7.29, 8) and not r(7.31, 8)
    for text, line, words in [("1\n", 1, "START END"), ("0 1\nx 2\n", 2, "START END"),
                              ("3 2\n", 1, "START <= END"), ("0 nan\n", 1, "START END"),
                              ("\n-1 2\n", 2, "START <= END"), ("1_0 2_0\n", 1, "START END"),
                              ("1,,2\n", 1, "START END")]:
        f.write_text(text)
        with pytest.raises(AudioError) as e:
            SpeechIntervals.load(f)
        assert str(e.value).startswith(f"{f}:{line} --robot-speech: ") and words in str(e.value)
    with pytest.raises(AudioError, match="cannot read"):
        SpeechIntervals.load(tmp_path / "missing.txt")
    f.write_bytes("\ufeff1 2\n".encode())   # a byte-order mark, as some editors write
    assert SpeechIntervals.load(f).starts == (1.0,)
    with pytest.raises(AudioError, match="longer than"):
        SpeechIntervals.load("/dev/zero")


def test_the_robots_own_speech_is_muted(tmp_path: Path, capsys) -> None:
    """While the robot speaks (a loud source where nobody is), its blocks have no sounds; the
    other blocks are those of a run without --robot-speech, up to the tracker's memory."""
    arr = PRESETS["kinect7"]
    x = _signal(6.0)
    wav = tmp_path / "a.wav"
    write_wav(wav, x)
    tts = tmp_path / "tts.txt"
    tts.write_text("2.0 3.0\n")
    muted, plain = tmp_path / "muted.jsonl", tmp_path / "plain.jsonl"
    assert main(["ssl", str(wav), "--vad", "spectral", "-o", str(plain)]) == 0
    assert main(["ssl", str(wav), "--vad", "spectral", "--robot-speech", str(tts), "-o", str(muted),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    frames = [json.loads(s) for s in muted.read_text().splitlines()[1:-1]]
    before = [json.loads(s) for s in plain.read_text().splitlines()[1:-1]]
    half = 0.128
    hit = [f for f in frames if f["t"] + half > 2.0 and f["t"] - half < 3.3]
    assert hit and all(not f.get("sounds") for f in hit) and summary["muted_blocks"] == len(hit)
    assert any(f.get("sounds") for f in before if f["t"] + half > 2.0 and f["t"] - half < 3.3)
    early = [f for f in frames if f["t"] + half <= 2.0]
    assert early == [f for f in before if f["t"] + half <= 2.0]
    assert any(f.get("sounds") for f in frames if f["t"] - half > 3.3)   # heard again after
    head = json.loads(muted.read_text().splitlines()[0])
    assert head["meta"]["robot_speech"] == {"file": str(tts), "intervals": 1, "tail_s": 0.3}
    del arr


class _FakeStream:
    """A stream that gives ``x`` (channels x samples, 16-bit scale) in reads, says one read
    overflowed, then fails as an unplugged card does."""

    def __init__(self, x: np.ndarray, fail_after: int) -> None:
        self.x = (np.clip(x, -1, 1) * 32767).astype(np.int16).T
        self.pos, self.reads, self.fail_after = 0, 0, fail_after
        self.started = self.closed = False

    def start(self) -> None:
        self.started = True

    def stop(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True

    def read(self, n: int):  # noqa: ANN201 - sounddevice's (frames, overflowed)
        import sounddevice as sd
        self.reads += 1
        if self.reads > self.fail_after:
            raise sd.PortAudioError("Unanticipated host error")
        out = self.x[self.pos:self.pos + n]
        self.pos += n
        return out, self.reads == 2


def test_a_device_that_fails_keeps_the_blocks_done(tmp_path: Path, monkeypatch, capsys) -> None:
    why = sounddevice_missing()
    if why is not None:
        pytest.skip(why)
    from ioi_fsm.perception.audio import device as dev
    fake = _FakeStream(_signal(4.0), fail_after=8)

    def open_fake(name: str, **kw):  # noqa: ANN202
        return dev.DeviceBlocks(fake, kw["channels"], kw["rate"], kw["block"], kw["hop"], kw["max_seconds"])
    monkeypatch.setattr(dev, "open_device", open_fake)
    out = tmp_path / "live.jsonl"
    assert main(["ssl", "--device", "card", "--vad", "none", "-o", str(out), "--json"]) == 4
    summary = json.loads(capsys.readouterr().out)
    assert summary["blocks"] == 8 and summary["overflows"] == 1
    assert "the device stopped after" in summary["device_error"] and fake.closed
    frames = out.read_text().splitlines()
    assert len(frames) == 8 + 2 and json.loads(frames[-1])["end"]["frames"] == 8


def _riff(path: Path, x: np.ndarray, *, bits: int = 16, float32: bool = False, extensible: bool = False,
          data_size: int | None = None) -> None:
    """A WAV file written by hand (as sox writes them for many channels: extensible headers)."""
    import struct
    ch = x.shape[0]
    if float32:
        pcm = x.T.astype("<f4").tobytes()
        bits = 32
    elif bits == 24:
        v = np.clip(np.round(x.T * (2 ** 23 - 1)), -2 ** 23, 2 ** 23 - 1).astype("<i4").reshape(-1)
        pcm = np.stack([(v & 0xFF), (v >> 8) & 0xFF, (v >> 16) & 0xFF], axis=1).astype(np.uint8).tobytes()
    else:
        pcm = np.round(x.T * (2 ** (bits - 1) - 1)).astype("<i2" if bits == 16 else "<i4").tobytes()
    align = ch * bits // 8
    tag = 0xFFFE if extensible else (3 if float32 else 1)
    fmt = struct.pack("<HHIIHH", tag, ch, 16000, 16000 * align, align, bits)
    if extensible:
        rest = b"\x00\x00\x00\x00\x10\x00\x80\x00\x00\xaa\x00\x38\x9b\x71"   # KSDATAFORMAT's GUID
        guid = struct.pack("<H", 3 if float32 else 1) + rest
        fmt += struct.pack("<HHI", 22, bits, 0) + guid
    body = b"WAVEfmt " + struct.pack("<I", len(fmt)) + fmt + b"LIST" + struct.pack("<I", 4) + b"INFO"
    body += b"data" + struct.pack("<I", len(pcm) if data_size is None else data_size) + pcm
    path.write_bytes(b"RIFF" + struct.pack("<I", 4 + len(body) - 4) + body)


def test_wav_formats_give_the_same_trace(tmp_path: Path) -> None:
    """16-bit plain, 24-bit and 32-bit PCM and float in extensible headers (sox's for 7
    channels), with a LIST chunk before the data: the same sounds as the 16-bit file; a file
    cut on a sample boundary is refused as cut short; a stream of unknown length is read."""
    x = _signal(3.0)
    outs = []
    kinds: list[tuple[str, dict]] = [("p16", {}), ("e24", {"bits": 24, "extensible": True}),
                                     ("e32", {"bits": 32, "extensible": True}),
                                     ("ef", {"float32": True, "extensible": True})]
    for name, kw in kinds:
        wav = tmp_path / f"{name}.wav"
        _riff(wav, x, **kw)
        out = tmp_path / f"{name}.jsonl"
        assert main(["ssl", str(wav), "--vad", "spectral", "-o", str(out)]) == 0
        outs.append([json.loads(s) for s in out.read_text().splitlines()[1:]])
    for o in outs[1:]:   # the same blocks; bearings within a tenth of a degree
        assert len(o) == len(outs[0])
        for a, b in zip(o, outs[0]):
            assert [round(s["azimuth_deg"]) for s in a.get("sounds", [])] == \
                [round(s["azimuth_deg"]) for s in b.get("sounds", [])]
    cut = tmp_path / "cut.wav"
    full = (tmp_path / "p16.wav").read_bytes()
    cut.write_bytes(full[: len(full) // 2 // 14 * 14])
    assert main(["ssl", str(cut), "-o", str(tmp_path / "cut.jsonl")]) == 2
    assert not (tmp_path / "cut.jsonl").exists()
    stream = tmp_path / "stream.wav"
    _riff(stream, x, data_size=0xFFFFFFFF)
    with open(stream, "rb") as fh:
        proc = subprocess.run(IOI + ["ssl", "-", "--vad", "spectral"], stdin=fh, capture_output=True,
                              text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.splitlines()) == len(outs[0]) + 1


def test_ssl_refuses_what_makes_no_sense(tmp_path: Path, capsys) -> None:
    wav = tmp_path / "a.wav"
    write_wav(wav, _signal(1.0))
    for argv, words in [
        (["ssl", "--list-devices", "-o", "x.jsonl"], "drop -o"),
        (["ssl", "--list-devices", "--robot-speech", "r.txt"], "drop --robot-speech"),
        (["ssl", str(wav), "--robot-speech-tail", "0.3"], "goes with --robot-speech"),
        (["ssl", str(wav), "--duration", "0.1"], "shorter than one block"),
        (["ssl", "-", "--robot-speech", "/dev/stdin"], "standard input is the WAV stream"),
        (["ssl", "--device", " "], "an empty device name"),
        (["ssl", str(wav), "--method", "srp", "--weighting", "onset"], "--weighting: the onset weighting"),
        (["ssl", str(wav), "--block-frames", "1", "--sources", "2"],
         "--block-frames: 1: a block of so few STFT frames"),
    ]:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_the_robots_speech_as_it_happens() -> None:
    """``SpeakingState``: muted while the robot speaks and ``tail`` seconds after it stops, an
    utterance between two blocks included; ``SpeakingLines``: whole lines from a pipe as they
    come, a partial line kept for later, bad lines reported with their numbers."""
    from ioi_fsm.perception.audio.self_speech import SpeakingLines, SpeakingState
    s = SpeakingState(tail=0.3)
    assert not s(0.0, 0.272)
    s.update(0.528, True)
    assert s(0.256, 0.528) and s.changes == 1
    s.update(1.040, False)
    assert s(0.768, 1.040) and s(1.024, 1.296) and not s(1.536, 1.808)
    s.update(2.064, True)         # a word between two blocks: on and off at one block's end
    s.update(2.064, False)
    assert s(1.792, 2.064) and s(2.048, 2.320) and not s(2.560, 2.832) and s.changes == 4
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        fifo = Path(d) / "speaking"
        os.mkfifo(fifo)
        lines = SpeakingLines(str(fifo))            # no writer yet: nothing, no wait
        assert lines.poll() == ([], [])
        w = os.open(fifo, os.O_WRONLY)
        os.write(w, b"1\nbanana\n  OFF  # the TTS ended\n\n\xef\xbb\xbfstart\r\n0")
        states, said = lines.poll()
        assert states == [True, False, True] and len(said) == 1 and "line 2: expected 1 or 0" in said[0]
        assert "got 'banana': ignored" in said[0]
        os.write(w, b"\n")
        assert lines.poll() == ([False], [])
        os.write(w, b"1")                            # no newline, then the writer leaves: a line
        os.close(w)
        assert lines.poll() == ([True], [])
        assert lines.poll() == ([], [])              # nobody writes: nothing more, no error
        # a writer that never pauses: a poll reads at most POLL_BYTES; a line without end is dropped
        w = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.write(w, b"0\n" * 30000)
        states, said = lines.poll()
        assert 0 < len(states) <= SpeakingLines.POLL_BYTES // 2 and not said
        while lines.poll()[0]:
            pass
        os.write(w, b"x" * 10000 + b"\n1\n")
        states, said = lines.poll()
        assert states == [True] and any("a line longer than 4 KiB" in m for m in said)
        told = lines.told
        os.write(w, b"".join(b"bad%d\n" % i for i in range(15)))
        states, said = lines.poll()
        assert len(said) == SpeakingLines.MAX_TOLD - told and "further bad lines are counted" in said[-1]
        assert lines.untold == 15 - len(said)
        os.close(w)
        lines.close()
        # a file: read from its start, appended to, rewritten shorter (read again from its start)
        f = Path(d) / "state.txt"
        f.write_text("1\n0\n1\n0\n")
        lines = SpeakingLines(str(f))
        assert lines.poll() == ([True, False, True, False], [])
        with open(f, "a") as fh:
            fh.write("1\n")
        assert lines.poll() == ([True], [])
        f.write_text("0\n")
        assert lines.poll() == ([False], [])
        lines.close()
        with pytest.raises(AudioError, match="--robot-speaking: cannot open"):
            SpeakingLines(str(Path(d) / "missing"))
        with pytest.raises(AudioError, match="a directory, not a named pipe"):
            SpeakingLines(d)


def test_ioi_ssl_mutes_the_blocks_a_live_input_says(tmp_path: Path, capsys) -> None:
    """``ioi ssl - --robot-speaking FILE`` on a stream: lines read at the first block (a file
    written before the run) take effect from its end; the option is refused where it has no
    live input to go with."""
    wav = tmp_path / "a.wav"
    write_wav(wav, _signal(3.0))
    said = tmp_path / "speaking.txt"
    out = tmp_path / "o.jsonl"
    for text, muted in (("1\n", 11), ("1\n0\n", 3)):
        said.write_text(text)
        with open(wav, "rb") as fh:
            proc = subprocess.run(IOI + ["ssl", "-", "--vad", "none", "--robot-speaking", str(said), "-o",
                                         str(out), "--json"], stdin=fh, capture_output=True, text=True,
                                  env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(proc.stdout)
        assert summary["muted_blocks"] == muted and summary["robot_speaking_changes"] == len(text.split())
        frames = [json.loads(s) for s in out.read_text().splitlines()[1:-1]]
        assert [bool(f.get("sounds")) for f in frames[:muted]] == [False] * muted
        assert any(f.get("sounds") for f in frames[muted:]) == (muted < len(frames))
        assert json.loads(out.read_text().splitlines()[0])["meta"]["robot_speaking"] == {
            "path": str(said), "tail_s": 0.3}
    for argv, words in [
        (["ssl", str(wav), "--robot-speaking", str(said)], "--robot-speaking PATH is for live input"),
        (["ssl", "-", "--robot-speaking", "-"], "standard input is the WAV stream; give a named pipe"),
        (["ssl", "-", "--robot-speaking", str(said), "--robot-speech", str(said)], "one of them"),
        (["ssl", "--list-devices", "--robot-speaking", str(said)], "drop --robot-speaking"),
    ]:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, err
