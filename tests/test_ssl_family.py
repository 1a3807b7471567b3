"""The room family for validating sound localization, and the adaptive source detector
(issue 13, first part)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import numpy as np
import pytest
from test_ssl import FS, err, plane_waves, write_wav

from ioi_fsm.cli import main
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.detection import SUBSPACE, DetectorParams, SourceDetector, _posterior
from ioi_fsm.perception.audio.localizer import Localizer
from ioi_fsm.perception.audio.wav import locate_signal
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, music


def test_the_family_draws_rooms_in_its_documented_ranges() -> None:
    assert draw_room(7) == draw_room(7) and draw_room(7) != draw_room(8)   # deterministic per seed
    kinds = set()
    for seed in range(60):
        sc = draw_room(seed)
        assert 4 <= sc.room[0] <= 8 and 3.5 <= sc.room[1] <= 7 and 2.4 <= sc.room[2] <= 3.0
        assert 0.2 <= sc.rt60 <= 0.9 and 0 <= sc.snr_db <= 30 and 0.6 <= sc.array_at[2] <= 1.3
        assert 1 <= len(sc.speakers) <= 3 and len(sc.talk) == len(sc.speakers)
        people = [s for s in sc.sources if s.kind in ("speaker", "silent")]
        for s in sc.sources:
            d = math.hypot(s.position[0], s.position[1])
            room = [sc.array_at[i] + s.position[i] for i in range(2)]
            assert 0.3 < room[0] < sc.room[0] - 0.3 and 0.3 < room[1] < sc.room[1] - 0.3
            if s.kind in ("speaker", "silent"):
                assert 1.0 <= d <= 4.0
                assert 1.05 <= sc.array_at[2] + s.position[2] <= 1.75
            else:
                assert 1.5 <= d <= 4.0
                assert all(err(s.azimuth_deg, p.azimuth_deg) >= 25 for p in people)
        for a in people:
            assert all(a is b or err(a.azimuth_deg, b.azimuth_deg) >= 20 for b in people)
        for turns in sc.talk:
            assert all(0 <= a < b <= sc.seconds and 1.0 - 1e-9 <= b - a <= 2.5 for a, b in turns[:-1])
        kinds.add(sc.interferer)
    assert kinds == {"none", "radio", "tv", "fan"}


def test_a_room_with_no_place_at_the_gap_still_draws_its_sources() -> None:
    """Seeds 1649 and 1882 found no place for their interferer at 25 deg from every person (a
    small room, the array near a wall) and raised; the gap is halved there, and the rest of the
    family is drawn as before (the gaps above hold for seeds 0-59)."""
    for seed in (1649, 1882):
        sc = draw_room(seed)
        assert sc.interferer in ("fan", "tv")
        for s in sc.sources:
            room = [sc.array_at[i] + s.position[i] for i in range(2)]
            assert 0.3 < room[0] < sc.room[0] - 0.3 and 0.3 < room[1] < sc.room[1] - 0.3
        people = [s for s in sc.sources if s.kind in ("speaker", "silent")]
        other = next(s for s in sc.sources if s.kind == sc.interferer)
        assert min(err(other.azimuth_deg, p.azimuth_deg) for p in people) >= 12.5


def test_activity_of_a_speaker_by_block() -> None:
    dry = np.zeros(4000)
    dry[1000:2000] = 1.0
    # a block's RMS against the level while talking (1): 0, 1, sqrt(0.2) = 0.45, 0
    assert active_blocks([dry], [0, 1000, 1800, 3000], 1000) == [[False], [True], [False], [False]]
    assert active_blocks([dry], [0, 1800], 1000, above=0.05) == [[False], [True]]


def test_music_is_not_speech_shaped_noise_but_tones() -> None:
    x = music(2.0, FS, seed=1)
    spec = np.abs(np.fft.rfft(x))
    assert len(x) == 2 * FS and np.abs(x).max() <= 1.0
    assert spec.max() > 20 * np.median(spec)          # strong harmonic lines


def test_the_existence_update_matches_its_equations() -> None:
    q = DetectorParams()
    p = 0.2
    pred = q.p_stay * p + q.p_birth * (1 - p)
    lr = math.exp(q.slope * (3.0 - q.e0_db))
    odds = pred / (1 - pred) * lr
    assert _posterior(pred, lr) == pytest.approx(odds / (1 + odds))
    assert _posterior(0.5, 1.0) == pytest.approx(0.5) and _posterior(0.5, q.miss) < 0.5


def test_a_steady_source_is_one_track_reported_soon_and_forgotten_after() -> None:
    arr = PRESETS["kinect7"]
    loc = Localizer(arr, fs=FS, nfft=512, band=(300.0, 3500.0), method="normmusic", sources=SUBSPACE)
    rng = np.random.default_rng(5)
    quiet = rng.standard_normal((7, FS * 3)) * 0.01
    x = np.concatenate([quiet, plane_waves(arr, [(40.0, 1.0)], FS * 3, seed=1), quiet], axis=1)
    det = SourceDetector()
    out = [(t, s) for t, s in locate_signal(x, FS, loc, det)]
    during = [s for t, ss in out if 3.3 < t < 5.8 for s in ss]
    assert during and all(err(s["azimuth_deg"], 40.0) <= 3 for s in during)
    assert len({s["source_id"] for s in during}) == 1 and sum(s["onset"] for s in during) <= 1
    first = min(t for t, ss in out if any(err(s["azimuth_deg"], 40.0) <= 3 for s in ss))
    assert first < 3.0 + 0.6                                # within two blocks of its start
    after = [s for t, ss in out if t > 6.8 for s in ss]
    assert all(s["power"] < 3.0 for s in after)             # weak, if anything, in plain noise
    assert not any(err(s["azimuth_deg"], 40.0) <= 3 and s["power"] > 3.0 for s in after)


def test_a_source_without_a_candidate_follows_its_own_direction() -> None:
    """follow_db: a source with no candidate peak near it reads the evidence at its own
    direction (within follow_deg), fades no faster than the miss ratio and never gains; it is
    reported while its belief holds, at that direction. Without it, it takes the miss."""
    loc = Localizer(PRESETS["kinect7"], fs=FS, nfft=512, method="normmusic", sources=SUBSPACE,
                    elevations_deg=(0.0,))
    az = loc.azimuths

    def block(*peaks: tuple[float, float]) -> np.ndarray:       # (azimuth, height) bumps on a floor of 1
        p = np.ones(az.size)
        for a, h in peaks:
            p = p + h * np.exp(-0.5 * (((az - a + 180) % 360 - 180) / 4.0) ** 2)
        return p[None, :]

    a_alone, both = block((40.0, 9.0)), block((40.0, 3.0), (100.0, 30.0))
    for follow, expect_a in ((None, False), (3.0, True)):
        q = DetectorParams(candidates=1, follow_db=follow)
        det = SourceDetector(q)
        for k in range(6):
            out = det.observe(0.25 * k, a_alone, loc)
        assert [round(s["azimuth_deg"]) for s in out] == [40]
        track_a = next(tr for tr in det._tracks if tr.azimuth == 40.0)
        p0, floor_a = track_a.p, float(det.floor[40])              # the floor before this block
        out = det.observe(1.5, both, loc)                     # A is no longer the candidate
        assert 100 in [round(s["azimuth_deg"]) for s in out]
        assert (40 in [round(s["azimuth_deg"]) for s in out]) is expect_a
        pred = q.p_stay * p0 + q.p_birth * (1 - p0)
        if follow is None:
            assert track_a.p == pytest.approx(_posterior(pred, q.miss))
        else:   # the evidence at 40 deg: over the block's median and over its floor, the smaller
            e = min(10 * math.log10(4.0 / float(np.median(both))), 10 * math.log10(4.0 / floor_a))
            lr = min(1.0, max(q.miss, math.exp(q.slope * (e - q.e0_db - follow))))
            assert track_a.p == pytest.approx(_posterior(pred, lr))
            assert q.miss < lr < 1.0 and _posterior(pred, q.miss) < track_a.p < pred
    # a second source within min_interval_deg of one placed in the block is its lobe: it takes
    # the miss, and one talker is never reported twice
    two = block((40.0, 9.0), (62.0, 9.0))
    broad = np.ones(az.size) + 20.0 * np.exp(-0.5 * (((az - 50.0 + 180) % 360 - 180) / 15.0) ** 2)
    det = SourceDetector(DetectorParams(candidates=2, follow_db=0.0))
    for k in range(6):
        out = det.observe(0.25 * k, two, loc)
    assert sorted(round(s["azimuth_deg"]) for s in out) == [40, 62]
    for k in range(4):
        out = det.observe(1.5 + 0.25 * k, broad[None, :], loc)
        got = sorted(s["azimuth_deg"] for s in out)
        assert got and all(b - a >= DetectorParams().min_interval_deg for a, b in zip(got, got[1:])), got
    with pytest.raises(SettingError, match="follow_db must be a finite number >= 0 or None"):
        DetectorParams(follow_db=-1.0)
    with pytest.raises(SettingError, match="follow_deg must be a finite number >= 0"):
        DetectorParams(follow_deg=float("nan"))
    # once the direction is flat as well, the source fades (at most the miss ratio's pace)
    det = SourceDetector(DetectorParams(candidates=1, follow_db=2.0))
    for k in range(6):
        det.observe(0.25 * k, a_alone, loc)
    only_b = block((100.0, 30.0))
    reported = [any(round(s["azimuth_deg"]) == 40 for s in det.observe(1.5 + 0.25 * k, only_b, loc))
                for k in range(12)]
    assert not any(reported[3:])


def test_ioi_ssl_detectors_and_the_threshold_option(tmp_path, capsys) -> None:
    arr = PRESETS["kinect7"]
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(arr, [(-60.0, 1.0)], FS * 2, seed=3))
    assert main(["ssl", str(wav), "--threshold-db", "1"]) == 2
    err = capsys.readouterr().err
    assert "--threshold-db is the threshold detector's: add --detector threshold" in err
    assert err.count("--threshold-db") == 1                    # the option named once
    for detector in ("adaptive", "threshold"):
        out = tmp_path / f"{detector}.jsonl"
        assert main(["ssl", str(wav), "--detector", detector, "-o", str(out)]) == 0
        text = out.read_text()
        assert f'"detector":"{detector}"' in text and '"azimuth_deg":-60.0' in text
    assert '"follow_db":3.0' in (tmp_path / "adaptive.jsonl").read_text()
    header = json.loads((tmp_path / "adaptive.jsonl").read_text().splitlines()[0])
    assert header["meta"]["detector_params"] == asdict(DetectorParams())
    other = json.loads((tmp_path / "threshold.jsonl").read_text().splitlines()[0])
    assert "detector_params" not in other["meta"]
    out = tmp_path / "off.jsonl"
    assert main(["ssl", str(wav), "--follow-db", "off", "-o", str(out)]) == 0
    assert '"follow_db":null' in out.read_text()
    for value, says in (("-1", "a finite number of dB >= 0, or off"),
                        ("nan", "a finite number of dB >= 0, or off"), ("x", "a number of dB >= 0, or off")):
        with pytest.raises(SystemExit) as stop:          # argparse's usage error
            main(["ssl", str(wav), "--follow-db", value, "-o", str(tmp_path / "bad.jsonl")])
        assert stop.value.code == 2 and says in capsys.readouterr().err
    assert main(["ssl", str(wav), "--detector", "threshold", "--follow-db", "2", "-o",
                 str(tmp_path / "bad.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "--follow-db is the adaptive detector's" in err and err.count("--follow-db") == 1
    assert not (tmp_path / "bad.jsonl").exists()


def test_steering_favours_the_source_direction() -> None:
    from ioi_fsm.perception.audio.vad import Phases, steer
    arr = PRESETS["kinect7"]
    x = plane_waves(arr, [(30.0, 1.0)], 4352, seed=2, snr_db=40.0)
    on = steer(x, arr, 30.0, 0.0, FS)
    off = steer(x, arr, -150.0, 0.0, FS)
    assert on.shape == (4352,)
    assert np.mean(on ** 2) > 1.5 * np.mean(off ** 2)      # the delays add up only toward it
    # steered at its own direction, the sum is (nearly) each microphone's signal aligned
    assert np.mean(on ** 2) > 0.8 * np.mean(x ** 2)
    # the kept factors give the same numbers, and only the last `size` directions are kept
    kept = Phases(arr, size=2)
    for az in (30.0, -150.0, 30.0, 10.0, 20.0, 30.0):
        assert np.array_equal(steer(x, arr, az, 0.0, FS, phases=kept), steer(x, arr, az, 0.0, FS))
    assert len(kept._kept) == 2 and (30.0, 0.0, 4352, FS) in kept._kept
    from ioi_fsm.perception.audio.vad import factors
    tau = np.array([-1.2e-4, 0.0, 3.3e-5, 1.17e-4])
    for n in (4352, 512, 33, 2):      # whole and partial tables of 64 bins
        direct = np.exp(2j * np.pi * np.fft.rfftfreq(n, 1.0 / FS)[None, :] * tau[:, None])
        assert factors(tau, n, FS).shape == direct.shape
        assert np.max(np.abs(factors(tau, n, FS) - direct)) < 1e-13
    small = Phases(arr)
    small.MAX_BYTES = 3 * kept._kept[(30.0, 0.0, 4352, FS)].nbytes      # room for three
    for az in range(10):
        steer(x, arr, float(az), 0.0, FS, phases=small)
    assert len(small._kept) == 3 and small._bytes <= small.MAX_BYTES


def _speech_or_skip() -> np.ndarray:
    from ioi_fsm.perception.simulation.rooms import speech
    sig, kind = speech(3.0, FS, seed=4)
    if kind != "espeak-ng":
        pytest.skip("needs espeak-ng and sox for real speech (make installs them as root)")
    return sig


def test_the_voice_activity_judges_tell_speech_from_music_and_a_fan() -> None:
    """silero-vad tells speech from music and from a fan; the spectral fallback tells it from
    music and from white noise, not from a fan (documented in docs/ssl.md)."""
    from ioi_fsm.perception.audio.vad import SileroVad, SpectralVad, silero_available
    from ioi_fsm.perception.simulation.room_family import fan_noise
    talk = _speech_or_skip()
    white = np.random.default_rng(1).standard_normal(3 * FS)
    cases = [(SpectralVad(FS), {"music": music(3.0, FS, seed=2), "white noise": white})]
    if silero_available():
        cases.append((SileroVad(FS), {"music": music(3.0, FS, seed=2), "fan": fan_noise(3.0, FS, seed=2),
                                      "white noise": white}))
    def mean_prob(judge, sig: np.ndarray) -> float:  # type: ignore[no-untyped-def]
        st = judge.stream()
        return float(np.mean([st.prob(sig[i:i + 4096]) for i in range(0, len(sig) - 4096, 4096)]))
    for judge, others in cases:
        p_talk = mean_prob(judge, talk)
        assert 0.0 <= p_talk <= 1.0
        for name, sig in others.items():
            assert p_talk > 2 * mean_prob(judge, sig), (type(judge).__name__, name)


def test_silero_sequence_judge_gives_the_streaming_models_numbers() -> None:
    """``probs`` (a block's chunks of a source through the wheel's sequence model in one call)
    gives each stream what a naive loop over the wheel's streaming model (``silero_vad.onnx``,
    one call per 32 ms chunk, its state and context carried by hand) gives it, block after
    block, with streams that start late and blocks that are not whole chunks; the samples
    left over wait for the next block."""
    import importlib.util
    from pathlib import Path

    from ioi_fsm.perception.audio.vad import SileroVad, silero_available
    if not silero_available():
        pytest.skip("silero-vad (>= 6.3) and onnxruntime are not installed")
    import onnxruntime
    vad = SileroVad(FS)
    spec = importlib.util.find_spec("silero_vad")
    stock = onnxruntime.InferenceSession(
        str(Path(next(iter(spec.submodule_search_locations))) / "data" / "silero_vad.onnx"),
        providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(3)
    sigs = [_speech_or_skip()[:3 * FS], music(3.0, FS, seed=5), rng.standard_normal(3 * FS)]
    ref = [{"state": np.zeros((2, 1, 128), np.float32), "ctx": np.zeros((1, 64), np.float32),
            "left": np.zeros(0, np.float32)} for _ in sigs]
    streams = [vad.stream() for _ in sigs]
    start, seen = 0, 0
    for block, size in enumerate((4096, 4096, 3000, 5000, 300, 4096)):
        live = [k for k in range(3) if not (k == 2 and block < 2)]      # the third starts late
        got = vad.probs([streams[k] for k in live], [sigs[k][start:start + size] for k in live])
        for k, g in zip(live, got):
            y = sigs[k][start:start + size]
            r = ref[k]
            x = np.concatenate([r["left"], (y / np.abs(y).max()).astype(np.float32)])
            ps = []
            while len(x) >= 512:
                chunk = np.concatenate([r["ctx"], x[None, :512]], axis=1)
                out, r["state"] = stock.run(None, {"input": chunk, "state": r["state"],
                                                   "sr": np.array(16000, np.int64)})
                r["ctx"], x = chunk[:, -64:], x[512:]
                ps.append(float(out[0, 0]))
            r["left"] = x
            want = float(np.mean(ps)) if ps else r.get("last")    # no whole chunk: the last one
            r["last"] = want
            assert (g is None and want is None) or abs(g - want) < 1e-5, (block, k, g, want)
            seen += len(ps)
        start += size
    assert seen > 60


def test_ioi_ssl_writes_a_speech_probability_per_source(tmp_path, capsys) -> None:
    from ioi_fsm.perception.io.trace import TraceReader
    arr = PRESETS["kinect7"]
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(arr, [(-60.0, 1.0)], FS * 2, seed=3))
    out = tmp_path / "s.jsonl"
    assert main(["ssl", str(wav), "--vad", "spectral", "-o", str(out)]) == 0
    sounds = [s for _t, _p, ss in TraceReader(out) for s in ss]
    assert sounds and all(s.speech_prob is not None and 0 <= s.speech_prob <= 1 for s in sounds)
    assert '"vad":"spectral"' in out.read_text()
    assert main(["ssl", str(wav), "--vad", "none", "-o", str(out)]) == 0
    assert all(s.speech_prob is None for _t, _p, ss in TraceReader(out) for s in ss)
    capsys.readouterr()
    assert main(["ssl", str(wav), "--vad", "silero", "--rate", "8000", "--band", "300,3500"]) == 2
    err_text = capsys.readouterr().err
    assert "takes 16 kHz audio" in err_text or "needs onnxruntime and silero-vad" in err_text, err_text


def test_ioi_ssl_reads_standard_input_as_a_stream(tmp_path) -> None:
    """``ioi ssl -`` on a pipe: the same frames as from the file, and the first block's frame
    is written while the input is still open (bounded latency: a block, then its processing)."""
    import select
    import subprocess
    import sys
    arr = PRESETS["kinect7"]
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(arr, [(25.0, 1.0)], FS * 3, seed=6))
    from_file = subprocess.run([sys.executable, "-m", "ioi_fsm.cli", "ssl", str(wav), "--vad", "spectral"],
                               capture_output=True, text=True, timeout=120)
    assert from_file.returncode == 0, from_file.stderr
    data = wav.read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "ioi_fsm.cli", "ssl", "-", "--vad", "spectral"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None and proc.stdout is not None
    first_block = 44 + 2 * 7 * (512 + 15 * 256)
    proc.stdin.write(data[:first_block + 2 * 7 * 4096])     # the header and two blocks' samples
    proc.stdin.flush()
    got = []
    while len(got) < 2:                                      # the header line, then a frame
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready, "no frame while the input is still open"
        got.append(proc.stdout.readline())
    assert b'"t":' in got[1]
    proc.stdin.write(data[first_block + 2 * 7 * 4096:])
    proc.stdin.close()
    rest = proc.stdout.read()
    assert proc.wait(timeout=120) == 0
    streamed = (b"".join(got) + rest).decode().splitlines()
    assert streamed[1:] == from_file.stdout.splitlines()[1:]          # same frames (header: source)
    assert '"source":"standard input"' in streamed[0]


def test_the_default_subspace_fits_the_array_and_the_block(tmp_path, capsys) -> None:
    """K is 3 where the array has room for it, at most the microphones less 2 (a 4-microphone
    array at K = 3 reports phantom sources around one real one) and the block's frames; the
    trace's header says which K was used."""
    import json

    from ioi_fsm.perception.audio.arrays import MicArray
    from ioi_fsm.perception.audio.detection import default_subspace
    assert [default_subspace(m) for m in (2, 3, 4, 5, 6, 7, 8)] == [1, 1, 2, 3, 3, 3, 3]
    assert default_subspace(7, block_frames=2) == 2
    rs4 = PRESETS["respeaker4"]
    wav = tmp_path / "rs4.wav"
    write_wav(wav, plane_waves(rs4, [(40.0, 1.0)], FS * 4, seed=3))
    out = tmp_path / "rs4.jsonl"
    assert main(["ssl", str(wav), "--array", "respeaker4", "--vad", "none", "-o", str(out)]) == 0
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert lines[0]["meta"]["sources"] == 2 and lines[0]["meta"]["block_frames"] == 16
    sounds = [s for rec in lines if "sounds" in rec for s in rec["sounds"]]
    off = [s for s in sounds if err(s["azimuth_deg"], 40.0) > 10]
    assert sounds and len(off) <= len(sounds) // 4, (len(off), len(sounds))
    tri = tmp_path / "tri.json"
    tri.write_text(json.dumps({"name": "tri", "mics": [[0.03, 0.0, 0.0], [-0.015, 0.026, 0.0],
                                                        [-0.015, -0.026, 0.0]]}))
    arr = MicArray.load(str(tri))
    write_wav(tmp_path / "tri.wav", plane_waves(arr, [(-30.0, 1.0)], FS * 2, seed=4))
    for extra in ([], ["--detector", "threshold"]):
        assert main(["ssl", str(tmp_path / "tri.wav"), "--array", str(tri), "--vad", "none",
                     "-o", str(tmp_path / "tri.jsonl"), *extra]) == 0, capsys.readouterr().err
        meta = json.loads((tmp_path / "tri.jsonl").read_text().splitlines()[0])["meta"]
        assert meta["sources"] == (1 if not extra else 2)
    write_wav(tmp_path / "k7.wav", plane_waves(PRESETS["kinect7"], [(10.0, 1.0)], FS * 2, seed=5))
    assert main(["ssl", str(tmp_path / "k7.wav"), "--block-frames", "2", "--vad", "none",
                 "-o", str(tmp_path / "k7.jsonl")]) == 0
    assert json.loads((tmp_path / "k7.jsonl").read_text().splitlines()[0])["meta"]["sources"] == 2


