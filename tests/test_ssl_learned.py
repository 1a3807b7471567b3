"""The learned method: the network's numpy inference against a naive loop (and torch), its file,
the localizer's checks, the talker detector, and ``ioi ssl --method learned``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_ssl import FS, err, plane_waves, write_wav

from ioi_fsm.cli import main
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.learned import DoaNet, LearnedStage, TalkerDetector, level_inputs
from ioi_fsm.perception.audio.localizer import Localizer
from ioi_fsm.perception.audio.wav import locate_signal
from ioi_fsm.perception.errors import SettingError

ARR = PRESETS["kinect7"]


def _naive(net: DoaNet, x: np.ndarray) -> np.ndarray:
    """Eq. N1-N2 as loops: out[o, a] = b[o] + sum_c sum_j w[o, c, j] h[c, (a + d (j - k // 2)) % n]."""
    h = x.astype(float)
    n = h.shape[1]
    for i, (w, b, d) in enumerate(net.layers):
        k = w.shape[2]
        out = np.zeros((w.shape[0], n))
        for o in range(w.shape[0]):
            for a in range(n):
                acc = float(b[o])
                for c in range(w.shape[1]):
                    for j in range(k):
                        acc += float(w[o, c, j]) * h[c, (a + d * (j - k // 2)) % n]
                out[o, a] = acc
        h = np.maximum(out, 0.0) if i < len(net.layers) - 1 else out
    return h[0]


def _small_net(seed: int = 0, *, cin: int = 3) -> DoaNet:
    rng = np.random.default_rng(seed)
    layers = ((rng.standard_normal((4, cin, 3)), rng.standard_normal(4), 1),
              (rng.standard_normal((4, 4, 5)), rng.standard_normal(4), 3),
              (rng.standard_normal((1, 4, 1)), rng.standard_normal(1), 1))
    return DoaNet(tuple((w.astype(np.float32), b.astype(np.float32), d) for w, b, d in layers), {})


def test_the_network_matches_a_naive_loop_of_its_equations() -> None:
    net = _small_net()
    x = np.random.default_rng(1).random((3, 36))
    assert np.allclose(net.logits(x), _naive(net, x), atol=1e-4)
    # circular: rotating the input rotates the output
    assert np.allclose(net.logits(np.roll(x, 7, axis=1)), np.roll(net.logits(x), 7), atol=1e-4)
    with pytest.raises(SettingError, match=r"takes \(3, azimuths\) inputs"):
        net.logits(np.zeros((2, 36)))
    # channels constant over the azimuths, given as values, are the same as convolved
    c = np.array([0.3, -1.2])
    full = np.concatenate([x[:1], np.repeat(c[:, None], 36, axis=1)])
    assert np.allclose(net.logits(x[:1], c), _naive(net, full), atol=1e-4)
    with pytest.raises(SettingError, match="and 1 constant channels"):
        net.logits(x[:1], c[:1])


def test_the_bundled_network_matches_torch() -> None:
    torch = pytest.importorskip("torch")
    net = DoaNet.load()
    convs = []
    for w, b, d in net.layers:
        k = w.shape[2]
        conv = torch.nn.Conv1d(w.shape[1], w.shape[0], k, padding=d * (k // 2), dilation=d,
                               padding_mode="circular" if k > 1 else "zeros")
        conv.weight.data = torch.tensor(w)
        conv.bias.data = torch.tensor(b)
        convs.append(conv)
    x = np.random.default_rng(2).random((net.channels, 360)).astype(np.float32)
    h = torch.tensor(x)[None]
    with torch.no_grad():
        for i, conv in enumerate(convs):
            h = conv(h)
            if i < len(convs) - 1:
                h = torch.relu(h)
    assert np.allclose(net.logits(x), h[0, 0].numpy(), atol=1e-4)


def test_a_network_file_round_trips_and_bad_files_are_refused(tmp_path: Path) -> None:
    shipped = DoaNet.load().meta
    meta = {k: shipped[k] for k in ("array", "positions", "fs", "nfft", "band", "freq_window", "freq_stride",
                                    "sources", "elevations_deg", "snr_cap_db", "azimuth_step_deg", "context")}
    net = DoaNet(_small_net().layers, meta)
    path = tmp_path / "net.npz"
    net.save(path)
    again = DoaNet.load(path)
    x = np.random.default_rng(3).random((3, 20))
    assert np.array_equal(again.logits(x), net.logits(x)) and again.meta["layers"] == 3
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(SettingError, match="text.npz: not a network file"):
        DoaNet.load(tmp_path / "text.npz")
    with pytest.raises(SettingError, match="missing.npz: not a network file"):
        DoaNet.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "nometa.npz", w0=np.zeros((1, 1, 1)))
    with pytest.raises(SettingError, match="needs meta"):
        DoaNet.load(tmp_path / "nometa.npz")
    DoaNet((net.layers[1], net.layers[2]), meta).save(tmp_path / "chain.npz")   # then break its chain
    data = dict(np.load(tmp_path / "chain.npz"))
    data["w1"] = np.zeros((1, 3, 1), np.float32)
    np.savez(tmp_path / "chain.npz", **data)
    with pytest.raises(SettingError, match="layer 1 takes 3 channels, layer 0 gives 4"):
        DoaNet.load(tmp_path / "chain.npz")
    data["w1"] = np.full((1, 4, 1), np.nan, np.float32)
    np.savez(tmp_path / "chain.npz", **data)
    with pytest.raises(SettingError, match="not finite"):
        DoaNet.load(tmp_path / "chain.npz")
    short = {k: v for k, v in json.loads(str(data["meta"])).items() if k != "fs"}
    data["meta"] = np.array(json.dumps(short))
    np.savez(tmp_path / "chain.npz", **data)
    with pytest.raises(SettingError, match="meta lacks fs"):
        DoaNet.load(tmp_path / "chain.npz")


def test_the_learned_localizer_refuses_what_it_was_not_trained_for() -> None:
    with pytest.raises(SettingError, match="trained for the kinect7 array's microphones"):
        Localizer(PRESETS["respeaker4"], method="learned", sources=2)
    with pytest.raises(SettingError, match=r"fs 48000 \(trained with 16000\)"):
        Localizer(ARR, method="learned", sources=3, fs=48000)
    with pytest.raises(SettingError, match=r"sources 2 \(trained with 3\)"):
        Localizer(ARR, method="learned", sources=2)
    # without sources, the network's own (the other methods keep 1)
    assert Localizer(ARR, method="learned").sources == 3 and Localizer(ARR, method="normmusic").sources == 1
    with pytest.raises(SettingError, match="bin weighting snr"):
        Localizer(ARR, method="learned", sources=3, bin_weighting="flat")
    with pytest.raises(SettingError, match="network file is for the learned method"):
        Localizer(ARR, method="normmusic", sources=3, net="x.npz")


def test_the_bands_are_normmusics_spectrum_unsummed() -> None:
    x = plane_waves(ARR, [(-60.0, 1.0), (75.0, 0.7)], 512 + 15 * 256, seed=4)
    loc = Localizer(ARR, method="normmusic", sources=3)
    bands = loc.band_spectra(x)
    assert bands.shape == (26, 2, 360)
    assert np.allclose(bands.sum(axis=0) * loc.snr_cap_db, loc.spectrum(x))
    with pytest.raises(SettingError, match="per-band spectra are NormMUSIC's"):
        Localizer(ARR, method="srp").band_spectra(x)


def test_the_level_channels_match_a_naive_loop_of_eq_n0() -> None:
    TINY = np.finfo(float).tiny   # noqa: N806
    rng = np.random.default_rng(6)
    power = rng.random((5, 16)) * np.array([1.0, 1e-3, 10.0, 1.0, 1e-40])[:, None]
    power[3, 8:] *= 1e-3                                 # band 3 falls by 30 dB in the second half
    prev = np.array([0.0, -40.0, 10.0, 100.0, -300.0])
    uv, level = level_inputs(power, prev)
    for c in range(5):
        lc = 10 * math.log10(power[c].mean() + TINY)
        assert level[c] == pytest.approx(lc)
        assert uv[c] == pytest.approx(min(2.0, max(-2.0, (lc - prev[c]) / 20)))
        v = 10 * (math.log10(power[c, 8:].mean() + TINY) - math.log10(power[c, :8].mean() + TINY)) / 20
        assert uv[5 + c] == pytest.approx(min(2.0, max(-2.0, v)))
    assert uv[5 + 3] == pytest.approx(-30 / 20, abs=0.05) and uv[3] == -2.0   # clipped
    first, _ = level_inputs(power, None)
    assert np.array_equal(first[:5], np.zeros(5)) and np.array_equal(first[5:], uv[5:])
    one, _ = level_inputs(power[:, :1], None)              # one frame: no halves, v = 0
    assert np.isfinite(one).all() and np.array_equal(one[5:], np.zeros(5))
    silent, lv = level_inputs(np.zeros((5, 16)), None)     # digital silence: finite, not -inf
    assert np.isfinite(silent).all() and np.isfinite(lv).all()


def test_a_network_with_levels_reads_the_band_power_of_the_frames() -> None:
    shipped = DoaNet.load()
    loc = Localizer(ARR, method="learned", sources=3)
    n_bands = 26
    x = plane_waves(ARR, [(-60.0, 1.0)], 512 + 15 * 256, seed=7)
    spec = loc._block_stft(x)
    power = loc.band_power(spec)
    assert power.shape == (n_bands, 16)
    # each band's power is the mean over its bins of the frames' power summed over the microphones
    lo, hi, _w = loc._windows
    full = (np.abs(spec) ** 2).sum(axis=1)               # (frames, bins)
    assert np.allclose(power[4], full[:, lo[4]:hi[4]].mean(axis=1))
    both = loc.band_inputs(x)                            # one STFT for the training's inputs
    assert np.array_equal(both[0], loc.band_spectra(x)) and np.array_equal(both[1], power)
    # the bundled network reads the levels: with their weights zeroed it is the network of its
    # other 104 channels without levels; with them, it is not
    w0, b0, d0 = shipped.layers[0]
    assert shipped.levels == 1 and shipped.channels == 104 + 2 * n_bands
    zeroed = w0.copy()
    zeroed[:, 104:] = 0.0
    without = DoaNet(((np.ascontiguousarray(w0[:, :104]), b0, d0), *shipped.layers[1:]),
                     {**shipped.meta, "levels": 0})
    silenced = DoaNet(((zeroed, b0, d0), *shipped.layers[1:]), shipped.meta)
    plain = Localizer(ARR, method="learned", net=without)
    assert plain.learned.levels == 0
    muted = Localizer(ARR, method="learned", net=silenced)
    for _ in range(2):                                   # the second block has a block before it
        a, b, c = plain.spectrum(x), muted.spectrum(x), loc.spectrum(x)
        assert np.allclose(a, b, rtol=1e-5) and not np.allclose(a, c, rtol=1e-3)
    with pytest.raises(SettingError, match="band power of the block's frames"):
        LearnedStage(shipped).spectrum(loc.band_spectra(x))
    with pytest.raises(SettingError, match="meta says levels 1, but its first layer takes 104 input "
                                           "channels, as levels 0 would"):
        Localizer(ARR, method="learned", net=DoaNet(without.layers, shipped.meta))
    # the localizer keeps net as given (None: the bundled one), so it can be replaced by another method
    import dataclasses
    assert loc.net is None and dataclasses.replace(loc, method="normmusic", net=None).method == "normmusic"
    assert dataclasses.replace(loc, method="normmusic").learned is None


def test_the_learned_method_finds_plane_waves_and_forgets_between_streams() -> None:
    loc = Localizer(ARR, method="learned", sources=3)
    for sources in ([(-60.0, 1.0)], [(-60.0, 1.0), (75.0, 0.8)]):
        x = plane_waves(ARR, sources, FS * 2, seed=3)
        blocks = [[s["azimuth_deg"] for s in sounds]
                  for _t, sounds in locate_signal(x, FS, loc, TalkerDetector())]
        later = blocks[1:]                     # the first block has no block before it
        # broadband noise is not the speech it was trained on: found, less sure and some
        # degrees off (7 deg for the network with levels, which never saw a steady level; the
        # rooms' figures, 2.8-3.1 deg, are in docs/ssl.md)
        for az, _amp in sources:
            assert all(any(err(a, az) <= 8 for a in got) for got in later)
        assert all(len(got) <= len(sources) for got in blocks)
    # each stream starts afresh: the same signal gives the same sounds on a reused localizer
    x = plane_waves(ARR, [(30.0, 1.0)], FS, seed=5)
    first = list(locate_signal(x, FS, loc, TalkerDetector()))
    assert list(locate_signal(x, FS, loc, TalkerDetector())) == first


def test_the_talker_detector_keeps_ids_with_its_hysteresis() -> None:
    loc = Localizer(ARR, method="normmusic", sources=3)          # its grid only
    def spec(*peaks_: tuple[float, float]) -> np.ndarray:        # (azimuth, p) -> odds map, 2 rows
        odds = np.full(360, 1e-4)
        for az, p in peaks_:
            odds[int(az)] = p / (1 - p)
        return np.stack([odds, odds * 0.5])
    det = TalkerDetector(on=0.07, keep=0.03)
    got = det.observe(0.0, spec((90, 0.1)), loc)
    assert [(s["source_id"], s["azimuth_deg"], s["onset"], s["elevation_deg"]) for s in got] == [
        (1, 90.0, True, 0.0)]
    assert math.isclose(got[0]["power"], round(10 * math.log10(0.1 / 0.9), 2))
    got = det.observe(0.25, spec((92, 0.05), (200, 0.05)), loc)   # kept near 90; 200 is below on
    assert [(s["source_id"], s["azimuth_deg"], s["onset"]) for s in got] == [(1, 92.0, False)]
    got = det.observe(0.5, spec((200, 0.2)), loc)                # a new talker; the first ended
    assert [(s["source_id"], s["onset"]) for s in got] == [(2, True)] and det.ended == [1]
    assert det.observe(0.75, spec((200, 0.02)), loc) == [] and det.ended == [2]
    for bad, says in ((dict(on=0.0), "on must be a probability"), (dict(keep=0.5, on=0.1), "keep"),
                      (dict(candidates=0), "candidates"), (dict(min_interval_deg=0), "min_interval_deg")):
        with pytest.raises(SettingError, match=says):
            TalkerDetector(**bad)                                 # type: ignore[arg-type]


def test_ioi_ssl_method_learned(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(ARR, [(-60.0, 1.0)], FS * 2, seed=3))
    out = tmp_path / "learned.jsonl"
    assert main(["ssl", str(wav), "--method", "learned", "--vad", "none", "-o", str(out)]) == 0
    lines = out.read_text().splitlines()
    meta = json.loads(lines[0])["meta"]
    assert meta["method"] == "learned" and meta["detector"] == "talker" and meta["net"] == "bundled"
    assert meta["detector_params"] == {"on": 0.03, "keep": 0.02, "candidates": 6, "min_interval_deg": 20.0}
    assert meta["freq_window"] == 5 and meta["elevations_deg"] == [0.0, 30.0] and meta["sources"] == 3
    sounds = [s for ln in lines[1:] for s in json.loads(ln).get("sounds", [])]
    assert sounds and all(err(s["azimuth_deg"], -60.0) <= 8 for s in sounds)   # noise: see above
    capsys.readouterr()
    for argv, says in ((["--method", "learned", "--detector", "adaptive"], "its own detector"),
                       (["--detector", "talker"], "its own detector"),
                       (["--net", str(wav)], "--net is the learned method's network"),
                       (["--method", "learned", "--net", str(tmp_path / "none.npz")], "not a network file"),
                       (["--method", "learned", "--array", "respeaker4"], "trained for the kinect7"),
                       (["--method", "learned", "--follow-db", "2"],
                        "--follow-db is the adaptive detector's"),
                       (["--method", "learned", "--threshold-db", "2"], "--threshold-db is the threshold")):
        bad = tmp_path / "bad.jsonl"
        assert main(["ssl", str(wav), *argv, "-o", str(bad)]) == 2, argv
        assert says in capsys.readouterr().err, argv
        assert not bad.exists()


def test_the_learned_method_on_a_reverberant_room_with_three_talkers_and_a_tv() -> None:
    """Room 130 of the family (one of the detector's training rooms, not the network's): three
    talkers taking turns and a talking TV. The learned method finds more of the talkers than
    the adaptive default there (0.94 against 0.82 of the pairs when measured with espeak-ng's
    speech), without a source near a silent person."""
    from ioi_fsm.perception.audio.detection import SourceDetector
    from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room
    scene = draw_room(130)
    x, dry, kind = render_room(scene, ARR.xyz, fs=FS)
    size = 512 + 15 * 256
    starts = list(range(0, x.shape[1] - size + 1, 16 * 256))
    active = active_blocks(dry, starts, size)
    scores = {}
    for name, loc, det in (("learned", Localizer(ARR, method="learned", sources=3), TalkerDetector()),
                           ("adaptive", Localizer(ARR, method="normmusic", sources=3), SourceDetector())):
        found = [[s["azimuth_deg"] for s in sounds] for _t, sounds in locate_signal(x, FS, loc, det)]
        pairs = [any(err(a, sp.azimuth_deg) <= 10 for a in got)
                 for got, act in zip(found, active) for sp, on in zip(scene.speakers, act) if on]
        others = [s for s in scene.sources if s.kind != "speaker"]
        silent = [any(err(a, o.azimuth_deg) <= 10 for a in got for o in others if o.kind == "silent")
                  for got in found]
        scores[name] = (sum(pairs) / len(pairs), sum(silent) / len(found))
    assert len(scene.speakers) == 3 and scene.interferer == "tv"
    assert scores["learned"][0] >= 0.85, (kind, scores)
    assert scores["learned"][0] > scores["adaptive"][0], (kind, scores)
    assert scores["learned"][1] <= 0.05, (kind, scores)


def test_damaged_and_foreign_network_files_are_refused_with_the_file_named(tmp_path: Path) -> None:
    good = DoaNet.load()
    path = tmp_path / "n.npz"
    good.save(path)
    raw = path.read_bytes()
    cases = {"empty.npz": b"", "text.npz": b"hello\n", "half.npz": raw[: len(raw) // 2]}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(SettingError, match=f"{name}: not a network file"):
            DoaNet.load(tmp_path / name)
    np.save(tmp_path / "one.npy", np.zeros(3))
    with pytest.raises(SettingError, match="a single array, not an .npz archive"):
        DoaNet.load(tmp_path / "one.npy")
    with pytest.raises(SettingError, match="never done"):             # never unpickled
        DoaNet.load(tmp_path / "text.npz")

    def variant(name: str, **change: object) -> Path:
        data = dict(np.load(path))
        meta = json.loads(str(data["meta"]))
        for k, v in change.items():
            if k.startswith("w") or k.startswith("b"):
                data[k] = v                                         # type: ignore[assignment]
            else:
                meta[k] = v
        data["meta"] = np.array(json.dumps(meta))
        out = tmp_path / name
        np.savez(out, **data)
        return out
    for name, change, says in (
            ("l0.npz", {"layers": 0}, "layers must be a whole number >= 1"),
            ("d15.npz", {"dilations": [1, 1.5, 4, 1]}, "dilations"),
            ("pos.npz", {"positions": "abc"}, "positions of the wrong type"),
            ("fs.npz", {"fs": "abc"}, "fs of the wrong type"),
            ("ctx.npz", {"context": "x"}, "context of the wrong type"),
            ("src.npz", {"sources": 3.0}, "sources of the wrong type"),
            ("src0.npz", {"sources": 0}, "sources of the wrong type"),
            ("cplx.npz", {"w3": np.zeros((1, 24, 1), np.complex64)}, "real floating-point")):
        with pytest.raises(SettingError, match=says):
            DoaNet.load(variant(name, **change))
    far = variant("far.npz", dilations=[1, 2, 100, 1])
    with pytest.raises(SettingError, match="far.npz: layer 2 reaches 400 azimuths"):
        Localizer(ARR, method="learned", sources=3, net=str(far))


def test_a_network_file_carries_its_detector_choice(tmp_path: Path) -> None:
    net = DoaNet.load()
    assert net.meta["detector"]["on"] == 0.03 and net.meta["detector"]["keep"] == 0.02
    det = TalkerDetector.for_net(net)
    assert (det.on, det.keep) == (0.03, 0.02)
    # a file without a choice takes TalkerDetector's defaults (those chosen for the bundled one)
    bare = DoaNet(net.layers, {k: v for k, v in net.meta.items() if k != "detector"})
    assert (TalkerDetector.for_net(bare).on, TalkerDetector.for_net(bare).keep) == (0.03, 0.02)
    other = DoaNet(net.layers, {**net.meta, "detector": {"on": 0.2, "keep": 0.1}})
    assert (TalkerDetector.for_net(other).on, TalkerDetector.for_net(other).keep) == (0.2, 0.1)
    bad = DoaNet(net.layers, {**net.meta, "detector": {"on": 2.0}})
    with pytest.raises(SettingError, match="its detector settings: on must be a probability"):
        TalkerDetector.for_net(bad)
    for odd in ("x", [1, 2]):
        with pytest.raises(SettingError, match="its detector settings must be a mapping"):
            TalkerDetector.for_net(DoaNet(net.layers, {**net.meta, "detector": odd}))
    assert TalkerDetector(on=np.float32(0.1), keep=np.float64(0.05), min_interval_deg=np.float32(10)).on > 0
    with pytest.raises(SettingError, match="min_interval_deg"):
        TalkerDetector(min_interval_deg=True)                       # type: ignore[arg-type]


def test_ioi_ssl_learned_names_the_options_and_keeps_the_bundled_network(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ioi_fsm.perception.audio.learned import bundled_path
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(ARR, [(-60.0, 1.0)], FS * 2, seed=3))
    out = tmp_path / "o.jsonl"
    trained = "the learned method's network was trained with"
    for argv, says in ((["--rate", "48000"], f"--rate 48000: {trained} --rate 16000"),
                       (["--block-frames", "8"], f"--block-frames 8: {trained} --block-frames 16 (give "
                                                 "--block-frames 16"),
                       (["--elevations", "0"], "--elevations [0.0] (trained with [0.0, 30.0])"),
                       (["--min-interval", "0"], "0 < --min-interval <= 180")):
        assert main(["ssl", str(wav), "--method", "learned", *argv, "-o", str(out)]) == 2, argv
        err_ = capsys.readouterr().err
        assert says in err_, (argv, err_)
        assert "--band" not in err_ and "--method:" not in err_
        assert not out.exists()
    # a file at another rate: the hint is one the learned method can follow (not --rate)
    import wave
    slow = tmp_path / "k8.wav"
    pcm = np.clip(plane_waves(ARR, [(30.0, 1.0)], 8000, fs=8000) * 8000, -32767, 32767).astype("<i2")
    with wave.open(str(slow), "wb") as w:
        w.setnchannels(7)
        w.setsampwidth(2)
        w.setframerate(8000)
        w.writeframes(pcm.T.tobytes())
    assert main(["ssl", str(slow), "--method", "learned", "-o", str(out)]) == 2
    err_ = capsys.readouterr().err
    assert "sample rate 8000 Hz" in err_ and "use --method normmusic --rate 8000" in err_, err_
    assert not out.exists()
    assert main(["ssl", str(slow), "--method", "normmusic", "--rate", "8000", "-o", str(out)]) == 0
    capsys.readouterr()
    bundled = bundled_path()
    assert bundled is not None
    before = bundled.read_bytes()
    try:
        assert main(["ssl", str(wav), "--method", "learned", "-o", str(bundled)]) == 2
        assert "is one of the inputs" in capsys.readouterr().err
    finally:
        if bundled.read_bytes() != before:                          # never leave the package damaged
            bundled.write_bytes(before)
    assert bundled.read_bytes() == before


def test_the_training_targets_weigh_a_talker_who_has_just_stopped() -> None:
    """bench/train_ssl_net.py's loss mask: 0 near an audible speaker who is not talking, the
    tail weight near one who talked in the block before and is inaudible now, else 1."""
    import sys
    from types import SimpleNamespace
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from train_ssl_net import targets
    room = {"scene": SimpleNamespace(speakers=[SimpleNamespace(azimuth_deg=30.0),
                                               SimpleNamespace(azimuth_deg=200.0)]),
            "starts": [0, 1, 2],
            "active": [[True, True], [False, True], [False, False]],
            "audible": [[True, True], [False, True], [False, True]]}
    y, m = targets(room, 4.0)
    assert y[0, 30] == pytest.approx(1.0) and y[0, 200] == pytest.approx(1.0) and y[1, 30] == 0.0
    assert m[1, 30] == 4.0 and m[1, 21] == 4.0 and m[1, 41] == 1.0   # speaker 1 has just stopped
    assert m[2, 200] == 0.0                                            # speaker 2 audible, not talking
    assert m[2, 30] == 1.0                                             # two blocks after: weight 1
    assert np.array_equal(targets(room)[1][1], np.ones(360))           # the default weight 1
    assert targets(room, 0.5)[1][1, 30] == 0.5                         # a weight below 1 as well
    # a stopped talker within 10 deg of an audible, silent one: left out, in either order
    near = {**room, "scene": SimpleNamespace(speakers=[SimpleNamespace(azimuth_deg=30.0),
                                                       SimpleNamespace(azimuth_deg=35.0)]),
            "active": [[True, True], [False, False]], "audible": [[True, True], [False, True]],
            "starts": [0, 1]}
    flipped = {**near, "scene": SimpleNamespace(speakers=near["scene"].speakers[::-1]),
               "active": [r[::-1] for r in near["active"]], "audible": [r[::-1] for r in near["audible"]]}
    assert targets(near, 4.0)[1][1, 30] == targets(flipped, 4.0)[1][1, 30] == 0.0


def test_ioi_ssl_takes_the_networks_subspace_when_sources_is_not_given(tmp_path: Path) -> None:
    net = DoaNet.load()
    DoaNet(net.layers, {**net.meta, "sources": 2}).save(tmp_path / "k2.npz")
    wav = tmp_path / "a.wav"
    write_wav(wav, plane_waves(ARR, [(-60.0, 1.0)], FS, seed=3))
    out = tmp_path / "t.jsonl"
    assert main(["ssl", str(wav), "--method", "learned", "--net", str(tmp_path / "k2.npz"), "--vad", "none",
                 "-o", str(out)]) == 0
    assert json.loads(out.read_text().splitlines()[0])["meta"]["sources"] == 2
    assert main(["ssl", str(wav), "--method", "learned", "--net", str(tmp_path / "k2.npz"), "--vad", "none",
                 "--sources", "3", "-o", str(tmp_path / "u.jsonl")]) == 2      # given, and not its own


def test_the_training_script_refuses_held_out_rooms_and_sets_too_large_for_memory() -> None:
    """bench/train_ssl_net.py checks its rooms by their ranges' ends (a billion seeds is refused
    at once, not built as a set) and refuses a set whose inputs would not fit in memory."""
    import subprocess
    import sys
    script = Path(__file__).resolve().parents[1] / "bench" / "train_ssl_net.py"

    def run(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, str(script), *argv, "-o", "/nonexistent-dir/x.npz"],
                              capture_output=True, text=True, timeout=120)
    for argv in (["--train", "5000-900000000"], ["--train", "5000-100000000000000000000"],
                 ["--train", "1000-1001", "--val", "3800-3800", "--detector-seeds", "5000-10000000000000"]):
        huge = run(*argv)
        assert huge.returncode == 2 and "need about" in huge.stderr and "GB" in huge.stderr, huge.stderr
        assert "Traceback" not in huge.stderr
    small = ["--train", "1000-1001", "--val", "3800-3800"]
    for argv, says in ((["--train", "1000-"], "expected seeds FIRST-LAST"),
                       ([*small, "-o", "/dev/null"], "not a regular file"),
                       ([*small, "-o", "/proc/x.npz"], "cannot write there")):
        got = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True,
                             timeout=120)
        assert got.returncode == 2 and says in got.stderr, (argv, got.stderr)
        assert "Traceback" not in got.stderr
    for argv, says in ((["--train", "250-300"], "seeds 1-280 are the held-out"),
                       (["--train", "5000-6000", "--val", "5500-5600"], "overlap"),
                       (["--train", "5000-6000", "--detector-seeds", "230-240"], "161-280 are the held-out"),
                       (["--train", "5000-6000", "--detector-seeds", "5990-6010"], "overlap the network")):
        got = run(*argv)
        assert got.returncode == 2 and says in got.stderr, (argv, got.stderr)
        assert "no such folder" in got.stderr
    sys.path.insert(0, str(script.parent))
    from train_ssl_net import memory_needed
    assert 2.0e9 < memory_needed(2900, 0) < memory_needed(2900, 1) < 10e9   # the shipped run: 7.7 GB
    # a validation room is held whole in float32 (measured: about 19 MB a room more)
    assert 15e6 < memory_needed(2, 1, n_val=2) - memory_needed(2, 1, n_val=1) < 25e6


def test_a_quiet_recording_gives_the_sounds_of_a_loud_one() -> None:
    """The chain has no absolute level in it: the same scene at 1e-20 or 1e-100 of the level
    gives the same sounds with both methods (the onset weights once had a fixed floor of 1e-30 on
    the power, which changed a quiet float recording's sounds)."""
    from ioi_fsm.perception.audio.detection import SourceDetector
    x = np.concatenate([plane_waves(ARR, [(40.0, 1.0)], FS * 2, seed=1),
                        plane_waves(ARR, [(-100.0, 1.0)], FS * 2, seed=2)], axis=1)
    for method, detector in (("learned", TalkerDetector), ("normmusic", SourceDetector)):
        loc = Localizer(ARR, method=method, sources=3)
        runs = []
        for scale in (0.5, 1e-20, 1e-100):
            loc.reset()
            runs.append([[(s["azimuth_deg"], s["power"]) for s in sounds]
                         for _t, sounds in locate_signal(x * scale, FS, loc, detector())])
        assert any(runs[0]) and runs[1] == runs[0] and runs[2] == runs[0], method
    # SRP-PHAT's spectrum and the spectral judge's probability have no level in them either
    from ioi_fsm.perception.audio.vad import SpectralVad
    srp = Localizer(ARR, method="srp")
    block = x[:, :4352]
    assert np.allclose(srp.spectrum(block * 1e-20), srp.spectrum(block), rtol=1e-9, atol=0)
    judge = SpectralVad(FS)
    assert math.isclose(judge.prob(block[0] * 1e-20), judge.prob(block[0]), rel_tol=1e-9)
