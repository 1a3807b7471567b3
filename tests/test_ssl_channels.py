"""A failed microphone (eq. C1, ``perception/audio/channels.py``): found from its level against
the array's, left out of the localization and the speech judge, taken back, reported by
``ioi ssl``; against a localizer built on the other microphones alone."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_ssl import FS, err, write_wav

from ioi_fsm.cli import main
from ioi_fsm.perception.audio.arrays import PRESETS, MicArray
from ioi_fsm.perception.audio.channels import ChannelWatch, mic_note, parse_channels
from ioi_fsm.perception.audio.detection import SourceDetector
from ioi_fsm.perception.audio.localizer import Localizer
from ioi_fsm.perception.audio.wav import locate_signal
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.io.trace import TraceReader
from ioi_fsm.perception.simulation.plane_waves import plane_waves

ARR = PRESETS["kinect7"]
BLOCK, HOP = 4352, 4096   # ioi ssl's blocks at 16 kHz: 16 frames of nfft 512, 16 hops apart


def levels(*db: float) -> np.ndarray:
    """A block's power per microphone at these levels (dB) against 1."""
    return 10.0 ** (np.asarray(db, dtype=float) / 10.0)


def test_a_microphone_far_from_the_median_for_four_blocks_is_left_out_and_taken_back() -> None:
    w = ChannelWatch(7, min_kept=4)
    dead = levels(0, 0.5, -0.5, -math.inf, 1, 0, -1)
    for k in range(3):
        assert w.observe(dead) == [] and w.out == frozenset(), k   # three blocks: not yet
    (e,) = w.observe(dead)
    assert (e.block, e.channel, e.action, e.why, e.level_db) == (3, 3, "left out", "silent", -math.inf)
    assert w.out == {3} and w.events == [e]
    # 10 dB below: between the bounds, nothing changes (a dead microphone's noise in a quiet room)
    for _ in range(10):
        assert w.observe(levels(0, 0, 0, -10, 0, 0, 0)) == []
    assert w.out == {3}
    for _ in range(3):
        assert w.observe(levels(0, 0, 0, -4, 0, 0, 0)) == []
    (back,) = w.observe(levels(0, 0, 0, -4, 0, 0, 0))
    assert (back.action, back.why, round(back.level_db, 3)) == ("taken back", "back", -4.0)
    assert w.out == frozenset()
    # a loud one: a block within 6 dB starts the count again, one in between (10 dB) holds it
    w.reset()
    loud = levels(0, 0, 25, 0, 0, 0, 0)
    for block in (loud, loud, loud, levels(0, 0, 3, 0, 0, 0, 0), loud, loud, levels(0, 0, 10, 0, 0, 0, 0),
                  loud):
        assert w.observe(block) == []
    (e,) = w.observe(loud)
    assert (e.channel, e.why, round(e.level_db, 3)) == (2, "loud", 25.0)
    # speech in bursts: a dead capsule 40 dB down in speech, 8 dB down in the pauses, is caught;
    # its level is the median of the blocks that decided (one of them without any power)
    w.reset()
    blocks = [levels(0, 0, 0, 0, 0, -40, 0), levels(0, 0, 0, 0, 0, -8, 0)] * 3
    assert [e for b in blocks for e in w.observe(b)] == []
    (e,) = w.observe(levels(0, 0, 0, 0, 0, -math.inf, 0))
    assert (e.channel, e.action, e.why, e.level_db) == (5, "left out", "quiet", -40.0)


