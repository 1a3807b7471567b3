"""Sound source localization: MUSIC, NormMUSIC and SRP-PHAT on synthetic plane waves, the
array presets, the tracker, and `ioi ssl` on multichannel WAV files."""

from __future__ import annotations

import json
import math
import wave
from pathlib import Path

import numpy as np
import pytest

from ioi_fsm.cli import main
from ioi_fsm.perception.audio.arrays import PRESETS, MicArray
from ioi_fsm.perception.audio.localizer import Localizer, peaks
from ioi_fsm.perception.audio.tracker import SourceTracker
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.simulation.plane_waves import plane_waves  # noqa: F401  (the other tests take it from here)

FS = 16000


def err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_presets() -> None:
    k = PRESETS["kinect7"]
    assert len(k.positions) == 7 and k.planar
    radii = sorted(round(math.hypot(x, y), 4) for x, y, _ in k.positions)
    assert radii == [0.0] + [0.04] * 6
    assert len(PRESETS["respeaker4"].positions) == 4 and len(PRESETS["respeaker6"].positions) == 6


@pytest.mark.parametrize("method", ["music", "normmusic", "srp"])
@pytest.mark.parametrize("array", ["kinect7", "respeaker4", "respeaker6"])
def test_single_source_is_found_everywhere(method: str, array: str) -> None:
    arr = PRESETS[array]
    loc = Localizer(arr, method=method)
    for az in range(0, 360, 29):
        spec = loc.spectrum(plane_waves(arr, [(az, 1.0)], 4608, seed=az))
        (found, _el, _v), = peaks(spec, loc.azimuths, 1, elevations=loc.elevations)
        assert err(found, az) <= 2.0, (method, array, az, found)


def test_two_sources_120_degrees_apart() -> None:
    arr = PRESETS["kinect7"]
    loc = Localizer(arr, method="music", sources=2)
    spec = loc.spectrum(plane_waves(arr, [(30.0, 1.0), (150.0, 0.8)], 4608))
    found = sorted(p[0] for p in peaks(spec, loc.azimuths, 2, elevations=loc.elevations))
    assert err(found[0], 30.0) <= 3 and err(found[1], 150.0) <= 3


@pytest.mark.parametrize("weighting", ["none", "onset"])
def test_vectorised_music_equals_a_naive_loop(weighting: str) -> None:
    """The batched implementation against a per-frequency, per-frame, per-direction loop of
    the equations (S1 or the onset-weighted S1', S2, S3)."""
    arr = PRESETS["respeaker4"]
    loc = Localizer(arr, method="music", azimuth_step_deg=10.0, sources=1, weighting=weighting)
    rng = np.random.default_rng(5)
    x = plane_waves(arr, [(70.0, 1.0)], 4096) * np.repeat(rng.uniform(0.2, 2.0, 16), 256)[None, :]
    from ioi_fsm.perception.audio.localizer import stft_block
    spec = stft_block(x, loc.nfft)[:, :, loc.bins]
    fast = loc.spectrum_stft(spec)[0]
    freqs = np.fft.rfftfreq(loc.nfft, 1 / FS)[loc.bins]
    naive = np.zeros(len(loc.azimuths))
    for fi, f in enumerate(freqs):
        xs = spec[:, :, fi].T                              # (M, B)
        if weighting == "none":
            r = xs @ xs.conj().T / xs.shape[1]             # S1
        else:                                              # S1'
            power = [float(np.sum(np.abs(xs[:, b]) ** 2)) for b in range(xs.shape[1])]
            r = np.zeros((xs.shape[0], xs.shape[0]), complex)
            total = 0.0
            for b in range(xs.shape[1]):
                before = power[max(0, b - 3):b]
                ratio = power[b] / (sum(before) / len(before)) if before else 1.0
                w = min(10.0, max(0.0, ratio - 1.0)) + 1e-3
                r += w * np.outer(xs[:, b], xs[:, b].conj())
                total += w
            r /= total
        _w, v = np.linalg.eigh(r)
        en = v[:, : r.shape[0] - 1]                        # noise subspace
        for gi, az in enumerate(loc.azimuths):
            u = np.array([math.cos(math.radians(az)), math.sin(math.radians(az)), 0.0])
            a = np.exp(-2j * np.pi * f * (-(arr.xyz @ u) / 343.0))   # S2
            naive[gi] += 1.0 / np.linalg.norm(en.conj().T @ a) ** 2   # S3
    assert np.allclose(fast, naive, rtol=1e-6)


