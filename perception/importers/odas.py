"""ODAS (introlab/odas) sound localization output as a frame source (``--format odas``).

ODAS writes a stream of pretty-printed JSON objects (not one per line), to a file or its
sockets: SSL potentials ``{"timeStamp": N, "src": [{"x", "y", "z", "E"}, ...]}`` and SST
tracked sources ``{"timeStamp": N, "src": [{"id", "tag", "x", "y", "z", "activity"}, ...]}``
(an id of 0 is an empty slot). Each object is a frame at ``t = timeStamp / rate_hz`` (ODAS's
frames are its hop: 128 samples at 16 kHz, 125 per second, by default); its sources are
sounds with a direction vector (the array's frame, turned by ``yaw_deg`` into the robot's):

* SST: every source with an id and ``activity >= min_activity`` (0.5), its id the sound's
  ``source_id``, ``onset`` on its first frame;
* SSL: every potential with ``E >= min_energy`` (0.5; E is an energy, not an elevation).

A malformed object stops reading with a TraceError naming the file and the object's number
(``skip_bad_lines``: skipped and counted).

ODAS's sockets are clients: its configuration names the address it sends each stream to
(``interface: {type = "socket"; ip = ...; port = ...}``). A ``path`` of the form
``tcp://HOST:PORT`` listens there (``tcp://127.0.0.1:9000`` for SST on this machine) for
``listen_s`` seconds, takes one connection and reads it until ODAS closes it (or Ctrl-C:
what came is kept).
"""

from __future__ import annotations

import codecs
import json
import math
import os
import socket
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import TraceError
from ..frame import Sound
from .base import ImportedSource

__all__ = ["OdasSource", "json_objects", "tcp_address"]

MAX_OBJECT_BYTES = 1 << 20


def json_objects(fh: Any, name: str) -> Iterator[tuple[int, Any]]:
    """(number, object) for each JSON value of a stream of concatenated values, read in chunks
    (a value longer than 1 MB is refused). A text file over a byte buffer is read with the
    buffer's ``read1``, which returns what has arrived (up to 64 KB) instead of waiting for a
    whole chunk: from a socket or a named pipe each object comes out as soon as it is complete."""
    dec = json.JSONDecoder()
    buf, n = "", 0
    first = True
    raw = getattr(fh, "buffer", None)
    read1 = getattr(raw, "read1", None)
    utf8 = codecs.getincrementaldecoder("utf-8")()
    while True:
        try:
            if read1 is not None:
                data = read1(65536)
                chunk = utf8.decode(data, final=not data)
            else:
                chunk = fh.read(65536)
        except UnicodeDecodeError as exc:
            raise TraceError(f"not UTF-8 text (byte {exc.start} of a chunk): not an ODAS stream",
                             source=name) from None
        if first:
            chunk, first = chunk.lstrip("\ufeff"), False     # a byte-order mark
        buf += chunk
        while True:
            stripped = buf.lstrip()
            if not stripped:
                buf = ""
                break
            try:
                obj, end = dec.raw_decode(stripped)
            except RecursionError:
                raise TraceError(f"object {n + 1}: nested too deeply", source=name) from None
            except ValueError as exc:   # a number of thousands of digits (JSONDecodeError is one too)
                if not isinstance(exc, json.JSONDecodeError):
                    raise TraceError(f"object {n + 1}: {str(exc)[:120]}", source=name) from None
                if not chunk:   # at the end: what is left is not JSON
                    raise TraceError(f"object {n + 1}: not JSON ({exc.msg})", source=name) from None
                if len(stripped) > MAX_OBJECT_BYTES:
                    raise TraceError(f"object {n + 1}: longer than {MAX_OBJECT_BYTES:,} bytes",
                                     source=name) from None
                buf = stripped
                break
            n += 1
            yield n, obj
            buf = stripped[end:]
        if not chunk:
            return


def tcp_address(text: str) -> tuple[str, int] | None:
    """``tcp://HOST:PORT`` -> (host, port); None for anything else (a file). (A path made of it
    has lost one slash: ``tcp:/HOST:PORT`` is read alike.)"""
    if not text.startswith("tcp:/"):
        return None
    host, sep, port = text[len("tcp:/"):].lstrip("/").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise TraceError("expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:9000)", source=text)
    return host.strip("[]"), int(port)