def test_a_knock_an_array_that_hears_nothing_and_the_fewest_microphones() -> None:
    w = ChannelWatch(7, min_kept=4)
    knock = levels(30, 0, 0, 0, 0, 0, 0)
    for block in (knock, knock, knock, levels(0, 0, 0, 0, 0, 0, 0)) * 3:   # 0.75 s knocks
        assert w.observe(block) == []
    for _ in range(8):                               # digital silence everywhere: no verdict
        assert w.observe(np.zeros(7)) == []
    assert w.out == frozenset() and w.events == []
    # three of seven die at once; with min_kept 5 only two are left out, the third kept, and
    # left out when another comes back
    w = ChannelWatch(7, min_kept=5)
    three = levels(0, 0, 0, 0, -math.inf, -math.inf, -math.inf)
    events = [e for _ in range(4) for e in w.observe(three)]
    assert [(e.channel, e.action, e.because) for e in events] == [
        (4, "left out", ""), (5, "left out", ""), (6, "kept", "too few left")] and w.out == {4, 5}
    events = [e for _ in range(4) for e in w.observe(levels(0, 0, 0, 0, 0, -math.inf, -math.inf))]
    assert [(e.channel, e.action, e.because) for e in events] == [(4, "taken back", ""),
                                                                 (6, "left out", "another is back")]
    assert w.out == {5, 6}
    assert mic_note(2.0, events[1], 7) == (
        "at 2.00 s microphone 6, failed before (silent, no power while the others hear sound), is now left "
        "out of the localization (another is back)")
    # four of seven: the median is theirs, and nothing can be told (the module's text), but said
    w = ChannelWatch(7, min_kept=2)
    assert [e for _ in range(8) for e in w.observe(levels(0, 0, 0, *[-math.inf] * 4))] == []
    assert w.unjudged == 8
    # drop=False only reports, the failure and the return; fixed microphones are out from the
    # start and never judged
    w = ChannelWatch(7, drop=False, fixed=(5,))
    events = [e for _ in range(4) for e in w.observe(levels(0, -40, 0, 0, 0, -math.inf, 0))]
    assert [(e.channel, e.action, e.because) for e in events] == [(1, "kept", "--faulty-mics keep")]
    events = [e for _ in range(4) for e in w.observe(levels(0, -1, 0, 0, 0, -math.inf, 0))]
    assert [(e.channel, e.action) for e in events] == [(1, "recovered")] and w.out == {5}
    w.reset()
    assert w.out == {5} and w.events == [] and w.unjudged == 0


def test_a_localizer_with_a_microphone_left_out_is_one_built_on_the_others() -> None:
    """The sliced steering vectors and covariances against a localizer of the six microphones'
    own array, for each method; the learned method's band power scaled to the seven."""
    x = plane_waves(ARR, [(70.0, 1.0), (-130.0, 0.6)], BLOCK, seed=4, elevation=20.0)
    keep = [0, 1, 2, 4, 5, 6]
    six = MicArray("six", tuple(ARR.positions[c] for c in keep))
    for method in ("music", "normmusic", "srp"):
        kw = {"sources": 2} if method != "srp" else {}
        dropped = Localizer(ARR, method=method, drop_mics=(3,), **kw)
        alone = Localizer(six, method=method, elevations_deg=dropped.elevations,
                          freq_window=dropped.freq_window, freq_stride=dropped.freq_stride, **kw)
        assert dropped.channels_in_use == (0, 1, 2, 4, 5, 6)
        np.testing.assert_allclose(dropped.spectrum(x), alone.spectrum(x[keep]), rtol=1e-9, atol=1e-12)
    loc = Localizer(ARR, method="normmusic", sources=3, drop_mics=(3,))
    spec = np.fft.rfft(x[:, :512] * np.hanning(512), axis=1)[None][:, :, loc.bins]
    full = Localizer(ARR, method="normmusic", sources=3)
    np.testing.assert_allclose(loc.band_power(spec) * 6 / 7, Localizer(
        six, method="normmusic", sources=3, freq_window=loc.freq_window,
        freq_stride=loc.freq_stride).band_power(spec[:, keep]))
    assert not np.allclose(loc.band_power(spec), full.band_power(spec))