@pytest.mark.parametrize("bins,window,stride", [("flat", 1, 1), ("snr", 1, 1), ("snr", 5, 2), ("flat", 4, 3)])
def test_normmusic_bins_equal_a_naive_loop(bins: str, window: int, stride: int) -> None:
    """NormMUSIC (eq. S4), its bins weighted by their eigenvalue SNR (eq. S4') and the
    frequency smoothing (eq. S6: W bins' covariances averaged, one every S bins, steered at the
    centre) against a per-frequency, per-direction loop, on two sources in white noise (K = 2 of
    6 microphones)."""
    arr = PRESETS["respeaker6"]
    loc = Localizer(arr, method="normmusic", azimuth_step_deg=10.0, sources=2, weighting="none",
                    bin_weighting=bins, freq_window=window, freq_stride=stride)
    rng = np.random.default_rng(7)
    x = plane_waves(arr, [(40.0, 1.0), (200.0, 0.5)], 4096) + 0.5 * rng.standard_normal((6, 4096))
    from ioi_fsm.perception.audio.localizer import stft_block
    spec = stft_block(x, loc.nfft)[:, :, loc.bins]
    fast = loc.spectrum_stft(spec)[0]
    freqs = np.fft.rfftfreq(loc.nfft, 1 / FS)[loc.bins]
    naive = np.zeros(len(loc.azimuths))
    weights = []
    covs = [spec[:, :, fi].T @ spec[:, :, fi].conj() / spec.shape[0] for fi in range(len(freqs))]   # S1
    for c in range(stride // 2, len(freqs), stride):
        f = freqs[c]
        lo = min(max(c - window // 2, 0), len(freqs) - window)
        r = sum(covs[lo:lo + window]) / window             # S6
        lam, v = np.linalg.eigh(r)
        en = v[:, : r.shape[0] - 2]
        pf = np.zeros(len(loc.azimuths))
        for gi, az in enumerate(loc.azimuths):
            u = np.array([math.cos(math.radians(az)), math.sin(math.radians(az)), 0.0])
            a = np.exp(-2j * np.pi * f * (-(arr.xyz @ u) / 343.0))   # S2
            pf[gi] = 1.0 / np.linalg.norm(en.conj().T @ a) ** 2      # S3
        w = 1.0
        if bins == "snr":                                  # S4': l_1 over the noise eigenvalues' mean
            w = min(20.0, max(0.0, 10 * math.log10(lam[-1] / np.mean(lam[: len(lam) - 2]))))
        weights.append(w)
        naive += w * pf / pf.max()                         # S4
    assert np.allclose(fast, naive, rtol=1e-6)
    if bins == "snr":   # the noise weighs the bins unequally; with almost none, all at the cap
        assert 0.0 <= min(weights) < max(weights) < 20.0
        clean = plane_waves(arr, [(40.0, 1.0), (200.0, 0.5)], 4096, snr_db=80.0)
        flat = Localizer(arr, method="normmusic", azimuth_step_deg=10.0, sources=2, weighting="none",
                         bin_weighting="flat", freq_window=window, freq_stride=stride)
        assert np.allclose(loc.spectrum(clean), 20.0 * flat.spectrum(clean), rtol=1e-9)
    with pytest.raises(ValueError, match="NormMUSIC"):
        Localizer(arr, method="music", bin_weighting="snr")
    for bad in (0, -1, 2.0, True, "5"):
        with pytest.raises(ValueError, match="freq_window"):
            Localizer(arr, method="normmusic", freq_window=bad)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="freq_stride"):
            Localizer(arr, method="music", freq_stride=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="wider than the band's 103 bins"):
        Localizer(arr, method="normmusic", freq_window=104)
    with pytest.raises(ValueError, match="SRP-PHAT takes freq_window 1"):
        Localizer(arr, method="srp", freq_stride=2)
    assert (Localizer(arr, method="music").freq_window, Localizer(arr, method="srp").freq_stride) == (1, 1)
    # the default only where it was chosen: 31.25 Hz bins (any rate), the Kinect's geometry (any
    # order or place of its microphones), within the band; numpy integers are ints
    kinect = PRESETS["kinect7"]
    spans = {(fs, nfft): (loc_.freq_window, loc_.freq_stride) for fs, nfft in
             ((16000, 512), (16000, 256), (16000, 1024), (48000, 512), (48000, 1536))
             for loc_ in [Localizer(kinect, method="normmusic", fs=fs, nfft=nfft)]}
    assert spans == {(16000, 512): (5, 4), (16000, 256): (1, 1), (16000, 1024): (1, 1), (48000, 512): (1, 1),
                     (48000, 1536): (5, 4)}
    other = Localizer(arr, method="normmusic")
    assert (other.freq_window, other.freq_stride) == (1, 1)
    c, s_ = math.cos(math.radians(30)), math.sin(math.radians(30))
    for mics, smoothed in ((tuple(reversed(kinect.positions)), True),
                           (tuple((x + 0.5, y, z + 1.0) for x, y, z in kinect.positions), True),
                           (tuple((c * x - s_ * y, s_ * x + c * y, z) for x, y, z in kinect.positions), True),
                           (kinect.positions[:6], False),
                           ((*kinect.positions[:6], (-0.0316, 0.02, 0.0)), False)):   # one mic 3 mm off
        assert (Localizer(MicArray("mine", mics), method="normmusic").freq_stride == 4) is smoothed, mics
    narrow = Localizer(kinect, method="normmusic", band=(300.0, 360.0))
    assert (narrow.bins.size, narrow.freq_window, narrow.freq_stride) == (2, 2, 2)
    typed = Localizer(kinect, method="normmusic", freq_window=np.int64(3), sources=np.int32(2))  # type: ignore[arg-type]
    assert (type(typed.freq_window), type(typed.sources), typed.freq_stride) == (int, int, 3)
    for bad in (2.0, True):
        with pytest.raises(ValueError, match="sources must be a whole number"):
            Localizer(arr, sources=bad)  # type: ignore[arg-type]
    for kw, why in (({"nfft": 0}, "nfft must be a whole number >= 2"), ({"nfft": 1024.0}, "nfft must be"),
                    ({"fs": 0}, "fs must be a sample rate"), ({"fs": True}, "fs must be"),
                    ({"fs": math.nan}, "fs must be")):
        with pytest.raises(ValueError, match=why):
            Localizer(arr, **kw)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bin weighting"):
        Localizer(arr, method="normmusic", bin_weighting="loud")
    for cap in (0.0, -3.0, math.nan, math.inf, True, "30"):
        with pytest.raises(ValueError, match="snr_cap_db"):
            Localizer(arr, method="normmusic", snr_cap_db=cap)  # type: ignore[arg-type]
    capped = Localizer(arr, method="normmusic", azimuth_step_deg=10.0, sources=2, weighting="none",
                       snr_cap_db=5.0)
    assert np.allclose(capped.spectrum(clean := plane_waves(arr, [(40.0, 1.0)], 4096, snr_db=80.0)),
                       5.0 * Localizer(arr, method="normmusic", azimuth_step_deg=10.0, sources=2,
                                       weighting="none", bin_weighting="flat").spectrum(clean), rtol=1e-9)


@pytest.mark.parametrize("bins", ["flat", "snr"])
def test_a_source_after_digital_silence_is_found(bins: str) -> None:
    """Blocks of zeros have no direction (no bin has energy): the detector's floors must not
    learn a level from them that hides the source that follows (flat NormMUSIC once gave
    silence the top level in every direction)."""
    from ioi_fsm.perception.audio.detection import SourceDetector
    from ioi_fsm.perception.audio.wav import locate_signal
    arr = PRESETS["kinect7"]
    loc = Localizer(arr, method="normmusic", sources=3, bin_weighting=bins)
    assert not loc.spectrum(np.zeros((7, 4352))).any()
    x = np.concatenate([np.zeros((7, 3 * FS)), plane_waves(arr, [(60.0, 1.0)], 4 * FS, seed=3)], axis=1)
    found = [[s["azimuth_deg"] for s in sounds] for t, sounds in locate_signal(x, FS, loc, SourceDetector())
             if t > 3.3]
    assert sum(any(err(a, 60.0) <= 3 for a in got) for got in found) >= len(found) - 1


def test_elevation_grid_and_arguments() -> None:
    tetra = MicArray("tetra", ((0.03, 0, 0), (-0.03, 0, 0), (0, 0.03, 0), (0, 0, 0.03)))
    assert not tetra.planar
    loc = Localizer(tetra, elevations_deg=(0.0, 20.0, 40.0))
    spec = loc.spectrum(plane_waves(tetra, [(60.0, 1.0)], 4608, elevation=40.0))
    (az, el, _v), = peaks(spec, loc.azimuths, 1, elevations=(0.0, 20.0, 40.0))
    assert err(az, 60) <= 3 and el == 40.0
    with pytest.raises(ValueError, match="method"):
        Localizer(tetra, method="beamforming")
    with pytest.raises(ValueError, match="sources"):
        Localizer(tetra, sources=4)
    with pytest.raises(ValueError, match="channels"):
        loc.spectrum(np.zeros((3, 4608)))


def test_array_file(tmp_path: Path) -> None:
    p = tmp_path / "mine.json"
    p.write_text(json.dumps({"name": "line", "mics": [[0, -0.05, 0], [0, 0, 0], [0, 0.05, 0]]}))
    arr = MicArray.load(p)
    assert arr.name == "line" and len(arr.positions) == 3
    p.write_text('{"mics": [[0, 0]]}')
    with pytest.raises(ValueError, match="at least two"):
        MicArray.load(p)


def test_tracker_ids_onsets_merging_and_threshold() -> None:
    tr = SourceTracker(threshold_db=3.0, min_interval_deg=20.0, pause_s=0.5)
    a = tr.update(0.0, [(30.0, 0.0, 100.0), (35.0, 0.0, 90.0)], median=1.0)  # one source, two peaks
    assert [(s["source_id"], s["onset"]) for s in a] == [(1, True)]
    b = tr.update(0.3, [(33.0, 0.0, 100.0), (200.0, 0.0, 50.0)], median=1.0)
    assert [(s["source_id"], s["onset"]) for s in b] == [(1, False), (2, True)]
    assert tr.update(0.6, [(90.0, 0.0, 1.5)], median=1.0) == []  # 1.8 dB: below the threshold
    c = tr.update(1.5, [(33.0, 0.0, 100.0)], median=1.0)        # after the pause: a new source
    assert [(s["source_id"], s["onset"]) for s in c] == [(3, True)]
    assert tr.ended == [1, 2]                                   # the offsets of the first two


def write_wav(path: Path, x: np.ndarray, *, width: int = 2) -> None:
    scale = 0.5 / np.abs(x).max()
    dtype = "<i2" if width == 2 else "<i4"
    data = (x * scale * (2 ** (8 * width - 1) - 1)).astype(dtype)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(x.shape[0])
        w.setsampwidth(width)
        w.setframerate(FS)
        w.writeframes(data.T.tobytes())


@pytest.mark.parametrize("width", [2, 4])
def test_ioi_ssl_writes_a_sounds_only_trace(tmp_path: Path, width: int,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    arr = PRESETS["kinect7"]
    x = np.concatenate([plane_waves(arr, [(40.0, 1.0)], FS * 2, seed=1),
                        plane_waves(arr, [(-100.0, 1.0)], FS * 2, seed=2)], axis=1)
    wav, out = tmp_path / "two.wav", tmp_path / "sounds.jsonl"
    write_wav(wav, x, width=width)
    assert main(["ssl", str(wav), "--array", "kinect7", "--sources", "1", "--yaw-deg", "10",
                 "-o", str(out)]) == 0
    frames = list(TraceReader(out))
    assert frames and all(persons == [] for _t, persons, _s in frames)
    ts = [t for t, _p, _s in frames]
    assert ts == sorted(ts) and abs(ts[0] - (512 + 15 * 256) / 2 / FS) < 1e-6  # the block's centre
    first = [s for t, _p, ss in frames if t < 1.8 for s in ss]
    second = [s for t, _p, ss in frames if t > 2.3 for s in ss]
    assert first and all(err(s.azimuth_deg, 50.0) <= 3 for s in first)      # 40 + mounting yaw 10
    assert second and all(err(s.azimuth_deg, -90.0) <= 3 for s in second)
    assert all(s.elevation_deg is None for s in first)  # a planar array gives bearings only
    # the tracker's source ids and onsets are part of the Sound, and survive ioi merge
    assert {s.source_id for s in first} and all(isinstance(s.onset, bool) for s in first + second)
    assert first[0].onset is True and not all(s.onset for s in first)  # a source begins once
    vision = tmp_path / "vision.jsonl"
    vision.write_text('{"format": "ioi-trace", "version": 1}\n'
                      + "".join(f'{{"t": {t}, "persons": []}}\n' for t in ts))
    merged = tmp_path / "merged.jsonl"
    assert main(["merge", str(vision), str(out), "-o", str(merged)]) == 0
    assert [s for _t, _p, ss in TraceReader(merged) for s in ss] == [s for _t, _p, ss in frames for s in ss]
    # two vision frames per audio block: both get its sounds, only the first its onsets
    vision.write_text('{"format": "ioi-trace", "version": 1}\n' + "".join(
        f'{{"t": {t + d}, "persons": []}}\n' for t in ts for d in (-0.05, 0.05)))
    assert main(["merge", str(vision), str(out), "-o", str(merged)]) == 0
    twice = [s for _t, _p, ss in TraceReader(merged) for s in ss]
    assert len(twice) == 2 * len([s for _t, _p, ss in frames for s in ss])
    assert sum(bool(s.onset) for s in twice) == sum(bool(s.onset) for _t, _p, ss in frames for s in ss)
    # -o - is standard output, as for ioi ssl (not a file named '-')
    import os
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        capsys.readouterr()
        assert main(["merge", str(vision), str(out), "-o", "-"]) == 0
        text = capsys.readouterr().out
        assert text.startswith('{"format":"ioi-trace"') and not (tmp_path / "-").exists()
        assert text.count("\n") == merged.read_text().count("\n")
    finally:
        os.chdir(here)


def test_ioi_ssl_refuses_a_wrong_file(tmp_path: Path, capsys) -> None:
    wav = tmp_path / "stereo.wav"
    write_wav(wav, np.random.default_rng(0).standard_normal((2, FS)))
    assert main(["ssl", str(wav), "--array", "kinect7", "-o", str(tmp_path / "o.jsonl")]) == 2
    assert "2 channels, array kinect7 has 7 microphones" in capsys.readouterr().err
    assert not (tmp_path / "o.jsonl").exists()  # refused before anything is written
    (tmp_path / "junk.wav").write_bytes(b"not a wav")
    assert main(["ssl", str(tmp_path / "junk.wav")]) == 2
    out, err = capsys.readouterr()
    assert "not a readable WAV file" in err and out == ""  # no header on standard output either
    (tmp_path / "short.wav").write_bytes(b"RIFF")
    assert main(["ssl", str(tmp_path / "short.wav")]) == 2
    assert "(it ends inside the RIFF header)" in capsys.readouterr().err
    for band, why in (("300", "expected LO,HI"), ("3500,300", "LO must be below HI"), ("a,b", "not a number"),
                      ("-5,300", "at least 0"), ("300,9000", "above half the sample rate")):
        with pytest.raises(SystemExit) if why != "above half the sample rate" else _nothing():
            code = main(["ssl", str(wav), f"--band={band}"])
            assert code == 2
        assert why in capsys.readouterr().err, band


def test_ioi_ssl_frequency_smoothing_options(tmp_path: Path, capsys) -> None:
    """The smoothing's defaults follow the detector its constants were chosen with; the trace
    records them; a wrong value is refused by option before anything is written."""
    from ioi_fsm.perception.audio.localizer import SMOOTHING
    with pytest.raises(SystemExit):
        main(["ssl", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"Default {SMOOTHING[0]} (at most the band's bins)" in text
    assert f"Default {SMOOTHING[1]} (at most W" in text
    arr = PRESETS["kinect7"]
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(arr, [(100.0, 1.0)], FS, seed=4))
    for extra, shape in (([], SMOOTHING), (["--detector", "threshold"], (1, 1)),
                         (["--freq-window", "3", "--freq-stride", "1"], (3, 1)),
                         (["--freq-window", "1"], (1, 1)), (["--freq-window", "3"], (3, 3)),
                         (["--band", "300,400"], (3, 3)), (["--nfft", "256"], (1, 1))):
        out = tmp_path / "o.jsonl"
        assert main(["ssl", str(wav), "-o", str(out), *extra]) == 0
        meta = json.loads(out.read_text().splitlines()[0])["meta"]
        assert (meta["freq_window"], meta["freq_stride"]) == shape, extra
        found = [s["azimuth_deg"] for line in out.read_text().splitlines()[1:]
                 for s in json.loads(line).get("sounds", [])]
        assert found and all(err(a, 100.0) <= 5.0 for a in found), (extra, found)   # 300-400 Hz: 3 deg
    for extra, why in ((["--method", "srp", "--freq-stride", "2"],
                        "--freq-window/--freq-stride: frequency smoothing"),
                       (["--freq-window", "200"], "error: --freq-window 200 is wider than the band's"),
                       (["--freq-stride", "104"], "--freq-stride 104 is longer than the band's 103 bins"),
                       (["--freq-window", "0"], "at least 1")):
        with pytest.raises(SystemExit) if why == "at least 1" else _nothing():
            assert main(["ssl", str(wav), "-o", str(tmp_path / "p.jsonl"), *extra]) == 2
        assert why in capsys.readouterr().err, extra
        assert not (tmp_path / "p.jsonl").exists()


class _nothing:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def test_speech_like_signal() -> None:
    from ioi_fsm.perception.simulation.rooms import speech, speech_like
    x = speech_like(2.0, FS, seed=3)
    assert x.shape == (2 * FS,) and np.abs(x).max() == pytest.approx(1.0)
    spec = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1 / FS)
    in_band = spec[(f > 300) & (f < 3500)].sum() / spec.sum()
    assert in_band > 0.99
    env = np.convolve(np.abs(x), np.ones(160) / 160, mode="same")  # 10 ms envelope
    assert (env < 0.02).mean() > 0.2  # syllables and pauses, not a steady noise
    assert np.array_equal(speech_like(1.0, FS, seed=3), speech_like(1.0, FS, seed=3))
    y, kind = speech(1.0, FS, seed=1)
    assert kind in ("espeak-ng", "speech-like") and y.shape == (FS,)


def test_room_recording_is_localized() -> None:
    pytest.importorskip("pyroomacoustics")
    from ioi_fsm.perception.simulation.rooms import room_recording, speech_like
    arr = PRESETS["kinect7"]
    sig = speech_like(1.5, FS, seed=0)
    x = room_recording(arr.xyz, [((1.2, 1.2, 0.3), sig)], fs=FS, rt60=0.3, snr_db=20)
    assert x.shape[0] == 7 and x.shape[1] >= sig.size
    loc = Localizer(arr, method="normmusic")
    energy = [np.sum(sig[k:k + 4608] ** 2) for k in range(0, sig.size - 4608, 512)]
    start = 512 * int(np.argmax(energy))  # where the speech is loudest
    block = x[:, start:start + 4608]
    (az, _el, _v), = peaks(loc.spectrum(block), loc.azimuths, 1, elevations=loc.elevations)
    assert err(az, 45.0) <= 5.0


def test_end_to_end_from_waveforms(tmp_path: Path, capsys) -> None:
    """Simulated session -> its audio in a reverberant room of the room family, with a radio
    playing music -> ioi ssl -> merged into the vision trace -> the detector: speech is
    localized onto the speaker (an audio-path IoI), the radio onto nobody."""
    pytest.importorskip("pyroomacoustics")
    assert main(["simulate", "-o", str(tmp_path), "--sessions", "1", "--per-type", "1", "--seed", "7",
                 "--audio", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["audio"] and (tmp_path / "session_00.wav").exists()
    (room,) = summary["rooms"]
    assert room["rt60_s"] >= 0.5 and room == json.loads((tmp_path / "audio.json").read_text())["rooms"][0]
    sounds, merged = tmp_path / "sounds.jsonl", tmp_path / "merged" / "session_00.jsonl"
    merged.parent.mkdir()
    assert main(["ssl", str(tmp_path / "session_00.wav"), "-o", str(sounds)]) == 0
    assert main(["merge", str(tmp_path / "session_00.jsonl"), str(sounds), "-o", str(merged)]) == 0
    capsys.readouterr()
    assert main(["eval", str(merged), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recall_by_kind"]["speak_and_look"] == 1.0 and out["recall"] == 1.0
    reader = TraceReader(merged)
    frames = list(reader)
    assert reader.truths and sum(1 for _t, _p, s in frames if s) > 50
    radio = [(s["start"], s["end"]) for s in reader.meta["scenes"] if s["type"] == "radio"]
    from ioi_fsm import Event, builtin_spec
    from ioi_fsm.perception.detectors.detector import Detector
    det = Detector(builtin_spec("ioi"))
    for t, ps, ss in frames:
        for e in det.process(t, ps, ss):
            if isinstance(e, Event) and e.detected:
                assert not any(a <= t < b for a, b in radio)


def test_the_home_family_is_heard_in_rooms_of_the_family(tmp_path: Path, capsys) -> None:
    """``--audio`` with the home family: one WAV per episode, rooms drawn per seed from the
    room family's ranges (the same seed, the same room and the same samples)."""
    pytest.importorskip("pyroomacoustics")
    from ioi_fsm.perception.simulation.family import make_family
    from ioi_fsm.perception.simulation.session_audio import draw_acoustics, render_session
    args = ["simulate", "--family", "home", "--sessions", "2", "--seed", "3", "--audio", "--json"]
    assert main([*args, "-o", str(tmp_path / "a")]) == 0
    rooms = json.loads(capsys.readouterr().out)["rooms"]
    assert [r["session"] for r in rooms] == ["session_00", "session_01"]
    for r in rooms:
        assert 0.2 <= r["rt60_s"] <= 0.9 and 0 <= r["snr_db"] <= 30 and 0.6 <= r["array_height_m"] <= 1.3
    with wave.open(str(tmp_path / "a" / "session_01.wav"), "rb") as w:
        assert w.getnchannels() == 7 and w.getframerate() == 16000
        eps = make_family(3, episodes=2)
        assert abs(w.getnframes() / 16000 - eps[1].duration) < 0.01
    assert main([*args, "-o", str(tmp_path / "b")]) == 0
    capsys.readouterr()
    for name in ("session_00.wav", "session_01.wav", "audio.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    ac = [draw_acoustics(s) for s in range(40)]
    assert 5 <= sum(a.fan is not None for a in ac) <= 16 and len({a.rt60 for a in ac}) == 40
    x, about = render_session(eps[0], PRESETS["kinect7"].xyz)
    assert x.shape == (7, int(eps[0].duration * 16000)) and np.isfinite(x).all()
    assert about["rt60_s"] == rooms[0]["rt60_s"]


def test_wav_is_read_in_bounded_memory(tmp_path: Path) -> None:
    """A long recording is localized block by block: memory does not grow with the file."""
    import tracemalloc

    from ioi_fsm.perception.audio.wav import locate_wav
    arr = PRESETS["respeaker4"]
    one = plane_waves(arr, [(30.0, 1.0)], FS * 2, seed=5)
    wav = tmp_path / "long.wav"
    write_wav(wav, np.tile(one, (1, 20)))  # 40 s, 5 MB
    loc = Localizer(arr)
    tracemalloc.start()
    n = sum(1 for _ in locate_wav(wav, loc, SourceTracker()))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert wav.stat().st_size > 5_000_000 and n > 100
    assert peak < 3_000_000, peak  # the steering vectors and one block, not the file


def test_simulated_audio_is_reproducible_and_never_stale(tmp_path: Path, capsys) -> None:
    """The same seed gives the same WAV bytes in another process (espeak-ng through sox without
    dither); a later run into the folder without --audio removes the earlier audio, so no
    trace is paired with another session's WAV; any integer is a seed."""
    pytest.importorskip("pyroomacoustics")
    import os
    import subprocess
    import sys
    args = ["simulate", "--sessions", "1", "--per-type", "1", "--seed", "5", "--audio"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    for name in ("a", "b"):
        r = subprocess.run([sys.executable, "-m", "ioi_fsm.cli", *args, "-o", str(tmp_path / name)],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
    a, b = tmp_path / "a" / "session_00.wav", tmp_path / "b" / "session_00.wav"
    assert a.read_bytes() == b.read_bytes()
    assert main(["simulate", "--sessions", "1", "--per-type", "1", "--seed", "6", "-o", str(a.parent)]) == 0
    assert not (tmp_path / "a" / "session_00.wav").exists() and not (tmp_path / "a" / "audio.json").exists()
    assert main(["simulate", "--sessions", "1", "--per-type", "1", "--seed", "-3", "--audio", "--json",
                 "-o", str(tmp_path / "c")]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["rooms"]


def test_running_equalization_cancels_the_microphones_gains(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Eq. S0: with equalize="running" a constant gain per microphone changes nothing (the
    sounds equal those of equal gains), where without it a 3 dB spread moves or loses them;
    reset() starts the sums afresh; ioi ssl --equalize running records it in its header."""
    from ioi_fsm.perception.audio.detection import SourceDetector
    from ioi_fsm.perception.audio.wav import locate_signal
    arr = PRESETS["kinect7"]
    x = plane_waves(arr, [(40.0, 1.0), (-100.0, 0.7)], FS * 2, seed=3)
    gains = 10 ** (np.array([3.0, -2.0, 1.5, -3.5, 2.5, 0.0, -1.0]) / 20)
    runs = {}
    for eq in ("none", "running"):
        loc = Localizer(arr, method="normmusic", sources=3, equalize=eq)
        for name, y in (("equal", x), ("spread", x * gains[:, None])):
            loc.reset()
            runs[eq, name] = [[(s["azimuth_deg"], s["power"]) for s in sounds]
                              for _t, sounds in locate_signal(y, FS, loc, SourceDetector())]
    assert any(runs["running", "equal"]) and runs["running", "spread"] == runs["running", "equal"]
    assert runs["none", "spread"] != runs["none", "equal"]
    # the sums are the stream's: a second stream on the same localizer after reset() is the first
    loc = Localizer(arr, method="normmusic", sources=3, equalize="running")
    first = [loc.spectrum(x[:, i:i + 4352]) for i in range(0, 3 * 4096, 4096)]
    loc.reset()
    again = [loc.spectrum(x[:, i:i + 4352]) for i in range(0, 3 * 4096, 4096)]
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    # a gap within a stream (the robot's own turn) keeps the sums: the next block is as without it
    y = x * gains[:, None]
    kept, plain = (Localizer(arr, method="normmusic", sources=3, equalize="running") for _ in range(2))
    for loc_ in (kept, plain):
        loc_.spectrum(y[:, :4352])
    kept.reset(keep_gains=True)
    assert np.array_equal(kept.spectrum(y[:, 4096:4096 + 4352]), plain.spectrum(y[:, 4096:4096 + 4352]))
    kept.reset()                                                 # a new stream: sums from nothing
    fresh = Localizer(arr, method="normmusic", sources=3, equalize="running")
    assert np.array_equal(kept.spectrum(y[:, 8192:8192 + 4352]), fresh.spectrum(y[:, 8192:8192 + 4352]))
    with pytest.raises(SettingError, match="equalize must be one of none, running"):
        Localizer(arr, method="normmusic", equalize="auto")
    wav, out = tmp_path / "g.wav", tmp_path / "g.jsonl"
    write_wav(wav, x * gains[:, None])
    assert main(["ssl", str(wav), "--array", "kinect7", "--equalize", "running", "-o", str(out)]) == 0
    capsys.readouterr()
    reader = TraceReader(out)
    assert list(reader) and reader.meta["equalize"] == "running"


def test_running_equalization_lets_a_tone_or_a_knock_on_one_microphone_pass() -> None:
    """Eq. S0's groups and median: a tone heard by one microphone (a fan's whine) or a knock
    on one, heard by no other, leave the sounds after the first seconds where they are without
    equalization, to within 2 dB of power (the first form, one gain per microphone from its
    summed power, turned such a microphone down everywhere and for minutes: 4-5 dB lower here;
    the third form's largest difference is 1.6 dB, after the knock)."""
    from ioi_fsm.perception.audio.detection import SourceDetector
    from ioi_fsm.perception.audio.wav import locate_signal
    arr = PRESETS["kinect7"]
    x = plane_waves(arr, [(40.0, 1.0), (-100.0, 0.7)], FS * 4, seed=3)
    t = np.arange(x.shape[1]) / FS
    tone = x.copy()
    tone[4] += math.sqrt(2) * x[4].std() * 10 * np.sin(2 * np.pi * 1000.3 * t)     # +20 dB
    knock = x.copy()
    knock[5, FS // 4:FS // 4 + FS // 2] += np.random.default_rng(1).standard_normal(FS // 2) * x[5].std() * 20
    for y in (tone, knock):
        got = {}
        for eq in ("none", "running"):
            loc = Localizer(arr, method="normmusic", sources=3, equalize=eq)
            got[eq] = [sorted((round(s["azimuth_deg"]), s["power"]) for s in sounds)
                       for t_, sounds in locate_signal(y, FS, loc, SourceDetector()) if t_ >= 2.0]
        assert got["none"] and len(got["none"]) == len(got["running"])
        for a, b in zip(got["none"], got["running"]):
            assert len(a) == len(b) == 2, (a, b)
            assert all(err(za, want) <= 2 and err(zb, want) <= 2 and abs(pa - pb) <= 2.0
                       for (za, pa), (zb, pb), want in zip(a, b, (-100.0, 40.0))), (a, b)
