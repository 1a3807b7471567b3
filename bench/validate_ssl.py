"""Validation and benchmark of ioi_fsm.perception.audio against pyroomacoustics' DOA algorithms.

On clips simulated with pyroomacoustics' image-source method (shoebox 6 x 5 x 2.7 m, RT60
0.3 s, white sensor noise at SNR 20 dB, the Azure Kinect 7-mic array, 16 kHz, STFT 512,
blocks of 16 frames, band 300-3500 Hz, 1 deg azimuth grid), both implementations see the
same STFT blocks:

  A. a single speaker (1.5-2.2 m away, random azimuths): azimuth error per speech block;
  B. a speaker and a radio that plays throughout (2 sources asked for): the share of speech
     blocks with a peak within 10 deg of the speaker;
  C. two speakers 120 deg apart talking at once (2 sources): both found within 10 deg.

Then the time per block of this MUSIC and of pyroomacoustics' MUSIC, side by side on the
same blocks and grid, and this MUSIC's real-time factor on one core (STFT included).
Targets: A mean error <= 3 deg and B >= 90 % with the default method of ``ioi ssl``
(NormMUSIC); a real-time factor <= 0.02 and >= 3x faster than pyroomacoustics' MUSIC.
Speech is espeak-ng's when installed (``make`` installs it as root), otherwise a
speech-like signal (printed). Usage: python bench/validate_ssl.py [--trials N] [--json]

With ``--family N`` it validates on N rooms of the family instead
(``perception.simulation.room_family``; seeds from ``--first-seed``, default 1: seeds 101-120
are kept for tuning): RT60 0.2-0.9 s, SNR 0-30 dB, 1-3 speakers and 0-2 silent persons 1-4 m
away at seated and standing heights, a radio, a talking TV, a fan or nothing. Per method, over
the speech blocks of each room (means +- sd over rooms): the share of (block, active speaker)
pairs with a reported source within 10 deg (recall; also in the rooms with a radio or a TV),
the share of reported sources within 10 deg of an active speaker (precision), the mean error
of the hits, and the share of blocks, speech or not, with a source within 10 deg of a person
who is silent in that block (a silent person, or a speaker between turns, below 5 % of their
talking level) and of no active source (a speaker talking, or the interferer): what would
give a silent person the speech cue s; and, for the default and the learned method, where those
come from: the share of the blocks just after a speaker's last talking block with such a
source at that speaker, and of the blocks of rooms with a silent person with one at that
person. The methods: ``ioi ssl`` as it reports with its
defaults (localization, then the adaptive detector of ``perception.audio.detection``); the same
without the onset weighting, with flat bins, without the frequency smoothing, steered at
elevation 0 alone, or with sources that take the miss ratio when no peak is near them
(``follow_db`` off; each paired over the rooms against the defaults); ``--method learned``
(the network of ``perception/audio/learned.py`` and its talker detector, paired against the
default and against NormMUSIC, and timed with and without the first speech judge); the same with the
earlier prominence threshold and tracker (``--detector threshold``); its localizer's
peaks alone, asked for the true number of active sources (speakers and interferer) in each
block; and pyroomacoustics' NormMUSIC, SRP-PHAT and MUSIC on the same STFT blocks, asked for
the same number (NormMUSIC timed, for the speed ratio; the other two not). ``--net FILE``
gives the learned rows another network (one that ``bench/train_ssl_net.py`` wrote) and the
detector's ``on`` and ``keep`` it carries.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from dataclasses import replace

# on one core, as the targets say: numpy's BLAS would otherwise spread the learned method's and
# pyroomacoustics' matrix products over a second one, which process time counts twice
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from ioi_fsm.cli import strict_json
from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.localizer import Localizer, peaks, stft_block
from ioi_fsm.perception.errors import SettingError
from ioi_fsm.perception.simulation.rooms import room_recording, speech

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ssl_scores import auroc, err, score_room, speech_labels  # noqa: E402

FS, NFFT, BLOCK = 16000, 512, 16
DEFAULT = "normmusic"  # the default method of `ioi ssl`
ONSET = "normmusic onset"  # NormMUSIC with the onset weighting (eq. S1'), the default of `ioi ssl`
BAND = (300.0, 3500.0)


def at(az_deg: float, dist: float, dz: float = 0.3) -> tuple[float, float, float]:
    a = math.radians(az_deg)
    return dist * math.cos(a), dist * math.sin(a), dz


def blocks(x: np.ndarray, dry: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """STFT blocks of a recording, each with whether the (dry) speech is active in it."""
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    out = []
    level = np.sqrt(np.mean(dry ** 2))
    for start in range(0, x.shape[1] - size, BLOCK * hop):
        seg = dry[start:start + size] if start + size <= len(dry) else dry[start:]
        active = bool(seg.size and np.sqrt(np.mean(seg ** 2)) > 0.5 * level)
        out.append((stft_block(x[:, start:start + size], NFFT), active))
    return out


def family(n: int, first: int, json_out: bool, net_file: str | None = None) -> int:
    """The validation over rooms of the family (see the module's text)."""
    import pyroomacoustics as pra

    from ioi_fsm.perception.audio.detection import SUBSPACE, DetectorParams, SourceDetector
    from ioi_fsm.perception.audio.learned import DoaNet, TalkerDetector
    from ioi_fsm.perception.audio.tracker import DEFAULT_THRESHOLD_DB, SourceTracker
    from ioi_fsm.perception.audio.vad import make_vad, silero_available
    from ioi_fsm.perception.audio.wav import locate_signal
    from ioi_fsm.perception.simulation.room_family import active_blocks, draw_room, render_room

    say = (lambda *a: None) if json_out else print
    arr = PRESETS["kinect7"]
    grid = np.radians(np.arange(360.0))
    hop = NFFT // 2
    size = NFFT + (BLOCK - 1) * hop
    per_room: dict[str, list[dict[str, float]]] = {"ioi ssl (adaptive)": [], "ioi ssl unweighted": [],
                                                   "ioi ssl bins flat": [], "ioi ssl unsmoothed": [],
                                                   "ioi ssl elevation 0": [], "ioi ssl follow off": [],
                                                   "ioi ssl --method learned": [],
                                                   "ioi ssl (threshold)": [],
                                                   "ioi ssl peaks (oracle k)": [],
                                                   "pra normmusic (oracle k)": [],
                                                   "pra srp-phat (oracle k)": [], "pra music (oracle k)": []}
    kinds, rooms = set(), []
    chain_cpu = audio_s = pra_cpu = learned_cpu = learned_vad_cpu = 0.0
    chain_blocks = pra_blocks = 0
    vads = ["silero", "spectral"] if silero_available() else ["spectral"]
    vad_cpu = {v: 0.0 for v in vads}
    vad_objs = {v: make_vad(v, FS) for v in vads}   # loaded once, outside the timing
    speech_rows: dict[str, list[list[tuple[float, bool]]]] = {v: [] for v in vads}
    net = DoaNet.load(net_file)          # the bundled network unless --net; loaded once
    chosen = TalkerDetector.for_net(net)    # its detector's on and keep (checked before any room)
    say(f"the learned method's network: {net.meta['file']} (on {chosen.on}, keep {chosen.keep})")
    for seed in range(first, first + n):
        scene = draw_room(seed)
        x, dry, kind = render_room(scene, arr.xyz, fs=FS)
        kinds.add(kind)
        rooms.append(scene)
        starts = list(range(0, x.shape[1] - size + 1, BLOCK * hop))
        active = active_blocks(dry, starts, size)
        audible = active_blocks(dry, starts, size, above=0.05)
        # the threshold detector with K = 2, as it was chosen; the adaptive one with its K
        loc2 = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=2, bin_weighting="flat",
                         freq_window=1, freq_stride=1, elevations_deg=(0.0,))
        tracker = SourceTracker(threshold_db=DEFAULT_THRESHOLD_DB[DEFAULT])
        ours = [[s["azimuth_deg"] for s in sounds] for _t, sounds in locate_signal(x, FS, loc2, tracker)]
        loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE)
        t0 = time.process_time()
        adaptive = [[s["azimuth_deg"] for s in sounds]
                    for _t, sounds in locate_signal(x, FS, loc, SourceDetector())]
        chain_cpu += time.process_time() - t0
        flat = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE, weighting="none")
        unweighted = [[s["azimuth_deg"] for s in sounds]
                      for _t, sounds in locate_signal(x, FS, flat, SourceDetector())]
        flat_bins = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE,
                              bin_weighting="flat")
        bins_flat = [[s["azimuth_deg"] for s in sounds]
                     for _t, sounds in locate_signal(x, FS, flat_bins, SourceDetector())]
        whole = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE,
                          freq_window=1, freq_stride=1)
        unsmoothed = [[s["azimuth_deg"] for s in sounds]
                      for _t, sounds in locate_signal(x, FS, whole, SourceDetector())]
        level = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=SUBSPACE,
                          elevations_deg=(0.0,))
        at_zero = [[s["azimuth_deg"] for s in sounds]
                   for _t, sounds in locate_signal(x, FS, level, SourceDetector())]
        no_follow = [[s["azimuth_deg"] for s in sounds]
                     for _t, sounds in locate_signal(x, FS, loc, SourceDetector(replace(DetectorParams(),
                                                                                        follow_db=None)))]
        net_loc = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="learned", sources=SUBSPACE, net=net)
        t0 = time.process_time()
        by_net = [[s["azimuth_deg"] for s in sounds]
                  for _t, sounds in locate_signal(x, FS, net_loc, TalkerDetector.for_net(net))]
        learned_cpu += time.process_time() - t0
        net_loc.reset()
        t0 = time.process_time()
        for _t, _sounds in locate_signal(x, FS, net_loc, TalkerDetector.for_net(net), vad=vad_objs[vads[0]]):
            pass
        learned_vad_cpu += time.process_time() - t0
        chain_blocks += len(adaptive)
        audio_s += x.shape[1] / FS
        for name in vads:
            t0 = time.process_time()
            located = locate_signal(x, FS, loc, SourceDetector(), vad=vad_objs[name])
            judged = [sounds for _t, sounds in located]
            vad_cpu[name] += time.process_time() - t0
            speech_rows[name].append(speech_labels(scene, active, judged))
        interferer = [s for s in scene.sources if s.kind in ("radio", "tv", "fan")]
        theirs, peaks_k, srp, music = [], [], [], []
        for start, act in zip(starts, active):
            k = sum(act) + len(interferer)
            if k == 0:
                for out in (theirs, peaks_k, srp, music):
                    out.append([])
                continue
            loc_k = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=DEFAULT, sources=min(k, 6))
            peaks_k.append([p[0] for p in peaks(loc_k.spectrum(x[:, start:start + size]), loc_k.azimuths, k,
                                                elevations=loc_k.elevations)])
            spec = stft_block(x[:, start:start + size], NFFT)
            t0 = time.process_time()
            doa = pra.doa.algorithms["NormMUSIC"](arr.xyz.T, FS, NFFT, c=343.0, num_src=k, azimuth=grid)
            doa.locate_sources(spec.transpose(1, 2, 0), num_src=k, freq_range=list(BAND))
            pra_cpu += time.process_time() - t0
            pra_blocks += 1
            theirs.append([math.degrees(a) for a in np.atleast_1d(doa.azimuth_recon)])
            for alg, out in (("SRP", srp), ("MUSIC", music)):   # the other methods, untimed
                other = pra.doa.algorithms[alg](arr.xyz.T, FS, NFFT, c=343.0, num_src=k, azimuth=grid)
                other.locate_sources(spec.transpose(1, 2, 0), num_src=k, freq_range=list(BAND))
                out.append([math.degrees(a) for a in np.atleast_1d(other.azimuth_recon)])
        for name, found in (("ioi ssl (adaptive)", adaptive), ("ioi ssl unweighted", unweighted),
                            ("ioi ssl bins flat", bins_flat), ("ioi ssl unsmoothed", unsmoothed),
                            ("ioi ssl elevation 0", at_zero), ("ioi ssl follow off", no_follow),
                            ("ioi ssl --method learned", by_net), ("ioi ssl (threshold)", ours),
                            ("ioi ssl peaks (oracle k)", peaks_k),
                            ("pra normmusic (oracle k)", theirs), ("pra srp-phat (oracle k)", srp),
                            ("pra music (oracle k)", music)):
            per_room[name].append(score_room(scene, active, audible, found))
    say(f"room family, seeds {first}-{first + n - 1} ({n} rooms), speech: {', '.join(sorted(kinds))}")
    say(f"   {'':26}{'recall':>14}{'radio/TV':>14}{'precision':>14}{'error':>12}{'silent':>12}")
    summary: dict[str, dict[str, tuple[float, float, int]]] = {}
    for name, rows in per_room.items():
        summary[name] = {}
        for key in ("recall", "recall_interfered", "precision", "error_deg", "silent_false",
                    "after_turn_false", "silent_person_false"):
            vals = [r[key] for r in rows if not math.isnan(r[key])]
            summary[name][key] = (statistics.fmean(vals) if vals else math.nan,
                                  statistics.stdev(vals) if len(vals) > 1 else math.nan, len(vals))
        m = summary[name]
        say(f"   {name:26}" + "".join(f"{100 * m[k][0]:>7.1f}+-{100 * m[k][1]:<4.1f}%"
                                        for k in ("recall", "recall_interfered", "precision"))
            + f"{m['error_deg'][0]:>7.2f}+-{m['error_deg'][1]:<4.1f}"
            + f"{100 * m['silent_false'][0]:>6.1f}+-{100 * m['silent_false'][1]:<4.1f}%")
    n_tv = summary["ioi ssl (adaptive)"]["recall_interfered"][2]
    say(f"   (radio/TV: the {n_tv} rooms with a radio or a TV; "
        "error: degrees, over hits; silent: blocks with a source near a silent person only)")
    for name in ("ioi ssl (adaptive)", "ioi ssl --method learned"):
        m = summary[name]
        say(f"   {name}: a source near a speaker in the block after their last talking one in "
            f"{100 * m['after_turn_false'][0]:.1f} % of such blocks, near a silent person in "
            f"{100 * m['silent_person_false'][0]:.1f} % of the blocks of rooms with one")
    paired = {}
    for a_name, b_name in (("ioi ssl peaks (oracle k)", "pra normmusic (oracle k)"),
                           ("ioi ssl (adaptive)", "ioi ssl unweighted"),
                           ("ioi ssl (adaptive)", "ioi ssl bins flat"),
                           ("ioi ssl (adaptive)", "ioi ssl unsmoothed"),
                           ("ioi ssl (adaptive)", "ioi ssl elevation 0"),
                           ("ioi ssl (adaptive)", "ioi ssl follow off"),
                           ("ioi ssl (adaptive)", "pra normmusic (oracle k)"),
                           ("ioi ssl --method learned", "ioi ssl (adaptive)"),
                           ("ioi ssl --method learned", "pra normmusic (oracle k)")):
        d = [ra["recall"] - rb["recall"] for ra, rb in zip(per_room[a_name], per_room[b_name])
             if not (math.isnan(ra["recall"]) or math.isnan(rb["recall"]))]
        paired[f"{a_name} - {b_name}"] = {"mean": statistics.fmean(d) if d else math.nan,
                                          "sd": statistics.stdev(d) if len(d) > 1 else math.nan,
                                          "rooms": len(d), "better": sum(v > 0 for v in d),
                                          "worse": sum(v < 0 for v in d)}
        p_ = paired[f"{a_name} - {b_name}"]
        say(f"   paired over rooms, recall of {a_name} minus {b_name}: {100 * p_['mean']:+.1f} +- "
            f"{100 * p_['sd']:.1f} points; higher in {p_['better']}, lower in {p_['worse']} of {p_['rooms']}")
    rtf = chain_cpu / audio_s
    say(f"real-time factor of ioi ssl's chain (STFT, NormMUSIC, adaptive detection), one core: {rtf:.4f}")
    learned_rtf, learned_vad_rtf = learned_cpu / audio_s, learned_vad_cpu / audio_s
    say(f"real-time factor with --method learned (STFT, NormMUSIC's bands, the network, its detector): "
        f"{learned_rtf:.4f}; with {vads[0]}: {learned_vad_rtf:.4f}")
    ours_ms, theirs_ms = 1000 * chain_cpu / chain_blocks, 1000 * pra_cpu / max(pra_blocks, 1)
    say(f"per block: ioi ssl's chain {ours_ms:.2f} ms (its STFT included), pyroomacoustics NormMUSIC "
        f"{theirs_ms:.2f} ms (given the STFT and the number of sources): {theirs_ms / ours_ms:.1f}x")
    speech_summary = {}
    for name in vads:
        aucs = [a for a in (auroc(r) for r in speech_rows[name]) if not math.isnan(a)]
        pooled = auroc([p for r in speech_rows[name] for p in r])
        n_sp = sum(lab for r in speech_rows[name] for _p, lab in r)
        n_ns = sum(not lab for r in speech_rows[name] for _p, lab in r)
        speech_summary[name] = {"auroc_mean": statistics.fmean(aucs) if aucs else math.nan,
                                "auroc_sd": statistics.stdev(aucs) if len(aucs) > 1 else math.nan,
                                "rooms": len(aucs), "pooled_auroc": pooled, "speech": n_sp, "other": n_ns,
                                "rtf": vad_cpu[name] / audio_s}
        m = speech_summary[name]
        say(f"speech_prob ({name}): AUROC speech (a talking speaker or TV) against radio or fan "
            f"{m['auroc_mean']:.3f} +- {m['auroc_sd']:.3f} over {m['rooms']} rooms with both "
            f"(pooled {pooled:.3f}; {n_sp} speech and {n_ns} other sources); chain with it: "
            f"real-time factor {m['rtf']:.4f}")
    ours_m, pra_m = summary["ioi ssl (adaptive)"], summary["pra normmusic (oracle k)"]
    ok = {"recall_ge_90": ours_m["recall"][0] >= 0.9,
          "interfered_ge_85": ours_m["recall_interfered"][0] >= 0.85,
          "at_least_normmusic": ours_m["recall"][0] >= pra_m["recall"][0],
          "silent_le_5": ours_m["silent_false"][0] <= 0.05,
          "ratio_ge_3": theirs_ms / ours_ms >= 3.0,
          "rtf_with_vad_le_0.02": speech_summary[vads[0]]["rtf"] <= 0.02}
    say("targets: " + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in ok.items()))
    if json_out:
        out = {"signal": sorted(kinds), "seeds": [first, first + n - 1], "rooms": per_room,
               "summary": summary, "paired": paired, "rtf": rtf, "speech": speech_summary,
               "learned_rtf": {"chain": learned_rtf, vads[0]: learned_vad_rtf},
               "net": {"file": net.meta["file"], "on": chosen.on, "keep": chosen.keep},
               "ms_per_block": {"ours": ours_ms, "pra_normmusic": theirs_ms}, "targets": ok}
        print(json.dumps(strict_json(out)))  # NaN (a figure with no rooms to it) as null
    return 0 if all(ok.values()) else 1