def test_a_dead_microphone_is_left_out_in_a_stream_and_the_sources_found_again() -> None:
    """Zeros on one microphone from the start: left out at the fourth block, after which the
    sources are those of a localizer without it from the start; the detector's per-direction
    floor starts again when the microphones change. Kept (faulty keep), it is reported only."""
    x = plane_waves(ARR, [(50.0, 1.0), (-120.0, 0.8)], FS * 4, seed=6, elevation=10.0)
    y = x.copy()
    y[4] = 0.0
    auto = Localizer(ARR, method="normmusic", sources=3)
    got = list(locate_signal(y, FS, auto, SourceDetector()))
    (e,) = auto.channel_events
    assert (e.block, e.channel, e.action, e.why) == (3, 4, "left out", "silent")
    fixed = Localizer(ARR, method="normmusic", sources=3, drop_mics=(4,))
    want = list(locate_signal(y, FS, fixed, SourceDetector()))
    assert fixed.channel_events == []
    # the same directions (the floor, started four blocks later, gives other evidence in dB)
    late = [[s["azimuth_deg"] for s in sounds] for _t, sounds in got[4:]]
    assert late == [[s["azimuth_deg"] for s in sounds] for _t, sounds in want[4:]] and all(late)
    assert all(any(err(s["azimuth_deg"], 50.0) <= 5 for s in sounds) for _t, sounds in got[8:])
    kept = Localizer(ARR, method="normmusic", sources=3, faulty="keep")
    list(locate_signal(y, FS, kept, SourceDetector()))
    assert [(e.channel, e.action) for e in kept.channel_events] == [(4, "kept")]
    assert kept.channels_in_use == tuple(range(7))
    # a new stream: every microphone in use again, nothing reported
    auto.reset()
    assert auto.channels_in_use == tuple(range(7)) and auto.channel_events == []


def test_equal_and_unequal_gains_leave_every_microphone_in() -> None:
    """A 3 dB spread of gains (more than MEMS parts' 1 dB) is far from the 20 dB of a failure,
    and a tone on one microphone 20 dB above its level fills one group of eq. C1's (over the
    whole band, it is 24 dB above the others: a failure, if the groups were not taken apart)."""
    x = plane_waves(ARR, [(10.0, 1.0)], FS * 3, seed=2, elevation=30.0)
    gains = 10 ** (np.array([3.0, -3.0, 1.5, -2.5, 2.5, 0.0, -1.0]) / 20)
    tone = x * gains[:, None]
    t = np.arange(x.shape[1]) / FS
    tone[2] += math.sqrt(2) * float(x[2].std()) * 10.0 * np.sin(2 * np.pi * 1000.3 * t)
    loc = Localizer(ARR, method="normmusic", sources=3)
    spec = np.fft.rfft(tone[:, :512] * np.hanning(512), axis=1)[:, loc.bins]
    band = (np.abs(spec) ** 2).sum(axis=1)
    assert 10 * np.log10(band[2] / np.median(band)) > 20.0      # the broadband level: a failure
    for y in (x, x * gains[:, None], tone):
        loc = Localizer(ARR, method="normmusic", sources=3)
        assert any(any(err(s["azimuth_deg"], 10.0) <= 5 for s in sounds)
                   for _t, sounds in locate_signal(y, FS, loc, SourceDetector()))
        assert loc.channel_events == []