def test_a_silero_vad_without_a_usable_sequence_model(tmp_path, monkeypatch, capsys) -> None:
    """An older wheel (no sequence model), a damaged file and a model with another interface:
    ``--vad silero`` refuses in one line naming the file, ``--vad auto`` takes the spectral
    judge and says why."""
    import importlib.machinery
    import importlib.util
    import shutil
    from pathlib import Path

    from ioi_fsm.perception.audio import vad as vad_mod
    from ioi_fsm.perception.errors import AudioError
    pytest.importorskip("onnxruntime")
    real_spec = importlib.util.find_spec("silero_vad")
    if real_spec is None:
        pytest.skip("silero-vad is not installed")
    real_data = Path(next(iter(real_spec.submodule_search_locations))) / "data"
    fake = tmp_path / "silero_vad"
    (fake / "data").mkdir(parents=True)
    find = importlib.util.find_spec

    def fake_find(name, *a, **k):  # type: ignore[no-untyped-def]
        if name == "silero_vad":
            spec = importlib.machinery.ModuleSpec("silero_vad", None, is_package=True)
            spec.submodule_search_locations = [str(fake)]
            return spec
        return find(name, *a, **k)
    monkeypatch.setattr(importlib.util, "find_spec", fake_find)
    model = fake / "data" / vad_mod.SileroVad.MODEL
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(PRESETS["kinect7"], [(-60.0, 1.0)], FS, seed=3))
    onnx = pytest.importorskip("onnx")
    h = onnx.helper
    io = [h.make_tensor_value_info(n, onnx.TensorProto.FLOAT, shape)
          for n, shape in (("input", [None, 576]), ("h", [1, 1, 128]), ("c", [1, 1, 128]))]
    echo = h.make_model(h.make_graph([h.make_node("Identity", [a], [b]) for a, b in
                                      (("input", "p"), ("h", "hn"), ("c", "cn"))], "echo", io,
                                     [h.make_tensor_value_info(n, onnx.TensorProto.FLOAT, None)
                                      for n in ("p", "hn", "cn")]),
                        opset_imports=[h.make_opsetid("", 13)])
    echo.ir_version = 8     # the right names, but it echoes its input: not a probability per chunk
    for content, says in ((None, "has no sequence model"), (b"not a model", "onnxruntime cannot load it"),
                          (real_data / "silero_vad.onnx", "not the sequence model this judge runs"),
                          (echo.SerializeToString(), "not the sequence model this judge runs")):
        if isinstance(content, bytes):
            model.write_bytes(content)
        elif content is not None:
            shutil.copy(content, model)
        with pytest.raises(AudioError, match=says):
            vad_mod.SileroVad(FS)
        name, judge, note = vad_mod.auto_vad(FS)
        assert name == "spectral" and isinstance(judge, vad_mod.SpectralVad) and says in (note or "")
        capsys.readouterr()
        assert main(["ssl", str(wav), "--vad", "silero", "-o", str(tmp_path / "s.jsonl")]) == 2
        err_text = capsys.readouterr().err
        assert says in err_text and "Traceback" not in err_text and str(model) in err_text
        assert main(["ssl", str(wav), "-o", str(tmp_path / "a.jsonl")]) == 0
        assert "--vad auto: the spectral judge, since" in capsys.readouterr().err
        assert '"vad":"spectral"' in (tmp_path / "a.jsonl").read_text()


