"""The ``ioi-trace`` v1 format (JSON Lines): streaming reader and writer, and the event log.

Format (a public interface; docs/trace-format.md has the full text):

* line 1, header: ``{"format": "ioi-trace", "version": 1}`` plus an optional ``"meta"`` object;
* frame lines: ``{"t": seconds, "persons": [...], "sounds": [...]}``, ``t`` non-decreasing;
  a person ``{"id": str, "position": [x, y, z]}`` with optional ``"frontal": bool`` and/or
  ``"yaw_deg"``, ``"pitch_deg"`` (no face keys, or null: no face seen); a sound
  ``{"azimuth_deg": deg}`` with optional ``"elevation_deg"``, ``"power"``, or
  ``{"direction": [x, y, z]}``; missing ``persons``/``sounds`` mean nobody / silence;
* ground-truth lines anywhere: ``{"truth": {"person": id, "start": s, "end": s,
  "kind": "speak_and_look" | "look"}}``;
* unknown keys are ignored; blank lines are skipped.

Coordinates: metres, robot frame, robot at the origin, x forward, y left, z up (REP-103).
A malformed line stops reading with a :class:`TraceError` naming the file, the line
and the problem; with ``skip_bad_lines=True`` it is skipped and counted instead.
Nothing is read whole: frames are yielded one line at a time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ioi_fsm.errors import IoIError

try:  # a faster JSON parser when installed (pip install 'ioi-fsm[perception]')
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

__all__ = ["TraceError", "Truth", "TraceReader", "TraceWriter", "EventLog", "check_frame",
           "check_truth", "FORMAT", "VERSION", "TRUTH_KINDS"]

FORMAT, VERSION = "ioi-trace", 1
TRUTH_KINDS = ("speak_and_look", "look")
_NUM = (int, float)


class TraceError(IoIError):
    """A trace line is malformed; ``source``, ``line`` and ``problem`` say where and what."""

    def __init__(self, problem: str, *, source: str = "<trace>", line: int | None = None) -> None:
        self.source, self.line, self.problem = source, line, problem
        loc = source if line is None else f"{source}:{line}"
        super().__init__(f"{loc}: {problem}")


@dataclass(frozen=True)
class Truth:
    """A ground-truth interval: ``person`` is initiating interaction from ``start`` to ``end``."""
    person: str
    start: float
    end: float
    kind: str
    line: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"truth": {"person": self.person, "start": self.start, "end": self.end,
                          "kind": self.kind}}


def _finite(v: object) -> bool:
    return type(v) in _NUM and v == v and v not in (math.inf, -math.inf)  # type: ignore[comparison-overlap]


def _vec3(v: object) -> bool:
    return type(v) is list and len(v) == 3 and _finite(v[0]) and _finite(v[1]) and _finite(v[2])


def check_frame(obj: object, previous_t: float) -> tuple[float, list[dict[str, Any]], list[dict[str, Any]]]:
    """Validate one frame object; return (t, persons, sounds) or raise ValueError(problem).

    A fast path accepts well-formed frames with few operations per value (``v - v == 0``
    holds exactly for finite numbers, and raises for non-numbers); anything it does not
    accept goes through the detailed check, which names the problem.
    """
    if type(obj) is dict:
        t = obj.get("t")
        persons = obj.get("persons")
        sounds = obj.get("sounds")
        if persons is None:
            persons = []
        if sounds is None:
            sounds = []
        try:
            ok = (t >= previous_t and t - t == 0 and type(t) is not bool  # type: ignore[operator]
                  and type(persons) is list and type(sounds) is list)
            if ok and persons:
                ids: set[str] = set()
                for p in persons:
                    pid = p["id"]
                    pos = p["position"]
                    x, y, z = pos
                    yaw, pitch, fr = p.get("yaw_deg"), p.get("pitch_deg"), p.get("frontal")
                    if not (type(pid) is str and pid and pid not in ids and type(pos) is list
                            and x - x == 0 and y - y == 0 and z - z == 0
                            and type(x) is not bool and type(y) is not bool and type(z) is not bool
                            and (yaw is None or (yaw - yaw == 0 and type(yaw) is not bool))
                            and (pitch is None or (pitch - pitch == 0 and type(pitch) is not bool))
                            and (fr is None or type(fr) is bool)):
                        ok = False
                        break
                    ids.add(pid)
            if ok and sounds:
                for snd in sounds:
                    az = snd.get("azimuth_deg")
                    el, pw = snd.get("elevation_deg"), snd.get("power")
                    if not (az is not None and az - az == 0 and type(az) is not bool
                            and (el is None or (el - el == 0 and type(el) is not bool))
                            and (pw is None or (pw - pw == 0 and type(pw) is not bool))):
                        ok = False
                        break
        except (TypeError, ValueError, KeyError, AttributeError):
            ok = False
        if ok:
            return t, persons, sounds  # type: ignore[return-value]
    return _check_frame_detailed(obj, previous_t)


def _check_frame_detailed(obj: object, previous_t: float
                          ) -> tuple[float, list[dict[str, Any]], list[dict[str, Any]]]:
    if type(obj) is not dict:
        raise ValueError(f"a frame must be a JSON object, got {type(obj).__name__}")
    t = obj.get("t")
    if t is None:
        raise ValueError("missing 't' (a frame needs its time in seconds)")
    if not _finite(t) or type(t) is bool:
        raise ValueError(f"'t' must be a finite number of seconds, got {t!r}")
    if t < previous_t:
        raise ValueError(f"time went backwards: t={t!r} after t={previous_t!r}")
    persons = obj.get("persons")
    if persons is None:
        persons = []
    elif type(persons) is not list:
        raise ValueError("'persons' must be a list")
    seen: set[str] = set()
    for k, p in enumerate(persons):
        if type(p) is not dict:
            raise ValueError(f"persons[{k}] must be an object")
        pid = p.get("id")
        if type(pid) is not str or not pid:
            raise ValueError(f"persons[{k}]: 'id' must be a non-empty string, got {pid!r}")
        if pid in seen:
            raise ValueError(f"persons[{k}]: id {pid!r} appears twice in one frame")
        seen.add(pid)
        if not _vec3(p.get("position")):
            raise ValueError(f"persons[{k}] ({pid}): 'position' must be 3 finite numbers "
                             f"[x, y, z] in metres, got {p.get('position')!r}")
        fr = p.get("frontal")
        if fr is not None and type(fr) is not bool:
            raise ValueError(f"persons[{k}] ({pid}): 'frontal' must be true, false or null, got {fr!r}")
        for key in ("yaw_deg", "pitch_deg"):
            v = p.get(key)
            if v is not None and (not _finite(v) or type(v) is bool):
                raise ValueError(f"persons[{k}] ({pid}): {key!r} must be a finite number or null, "
                                 f"got {v!r}")
    sounds = obj.get("sounds")
    if sounds is None:
        sounds = []
    elif type(sounds) is not list:
        raise ValueError("'sounds' must be a list")
    for k, s in enumerate(sounds):
        if type(s) is not dict:
            raise ValueError(f"sounds[{k}] must be an object")
        az = s.get("azimuth_deg")
        if az is not None:
            if not _finite(az) or type(az) is bool:
                raise ValueError(f"sounds[{k}]: 'azimuth_deg' must be a finite number, got {az!r}")
            el = s.get("elevation_deg")
            if el is not None and (not _finite(el) or type(el) is bool):
                raise ValueError(f"sounds[{k}]: 'elevation_deg' must be a finite number, got {el!r}")
        elif "direction" in s:
            d = s["direction"]
            if not _vec3(d) or (d[0] == 0 and d[1] == 0 and d[2] == 0):
                raise ValueError(f"sounds[{k}]: 'direction' must be 3 finite numbers, not all 0, "
                                 f"got {d!r}")
        else:
            raise ValueError(f"sounds[{k}] needs 'azimuth_deg' or 'direction'")
        pw = s.get("power")
        if pw is not None and (not _finite(pw) or type(pw) is bool):
            raise ValueError(f"sounds[{k}]: 'power' must be a finite number, got {pw!r}")
    return t, persons, sounds


def check_truth(obj: object, line: int | None = None) -> Truth:
    if type(obj) is not dict:
        raise ValueError("'truth' must be an object")
    p, start, end, kind = obj.get("person"), obj.get("start"), obj.get("end"), obj.get("kind")
    if type(p) is not str or not p:
        raise ValueError(f"truth: 'person' must be a non-empty string, got {p!r}")
    for key, v in (("start", start), ("end", end)):
        if not _finite(v) or type(v) is bool:
            raise ValueError(f"truth: {key!r} must be a finite number of seconds, got {v!r}")
    if end < start:  # type: ignore[operator]
        raise ValueError(f"truth: 'end' ({end}) is before 'start' ({start})")
    if kind not in TRUTH_KINDS:
        raise ValueError(f"truth: 'kind' must be one of {', '.join(TRUTH_KINDS)}, got {kind!r}")
    return Truth(p, float(start), float(end), kind, line)  # type: ignore[arg-type]


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number in JSON")


def _loads_std(text: str | bytes) -> Any:
    return json.loads(text, parse_constant=_reject_constant)


_loads = _orjson.loads if _orjson is not None else _loads_std


@dataclass
class TraceReader:
    """Iterate the frames of one trace; truths, meta and skipped-line counts fill in as it goes.

    ``for t, persons, sounds in TraceReader(path): ...`` reads one line at a time.
    """
    path: str | Path
    skip_bad_lines: bool = False
    meta: dict[str, Any] = field(default_factory=dict)
    truths: list[Truth] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)   # (line, problem)
    frames_read: int = 0
    first_t: float | None = None
    last_t: float | None = None

    def _bad(self, line: int, problem: str) -> None:
        if not self.skip_bad_lines:
            raise TraceError(problem, source=str(self.path), line=line)
        self.skipped.append((line, problem))

    def __iter__(self) -> Iterator[tuple[float, list[dict[str, Any]], list[dict[str, Any]]]]:
        source = str(self.path)
        try:
            fh: IO[bytes] = open(self.path, "rb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise TraceError(f"cannot open: {exc.strerror}", source=source) from None
        with fh:
            prev = -math.inf
            header_seen = False
            for n, raw in enumerate(fh, 1):
                if not raw.strip():
                    continue
                try:
                    obj = _loads(raw)
                except (ValueError, UnicodeDecodeError) as exc:
                    problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                    if not header_seen:
                        raise TraceError(f"bad JSON in the header: {problem}", source=source,
                                         line=n) from None
                    self._bad(n, f"bad JSON: {problem}")
                    continue
                if not header_seen:
                    self._header(obj, n)
                    header_seen = True
                    continue
                if type(obj) is dict and "truth" in obj and "t" not in obj:
                    try:
                        self.truths.append(check_truth(obj["truth"], n))
                    except ValueError as exc:
                        self._bad(n, str(exc))
                    continue
                try:
                    t, persons, sounds = check_frame(obj, prev)
                except ValueError as exc:
                    self._bad(n, str(exc))
                    continue
                prev = t
                self.frames_read += 1
                if self.first_t is None:
                    self.first_t = t
                self.last_t = t
                yield t, persons, sounds
            if not header_seen:
                raise TraceError("empty trace: the first line must be the header "
                                 '{"format": "ioi-trace", "version": 1}', source=source, line=1)

    def _header(self, obj: object, n: int) -> None:
        source = str(self.path)
        if type(obj) is not dict or obj.get("format") != FORMAT:
            raise TraceError('the first line must be the header {"format": "ioi-trace", '
                             '"version": 1}', source=source, line=n)
        if obj.get("version") != VERSION:
            raise TraceError(f"unsupported ioi-trace version {obj.get('version')!r}; this reader "
                             f"knows {VERSION}", source=source, line=n)
        meta = obj.get("meta", {})
        if type(meta) is not dict:
            raise TraceError("'meta' must be an object", source=source, line=n)
        self.meta = meta

    @property
    def duration(self) -> float:
        return 0.0 if self.first_t is None or self.last_t is None else self.last_t - self.first_t


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


class TraceWriter:
    """Write an ``ioi-trace`` v1 file (or stream) one line at a time."""

    def __init__(self, target: str | Path | IO[str], *, meta: Mapping[str, Any] | None = None) -> None:
        if isinstance(target, str | Path):
            self._fh: IO[str] = open(target, "w", encoding="utf-8")  # noqa: SIM115
            self._own = True
        else:
            self._fh, self._own = target, False
        header: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if meta:
            header["meta"] = dict(meta)
        self._fh.write(_dumps(header) + "\n")
        self._last = -math.inf

    def frame(self, t: float, persons: Sequence[Mapping[str, Any]] = (),
              sounds: Sequence[Mapping[str, Any]] = ()) -> None:
        rec: dict[str, Any] = {"t": t, "persons": list(persons)}
        if sounds:
            rec["sounds"] = list(sounds)
        check_frame(json.loads(_dumps(rec)), self._last)  # refuse to write what cannot be read
        self._last = t
        self._fh.write(_dumps(rec) + "\n")

    def truth(self, truth: Truth) -> None:
        self._fh.write(_dumps(truth.to_json()) + "\n")

    def close(self) -> None:
        if self._own:
            self._fh.close()

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class EventLog:
    """JSON Lines log of the decisions: a header, then one line per transition or focus change."""

    def __init__(self, target: str | Path | IO[str], *, spec: str, source: str = "") -> None:
        if isinstance(target, str | Path):
            self._fh: IO[str] = open(target, "w", encoding="utf-8")  # noqa: SIM115
            self._own = True
        else:
            self._fh, self._own = target, False
        self._fh.write(_dumps({"format": "ioi-events", "version": 1, "spec": spec,
                               "trace": source}) + "\n")

    def write(self, events: Iterable[Any]) -> None:
        for e in events:
            rec = e.to_json()
            self._fh.write(_dumps({"event": "focus" if "focus" in rec else "transition", **rec})
                           + "\n")

    def close(self) -> None:
        if self._own:
            self._fh.close()

    def __enter__(self) -> EventLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