def test_the_options_refuse_what_cannot_be() -> None:
    with pytest.raises(SettingError, match="faulty must be one of drop, keep"):
        Localizer(ARR, faulty="auto")
    for bad in ((7,), (1, 1), (-1,), (True,)):
        with pytest.raises(SettingError, match="drop_mics must be distinct microphone numbers 0-6"):
            Localizer(ARR, drop_mics=bad)
    for bad in (2, np.int64(2), None, "3"):
        with pytest.raises(SettingError, match="drop_mics must be a sequence of microphone numbers"):
            Localizer(ARR, drop_mics=bad)  # type: ignore[arg-type]
    assert Localizer(ARR, drop_mics=[6, np.int64(1)]).drop_mics == (1, 6)
    loc = Localizer(ARR, method="normmusic", sources=3, drop_mics=(0,))
    for shape in ((16, 5, 103), (16, 103)):
        with pytest.raises(SettingError, match="expected STFT frames .* of the array's 7 microphones or of "
                           "the 6 in use"):
            loc.spectrum_stft(np.zeros(shape, dtype=complex))
    with pytest.raises(SettingError, match="leave 2: the localizer needs three"):
        Localizer(ARR, sources=3, drop_mics=(0, 1, 2, 3, 4))
    with pytest.raises(SettingError, match="learned method reads spectra of 3 sources and needs 5"):
        Localizer(ARR, method="learned", drop_mics=(0, 1, 2))
    # MUSIC's K with microphones left out: at most those in use less two
    assert Localizer(ARR, sources=3, drop_mics=(0, 1, 2, 3)).sources_in_use == 1
    assert Localizer(ARR, sources=3, drop_mics=(0, 1)).sources_in_use == 3
    assert parse_channels("3, 5", 7) == (3, 5)
    for text, said in (("9", "channel 9 does not exist"), ("a", "expected channel numbers"),
                       ("2,2", "listed twice"), ("", "expected channel numbers"),
                       ("\u00b3", "expected channel numbers"), ("\uff10", "expected channel numbers"),
                       ("\u0663", "expected channel numbers")):
        with pytest.raises(SettingError, match=said):
            parse_channels(text, 7)
    with pytest.raises(SettingError, match="0 < back_db < limit_db"):
        ChannelWatch(7, back_db=30.0)