def test_a_file_shorter_than_a_block_is_said_so(tmp_path, capsys) -> None:
    wav = tmp_path / "short.wav"
    write_wav(wav, plane_waves(PRESETS["kinect7"], [(10.0, 1.0)], 100, seed=1))
    assert main(["ssl", str(wav), "-o", str(tmp_path / "s.jsonl")]) == 0
    assert "0 blocks" in (err := capsys.readouterr().err) and "shorter than one block (4352 samples" in err
    assert main(["ssl", str(wav), "-o", str(tmp_path / "j.jsonl"), "--json", "--vad", "none"]) == 0
    summary = json.loads(capsys.readouterr().out)      # --json carries the same note
    assert summary["blocks"] == 0 and any("shorter than one block" in n for n in summary["notes"])


def test_silero_judges_a_streams_first_short_block() -> None:
    """Blocks shorter than silero's 32 ms chunk (``--block-frames 1``): a stream's first block
    is judged with silence before it, a later block without a whole chunk keeps the last
    probability, and a whole chunk is judged again."""
    from ioi_fsm.perception.audio.vad import SileroVad, silero_available
    if not silero_available():
        pytest.skip("silero-vad (>= 6.3) and onnxruntime are not installed")
    st = SileroVad(FS).stream()
    sig = music(1.0, FS, seed=7)
    got = [st.prob(sig[i:i + 256]) for i in range(0, 1024, 256)]
    assert all(p is not None and 0.0 <= p <= 1.0 for p in got)
    assert got[1] == got[0] and got[3] == got[2]        # carried: no whole chunk in those blocks


