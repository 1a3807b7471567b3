"""Live input from a sound card (``ioi ssl --device``), through sounddevice (PortAudio).

sounddevice is imported only here, when a device is listed or opened (install extra
``live``; on Debian, PortAudio is the package ``libportaudio2``). The stream is read in
blocking mode from the caller's thread (PortAudio keeps its own audio thread; there are no
Python threads): each block of the localizer is yielded as soon as its last hop of samples
has arrived, so the latency is one block plus its processing. The block's time is its
sample count since the stream started (the sound card's clock, not the computer's), so the
same samples give the same trace. Samples are read as 16-bit integers (what sound cards
deliver; PortAudio converts where a card differs). A read that PortAudio reports as overflowed (samples
lost because processing fell behind) is counted: ``DeviceBlocks.overflows``. A device that
fails while it records is an AudioError; ``ioi ssl`` then keeps the blocks done.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import AudioError

__all__ = ["DeviceBlocks", "DeviceQueue", "input_devices", "open_device", "open_device_queue",
           "sounddevice_missing"]


def sounddevice_missing() -> str | None:
    """Why live input cannot be used here (None: it can)."""
    try:
        import sounddevice  # noqa: F401
    except ImportError:
        return "live input needs sounddevice: pip install 'ioi-fsm[live]'"
    except OSError as exc:   # sounddevice is there, the PortAudio library is not
        return f"live input needs the PortAudio library (Debian: apt-get install libportaudio2): {exc}"
    return None


def _sd() -> Any:
    why = sounddevice_missing()
    if why is not None:
        raise AudioError(why, field="--device")
    import sounddevice
    return sounddevice


def input_devices() -> list[dict[str, Any]]:
    """The devices that can record: index, name, host API, input channels, default rate."""
    sd = _sd()
    apis = sd.query_hostapis()
    out = []
    for i, d in enumerate(sd.query_devices()):
        if d["max_input_channels"] > 0:
            out.append({"index": i, "name": d["name"], "host_api": apis[d["hostapi"]]["name"],
                        "input_channels": int(d["max_input_channels"]),
                        "default_rate_hz": float(d["default_samplerate"])})
    return out


def _resolve(name: str) -> int | str:
    """A device index (a number) or a name as sounddevice matches it (a unique substring)."""
    return int(name) if name.strip().isdigit() else name


@dataclass
class DeviceBlocks:
    """An open input stream, read as the localizer's blocks: iterate for (start sample,
    channels x samples, rate, channels); ``max_seconds`` stops after that much audio."""
    stream: Any
    channels: int
    rate: int
    block: int
    hop: int
    max_seconds: float | None = None
    overflows: int = 0
    samples: int = 0
    _closed: bool = field(default=False, repr=False)

    def __iter__(self) -> Iterator[tuple[int, np.ndarray, int, int]]:
        limit = math.inf if self.max_seconds is None else self.max_seconds * self.rate
        buf = np.zeros((self.channels, 0))
        start = 0
        try:
            self.stream.start()
            while start + self.block <= limit:
                need = self.block - buf.shape[1]
                data, overflowed = self._read(need)
                self.overflows += bool(overflowed)
                self.samples += len(data)
                buf = np.concatenate([buf, np.asarray(data, dtype=float).T / 32768.0], axis=1)
                yield start, buf, self.rate, self.channels
                buf = buf[:, self.hop:]
                start += self.hop
        finally:
            self.close()

    def _read(self, n: int) -> tuple[Any, bool]:
        """n frames, and whether samples were lost; an AudioError when the device fails (it
        was unplugged, say), naming ``--device`` and the time."""
        import sounddevice as sd
        try:
            data, overflowed = self.stream.read(n)
        except sd.PortAudioError as exc:
            raise AudioError(f"the device stopped after {self.samples / self.rate:.3f} s of audio: {exc}",
                             field="--device") from None
        return data, bool(overflowed)

    def close(self) -> None:
        _close(self)


def _close(reader: Any) -> None:
    """Stop and close a reader's stream, once."""
    if not reader._closed:
        reader._closed = True
        try:
            reader.stream.stop()
        finally:
            reader.stream.close()