def _finite(d: Any, key: str) -> float:
    """``d[key]`` as a finite number (a ValueError naming the key otherwise)."""
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise ValueError(f"{key} is not a finite number ({type(v).__name__})")
    return float(v)


def _rotate(x: float, y: float, z: float, yaw_deg: float) -> tuple[float, float, float]:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return (c * x - s * y, s * x + c * y, z)


def _is_fifo(path: str | Path) -> bool:
    try:
        return stat.S_ISFIFO(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


class OdasSource(ImportedSource):
    record = "object"

    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False, rate_hz: float = 125.0,
                 min_activity: float = 0.5, min_energy: float = 0.5, yaw_deg: float = 0.0,
                 listen_s: float = 30.0) -> None:
        super().__init__(path, skip_bad_lines=skip_bad_lines, meta={"format": "odas", "rate_hz": rate_hz})
        self.rate_hz, self.yaw_deg = rate_hz, yaw_deg
        self.min_activity, self.min_energy = min_activity, min_energy
        self.address = tcp_address(str(path))
        # a socket or a named pipe (ODAS writing into a FIFO): live, Ctrl-C ends it, keeping what came
        self.live = self.address is not None or _is_fifo(path)
        self.listen_s = listen_s
        self._text = str(path) if self.address is None else "tcp://{}:{}".format(*self.address)

    @property
    def name(self) -> str:
        return self._text

    def _open_text(self) -> Any:
        if self.address is None:
            return super()._open_text()
        host, port = self.address
        try:
            family = socket.AF_INET6 if ":" in host else socket.AF_INET
            server = socket.create_server((host, port), family=family)
        except OSError as exc:
            raise TraceError(f"cannot listen there: {exc.strerror or exc}", source=self.name) from None
        with server:
            server.settimeout(self.listen_s)
            try:
                conn, _peer = server.accept()
            except TimeoutError:
                raise TraceError(f"ODAS did not connect within {self.listen_s:g} s (its socket sink must "
                                 f"name {host}:{port})", source=self.name) from None
        return conn.makefile("r", encoding="utf-8", newline="")

    def __iter__(self) -> Iterator[tuple[float, list[Any], list[Sound]]]:
        seen: set[Any] = set()
        last = -math.inf
        with self._open_text() as fh:
            for n, obj in json_objects(fh, self.name):
                try:
                    t, sounds = self._frame(obj, seen)
                    if t < last:
                        raise ValueError(f"timeStamp went backwards ({t * self.rate_hz:g} after "
                                         f"{last * self.rate_hz:g})")
                except (KeyError, TypeError, ValueError, OverflowError) as exc:
                    self._bad(n, f"not an ODAS SSL/SST object ({exc})")
                    continue
                last = t
                self._seen(t)
                yield t, [], sounds

    def _frame(self, obj: Any, seen: set[Any]) -> tuple[float, list[Sound]]:
        stamp = obj["timeStamp"]
        if isinstance(stamp, bool) or not isinstance(stamp, int | float) or not math.isfinite(stamp):
            raise ValueError(f"timeStamp {stamp!r} is not a number")
        sounds = []
        for s in obj["src"]:
            x, y, z = (_finite(s, k) for k in ("x", "y", "z"))
            if "id" in s:      # SST: a tracked source
                sid = s["id"]
                if isinstance(sid, bool) or not isinstance(sid, int | str):
                    raise ValueError(f"id {str(sid)[:40]!r} is not an integer or a string")
                activity = _finite(s, "activity")
                if sid == 0 or activity < self.min_activity or (x, y, z) == (0, 0, 0):
                    continue
                sounds.append(Sound(direction=_rotate(x, y, z, self.yaw_deg), power=activity,
                                    source_id=sid, onset=sid not in seen))
                seen.add(sid)
            else:              # SSL: a potential
                energy = _finite(s, "E")
                if energy < self.min_energy or (x, y, z) == (0, 0, 0):
                    continue
                sounds.append(Sound(direction=_rotate(x, y, z, self.yaw_deg), power=energy))
        return round(float(stamp) / self.rate_hz, 6), sounds