def test_a_stream_on_standard_input_stopped_by_ctrl_c_keeps_a_whole_trace(tmp_path) -> None:
    """``arecord ... | ioi ssl - -o FILE`` stopped by Ctrl-C: a recorder's stream is live input,
    so the blocks done are kept in a whole trace (exit 130), as with a sound card."""
    import signal
    import subprocess
    import sys
    import time
    arr = PRESETS["kinect7"]
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(arr, [(25.0, 1.0)], FS * 3, seed=6))
    out = tmp_path / "live.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "ioi_fsm.cli", "ssl", "-", "--vad", "spectral",
                             "-o", str(out)], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    # the header and a second of samples: more than a pipe holds (64 KiB), so the write returns
    # once the command has read most of it (several blocks); then time to process them
    proc.stdin.write(wav.read_bytes()[:44 + 2 * 7 * 16000])
    proc.stdin.flush()
    time.sleep(2.0)                # the input still open
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1].decode()
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err
    assert main(["eval", str(out)]) == 0                     # whole: the end record counts its frames
    assert out.read_text().count('"t":') >= 2


def test_the_validation_scores_a_hand_made_room_as_its_text_says() -> None:
    """bench/validate_ssl.py's per-room figures on a room whose answers are counted by hand."""
    import sys
    from pathlib import Path
    from types import SimpleNamespace
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from ssl_scores import score_room
    a = SimpleNamespace(azimuth_deg=10.0, kind="speaker")
    b = SimpleNamespace(azimuth_deg=120.0, kind="speaker")
    mute = SimpleNamespace(azimuth_deg=250.0, kind="silent")
    tv = SimpleNamespace(azimuth_deg=300.0, kind="tv")
    scene = SimpleNamespace(speakers=[a, b], sources=[a, b, mute, tv], interferer="tv")
    active = [[True, False], [True, True], [False, True], [False, False]]
    audible = [[True, False], [True, True], [False, True], [False, True]]
    found = [[12.0, 305.0],        # a found; the TV is no false source
             [9.0, 251.0],         # a found, b missed; a source at the silent person
             [14.0, 118.0],        # a source where a has just stopped; b found
             [200.0]]              # b audible, not talking: not quiet; 200 is near no one
    r = score_room(scene, active, audible, found)
    assert r["recall"] == pytest.approx(3 / 4) and r["recall_interfered"] == r["recall"]
    # precision: of the 6 sources in blocks with a talker, 12, 9 and 118 are near one (not the TV's)
    assert r["precision"] == pytest.approx(3 / 6)
    assert r["silent_false"] == pytest.approx(2 / 4)       # blocks 1 (250) and 2 (at a, just stopped)
    assert r["after_turn_false"] == pytest.approx(1 / 1)   # block 2 is a's only block after a turn
    assert r["silent_person_false"] == pytest.approx(1 / 4)
    assert r["error_deg"] == pytest.approx((2 + 1 + 2) / 3)


