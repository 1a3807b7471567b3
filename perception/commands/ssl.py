"""``ioi ssl``: sound source localization from a multichannel WAV file to an ioi-trace of sounds."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .common import progress, real, refuse_inputs, whole

__all__ = ["register"]


def _band(text: str) -> tuple[float, float]:
    """An argparse type: LO,HI in Hz, finite, 0 <= LO < HI."""
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LO,HI in Hz, e.g. 300,3500")
    lo, hi = (real(low=0.0)(p.strip()) for p in parts)
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"{text!r}: LO must be below HI")
    return lo, hi


def register(sub: Any) -> None:
    a = sub.add_parser("ssl", help="sound source localization from a multichannel WAV file",
                       description="Localize sound sources in a multichannel PCM WAV file (one "
                       "channel per microphone) with MUSIC, NormMUSIC or SRP-PHAT, track them, "
                       "and write an ioi-trace whose frames carry only sounds (t = each block's "
                       "centre time in the file), to merge with a vision trace (docs/ssl.md).")
    a.add_argument("wav", help="multichannel 16- or 32-bit PCM WAV file, or - for standard input "
                   "(a stream, e.g. from a recorder: each block's sounds are written as it arrives)")
    a.add_argument("--array", default="kinect7",
                   help="kinect7, respeaker4, respeaker6, or an array file (JSON/YAML: mics in metres)")
    a.add_argument("--method", default="normmusic", choices=("music", "normmusic", "srp"),
                   help="localization method (default normmusic: the best in docs/ssl.md)")
    a.add_argument("--sources", type=whole(1), default=2, help="sources to look for per block (default 2)")
    a.add_argument("--rate", type=whole(1), default=16000,
                   help="the file's sample rate, Hz (default 16000)")
    a.add_argument("--nfft", type=whole(8), default=512, help="STFT length (default 512)")
    a.add_argument("--block-frames", type=whole(1), default=16, help="STFT frames per block (default 16)")
    a.add_argument("--band", default=(300.0, 3500.0), type=_band, metavar="LO,HI",
                   help="frequency band, Hz: 0 <= LO < HI <= half the sample rate (default 300,3500)")
    a.add_argument("--step", type=real(above=0.0), default=1.0,
                   help="azimuth grid step, degrees (default 1)")
    a.add_argument("--detector", choices=("adaptive", "threshold"), default="adaptive",
                   help="how sources are told from the background: adaptive (a per-direction noise "
                   "floor and sources with existence probabilities; the default, chosen on the "
                   "training rooms of the room family, docs/ssl.md) or threshold (a fixed prominence "
                   "over the block's median, --threshold-db)")
    a.add_argument("--vad", choices=("auto", "silero", "spectral", "none"), default="auto",
                   help="the speech probability of each source (speech_prob): silero (the pretrained "
                   "silero-vad model; needs onnxruntime and silero-vad), spectral (a cheap fallback), "
                   "none, or auto (default: silero when installed, else spectral; docs/ssl.md)")
    a.add_argument("--threshold-db", type=real(), default=None,
                   help="peak prominence over the spectrum's median to count as a source "
                        "(default 3 for MUSIC, 1 for SRP)")
    a.add_argument("--min-interval", type=real(low=0.0), default=20.0,
                   help="sources closer than this (degrees) are one (default 20)")
    a.add_argument("--yaw-deg", type=real(), default=0.0,
                   help="the array's mounting yaw in the robot frame (degrees)")
    a.add_argument("-o", "--output", metavar="FILE", help="ioi-trace to write (default: standard output)")
    a.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..audio.arrays import PRESETS, MicArray
    from ..audio.detection import DetectorParams, SourceDetector
    from ..audio.localizer import Localizer
    from ..audio.tracker import DEFAULT_THRESHOLD_DB, SourceTracker
    from ..audio.vad import make_vad, silero_available
    from ..audio.wav import locate_wav
    from ..errors import SettingError
    from ..io.trace import TraceWriter

    array = PRESETS[args.array] if args.array in PRESETS else MicArray.load(args.array)
    lo, hi = args.band
    if hi > args.rate / 2:
        raise SettingError(f"{lo:g},{hi:g}: the band's top is above half the sample rate "
                           f"({args.rate / 2:g} Hz)", field="--band")
    try:
        localizer = Localizer(array, fs=args.rate, nfft=args.nfft, band=(lo, hi),
                              azimuth_step_deg=args.step, method=args.method, sources=args.sources)
    except SettingError as exc:  # say which options (the localizer's own words name its fields)
        options = {"sources": "--sources", "steering": "--nfft/--band/--step", "azimuth_step": "--step",
                   "band": "--band/--nfft", "method": "--method"}
        option = next((o for k, o in options.items() if k in exc.problem), None)
        raise SettingError(exc.problem, field=option) from None
    if args.detector == "adaptive" and args.threshold_db is not None:
        raise SettingError("--threshold-db is the threshold detector's: add --detector threshold",
                           field="--threshold-db")
    threshold = args.threshold_db if args.threshold_db is not None else DEFAULT_THRESHOLD_DB[args.method]
    tracker: SourceTracker | SourceDetector
    if args.detector == "adaptive":
        tracker = SourceDetector(DetectorParams(min_interval_deg=args.min_interval))
    else:
        tracker = SourceTracker(threshold_db=threshold, min_interval_deg=args.min_interval)
    show = progress(sys.stderr.isatty())
    blocks = detected = 0
    meta = {"source": "standard input" if args.wav == "-" else str(args.wav), "array": array.name,
            "method": args.method, "nfft": args.nfft,
            "band_hz": [lo, hi], "detector": args.detector, "yaw_deg": args.yaw_deg}
    if args.detector == "threshold":
        meta["threshold_db"] = threshold
    vad_name = args.vad
    if vad_name == "auto":
        vad_name = "silero" if silero_available() and args.rate == 16000 else "spectral"
    vad = make_vad(vad_name, args.rate)
    meta["vad"] = vad_name
    located = locate_wav(args.wav, localizer, tracker, block_frames=args.block_frames,
                         yaw_deg=args.yaw_deg, vad=vad)  # checks the file before anything is written
    out = sys.stdout if args.output in (None, "-") else args.output
    if out is not sys.stdout:
        refuse_inputs("-o", args.output, [args.wav, args.array])
    with TraceWriter(out, meta=meta) as w:
        for t, sounds in located:
            w.frame(t, [], sounds)
            if out is sys.stdout:
                sys.stdout.flush()      # a reader downstream gets each block as it is done
            blocks += 1
            detected += len(sounds)
            if blocks % 20 == 0:
                show(f"  {t:7.1f} s of audio, {detected} source detections")
    show("")
    if args.output not in (None, "-"):
        print(f"wrote {args.output}: {blocks} blocks, {detected} source detections "
              f"({args.method}, array {array.name})", file=sys.stderr)
    return 0
