"""Multichannel WAV files: checked, read in blocks, localized block by block."""

from __future__ import annotations

import struct
import sys
import wave
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import AudioError
from .detection import SourceDetector
from .localizer import Localizer
from .tracker import SourceTracker
from .vad import VoiceActivity, steer

__all__ = ["read_wav_blocks", "locate_wav", "locate_signal", "locate_blocks", "Muted"]

Tracker = SourceTracker | SourceDetector   # what tells the sources of a block
Muted = Callable[[float, float], bool]     # (block start s, block end s) -> is the robot speaking


STDIN = "-"   # the WAV argument that reads standard input (a pipe from a recorder, say)


def _name(path: str | Path) -> str:
    return "standard input" if str(path) == STDIN else str(path)


def _open_wav(path: str | Path) -> Any:
    """The open ``wave`` reader of a 16- or 32-bit PCM WAV file (``-``: standard input, read as a
    stream); an AudioError names the file."""
    try:
        src: Any = sys.stdin.buffer if str(path) == STDIN else str(path)
        wf = wave.open(src, "rb")  # noqa: SIM115 - the caller closes it
    except (OSError, EOFError, wave.Error, struct.error) as exc:
        why = str(exc) or "it ends before its header does"
        raise AudioError(f"{_name(path)}: not a readable WAV file ({why})") from None
    except RuntimeError:   # the wave module's chunk reader, on a chunk size past the file
        why = "a chunk's size runs past its end"
        raise AudioError(f"{_name(path)}: not a readable WAV file ({why})") from None
    width = wf.getsampwidth()
    if width not in (2, 4):
        wf.close()
        raise AudioError(f"{_name(path)}: {8 * width}-bit samples; 16- and 32-bit PCM are supported")
    return wf


def _check_wav(wf: Any, path: str | Path, localizer: Localizer) -> None:
    """An AudioError naming the file unless ``localizer`` can read the open WAV ``wf``."""
    rate, ch = wf.getframerate(), wf.getnchannels()
    if rate != localizer.fs:
        raise AudioError(f"{_name(path)}: sample rate {rate} Hz, the localizer expects {localizer.fs} Hz")
    if ch != len(localizer.array.positions):
        raise AudioError(f"{_name(path)}: {ch} channels, array {localizer.array.name} has "
                         f"{len(localizer.array.positions)} microphones")


def read_wav_blocks(path: str | Path, *, block_samples: int, hop_samples: int
                    ) -> Any:
    """(start sample, channels x samples float array, rate, channels) for consecutive blocks of a
    PCM WAV file, read incrementally (memory bounded by one block)."""
    with _open_wav(path) as wf:
        yield from _blocks(wf, path, block_samples, hop_samples)


def _blocks(wf: Any, path: str | Path, block_samples: int, hop_samples: int
            ) -> Iterator[tuple[int, np.ndarray, int, int]]:
    """The blocks of an open WAV reader: each is yielded as soon as its samples have been read,
    so that a stream (standard input) is localized as it arrives."""
    ch, width, rate = wf.getnchannels(), wf.getsampwidth(), wf.getframerate()
    dtype = "<i2" if width == 2 else "<i4"
    scale = float(2 ** (8 * width - 1))
    buf = np.zeros((ch, 0))
    start = 0
    while True:
        need = block_samples - buf.shape[1]
        raw = wf.readframes(max(need, 0))
        if len(raw) % (ch * width):   # the file ends inside a sample: cut short
            whole = start + buf.shape[1] + len(raw) // (ch * width)
            raise AudioError(f"{_name(path)}: the WAV data ends inside a sample (after {whole} whole "
                             "samples): the file is cut short")
        if raw:
            data = np.frombuffer(raw, dtype=dtype).reshape(-1, ch).T / scale
            buf = np.concatenate([buf, data], axis=1)
        if buf.shape[1] < block_samples:
            return
        yield start, buf[:, :block_samples], rate, ch
        buf = buf[:, hop_samples:]
        start += hop_samples


def locate_wav(path: str | Path, localizer: Localizer, tracker: Tracker, *, block_frames: int = 16,
               yaw_deg: float = 0.0, vad: VoiceActivity | None = None, muted: Muted | None = None
               ) -> Iterator[tuple[float, list[dict[str, Any]]]]:
    """(t, sounds) per block: t is the block's centre time in the file, sounds in the robot frame
    (the array's azimuths turned by its mounting ``yaw_deg``), as ``ioi-trace`` sound dicts.

    The file (``-``: standard input) is opened and checked when this is called, not when the
    first block is read: a file the localizer cannot read (not a WAV, another rate, another
    channel count) is an AudioError before the caller has written anything. It is read once,
    block by block: a block's sounds come as soon as its samples have arrived."""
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
            yield from _blocks(wf, path, block, block_frames * hop)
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
    """(t, sounds) per block of samples ((start sample, channels x samples, rate, channels),
    ``block_frames`` STFT frames long, each ``block_frames`` hops after the last): localization,
    then tracking, then (with ``vad``) each source's speech probability from the block's new
    samples steered at it.

    ``muted(start_s, end_s)``, when given, says whether the robot itself was speaking during a
    block: such a block has no sounds, and neither the tracker nor the speech judges see it
    (the robot's own voice is not a source to track, nor a noise floor to learn)."""
    hop = localizer.nfft // 2
    block = localizer.nfft + (block_frames - 1) * hop
    step = block_frames * hop
    streams: dict[Any, Any] = {}
    for start, x, rate, _ch in blocks:
        t = (start + block / 2) / rate
        if muted is not None and muted(start / rate, (start + block) / rate):
            streams.clear()     # the speech judges start afresh after the robot's turn
            yield round(t, 6), []
            continue
        if not np.isfinite(x).all():
            raise AudioError(f"block at {start / rate:.3f} s: samples that are not finite numbers")
        spec = localizer.spectrum(x)
        sounds = []
        for src in tracker.observe(t, spec, localizer):
            az = (src["azimuth_deg"] + yaw_deg + 180.0) % 360.0 - 180.0
            sound = {"azimuth_deg": round(az, 2), "power": src["power"], "source_id": src["source_id"],
                     "onset": src["onset"]}
            if not localizer.array.planar:
                sound["elevation_deg"] = src["elevation_deg"]
            if vad is not None:
                stream = streams.get(src["source_id"])
                if stream is None or src["onset"]:
                    stream = streams[src["source_id"]] = vad.stream()
                y = steer(x[:, -step:] if step else x, localizer.array, src["azimuth_deg"],
                          src["elevation_deg"], rate)
                sound["speech_prob"] = round(stream.prob(y), 3)
            sounds.append(sound)
        yield round(t, 6), sounds