def test_the_mismatch_bench_draws_a_rooms_errors_once_and_reads_its_conditions() -> None:
    """bench/ssl_mismatch.py: a room's errors are one draw scaled by each condition (so a
    condition's errors do not depend on the others listed), the local noises touch one
    microphone, and bad conditions are refused."""
    import argparse
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from ssl_mismatch import _conditions, local_noise, mismatch
    off1, g1 = mismatch(5, 1.0, 1.0, 7)
    off2, g2 = mismatch(5, 2.0, 2.0, 7)
    assert np.allclose(off2, 2 * off1) and np.allclose(20 * np.log10(g2), 2 * 20 * np.log10(g1))
    assert np.array_equal(mismatch(5, 0.0, 0.0, 7)[1], np.ones(7))
    x = np.random.default_rng(0).standard_normal((7, 16000 * 2))
    for kind in ("tone", "knock"):
        y = local_noise(x, 12, kind)
        changed = [m for m in range(7) if not np.array_equal(y[m], x[m])]
        assert changed == [12 % 7]
    assert local_noise(x, 12, "") is x
    assert _conditions("0:0,1:1,0:0:tone") == [(0.0, 0.0, ""), (1.0, 1.0, ""), (0.0, 0.0, "tone")]
    assert _conditions("-0:0") == [(0.0, 0.0, "")]
    for bad in ("1", "1:", "a:b", "21:0", "1:1,1:1", "1:1:hum", "1_0:0", "nan:0"):
        with pytest.raises(argparse.ArgumentTypeError):
            _conditions(bad)
