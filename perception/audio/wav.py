"""Multichannel WAV files: checked, read in blocks, localized block by block."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import AudioError
from .arrays import MicArray
from .localizer import Localizer
from .vad import Phases, VoiceActivity, steer
from .wav_format import WavFormatError, WavReader, decode

__all__ = ["read_wav_blocks", "locate_wav", "locate_signal", "locate_blocks", "BlockLocator", "Muted"]


class Tracker(Protocol):
    """What tells the sources of a block from its spectrum: ``tracker.SourceTracker``,
    ``detection.SourceDetector`` or ``learned.TalkerDetector``."""
    ended: list[int]

    def observe(self, t: float, spectrum: np.ndarray, localizer: Localizer) -> list[dict[str, Any]]: ...


Muted = Callable[[float, float], bool]     # (block start s, block end s) -> is the robot speaking


STDIN = "-"   # the WAV argument that reads standard input (a pipe from a recorder, say)


def _name(path: str | Path) -> str:
    return "standard input" if str(path) == STDIN else str(path)


def _open_wav(path: str | Path) -> WavReader:
    """The open reader of a PCM (16, 24, 32-bit) or float WAV file (``-``: standard input, read
    as a stream); an AudioError names the file."""
    if str(path) == STDIN:
        if sys.stdin is None:
            raise AudioError("standard input is closed: there is no WAV to read")
        fh: Any = sys.stdin.buffer
        regular = False
    else:
        try:
            fh = open(path, "rb")  # noqa: SIM115 - the reader closes it
        except OSError as exc:
            raise AudioError(f"{path}: cannot read it ({exc.strerror or exc})") from None
        regular = Path(path).is_file()
    try:
        return WavReader(fh, regular=regular, owns=regular or str(path) != STDIN)
    except WavFormatError as exc:
        if str(path) != STDIN:
            fh.close()
        raise AudioError(f"{_name(path)}: not a readable WAV file ({exc})") from None
    except OSError as exc:
        raise AudioError(f"{_name(path)}: cannot read it ({exc.strerror or exc})") from None


def _check_wav(wf: Any, path: str | Path, localizer: Localizer) -> None:
    """An AudioError naming the file unless ``localizer`` can read the open WAV ``wf``."""
    rate, ch = wf.rate, wf.channels
    if rate != localizer.fs:
        # the learned method's network takes only the rate it was trained at: no --rate for it
        hint = (f"resample it to {localizer.fs} Hz, or use --method normmusic --rate {rate}"
                if localizer.method == "learned" else
                f"ioi ssl --rate {rate} localizes at the file's rate, and ioi merge joins "
                "its sounds to a vision trace")
        raise AudioError(f"{_name(path)}: sample rate {rate} Hz, the localizer expects {localizer.fs} Hz "
                         f"({hint})")
    if ch != len(localizer.array.positions):
        raise AudioError(f"{_name(path)}: {ch} channel{'s' if ch != 1 else ''}, array "
                         f"{localizer.array.name} has {len(localizer.array.positions)} microphones")


def read_wav_blocks(path: str | Path, *, block_samples: int, hop_samples: int
                    ) -> Any:
    """(start sample, channels x samples float array, rate, channels) for consecutive blocks of a
    PCM WAV file, read incrementally (memory bounded by one block)."""
    with _open_wav(path) as wf:
        yield from _blocks(wf, path, block_samples, hop_samples)


def _blocks(wf: WavReader, path: str | Path, block_samples: int, hop_samples: int,
            max_seconds: float | None = None) -> Iterator[tuple[int, np.ndarray, int, int]]:
    """The blocks of an open WAV reader: each is yielded as soon as its samples have been read,
    so that a stream (standard input) is localized as it arrives; with ``max_seconds``, only
    the blocks that end by then."""
    ch, width, rate = wf.channels, wf.width, wf.rate
    limit = float("inf") if max_seconds is None else max_seconds * rate + 1e-6
    buf = np.zeros((ch, 0))
    start = 0
    while start + block_samples <= limit:
        need = block_samples - buf.shape[1]
        try:
            raw = wf.readframes(max(need, 0))
        except OSError as exc:
            raise AudioError(f"{_name(path)}: cannot read it ({exc.strerror or exc})") from None
        if len(raw) % (ch * width):   # the file ends inside a sample: cut short
            whole = start + buf.shape[1] + len(raw) // (ch * width)
            raise AudioError(f"{_name(path)}: the WAV data ends inside a sample (after {whole} whole "
                             "samples): the file is cut short")
        if raw:
            buf = np.concatenate([buf, decode(raw, ch, width, wf.kind)], axis=1)
        if buf.shape[1] < block_samples:
            if wf.short:
                raise AudioError(f"{_name(path)}: the file is cut short: its header says "
                                 f"{wf.frames:,} samples per channel, it has {wf.read_frames:,}")
            return
        yield start, buf[:, :block_samples], rate, ch
        buf = buf[:, hop_samples:]
        start += hop_samples


def locate_wav(path: str | Path, localizer: Localizer, tracker: Tracker, *, block_frames: int = 16,
               yaw_deg: float = 0.0, vad: VoiceActivity | None = None, muted: Muted | None = None,
               max_seconds: float | None = None) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    """(t, sounds) per block: t is the block's centre time in the file, sounds in the robot frame
    (the array's azimuths turned by its mounting ``yaw_deg``), as ``ioi-trace`` sound dicts.

    The file (``-``: standard input) is opened and checked when this is called, not when the
    first block is read: a file the localizer cannot read (not a WAV, another rate, another
    channel count) is an AudioError before the caller has written anything. It is read once,
    block by block: a block's sounds come as soon as its samples have arrived; with
    ``max_seconds``, only the blocks that end by then are read."""
    wf = _open_wav(path)
    try:
        _check_wav(wf, path, localizer)
    except AudioError:
        wf.close()
        raise
    hop = localizer.nfft // 2
    block = localizer.nfft + (block_frames - 1) * hop

    def blocks() -> Iterator[tuple[int, np.ndarray, int, int]]:
        with wf:
            yield from _blocks(wf, path, block, block_frames * hop, max_seconds)
    return locate_blocks(blocks(), localizer, tracker, block_frames=block_frames, yaw_deg=yaw_deg, vad=vad,
                         muted=muted)


def locate_signal(x: np.ndarray, rate: int, localizer: Localizer, tracker: Tracker, *, block_frames: int = 16,
                  yaw_deg: float = 0.0, vad: VoiceActivity | None = None, muted: Muted | None = None
                  ) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    """As :func:`locate_wav`, on samples already in memory (channels x samples, at ``rate``):
    the same blocks, localization and tracking, so that a benchmark measures what
    ``ioi ssl`` reports."""
    if rate != localizer.fs or x.ndim != 2 or x.shape[0] != len(localizer.array.positions):
        raise AudioError(f"expected {len(localizer.array.positions)} channels at {localizer.fs} Hz, got "
                         f"{x.shape[0] if x.ndim == 2 else x.shape} at {rate} Hz")
    hop = localizer.nfft // 2
    block = localizer.nfft + (block_frames - 1) * hop

    def blocks() -> Iterator[tuple[int, np.ndarray, int, int]]:
        for start in range(0, x.shape[1] - block + 1, block_frames * hop):
            yield start, x[:, start:start + block], rate, x.shape[0]
    return locate_blocks(blocks(), localizer, tracker, block_frames=block_frames, yaw_deg=yaw_deg, vad=vad,
                         muted=muted)


def locate_blocks(blocks: Iterable[tuple[int, np.ndarray, int, int]], localizer: Localizer, tracker: Tracker,
                  *, block_frames: int = 16, yaw_deg: float = 0.0, vad: VoiceActivity | None = None,
                  muted: Muted | None = None) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    """(t, sounds) per block of samples ((start sample, channels x samples, rate, channels)):
    :class:`BlockLocator` on each, in order."""
    locate = BlockLocator(localizer, tracker, block_frames=block_frames, yaw_deg=yaw_deg, vad=vad,
                          muted=muted)
    for start, x, rate, _ch in blocks:
        yield locate(start, x, rate)


class BlockLocator:
    """One block at a time, in order: ``locate(start, x, rate)`` -> (t, sounds) for the block of
    samples ``x`` (channels x samples, ``block_frames`` STFT frames long, each block
    ``block_frames`` hops after the last) that starts at sample ``start``: localization, then
    tracking, then (with ``vad``) each source's speech probability from the block's new samples
    steered at it. For a caller that gets its blocks one by one (a live loop), as
    :func:`locate_blocks` does for an iterable.

    ``muted(start_s, end_s)``, when given, says whether the robot itself was speaking during a
    block: such a block has no sounds, and neither the tracker nor the speech judges see it
    (the robot's own voice is not a source to track, nor a noise floor to learn)."""

    def __init__(self, localizer: Localizer, tracker: Tracker, *, block_frames: int = 16,
                 yaw_deg: float = 0.0, vad: VoiceActivity | None = None, muted: Muted | None = None) -> None:
        self.localizer, self.tracker, self.yaw_deg = localizer, tracker, yaw_deg
        self.vad, self.muted = vad, muted
        hop = localizer.nfft // 2
        self.block = localizer.nfft + (block_frames - 1) * hop
        self.step = block_frames * hop
        self._streams: dict[Any, Any] = {}
        self._phases = Phases(localizer.array)
        self._steer_with: tuple[tuple[int, ...], Any, MicArray] | None = None   # a subarray's
        localizer.reset()             # a new stream: the learned method forgets an earlier one

    def __call__(self, start: int, x: np.ndarray, rate: int) -> tuple[float, list[dict[str, Any]]]:
        localizer, block, step = self.localizer, self.block, self.step
        t = (start + block / 2) / rate
        if self.muted is not None and self.muted(start / rate, (start + block) / rate):
            self._streams.clear()     # the speech judges start afresh after the robot's turn
            localizer.reset(keep_gains=True)   # the learned method forgets the block before it
            return round(t, 6), []
        if not np.isfinite(x).all():
            raise AudioError(f"block at {start / rate:.3f} s: samples that are not finite numbers")
        spec = localizer.spectrum(x)     # (eq. C1 may change the microphones in use: channels.py)
        sounds = []
        judged = x[:, -step:] if step else x
        array, phases = localizer.array, self._phases
        use = localizer.channels_in_use
        if len(use) != len(array.positions):    # steered with the microphones in use only
            if self._steer_with is None or self._steer_with[0] != use:
                sub = MicArray(f"{array.name} without {sorted(set(range(len(array.positions))) - set(use))}",
                               tuple(array.positions[c] for c in use))
                self._steer_with = (use, Phases(sub), sub)
            _use, phases, array = self._steer_with
            judged = judged[list(use)]
        judged_spec = None                     # its FFT, shared by the block's sources
        to_judge: list[tuple[dict[str, Any], Any, np.ndarray]] = []
        for src in self.tracker.observe(t, spec, localizer):
            az = (src["azimuth_deg"] + self.yaw_deg + 180.0) % 360.0 - 180.0
            sound = {"azimuth_deg": round(az, 2), "power": src["power"], "source_id": src["source_id"],
                     "onset": src["onset"]}
            if not localizer.array.planar:
                sound["elevation_deg"] = src["elevation_deg"]
            if self.vad is not None:
                stream = self._streams.get(src["source_id"])
                if stream is None or src["onset"]:
                    stream = self._streams[src["source_id"]] = self.vad.stream()
                if judged_spec is None:
                    judged_spec = np.fft.rfft(judged, axis=1)
                y = steer(judged, array, src["azimuth_deg"], src["elevation_deg"], rate,
                          spectrum=judged_spec, phases=phases)
                to_judge.append((sound, stream, y))
            sounds.append(sound)
        if to_judge and self.vad is not None:     # the block's sources judged together
            probs = self.vad.probs([s for _o, s, _y in to_judge], [y for _o, _s, y in to_judge])
            for (sound, _s, _y), p in zip(to_judge, probs):
                if p is not None:       # None: not judged yet (a block shorter than silero's chunk)
                    sound["speech_prob"] = round(p, 3)
        return round(t, 6), sounds