def open_device(name: str, *, channels: int, rate: int, block: int, hop: int,
                max_seconds: float | None = None) -> DeviceBlocks:
    """Open input device ``name`` (an index or a unique part of its name) for ``channels``
    channels at ``rate`` Hz; an AudioError naming ``--device`` when it does not exist, has
    fewer input channels, or cannot record at that rate. Nothing is read until iterated."""
    sd = _sd()
    dev = _resolve(name)
    try:
        info = sd.query_devices(dev, "input")
    except (ValueError, OverflowError, sd.PortAudioError) as exc:
        known = "; ".join(f"{d['index']}: {d['name']}" for d in input_devices()) or "none"
        if "Multiple" in str(exc):
            raise AudioError(f"{name}: names more than one input device (give its index or more of its "
                             f"name); input devices: {known}", field="--device") from None
        raise AudioError(f"{name}: no such input device; input devices: {known}", field="--device") from None
    if info["max_input_channels"] < channels:
        raise AudioError(f"{name}: {info['name']} records {info['max_input_channels']} channels, the array "
                         f"has {channels} microphones", field="--device")
    try:
        sd.check_input_settings(device=dev, channels=channels, samplerate=rate, dtype="int16")
        stream = sd.InputStream(device=dev, channels=channels, samplerate=rate, dtype="int16",
                                blocksize=hop, latency="low")
    except (ValueError, sd.PortAudioError) as exc:
        raise AudioError(f"{name}: cannot record {channels} channels at {rate} Hz ({exc})",
                         field="--device") from None
    return DeviceBlocks(stream, channels, rate, block, hop, max_seconds)


class DeviceQueue:
    """An input stream read without blocking, for a loop that also waits on something else
    (a camera): PortAudio's callback puts each chunk of samples in a bounded queue;
    ``blocks()`` returns the localizer's blocks whose samples have all arrived, oldest
    first. A chunk that finds the queue full is dropped and counted (``dropped``); the
    blocks' times stay sample counts of what arrived."""

    def __init__(self, stream_factory: Any, *, channels: int, rate: int, block: int, hop: int,
                 max_chunks: int = 256) -> None:
        import queue
        self._q: Any = queue.Queue(maxsize=max_chunks)
        self.dropped = 0
        self.channels, self.rate, self.block, self.hop = channels, rate, block, hop
        self._buf = np.zeros((channels, 0))
        self._start = 0
        self.status_flags = 0

        def callback(indata: Any, frames: int, _time: Any, status: Any) -> None:   # PortAudio's thread
            if status:
                self.status_flags += 1
            try:
                self._q.put_nowait(np.array(indata, dtype=np.int16, copy=True))
            except queue.Full:
                self.dropped += 1
        self.stream = stream_factory(callback)
        self._closed = False

    def start(self) -> None:
        self.stream.start()

    def blocks(self) -> list[tuple[int, np.ndarray]]:
        """(start sample, channels x samples) of every block now complete."""
        import queue
        while True:
            try:
                chunk = self._q.get_nowait()
            except queue.Empty:
                break
            self._buf = np.concatenate([self._buf, chunk.astype(float).T / 32768.0], axis=1)
        out = []
        while self._buf.shape[1] >= self.block:
            out.append((self._start, self._buf[:, :self.block].copy()))
            self._buf = self._buf[:, self.hop:]
            self._start += self.hop
        return out

    def close(self) -> None:
        _close(self)


def open_device_queue(name: str, *, channels: int, rate: int, block: int, hop: int) -> DeviceQueue:
    """As :func:`open_device`, read through PortAudio's callback into a :class:`DeviceQueue`."""
    sd = _sd()
    dev = _resolve(name)
    open_device(name, channels=channels, rate=rate, block=block, hop=hop).stream.close()  # the same checks

    def factory(callback: Any) -> Any:
        try:
            return sd.InputStream(device=dev, channels=channels, samplerate=rate, dtype="int16",
                                  blocksize=hop, latency="low", callback=callback)
        except (ValueError, sd.PortAudioError) as exc:
            raise AudioError(f"{name}: cannot record {channels} channels at {rate} Hz ({exc})",
                             field="--audio") from None
    return DeviceQueue(factory, channels=channels, rate=rate, block=block, hop=hop)