def _rooms(text: str) -> int:
    """--family's N: a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=12, help="simulated clips per scenario")
    ap.add_argument("--block", type=int, default=16, help="STFT frames per block (default 16)")
    ap.add_argument("--family", type=_rooms, metavar="N", help="validate on N rooms of the family instead")
    ap.add_argument("--first-seed", type=int, default=1, help="the family's first room seed (default 1)")
    ap.add_argument("--net", metavar="FILE", help="with --family: the learned rows with this network "
                    "(bench/train_ssl_net.py's; default the bundled one) and the detector it carries")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.net and not args.family:
        ap.error("--net is for the family's validation (--family N)")
    if args.family:
        try:
            return family(args.family, args.first_seed, args.json, args.net)
        except SettingError as exc:
            print(f"validate_ssl: --net: {exc}", file=sys.stderr)
            return 2
    global BLOCK  # noqa: PLW0603 - the block length of this run, read by blocks()
    BLOCK = args.block
    import pyroomacoustics as pra

    say = (lambda *a: None) if args.json else print
    arr = PRESETS["kinect7"]
    rng = np.random.default_rng(1)
    kinds = set()
    # eq. S1 and S4 (unweighted frames and bins, no frequency smoothing) for the side-by-side
    # with pyroomacoustics, which does none of them; and the default of ioi ssl, NormMUSIC with
    # the onset weighting (eq. S1'), the bins' SNR weighting (eq. S4') and the smoothing (S6)
    plain = {"weighting": "none", "bin_weighting": "flat", "freq_window": 1, "freq_stride": 1}
    ours = {m: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=m, sources=1, **plain)  # type: ignore[arg-type]
            for m in ("music", "normmusic", "srp")}
    ours2 = {m: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=m, sources=2, **plain)  # type: ignore[arg-type]
             for m in ("music", "normmusic", "srp")}
    ours[ONSET] = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="normmusic", sources=1)
    ours2[ONSET] = Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method="normmusic", sources=2)
    grid = np.radians(np.arange(360.0))
    pra_names = {"music": "MUSIC", "normmusic": "NormMUSIC", "srp": "SRP"}

    def pra_locate(name: str, spec: np.ndarray, k: int) -> list[float]:
        doa = pra.doa.algorithms[name](arr.xyz.T, FS, NFFT, c=343.0, num_src=k, azimuth=grid)
        doa.locate_sources(spec.transpose(1, 2, 0), num_src=k, freq_range=list(BAND))
        return [math.degrees(a) % 360.0 for a in np.atleast_1d(doa.azimuth_recon)]

    def our_locate(loc: Localizer, spec: np.ndarray, k: int) -> list[float]:
        return [p[0] for p in peaks(loc.spectrum_stft(spec[:, :, loc.bins]), loc.azimuths, k,
                                    elevations=loc.elevations)]

    results: dict[str, dict[str, float]] = {}
    # A: a single speaker
    errors: dict[str, list[float]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in pra_names}
    timing_blocks = []
    for trial in range(args.trials):
        az = float(rng.uniform(-180, 180))
        sig, kind = speech(3.0, FS, seed=trial)
        kinds.add(kind)
        x = room_recording(arr.xyz, [(at(az, float(rng.uniform(1.5, 2.2))), sig)], fs=FS, seed=trial)
        for spec, active in blocks(x, sig):
            if not active:
                continue
            timing_blocks.append(spec)
            for m, loc in ours.items():
                errors[f"ours {m}"].append(err(our_locate(loc, spec, 1)[0], az))
                if m in pra_names:
                    errors[f"pra {m}"].append(err(pra_locate(pra_names[m], spec, 1)[0], az))
    for name, e in errors.items():
        s = sorted(e)
        results[f"A {name}"] = {"blocks": len(e), "mean_deg": statistics.fmean(e),
                                "p90_deg": s[int(0.9 * (len(s) - 1))],
                                **{f"within_{d}": sum(v <= d for v in e) / len(e) for d in (5, 10, 15)}}
    # B: a speaker and a radio playing throughout
    hits: dict[str, list[bool]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in pra_names}
    radio_az = 60.0
    for trial in range(args.trials):
        az = float(rng.uniform(-180, 180))
        while err(az, radio_az) < 40:
            az = float(rng.uniform(-180, 180))
        sig, _kind = speech(3.0, FS, seed=100 + trial)
        radio, _ = speech(3.0, FS, seed=500 + trial)
        x = room_recording(arr.xyz, [(at(az, 2.0), sig), (at(radio_az, 2.2, 0.0), 0.8 * radio)], fs=FS,
                           seed=trial)
        for spec, active in blocks(x, sig):
            if not active:
                continue
            for m, loc in ours2.items():
                hits[f"ours {m}"].append(min(err(a, az) for a in our_locate(loc, spec, 2)) <= 10)
                if m in pra_names:
                    hits[f"pra {m}"].append(min(err(a, az) for a in pra_locate(pra_names[m], spec, 2)) <= 10)
    for name, h in hits.items():
        results[f"B {name}"] = {"blocks": len(h), "speaker_within_10": sum(h) / len(h)}
    # C: two speakers 120 deg apart
    both: dict[str, list[bool]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in pra_names}
    for trial in range(args.trials):
        a1 = float(rng.uniform(-180, 180))
        a2 = a1 + 120.0
        s1, _ = speech(3.0, FS, seed=200 + trial)
        s2, _ = speech(3.0, FS, seed=300 + trial)
        x = room_recording(arr.xyz, [(at(a1, 2.0), s1), (at(a2, 2.0), s2)], fs=FS, seed=trial)
        for spec, active in blocks(x, s1 + s2):
            if not active:
                continue
            for m, loc in ours2.items():
                found = our_locate(loc, spec, 2)
                both[f"ours {m}"].append(all(min(err(f, a) for f in found) <= 10 for a in (a1, a2)))
                if m in pra_names:
                    found = pra_locate(pra_names[m], spec, 2)
                    both[f"pra {m}"].append(all(min(err(f, a) for f in found) <= 10 for a in (a1, a2)))
    for name, b in both.items():
        results[f"C {name}"] = {"blocks": len(b), "both_within_10": sum(b) / len(b)}

    # speed, side by side on the same blocks
    bench = timing_blocks[:120]
    loc = ours["music"]
    t0 = time.process_time()
    for spec in bench:
        our_locate(loc, spec, 1)
    t_ours = (time.process_time() - t0) / len(bench)
    t0 = time.process_time()
    for spec in bench:
        pra_locate("MUSIC", spec, 1)
    t_pra = (time.process_time() - t0) / len(bench)
    block_s = (NFFT + (BLOCK - 1) * NFFT // 2) / FS
    raw = np.random.default_rng(0).standard_normal((7, int(block_s * FS)))
    t0 = time.process_time()
    for _ in range(100):
        peaks(loc.spectrum(raw), loc.azimuths, 1, elevations=loc.elevations)
    t_full = (time.process_time() - t0) / 100
    speed = {"ours_music_ms_per_block": 1000 * t_ours, "pra_music_ms_per_block": 1000 * t_pra,
             "ratio": t_pra / t_ours, "rtf_with_stft": t_full / block_s, "block_s": block_s}

    say(f"speech signal: {', '.join(sorted(kinds))}; {args.trials} clips per scenario; RT60 0.3 s, SNR 20 dB")
    say("A. single speaker: azimuth error over speech blocks")
    say(f"   {'':22}{'blocks':>7}{'mean':>8}{'p90':>8}{'<=5':>8}{'<=10':>8}{'<=15':>8}")
    for name in errors:
        r = results[f"A {name}"]
        say(f"   {name:22}{r['blocks']:>7}{r['mean_deg']:>7.2f}°{r['p90_deg']:>7.1f}°"
            f"{100 * r['within_5']:>7.1f}%{100 * r['within_10']:>7.1f}%{100 * r['within_15']:>7.1f}%")
    say("B. speaker + radio (2 sources): speech blocks with a peak within 10 deg of the speaker")
    for name in hits:
        r = results[f"B {name}"]
        say(f"   {name:22}{r['blocks']:>7} blocks {100 * r['speaker_within_10']:>6.1f}%")
    say("C. two speakers 120 deg apart (2 sources): blocks with both within 10 deg")
    for name in both:
        r = results[f"C {name}"]
        say(f"   {name:22}{r['blocks']:>7} blocks {100 * r['both_within_10']:>6.1f}%")
    ours_ms, pra_ms = speed["ours_music_ms_per_block"], speed["pra_music_ms_per_block"]
    say(f"speed, same {len(bench)} blocks and 1 deg grid: this MUSIC {ours_ms:.2f} ms, "
        f"pyroomacoustics MUSIC {pra_ms:.2f} ms per block: {speed['ratio']:.1f}x faster")
    say(f"real-time factor of this MUSIC with its STFT, one core: {speed['rtf_with_stft']:.4f} "
        f"({1000 * t_full:.2f} ms per {block_s:.3f} s block)")
    # the accuracy targets are judged on the method `ioi ssl` uses by default
    ok = {"A_mean_le_3": results[f"A ours {ONSET}"]["mean_deg"] <= 3.0,
          "B_ge_90": results[f"B ours {ONSET}"]["speaker_within_10"] >= 0.9,
          "rtf_le_0.02": speed["rtf_with_stft"] <= 0.02, "ratio_ge_3": speed["ratio"] >= 3.0}
    say(f"targets (accuracy with {ONSET}, the default of ioi ssl; speed with MUSIC): "
        + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in ok.items()))
    if args.json:
        print(json.dumps(strict_json({"signal": sorted(kinds), "results": results, "speed": speed,
                                      "targets": ok})))
    return 0 if all(ok.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
