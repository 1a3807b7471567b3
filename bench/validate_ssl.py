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
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np

from ioi_fsm.perception.audio.arrays import PRESETS
from ioi_fsm.perception.audio.localizer import Localizer, peaks, stft_block
from ioi_fsm.perception.simulation.rooms import room_recording, speech

FS, NFFT, BLOCK = 16000, 512, 16
DEFAULT = "normmusic"  # the default method of `ioi ssl`
BAND = (300.0, 3500.0)


def err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=12, help="simulated clips per scenario")
    ap.add_argument("--block", type=int, default=16, help="STFT frames per block (default 16)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    global BLOCK  # noqa: PLW0603 - the block length of this run, read by blocks()
    BLOCK = args.block
    import pyroomacoustics as pra

    say = (lambda *a: None) if args.json else print
    arr = PRESETS["kinect7"]
    rng = np.random.default_rng(1)
    kinds = set()
    ours = {m: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=m, sources=1)
            for m in ("music", "normmusic", "srp")}
    ours2 = {m: Localizer(arr, fs=FS, nfft=NFFT, band=BAND, method=m, sources=2)
             for m in ("music", "normmusic", "srp")}
    grid = np.radians(np.arange(360.0))
    pra_names = {"music": "MUSIC", "normmusic": "NormMUSIC", "srp": "SRP"}

    def pra_locate(name: str, spec: np.ndarray, k: int) -> list[float]:
        doa = pra.doa.algorithms[name](arr.xyz.T, FS, NFFT, c=343.0, num_src=k, azimuth=grid)
        doa.locate_sources(spec.transpose(1, 2, 0), num_src=k, freq_range=list(BAND))
        return [math.degrees(a) % 360.0 for a in np.atleast_1d(doa.azimuth_recon)]

    def our_locate(loc: Localizer, spec: np.ndarray, k: int) -> list[float]:
        return [p[0] for p in peaks(loc.spectrum_stft(spec[:, :, loc.bins]), loc.azimuths, k)]

    results: dict[str, dict[str, float]] = {}
    # A: a single speaker
    errors: dict[str, list[float]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in ours}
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
                errors[f"pra {m}"].append(err(pra_locate(pra_names[m], spec, 1)[0], az))
    for name, e in errors.items():
        s = sorted(e)
        results[f"A {name}"] = {"blocks": len(e), "mean_deg": statistics.fmean(e),
                                "p90_deg": s[int(0.9 * (len(s) - 1))],
                                **{f"within_{d}": sum(v <= d for v in e) / len(e) for d in (5, 10, 15)}}
    # B: a speaker and a radio playing throughout
    hits: dict[str, list[bool]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in ours}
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
                hits[f"pra {m}"].append(min(err(a, az) for a in pra_locate(pra_names[m], spec, 2)) <= 10)
    for name, h in hits.items():
        results[f"B {name}"] = {"blocks": len(h), "speaker_within_10": sum(h) / len(h)}
    # C: two speakers 120 deg apart
    both: dict[str, list[bool]] = {f"ours {m}": [] for m in ours} | {f"pra {m}": [] for m in ours}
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
        peaks(loc.spectrum(raw), loc.azimuths, 1)
    t_full = (time.process_time() - t0) / 100
    speed = {"ours_music_ms_per_block": 1000 * t_ours, "pra_music_ms_per_block": 1000 * t_pra,
             "ratio": t_pra / t_ours, "rtf_with_stft": t_full / block_s, "block_s": block_s}

    say(f"speech signal: {', '.join(sorted(kinds))}; {args.trials} clips per scenario; RT60 0.3 s, SNR 20 dB")
    say("A. single speaker: azimuth error over speech blocks")
    say(f"   {'':18}{'blocks':>7}{'mean':>8}{'p90':>8}{'<=5':>8}{'<=10':>8}{'<=15':>8}")
    for name in errors:
        r = results[f"A {name}"]
        say(f"   {name:18}{r['blocks']:>7}{r['mean_deg']:>7.2f}°{r['p90_deg']:>7.1f}°"
            f"{100 * r['within_5']:>7.1f}%{100 * r['within_10']:>7.1f}%{100 * r['within_15']:>7.1f}%")
    say("B. speaker + radio (2 sources): speech blocks with a peak within 10 deg of the speaker")
    for name in hits:
        r = results[f"B {name}"]
        say(f"   {name:18}{r['blocks']:>7} blocks {100 * r['speaker_within_10']:>6.1f}%")
    say("C. two speakers 120 deg apart (2 sources): blocks with both within 10 deg")
    for name in both:
        r = results[f"C {name}"]
        say(f"   {name:18}{r['blocks']:>7} blocks {100 * r['both_within_10']:>6.1f}%")
    ours_ms, pra_ms = speed["ours_music_ms_per_block"], speed["pra_music_ms_per_block"]
    say(f"speed, same {len(bench)} blocks and 1 deg grid: this MUSIC {ours_ms:.2f} ms, "
        f"pyroomacoustics MUSIC {pra_ms:.2f} ms per block: {speed['ratio']:.1f}x faster")
    say(f"real-time factor of this MUSIC with its STFT, one core: {speed['rtf_with_stft']:.4f} "
        f"({1000 * t_full:.2f} ms per {block_s:.3f} s block)")
    # the accuracy targets are judged on the method `ioi ssl` uses by default
    ok = {"A_mean_le_3": results[f"A ours {DEFAULT}"]["mean_deg"] <= 3.0,
          "B_ge_90": results[f"B ours {DEFAULT}"]["speaker_within_10"] >= 0.9,
          "rtf_le_0.02": speed["rtf_with_stft"] <= 0.02, "ratio_ge_3": speed["ratio"] >= 3.0}
    say(f"targets (accuracy with {DEFAULT}, the default of ioi ssl; speed with MUSIC): "
        + ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in ok.items()))
    if args.json:
        print(json.dumps({"signal": sorted(kinds), "results": results, "speed": speed, "targets": ok}))
    return 0 if all(ok.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