def test_ioi_ssl_notes_a_dead_microphone_and_records_it(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    x = plane_waves(ARR, [(-60.0, 1.0)], FS * 3, seed=8, elevation=20.0)
    x[2] = 0.0
    wav, out = tmp_path / "dead.wav", tmp_path / "dead.jsonl"
    write_wav(wav, x)
    assert main(["ssl", str(wav), "-o", str(out), "--vad", "none", "--json"]) == 0
    cap = capsys.readouterr()
    assert "ioi ssl: note: at 0.90 s microphone 2 of 0-6 has failed, silent (no power while the others " \
           "hear sound): it is left out of the localization" in cap.err
    summary = json.loads(cap.out)
    assert summary["microphones"] == [{"t": 0.904, "channel": 2, "action": "left out", "why": "silent",
                                       "level_db": None, "because": None}]
    assert summary["microphones_in_use"] == [0, 1, 3, 4, 5, 6]
    assert any("1 microphone event (in use at the end: 0, 1, 3, 4, 5, 6" in n for n in summary["notes"])
    reader = TraceReader(out)
    frames = list(reader)
    assert reader.meta["faulty_mics"] == "drop" and reader.meta["drop_mics"] == []
    assert any(err(s.azimuth_deg, -60.0) <= 5 for _t, _p, ss in frames[4:] for s in ss)
    assert main(["ssl", str(wav), "-o", str(out), "--vad", "none", "--faulty-mics", "keep", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [m["action"] for m in summary["microphones"]] == ["kept"]
    assert summary["microphones_in_use"] == list(range(7))
    assert main(["ssl", str(wav), "-o", str(out), "--vad", "none", "--drop-mics", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    reader = TraceReader(out)
    assert summary["microphones"] == [] and list(reader) and reader.meta["drop_mics"] == [2]
    # four left out: the default K is that of the three left (1), not the array's 3
    assert main(["ssl", str(wav), "-o", str(out), "--vad", "none", "--drop-mics", "3,0,1,2"]) == 0
    reader = TraceReader(out)
    assert list(reader) and reader.meta["drop_mics"] == [0, 1, 2, 3] and reader.meta["sources"] == 1
    for bad, said in (("7", "channel 7 does not exist"), ("0,1,2,3,4", "leaves 2 of 7 microphones"),
                      ("\u00b3", "expected channel numbers"), ("0,1,2 --sources 3", "at most 2"),
                      ("0,1,2 --method learned", "at least 5 are needed")):
        out.unlink(missing_ok=True)
        assert main(["ssl", str(wav), "-o", str(out), "--drop-mics", *bad.split()]) == 2
        cap = capsys.readouterr()
        assert said in cap.err and "--drop-mics" in cap.err and "Traceback" not in cap.err
        assert not out.exists()


def test_the_note_says_what_happened() -> None:
    from ioi_fsm.perception.audio.channels import ChannelEvent
    assert mic_note(3.2, ChannelEvent(12, 5, "left out", "loud", 24.26), 7) == (
        "at 3.20 s microphone 5 of 0-6 has failed, loud (+24.3 dB against the array's median): it is left "
        "out of the localization")
    assert mic_note(9.0, ChannelEvent(30, 5, "taken back", "back", -1.0), 7).startswith(
        "at 9.00 s microphone 5 is back (-1.0 dB")


def test_a_four_microphone_array_leaves_a_dead_one_out_with_one_source_fewer() -> None:
    """ReSpeaker 4 at its default K of 2: a dead microphone is left out and K becomes 1 (three
    microphones, a noise subspace of two), without phantom sources; kept (keep), it is not."""
    arr = PRESETS["respeaker4"]
    x = plane_waves(arr, [(-30.0, 1.0)], FS * 3, seed=5)
    x[1] = 0.0
    loc = Localizer(arr, method="normmusic", sources=2)
    got = list(locate_signal(x, FS, loc, SourceDetector()))
    assert [(e.channel, e.action) for e in loc.channel_events] == [(1, "left out")]
    assert loc.sources_in_use == 1 and loc.channels_in_use == (0, 2, 3)
    assert all(len(sounds) <= 1 and all(err(s["azimuth_deg"], -30.0) <= 5 for s in sounds)
               for _t, sounds in got[4:]) and any(sounds for _t, sounds in got[4:])


def test_a_dead_capsule_stays_out_through_a_quiet_rooms_pauses() -> None:
    """Recovery counts only blocks the array hears within 20 dB of those that failed the
    microphone: in a pause 40 dB down, a dead capsule's own noise, as loud as the room's, does
    not bring it back; a block as loud as the talk does (when the microphone is repaired)."""
    w = ChannelWatch(7, min_kept=5)
    talk, pause = 1.0, 1e-4
    dead_in_talk = np.array([talk] * 7)
    dead_in_talk[3] = talk * 1e-4
    for _ in range(4):
        w.observe(dead_in_talk)
    assert w.out == {3}
    for _ in range(10):                  # the pause: every microphone at the room's noise
        assert w.observe(np.full(7, pause)) == []
    assert w.out == {3}
    (e,) = [e for _ in range(4) for e in w.observe(np.full(7, talk))]
    assert e.action == "taken back" and w.out == frozenset()


def test_the_detector_keeps_a_floor_for_each_set_of_microphones() -> None:
    """The adaptive detector learns its floor anew for microphones it has not localized with,
    and takes it up where it left it for a set it has (a microphone that drops out and comes
    back does not restart it each time)."""
    from types import SimpleNamespace
    loc = Localizer(ARR, method="normmusic", sources=3)
    det = SourceDetector()
    spec = np.ones((len(loc.elevations), len(loc.azimuths)))
    view = SimpleNamespace(azimuths=loc.azimuths, elevations=loc.elevations, azimuth_step_deg=1.0,
                           channels_in_use=tuple(range(7)))
    for t in range(5):
        det.observe(0.256 * t, spec * (1 + t), view)
    seven = det.floor.copy()
    view.channels_in_use = (0, 1, 2, 4, 5, 6)
    det.observe(1.5, spec * 3, view)
    assert np.allclose(det.floor, 3.0)          # new microphones: a floor from this block
    view.channels_in_use = tuple(range(7))
    det.observe(1.8, spec * 5, view)             # the seven again: their floor, one block on
    a_up = math.exp(-0.3 / det.params.tau_up_s)
    assert np.all(seven < 5.0)
    np.testing.assert_allclose(det.floor, a_up * seven + (1 - a_up) * 5.0)
