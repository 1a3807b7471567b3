"""``ioi ssl``: sound source localization from a multichannel WAV file to an ioi-trace of sounds."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from ioi_fsm.cli import EXIT_IO, UsageError, path_arg, print_json

from .common import progress, real, refuse_inputs, whole
from .interrupts import WholeLines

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
    a = sub.add_parser("ssl", help="sound source localization from a multichannel WAV file or a sound card",
                       description="Localize sound sources in a multichannel PCM WAV file (one "
                       "channel per microphone), or live from a sound card (--device), with MUSIC, "
                       "NormMUSIC, SRP-PHAT or a learned stage over NormMUSIC (--method learned), "
                       "track them, judge whether each is speech, and write an "
                       "ioi-trace whose frames carry only sounds (t = each block's centre time in the "
                       "recording), to merge with a vision trace (docs/ssl.md).")
    a.add_argument("wav", nargs="?", default=None, type=path_arg,
                   help="multichannel WAV file (16-, 24- or 32-bit PCM or 32-bit float), or - for standard "
                   "input (a stream, e.g. from a recorder: each block's sounds are written as it arrives)")
    a.add_argument("--device", metavar="NAME", default=None,
                   help="record live from this input device instead of a file (its index or a "
                   "unique part of its name, as --list-devices shows; needs sounddevice and "
                   "PortAudio); Ctrl-C stops it, keeping every block done")
    a.add_argument("--list-devices", action="store_true", help="list the input devices and exit")
    a.add_argument("--duration", type=real(above=0.0), default=None, metavar="S",
                   help="stop after this many seconds of audio (default: the whole file, or until Ctrl-C)")
    a.add_argument("--robot-speech", metavar="FILE", type=path_arg, default=None,
                   help="when the robot itself spoke: a text file of START END lines (seconds of "
                   "the recording); blocks then have no sounds (docs/ssl.md)")
    a.add_argument("--robot-speaking", metavar="PATH", default=None,
                   help="live (--device, or a stream on standard input): the robot's own speech as it "
                   "happens, lines 1 and 0 (or on/off) written as it starts and stops speaking to a named "
                   "pipe (mkfifo), a file being appended to, or - (standard input, with --device); each "
                   "is read as it comes and takes effect at that block (docs/ssl.md)")
    a.add_argument("--robot-speech-tail", type=real(low=0.0), default=None, metavar="S",
                   help="blocks this long after the robot stops speaking are muted too: its "
                   "voice's reverberation (default 0.3 s)")
    a.add_argument("--array", default="kinect7",
                   help="kinect7, respeaker4, respeaker6, or an array file (JSON/YAML: mics in metres)")
    a.add_argument("--method", default="normmusic", choices=("music", "normmusic", "srp", "learned"),
                   help="localization method (default normmusic); learned: a small network over "
                   "NormMUSIC's per-band spectra, trained on simulated rooms for the kinect7 array at "
                   "16 kHz, with its own detector; it takes the --rate, --nfft, --block-frames, --band, "
                   "--sources, smoothing and --elevations it was trained with and refuses others "
                   "(docs/ssl.md)")
    a.add_argument("--net", metavar="FILE", type=path_arg, default=None,
                   help="--method learned: the network file (default: the bundled kinect7 network; "
                   "bench/train_ssl_net.py writes one)")
    a.add_argument("--equalize", default="none", choices=("none", "running"),
                   help="running: each microphone's gain equalized to the array's from the median of "
                   "its level over 250 Hz groups and the stream's last 31 s (eq. S0; for a "
                   "board whose microphones' gains may differ: in simulation a 1 dB spread costs the "
                   "default 6-10 points of recall, docs/ssl.md; srp's PHAT is unaffected by gains, "
                   "so it changes nothing there); none (the default): the gains taken as equal")
    a.add_argument("--faulty-mics", default="drop", choices=("drop", "keep"),
                   help="a microphone whose level in the band is 20 dB or more from the array's median "
                   "in 4 blocks (about a second; none within 6 dB between) has failed (dead: zeros or "
                   "its own hiss; or loud: noise the others do not hear): drop (the default) leaves it "
                   "out of the localization and the speech judge until it is back within 6 dB for 4 "
                   "blocks, if three or more are left (MUSIC's K then at most those less two); keep only "
                   "reports it. Each event is a note on standard error and in the --json summary "
                   "(docs/ssl.md)")
    a.add_argument("--drop-mics", default=None, metavar="CH[,CH...]",
                   help="channels (0-based) to leave out from the start, for good: microphones you know "
                   "are broken (the default --sources is then the remaining microphones')")
    a.add_argument("--weighting", default=None, choices=("onset", "none"),
                   help="the covariance's frames weighted toward power onsets (onset: the direct sound "
                   "before its reflections; the default for music and normmusic) or all alike (none; "
                   "srp takes only none)")
    a.add_argument("--bin-weighting", default=None, choices=("snr", "flat"),
                   help="normmusic's frequency bins weighted by their SNR in dB, from the covariance's "
                   "eigenvalues, capped at 20 dB (snr: the default with the adaptive detector) or all "
                   "alike (flat: pyroomacoustics' NormMUSIC; the default with --detector threshold, "
                   "whose threshold was chosen with flat bins; music and srp take only flat)")
    a.add_argument("--freq-window", type=whole(1), default=None, metavar="W",
                   help="music and normmusic: the covariances of W adjacent STFT bins (rate/nfft Hz each) "
                   "averaged into one (frequency smoothing). Default 5 (at most the band's bins) where "
                   "it was chosen: normmusic, the adaptive detector, the kinect7 geometry (preset or an "
                   "array file with its spacing) and 31.25 Hz bins (16 kHz with nfft 512); else 1. "
                   "srp takes only 1")
    a.add_argument("--freq-stride", type=whole(1), default=None, metavar="S",
                   help="one smoothed covariance every S bins, so only 1/S of them are decomposed. "
                   "Default 4 (at most W, also a W you give) where the smoothing's default applies "
                   "(see --freq-window), else 1; an S above W leaves bins out; srp takes only 1")
    a.add_argument("--elevations", type=_angles, default=None, metavar="DEG[,DEG...]",
                   help="the elevations (deg) each azimuth is steered at, its best one taken: a talker "
                   "near a table-height array is well above it. Default 0,30 where it was chosen "
                   "(normmusic, the adaptive detector, the kinect7 geometry and 31.25 Hz bins, as "
                   "--freq-window); else 0. A planar array's sounds still carry bearings only")
    a.add_argument("--sources", type=whole(1), default=None,
                   help="the signal subspace's dimension K: how many sources MUSIC resolves per block "
                   "(default 3 with the adaptive detector, whose constants were chosen with it, at most "
                   "the microphones less 2 and the block's frames; 2 with the threshold detector, "
                   "which reports up to K per block)")
    a.add_argument("--rate", type=whole(1), default=16000,
                   help="the file's sample rate, Hz (default 16000)")
    a.add_argument("--nfft", type=whole(8), default=512, help="STFT length (default 512)")
    a.add_argument("--block-frames", type=whole(1), default=16, help="STFT frames per block (default 16)")
    a.add_argument("--band", default=(300.0, 3500.0), type=_band, metavar="LO,HI",
                   help="frequency band, Hz: 0 <= LO < HI <= half the sample rate (default 300,3500)")
    a.add_argument("--step", type=real(above=0.0), default=1.0,
                   help="azimuth grid step, degrees (default 1)")
    a.add_argument("--detector", choices=("adaptive", "threshold", "talker"), default=None,
                   help="how sources are told from the background: adaptive (a per-direction noise "
                   "floor and sources with existence probabilities; the default, chosen on the "
                   "training rooms of the room family, docs/ssl.md), threshold (a fixed prominence "
                   "over the block's median, --threshold-db), or talker (the learned method's, and "
                   "its default: the network's probability of a talker, with a hysteresis)")
    a.add_argument("--follow-db", type=_follow, default=None, metavar="DB|off",
                   help="the adaptive detector: a source with no candidate peak near it keeps its odds "
                   "while its own direction stands out by this much (default 3 dB, chosen on the "
                   "training rooms; off or none: it takes the miss ratio, as before 2026-12-24; docs/ssl.md)")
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
    a.add_argument("--json", action="store_true",
                   help="with -o or --list-devices: print a JSON summary on standard output")
    a.set_defaults(func=run)


_STDIN_PATHS = {os.path.realpath(p) for p in ("/dev/stdin", "/proc/self/fd/0", "/dev/fd/0")}


def _list_devices(args: argparse.Namespace) -> int:
    from ..audio.device import input_devices
    devices = input_devices()
    if args.json:
        print_json({"devices": devices})
    elif not devices:
        print("no input devices")
    else:
        for d in devices:
            print(f"{d['index']:3d}  {d['name']}  ({d['host_api']}, {d['input_channels']} channels, "
                  f"{d['default_rate_hz']:g} Hz)")
    return 0


def _check_sources(args: argparse.Namespace) -> None:
    """One input: a file (or -) or --device; the options that go with it."""
    if args.list_devices:
        extra = [o for o, v in (("a WAV file", args.wav), ("--device", args.device), ("-o", args.output),
                                ("--duration", args.duration), ("--robot-speech", args.robot_speech),
                                ("--robot-speaking", args.robot_speaking))
                 if v is not None]
        if extra:
            raise UsageError(f"--list-devices lists the input devices and does nothing else: drop {extra[0]}")
        return
    if (args.wav is None) == (args.device is None):
        raise UsageError("give a WAV file (or - for standard input) or --device NAME, one of them")
    if args.device is not None and not args.device.strip():
        raise UsageError("--device: an empty device name (--list-devices shows them)")
    if args.robot_speech_tail is not None and args.robot_speech is None and args.robot_speaking is None:
        raise UsageError("--robot-speech-tail goes with --robot-speech FILE or --robot-speaking PATH")
    if args.robot_speaking is not None:
        if not args.robot_speaking.strip():
            raise UsageError("--robot-speaking: an empty path")
        if args.robot_speech is not None:
            raise UsageError("--robot-speech FILE (a recording's intervals) or --robot-speaking PATH (live), "
                             "one of them")
        if args.device is None and args.wav != "-":
            raise UsageError("--robot-speaking PATH is for live input (--device, or a stream on standard "
                             "input); a recording's utterances go in --robot-speech FILE")
        if args.wav == "-" and (args.robot_speaking == "-"
                                or os.path.realpath(args.robot_speaking) in _STDIN_PATHS):
            raise UsageError("--robot-speaking: standard input is the WAV stream; give a named pipe")
    if args.wav == "-" and args.robot_speech is not None and (
            args.robot_speech == "-" or os.path.realpath(args.robot_speech) in _STDIN_PATHS):
        raise UsageError("--robot-speech: standard input is the WAV stream; give the intervals as a file")
    block_s = (args.nfft + (args.block_frames - 1) * (args.nfft // 2)) / args.rate
    if args.duration is not None and args.duration < block_s:
        raise UsageError(f"--duration {args.duration:g}: shorter than one block ({block_s:.3f} s), so "
                         "nothing would be localized")
    if args.json and args.output in (None, "-"):
        raise UsageError("--json prints a summary beside a trace written with -o FILE (the trace "
                         "itself goes to standard output without -o)")


def run(args: argparse.Namespace) -> int:  # noqa: C901 - one option after another
    _check_sources(args)
    if args.list_devices:
        return _list_devices(args)
    from dataclasses import asdict, replace

    from ..audio.arrays import PRESETS, MicArray
    from ..audio.channels import mic_note, parse_channels
    from ..audio.detection import DetectorParams, SourceDetector
    from ..audio.localizer import Localizer
    from ..audio.self_speech import RobotMute
    from ..audio.tracker import DEFAULT_THRESHOLD_DB, SourceTracker
    from ..audio.vad import auto_vad, make_vad
    from ..audio.wav import locate_blocks, locate_wav
    from ..errors import AudioError, SettingError
    from ..io.trace import TraceWriter
    array = PRESETS[args.array] if args.array in PRESETS else MicArray.load(args.array)
    learned = args.method == "learned"
    if args.detector is None:
        args.detector = "talker" if learned else "adaptive"
    if learned != (args.detector == "talker"):
        raise UsageError("--method learned reports its sources with its own detector (--detector talker), "
                         "and that detector reads only the learned method's probabilities")
    if args.net is not None and not learned:
        raise UsageError("--net is the learned method's network: add --method learned")
    network = None
    if learned:     # the settings a network file fixes, named by their options
        from ..audio.learned import DoaNet
        network = DoaNet.load(args.net)          # loaded once, handed to the localizer
        trained = network.meta
        for opt, key, value in (("--rate", "fs", args.rate), ("--nfft", "nfft", args.nfft),
                                   ("--block-frames", "block_frames", args.block_frames)):
            want = trained.get(key, 16 if key == "block_frames" else None)
            if want is not None and value != want:
                fix = "resample the audio" if opt == "--rate" else f"give {opt} {want:g}"
                raise UsageError(f"{opt} {value}: the learned method's network was trained with "
                                 f"{opt} {want:g} ({fix}, or use --method normmusic)")
    dropped = parse_channels(args.drop_mics, len(array.positions))
    kept = len(array.positions) - len(dropped)     # the microphones --drop-mics leaves
    if dropped and kept < 3:
        raise SettingError(f"{args.drop_mics}: leaves {kept} of {len(array.positions)} microphones; the "
                           "localizer needs three", field="--drop-mics")
    if args.sources is None and network is not None:   # the learned method: its network's K
        args.sources = network.meta["sources"]
    if dropped and learned and kept < args.sources + 2:
        raise SettingError(f"{args.drop_mics}: leaves {kept} microphones; the learned method's network "
                           f"reads spectra of {args.sources} sources, for which at least "
                           f"{args.sources + 2} are needed", field="--drop-mics")
    if dropped and args.sources is not None and args.method != "srp" and args.sources > kept - 2:
        raise SettingError(f"--sources {args.sources} with the {kept} microphones --drop-mics leaves: at "
                           f"most {kept - 2} (a noise subspace of one dimension gives phantom sources)",
                           field="--drop-mics")
    if args.sources is None:      # the default K: the adaptive detector's, or 2, within the array's
        from ..audio.detection import default_subspace
        m = kept                  # (the microphones in use: --drop-mics' leave fewer)
        args.sources = (default_subspace(m, args.block_frames) if args.detector in ("adaptive", "talker")
                        or dropped else default_subspace(m, args.block_frames, k=2, spare=1))  # as chosen
    lo, hi = args.band
    if hi > args.rate / 2:
        raise SettingError(f"{lo:g},{hi:g}: the band's top is above half the sample rate "
                           f"({args.rate / 2:g} Hz)", field="--band")
    if args.method != "srp" and args.block_frames < args.sources:
        raise SettingError(f"{args.block_frames}: a block of so few STFT frames gives a covariance of rank "
                           f"{args.block_frames}, in which MUSIC cannot tell {args.sources} sources apart: "
                           "take --block-frames >= --sources", field="--block-frames")
    bin_weighting, window, stride = args.bin_weighting, args.freq_window, args.freq_stride
    # as each detector was chosen (the learned method reads NormMUSIC as the adaptive detector does)
    tuned = (args.method == "normmusic" and args.detector == "adaptive") or learned
    if bin_weighting is None:
        bin_weighting = "snr" if tuned else "flat"
    if not tuned:               # None: the localizer's own default (SMOOTHING where it was chosen)
        window = 1 if window is None else window
        stride = 1 if stride is None else stride
    elevations = args.elevations if args.elevations is not None or tuned else (0.0,)
    try:
        localizer = Localizer(array, fs=args.rate, nfft=args.nfft, band=(lo, hi),
                              azimuth_step_deg=args.step, method=args.method, sources=args.sources,
                              weighting=args.weighting, bin_weighting=bin_weighting,
                              freq_window=window, freq_stride=stride, elevations_deg=elevations,
                              net=network, equalize=args.equalize, faulty=args.faulty_mics,
                              drop_mics=dropped)
    except SettingError as exc:  # say which options (the localizer's own words name its fields)
        if learned and ("learned method" in exc.problem or "network" in exc.problem):
            said = str(exc.problem)      # the network's checks: the settings named as options
            for name, flag in (("fs ", "--rate "), ("elevations_deg ", "--elevations "),
                               ("azimuth_step_deg ", "--step "), ("freq_window ", "--freq-window "),
                               ("freq_stride ", "--freq-stride "), ("sources ", "--sources "),
                               ("band ", "--band "), ("nfft ", "--nfft "),
                               ("(use method normmusic)", "(use --method normmusic)")):
                said = said.replace(name, flag)
            raise SettingError(said) from None
        options = {"frequency smoothing": "--freq-window/--freq-stride", "freq_window": "--freq-window",
                   "freq_stride": "--freq-stride", "sources": "--sources",
                   "steering": "--nfft/--band/--step", "azimuth_step": "--step",
                   "band": "--band/--nfft", "onset weighting": "--weighting",
                   "bin weighting": "--bin-weighting", "bins' SNR": "--bin-weighting",
                   "weighting": "--weighting", "method": "--method", "elevations_deg": "--elevations"}
        option = next((o for k, o in options.items() if k in exc.problem), None)
        problem = exc.problem
        for name, flag in (("freq_window", "--freq-window"), ("freq_stride", "--freq-stride")):
            problem = problem.replace(name, flag)    # the option's own spelling, named once
        raise SettingError(problem, field=None if option and option in problem else option) from None
    if args.detector == "adaptive" and args.threshold_db is not None:
        raise SettingError("--threshold-db is the threshold detector's: add --detector threshold")
    threshold = (args.threshold_db if args.threshold_db is not None
                 else DEFAULT_THRESHOLD_DB.get(args.method, 3.0))
    tracker: Any             # a wav.Tracker; the meta below reads each detector's own settings
    if args.detector != "adaptive" and args.follow_db is not None:
        raise SettingError(f"--follow-db is the adaptive detector's (the {args.detector} detector has no "
                           "sources' odds to keep)")
    if args.detector == "talker" and args.threshold_db is not None:
        raise SettingError("--threshold-db is the threshold detector's: the learned method's detector "
                           "reads probabilities")
    if args.detector == "adaptive":
        params = DetectorParams(min_interval_deg=args.min_interval)
        if args.follow_db is not None:
            params = replace(params, follow_db=None if args.follow_db == "off" else args.follow_db)
        tracker = SourceDetector(params)
    elif args.detector == "talker":
        from ..audio.learned import TalkerDetector
        try:
            tracker = TalkerDetector.for_net(localizer.learned.net, min_interval_deg=args.min_interval)
        except SettingError as exc:
            if "min_interval_deg" not in exc.problem:
                raise
            raise SettingError(f"the learned method's detector takes 0 < --min-interval <= 180, got "
                               f"{args.min_interval:g}", field=None) from None
    else:
        tracker = SourceTracker(threshold_db=threshold, min_interval_deg=args.min_interval)
    show = progress(sys.stderr.isatty())
    blocks = detected = 0
    source = (f"device {args.device}" if args.device is not None
              else "standard input" if args.wav == "-" else str(args.wav))
    meta = {"source": source, "array": array.name,
            "method": args.method, "weighting": localizer.weighting,
            "bin_weighting": localizer.bin_weighting, "freq_window": localizer.freq_window,
            "freq_stride": localizer.freq_stride, "sources": localizer.sources,
            "equalize": localizer.equalize, "faulty_mics": localizer.faulty,
            "drop_mics": list(localizer.drop_mics),
            "elevations_deg": localizer.elevations, "rate_hz": args.rate, "nfft": args.nfft,
            "block_frames": args.block_frames, "band_hz": [lo, hi],
            "azimuth_step_deg": args.step, "detector": args.detector,
            "min_interval_deg": args.min_interval, "yaw_deg": args.yaw_deg}
    if args.detector == "threshold":
        meta["threshold_db"] = threshold
    elif args.detector == "talker":
        meta["net"] = str(args.net) if args.net is not None else "bundled"
        meta["detector_params"] = {"on": tracker.on, "keep": tracker.keep, "candidates": tracker.candidates,
                                   "min_interval_deg": tracker.min_interval}
    else:
        meta["follow_db"] = tracker.params.follow_db
        # every constant of the detector, so that a trace says how its sounds were told from
        # the background (the defaults may change between versions)
        meta["detector_params"] = asdict(tracker.params)
    vad_name = args.vad
    if vad_name == "auto":
        vad_name, vad, note = auto_vad(args.rate)
        if note:
            print(f"ioi ssl: {note}", file=sys.stderr)
    else:
        vad = make_vad(vad_name, args.rate)
    meta["vad"] = vad_name
    robot = None
    if args.robot_speech is not None or args.robot_speaking is not None:
        robot = RobotMute(intervals=args.robot_speech, live=args.robot_speaking, tail=args.robot_speech_tail,
                          warn=lambda m: print(f"ioi ssl: warning: {m}", file=sys.stderr))
        meta[robot.key] = robot.meta
    inputs = [p for p in (args.wav, args.array, args.robot_speech, args.net, args.robot_speaking)
              if p not in (None, "-")]
    if learned and args.net is None:          # the bundled network is an input too
        from ..audio.learned import bundled_path
        inputs += [p for p in (bundled_path(),) if p is not None]
    if args.output not in (None, "-"):
        refuse_inputs("-o", args.output, inputs)
    how: dict[str, Any] = {"block_frames": args.block_frames, "yaw_deg": args.yaw_deg, "vad": vad,
                           "muted": robot}
    device = None
    if args.device is not None:
        from ..audio.device import open_device
        hop = args.nfft // 2
        device = open_device(args.device, channels=len(array.positions), rate=args.rate,
                             block=args.nfft + (args.block_frames - 1) * hop, hop=args.block_frames * hop,
                             max_seconds=args.duration)
        located = locate_blocks(device, localizer, tracker, **how)
    else:   # checks the file before anything is written
        located = locate_wav(args.wav, localizer, tracker, max_seconds=args.duration, **how)
    out = sys.stdout if args.output in (None, "-") else args.output
    interrupted = False
    failed: AudioError | None = None
    last_t = 0.0
    mics: list[tuple[float, Any]] = []       # (block time, channels.ChannelEvent)
    with WholeLines() as guard, TraceWriter(out, meta=meta) as w:
        try:
            for t, sounds in located:
                with guard.writing():       # a Ctrl-C waits for the line and the counts of it
                    w.frame(t, [], sounds)
                    blocks += 1
                    detected += len(sounds)
                    last_t = t
                if len(localizer.channel_events) != len(mics):   # eq. C1 changed something in it
                    for e in localizer.channel_events[len(mics):]:
                        mics.append((t, e))
                        print(f"ioi ssl: note: {mic_note(t, e, len(array.positions))}", file=sys.stderr)
                if out is sys.stdout:
                    sys.stdout.flush()      # a reader downstream gets each block as it is done
                if blocks % 20 == 0:
                    show(f"  {t:7.1f} s of audio, {detected} source detections")
        except KeyboardInterrupt:
            if device is None and args.wav != "-":
                raise               # a file: the run did not finish, its output is dropped
            interrupted = True      # live input (a sound card, a recorder's stream on standard
            #                         input): Ctrl-C is how it stops; the blocks done are kept
            guard.stop()            # a second Ctrl-C must not cut the trace's end short
        except AudioError as exc:
            if device is None:      # a file or standard input: named, then raised
                raise exc if str(exc).startswith(f"{source}:") else AudioError(f"{source}: {exc}") from None
            failed = exc            # the device failed: the blocks done are kept, then the error
        finally:
            if device is not None:
                device.close()
            if robot is not None:
                robot.close()
    show("")
    muted_blocks = robot.count if robot is not None else 0
    summary = {"output": None if out is sys.stdout else str(out), "source": source, "blocks": blocks,
               "detections": detected, "seconds": round(last_t, 3), "method": args.method,
               "array": array.name, "vad": vad_name, "equalize": localizer.equalize,
               "muted_blocks": muted_blocks if robot is not None else None,
               "robot_speaking_changes": robot.changes if robot is not None else None,
               "overflows": device.overflows if device is not None else None, "interrupted": interrupted,
               "device_error": None if failed is None else str(failed),
               "microphones": [{"t": t} | e.to_json() for t, e in mics],
               "microphones_in_use": list(localizer.channels_in_use),
               "microphones_unjudged_blocks": localizer.channels_unjudged}
    notes = []
    if mics:
        notes.append(f"{len(mics)} microphone event{'s' if len(mics) != 1 else ''} (in use at the end: "
                     f"{', '.join(map(str, localizer.channels_in_use))} of 0-{len(array.positions) - 1})")
    if localizer.channels_unjudged:
        notes.append(f"{localizer.channels_unjudged} blocks with sound in which fewer than half the "
                     "microphones heard anything: no microphone could be judged (eq. C1)")
    if robot is not None:
        notes.append(f"{muted_blocks} muted while the robot spoke")
    if device is not None and device.overflows:
        notes.append(f"{device.overflows} reads lost samples (processing fell behind)")
    if blocks == 0 and device is None and not interrupted:
        size = args.nfft + (args.block_frames - 1) * (args.nfft // 2)
        notes.append(f"the input is shorter than one block ({size} samples, {size / args.rate:.3f} s)")
    if args.json:
        print_json(summary | {"notes": notes})
    if args.output not in (None, "-") or notes or interrupted:
        where = f"wrote {args.output}: " if args.output not in (None, "-") else ""
        print(f"{where}{blocks} blocks, {detected} source detections ({args.method}, array {array.name})"
              + "".join(f"; {n}" for n in notes) + ("; stopped by Ctrl-C" if interrupted else ""),
              file=sys.stderr)
    if failed is not None:
        print(f"ioi ssl: error: {failed}", file=sys.stderr)
        return EXIT_IO
    return 130 if interrupted else 0


def _follow(text: str) -> float | str:
    """--follow-db: a finite number of dB >= 0, or off."""
    import argparse
    import math
    if text.strip().lower() in ("off", "none"):
        return "off"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a number of dB >= 0, or off") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: a finite number of dB >= 0, or off")
    return v


def _angles(text: str) -> tuple[float, ...]:
    """--elevations: angles in degrees, separated by commas."""
    import argparse
    import math
    try:
        out = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: angles in degrees separated by commas, "
                                         "e.g. 0,30") from None
    if not all(math.isfinite(v) and -90.0 <= v <= 90.0 for v in out):
        raise argparse.ArgumentTypeError(f"{text!r}: each angle within -90..90 deg")
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: an angle given twice")
    return out
