"""``ioi run``: camera, sound localization and the detector together, printing IoI events as
they happen (from a camera and a sound card, or from a video or images and a WAV file)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ioi_fsm.cli import UsageError, path_arg

from .common import progress, real, settings, settings_option, spec_of
from .interrupts import WholeLines
from .perceive import (
    build_vision,
    check_outputs,
    check_vision,
    see,
    source_options,
    vision_inputs,
    vision_notes,
    vision_options,
)

__all__ = ["register"]


def register(sub: Any) -> None:
    p = sub.add_parser("run", help="camera, sound localization and the detector together, live",
                       description="Run the camera pipeline (as ioi perceive), sound source localization "
                       "(as ioi ssl, with its defaults) and the IoI detector together, and print each IoI "
                       "as it happens. Live: --camera N with --audio DEVICE; offline: a video, an image "
                       "folder or glob with --wav FILE (times from both starting at 0). docs/vision.md.")
    source_options(p)
    audio = p.add_mutually_exclusive_group()
    audio.add_argument("--wav", type=path_arg, default=None, metavar="FILE",
                       help="the microphone array's recording that goes with SOURCE (its time 0 is the "
                       "first image's)")
    audio.add_argument("--audio", default=None, metavar="DEVICE",
                       help="record live from this sound card (ioi ssl --list-devices shows them)")
    p.add_argument("--array", default="kinect7",
                   help="kinect7, respeaker4, respeaker6, or an array file (default kinect7)")
    p.add_argument("--array-yaw-deg", type=real(), default=0.0, metavar="DEG",
                   help="the microphone array's mounting yaw in the robot frame (degrees)")
    p.add_argument("--equalize", default=None, choices=("none", "running"),
                   help="the microphones' gains equalized over the stream (running) or taken as equal "
                   "(none, the default); as ioi ssl --equalize")
    p.add_argument("--faulty-mics", default=None, choices=("drop", "keep"),
                   help="a microphone found failed (its level 20 dB from the array's for a second) is left "
                   "out (drop, the default) or only reported (keep); as ioi ssl --faulty-mics")
    p.add_argument("--drop-mics", default=None, metavar="CH[,CH...]",
                   help="channels (0-based) to leave out from the start: microphones you know are broken")
    p.add_argument("--vad", choices=("auto", "silero", "spectral", "none"), default="auto",
                   help="each sound's speech probability (as ioi ssl; default auto)")
    p.add_argument("--robot-speech", metavar="FILE", type=path_arg, default=None,
                   help="with --wav: when the robot itself spoke, a text file of START END lines (seconds "
                   "of the recording); its blocks have no sounds, so the robot does not answer itself "
                   "(as ioi ssl --robot-speech, docs/ssl.md)")
    p.add_argument("--robot-speaking", metavar="PATH", default=None,
                   help="with --audio: the robot's own speech as it happens, lines 1 and 0 written as it "
                   "starts and stops speaking to a named pipe, a file, or - (standard input); as ioi ssl "
                   "--robot-speaking, docs/ssl.md")
    p.add_argument("--robot-speech-tail", type=real(low=0.0), default=None, metavar="S",
                   help="blocks this long after the robot stops speaking are muted too (default 0.3 s)")
    vision_options(p)
    p.add_argument("--spec", default="ioi", help="spec file or built-in name (default: ioi)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="perception setting, e.g. min_speech_prob=0.5 (docs/perception.md)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a spec parameter")
    settings_option(p)
    p.add_argument("--events", metavar="FILE", default=None, help="also write every event (ioi-events)")
    p.add_argument("-o", "--output", metavar="FILE", default=None,
                   help="also write the merged frames (persons and sounds) as an ioi-trace")
    p.set_defaults(func=run)


class _Sounds:
    """What both audio inputs share: a block's sounds as the frame contract's values, its
    onsets on its first frame only (as ``ioi merge``)."""

    def __init__(self) -> None:
        self._given: Any = None

    def _once(self, block: tuple[float, list[dict[str, Any]]]) -> list[Any]:
        from ..frame import Sound
        sounds = [Sound(**d) for d in block[1]]
        if self._given is block:
            import msgspec
            sounds = [msgspec.structs.replace(s, onset=False) if s.onset else s for s in sounds]
        self._given = block
        return sounds


class _WavSounds(_Sounds):
    """The sounds of a WAV file's blocks at a frame's time: each frame takes the block whose
    span contains its time (as ``ioi merge``)."""

    def __init__(self, located: Iterator[tuple[float, list[dict[str, Any]]]]) -> None:
        super().__init__()
        self._it = located
        self.cur = next(self._it, None)
        self.nxt = next(self._it, None)
        self.ended: float | None = None if self.nxt is not None else (self.cur[0] if self.cur else 0.0)

    def at(self, t: float) -> list[Any]:
        while self.cur is not None and self.nxt is not None and t >= (self.cur[0] + self.nxt[0]) / 2:
            self.cur, self.nxt = self.nxt, next(self._it, None)
            if self.nxt is None:
                self.ended = self.cur[0]
        cur, nxt = self.cur, self.nxt
        if cur is None:
            return []
        half = (nxt[0] - cur[0]) / 2 if nxt is not None else 0.5     # the last block: as ioi merge
        if abs(t - cur[0]) > half:
            return []
        return self._once(cur)


class _Stamped:
    """Eq. C1's verdicts (``localizer.channel_events``) with the time of the block that made
    each, as the blocks are localized (a WAV's are read a block ahead of the frames)."""

    def __init__(self, localizer: Any) -> None:
        self.localizer = localizer
        self.events: list[tuple[float, Any]] = []

    def _after(self, block: tuple[float, list[dict[str, Any]]]) -> tuple[float, list[dict[str, Any]]]:
        new = self.localizer.channel_events[len(self.events):]
        self.events += [(block[0], e) for e in new]
        return block

    def blocks(self, located: Iterator[tuple[float, list[dict[str, Any]]]]
               ) -> Iterator[tuple[float, list[dict[str, Any]]]]:
        for block in located:
            yield self._after(block)

    def locate(self, locate: Any) -> Any:
        return lambda start, x, rate: self._after(locate(start, x, rate))


class _LiveSounds(_Sounds):
    """The sounds of a sound card's blocks, localized as their samples arrive (``DeviceQueue``)."""

    def __init__(self, queue: Any, locate: Any, rate: int) -> None:
        super().__init__()
        self.queue, self.locate, self.rate = queue, locate, rate
        self.blocks: list[tuple[float, list[dict[str, Any]]]] = []

    def at(self, t: float) -> list[Any]:
        for start, x in self.queue.blocks():
            self.blocks.append(self.locate(start, x, self.rate))
            del self.blocks[:-3]
        best = min(self.blocks, key=lambda b: abs(b[0] - t), default=None)
        if best is None or abs(best[0] - t) > 0.2:
            return []
        return self._once(best)


def run(args: argparse.Namespace) -> int:  # noqa: C901 - the options, then one loop
    from ioi_fsm import Event, Program

    from ..audio.arrays import PRESETS, MicArray
    from ..audio.channels import mic_note, parse_channels
    from ..audio.detection import SourceDetector, default_subspace
    from ..audio.localizer import Localizer
    from ..audio.vad import auto_vad, make_vad
    from ..audio.wav import BlockLocator, locate_wav
    from ..detectors.detector import Detector
    from ..errors import SettingError
    from ..io.events import EventLog
    from ..io.trace import TraceWriter

    check_vision(args)
    if args.camera is not None and args.wav is not None:
        raise UsageError("--wav goes with a video or images; a live camera goes with --audio DEVICE")
    if args.camera is None and args.audio is not None:
        raise UsageError("--audio DEVICE goes with a live --camera N; a video or images go with --wav FILE")
    audio_only = [opt for opt, given in (("--drop-mics", args.drop_mics is not None),
                                         ("--faulty-mics", args.faulty_mics is not None),
                                         ("--equalize", args.equalize is not None)) if given]
    if audio_only and args.wav is None and args.audio is None:
        raise UsageError(f"{audio_only[0]} is for the sound localization: add --wav FILE or --audio DEVICE")
    args.faulty_mics = args.faulty_mics or "drop"
    args.equalize = args.equalize or "none"
    if args.robot_speech is not None and args.wav is None:
        raise UsageError("--robot-speech FILE goes with --wav FILE (a recording's intervals); live, "
                         "--robot-speaking PATH with --audio DEVICE")
    if args.robot_speaking is not None and not args.robot_speaking.strip():
        raise UsageError("--robot-speaking: an empty path")
    if args.robot_speaking is not None and args.audio is None:
        raise UsageError("--robot-speaking PATH goes with --audio DEVICE (live); a recording's utterances go "
                         "in --robot-speech FILE")
    if args.robot_speech_tail is not None and args.robot_speech is None and args.robot_speaking is None:
        raise UsageError("--robot-speech-tail goes with --robot-speech FILE or --robot-speaking PATH")
    spec = spec_of(args)
    cfg = settings(args.set, args)
    det = Detector(Program(spec), config=cfg)
    images, seeing, meta = build_vision(args, command="run")
    inputs = vision_inputs(args, images) + [Path(x) for x in (args.wav, args.array, args.robot_speech,
                                                              args.robot_speaking)
                                            if x is not None and Path(x).is_file()]
    for opt, path in (("-o", args.output), ("--events", args.events)):
        if path == "-":     # standard output carries the events as they happen
            raise UsageError(f"{opt} -: ioi run prints its IoI events on standard output; give a file name")
    check_outputs([("-o", args.output), ("--events", args.events)], inputs)
    sounds: Any = None
    robot: Any = None         # the robot's own speech muted (self_speech.RobotMute), or None
    if args.wav is not None or args.audio is not None:
        array = PRESETS[args.array] if args.array in PRESETS else MicArray.load(args.array)
        left_out = parse_channels(args.drop_mics, len(array.positions))
        k = default_subspace(len(array.positions) - len(left_out))
        if len(array.positions) - len(left_out) < 3:
            raise SettingError(f"{args.drop_mics}: leaves {len(array.positions) - len(left_out)} of "
                               f"{len(array.positions)} microphones; the localizer needs three",
                               field="--drop-mics")
        localizer = Localizer(array, fs=16000, method="normmusic", sources=k, equalize=args.equalize,
                              faulty=args.faulty_mics, drop_mics=left_out)
        stamped = _Stamped(localizer)
        if args.robot_speech is not None or args.robot_speaking is not None:
            from ..audio.self_speech import RobotMute
            robot = RobotMute(intervals=args.robot_speech, live=args.robot_speaking,
                              tail=args.robot_speech_tail,
                              warn=lambda m: print(f"ioi run: warning: {m}", file=sys.stderr))
            meta = {**meta, robot.key: robot.meta}
        if args.vad == "auto":
            vad_name, vad, note = auto_vad(16000)
            if note:
                print(f"ioi run: {note}", file=sys.stderr)
        else:
            vad_name, vad = args.vad, make_vad(args.vad, 16000)
        if args.wav is not None:
            sounds = _WavSounds(stamped.blocks(locate_wav(
                args.wav, localizer, SourceDetector(), yaw_deg=args.array_yaw_deg, vad=vad,
                muted=robot)))
        else:
            from ..audio.device import open_device_queue
            hop = localizer.nfft // 2
            q = open_device_queue(args.audio, channels=len(array.positions), rate=16000,
                                  block=localizer.nfft + 15 * hop, hop=16 * hop)
            sounds = _LiveSounds(q, stamped.locate(BlockLocator(localizer, SourceDetector(),
                                                                yaw_deg=args.array_yaw_deg, vad=vad,
                                                                muted=robot)), 16000)
        meta = {**meta, "audio": str(args.wav or f"device {args.audio}"), "array": array.name,
                "vad": vad_name, "localizer": {   # as ioi ssl's header records them
                    "method": localizer.method, "weighting": localizer.weighting,
                    "bin_weighting": localizer.bin_weighting, "freq_window": localizer.freq_window,
                    "freq_stride": localizer.freq_stride, "sources": localizer.sources,
                    "equalize": localizer.equalize, "faulty_mics": localizer.faulty,
                    "drop_mics": list(localizer.drop_mics),
                    "elevations_deg": localizer.elevations,
                    "rate_hz": localizer.fs, "nfft": localizer.nfft, "band_hz": list(localizer.band)}}
    log = EventLog(args.events, spec=spec.name, source=meta["source"]) if args.events else None
    trace = TraceWriter(args.output, meta=meta) if args.output else None
    show = progress(sys.stderr.isatty())
    frames = hits = told = 0
    last_t = 0.0
    interrupted = False
    ok = False
    # the outputs are closed inside: a second Ctrl-C while they end is ignored (guard.stop)
    with WholeLines() as guard:
        try:
            if sounds is not None and isinstance(sounds, _LiveSounds):
                sounds.queue.start()
            try:
                for t, image, name in images:
                    persons = see(seeing, images, t, image, name)
                    heard = sounds.at(t) if sounds is not None else []
                    if sounds is not None and len(stamped.events) != told:
                        show("")            # eq. C1's verdicts as they come, at their blocks' times
                        for tb, e in stamped.events[told:]:
                            print(f"ioi run: note: {mic_note(tb, e, len(array.positions))}", file=sys.stderr)
                        told = len(stamped.events)
                    events = det.process(t, persons, heard)
                    with guard.writing():   # a Ctrl-C waits for the lines and the counts of them
                        if trace is not None:
                            trace.frame(t, persons, heard)
                        if log is not None and events:
                            log.write(events)
                        frames += 1
                        last_t = t
                    for e in events:
                        if isinstance(e, Event) and e.detected:
                            show("")
                            print(f"{t:7.1f} s  IoI  person {e.person} ({e.path} path)", flush=True)
                            hits += 1
                    if frames % 10 == 0:
                        show(f"  {t:6.1f} s, {frames} frames, state {det.robot.state}")
            except KeyboardInterrupt:
                if args.camera is None:
                    raise
                interrupted = True
                guard.stop()                # a second Ctrl-C must not cut the outputs' ends short
            ok = True
        finally:
            if sounds is not None and isinstance(sounds, _LiveSounds):
                sounds.queue.close()
            for w in (trace, log):
                if w is not None:
                    if ok:
                        w.close()
                    else:
                        w.abort()
    show("")
    queue = getattr(sounds, "queue", None)
    dropped, flagged = getattr(queue, "dropped", 0), getattr(queue, "status_flags", 0)
    notes = vision_notes(seeing, images)
    notes += [f"{dropped} audio chunks dropped (processing fell behind)"] if dropped else []
    notes += [f"{flagged} audio chunks that PortAudio flagged (an overflow: samples lost)"] if flagged else []
    if sounds is None:
        notes.append("no --wav or --audio: the vision path only")
    elif isinstance(sounds, _WavSounds) and sounds.ended is not None and last_t > sounds.ended + 0.5:
        notes.append(f"the WAV ends at {sounds.ended:.1f} s, the images go on to {last_t:.1f} s "
                     "(silence after)")
    if robot is not None:
        robot.close()
        notes.append(f"{robot.count} audio blocks muted while the robot spoke")
    if sounds is not None and localizer.channel_events:     # eq. C1's verdicts, noted as they came
        n = len(localizer.channel_events)
        notes.append(f"{n} microphone event{'s' if n != 1 else ''} (in use at the end: "
                     f"{', '.join(map(str, localizer.channels_in_use))} of 0-{len(array.positions) - 1})")
    if sounds is not None and localizer.channels_unjudged:
        notes.append(f"{localizer.channels_unjudged} audio blocks in which fewer than half the microphones "
                     "heard anything: no microphone could be judged")
    notes += ["stopped by Ctrl-C"] if interrupted else []
    print(f"{frames} frames, {hits} IoI" + "".join(f"; {n}" for n in notes), file=sys.stderr)
    return 130 if interrupted else 0
