"""A reader of RIFF/WAVE files as recorders and audio tools write them: PCM (16, 24 or 32 bits)
or IEEE float (32 bits), in the plain header or in WAVE_FORMAT_EXTENSIBLE (which sox writes
for every file of more than two channels, and arecord for some), from a file or a stream.

Only the header is parsed here; the samples are read by ``readframes`` as they are needed.
A stream (standard input) may give an unknown data size (0 or 0xFFFFFFFF, as a recorder
writing to a pipe does): it is read to its end. A regular file whose data ends before its
header says is reported by ``WavReader.short`` (how many sample frames are missing).
"""

from __future__ import annotations

import struct
from typing import IO, Any

import numpy as np

__all__ = ["WavReader", "WavFormatError", "decode"]

PCM, FLOAT, EXTENSIBLE = 1, 3, 0xFFFE
MAX_HEADER_CHUNK = 1 << 20    # a chunk before the data (LIST, JUNK, ...) longer than this is refused


class WavFormatError(ValueError):
    """Not a WAV file this reader takes (the message says why)."""


class WavReader:
    """``open(fh)`` reads the header; then ``channels``, ``rate``, ``width`` (bytes per sample),
    ``kind`` (``pcm`` or ``float``), ``frames`` (None when the stream does not say) and
    ``readframes(n)``."""

    def __init__(self, fh: IO[bytes], *, regular: bool, owns: bool = True) -> None:
        self.fh, self.regular, self.owns = fh, regular, owns
        self.read_frames = 0
        head = self._exact(12, "the RIFF header")
        if head[:4] not in (b"RIFF", b"RF64") or head[8:12] != b"WAVE":
            raise WavFormatError("no RIFF/WAVE header")
        fmt: bytes | None = None
        while True:
            cid, size = struct.unpack("<4sI", self._exact(8, "a chunk header"))
            if cid == b"data":
                break
            if size > MAX_HEADER_CHUNK:
                raise WavFormatError(f"a {cid.decode('latin-1')!r} chunk of {size:,} bytes before the data")
            body = self._exact(size + (size & 1), f"the {cid.decode('latin-1')!r} chunk")
            if cid == b"fmt ":
                fmt = body[:size]
        if fmt is None or len(fmt) < 16:
            raise WavFormatError("no format chunk before the data")
        tag, ch, rate, _byte_rate, align, bits = struct.unpack("<HHIIHH", fmt[:16])
        if tag == EXTENSIBLE:
            if len(fmt) < 40:
                raise WavFormatError("an extensible format chunk shorter than 40 bytes")
            tag = struct.unpack("<H", fmt[24:26])[0]      # the sub-format GUID's first two bytes
        if tag not in (PCM, FLOAT):
            raise WavFormatError(f"format code {tag}: PCM or IEEE float samples are read")
        width = bits // 8
        if ch < 1 or rate < 1 or bits % 8 or width < 1 or align != ch * width:
            raise WavFormatError(f"an inconsistent format ({ch} channels, {bits} bits, block {align})")
        if tag == PCM and width not in (2, 3, 4):
            raise WavFormatError(f"{bits}-bit PCM samples; 16-, 24- and 32-bit PCM are read")
        if tag == FLOAT and width != 4:
            raise WavFormatError(f"{bits}-bit float samples; 32-bit float is read")
        self.channels, self.rate, self.width = ch, rate, width
        self.kind = "pcm" if tag == PCM else "float"
        unknown = size in (0, 0xFFFFFFFF) and not regular or head[:4] == b"RF64"
        self.frames: int | None = None if unknown else size // align

    def _exact(self, n: int, what: str) -> bytes:
        data = self.fh.read(n)
        if len(data) != n:
            raise WavFormatError(f"it ends inside {what}")
        return data

    def readframes(self, n: int) -> bytes:
        """Up to ``n`` sample frames (fewer at the end of the data)."""
        if self.frames is not None:
            n = min(n, self.frames - self.read_frames)
        if n <= 0:
            return b""
        data = self.fh.read(n * self.channels * self.width)
        self.read_frames += len(data) // (self.channels * self.width)
        return data

    @property
    def short(self) -> int:
        """Sample frames the header promised that the file does not have (0: none missing)."""
        return 0 if self.frames is None else max(0, self.frames - self.read_frames)

    def close(self) -> None:
        """Close the file (not a stream it was given, such as standard input)."""
        if self.owns:
            self.fh.close()

    def __enter__(self) -> WavReader:
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()


def decode(raw: bytes, channels: int, width: int, kind: str) -> np.ndarray:
    """Interleaved samples as channels x samples floats in -1..1."""
    if kind == "float":
        a = np.frombuffer(raw, dtype="<f4").astype(float)
    elif width == 3:
        b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        a = ((b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)) << 8 >> 8) / float(1 << 23)
    else:
        a = np.frombuffer(raw, dtype="<i2" if width == 2 else "<i4") / float(1 << (8 * width - 1))
    out: np.ndarray = a.reshape(-1, channels).T
    return out
