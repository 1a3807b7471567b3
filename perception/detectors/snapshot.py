"""A detector's whole state as data, and back (``ioi-detector`` snapshots): what a robot node
writes now and then so that, restarted, it goes on where it was (the machines' states and
timers, the tracks' debouncers or filters, the front end's clock) and loses no IoI.

A snapshot is JSON-ready data, never code: the track table's decision state is read slot by
slot (numbers, flags, lists, and the strategy's own slotted objects, such as a Bayes
filter), and restoring checks every value against a fresh track of the same detector
(same type, same length) before anything changes. A snapshot fits only a detector with the
same spec (the robot snapshot's digest), the same perception settings and the same
decision strategy (both recorded). Non-finite floats (a track's ``last_seen`` is -inf until
it leaves the view) are written as ``{"float": "-inf"}``, and only where a fresh track has
one. A snapshot carries the SHA-256 of its content: one changed by hand or damaged on disk
is refused (plausible-looking numbers cannot all be checked for meaning, a digest can).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

from ioi_fsm import Robot
from ioi_fsm.errors import SnapshotError

__all__ = ["detector_snapshot", "restore_detector", "FORMAT"]

FORMAT = "ioi-detector"
_SCALARS = (bool, int, float, str, type(None))


def _slots(obj: Any) -> list[str]:
    names: list[str] = []
    for cls in type(obj).__mro__:
        for n in getattr(cls, "__slots__", ()):
            if n not in names and n != "__weakref__":
                names.append(n)
    return names


_SKIP: Any = object()      # not data: left out (the detector's settings make it again)


def _encode(value: Any) -> Any:
    """A value as data (None: not data, e.g. a model object the settings make again)."""
    if isinstance(value, float) and not math.isfinite(value):
        return {"float": repr(value)}
    if isinstance(value, _SCALARS):
        return value
    if isinstance(value, list | tuple):
        out = [_encode(v) for v in value]
        return _SKIP if any(v is _SKIP for v in out) else out
    if _slots(value):
        return {"slots": {n: e for n in _slots(value) if hasattr(value, n)
                          and (e := _encode(getattr(value, n))) is not _SKIP}}
    return _SKIP


def _decode(data: Any, fresh: Any, where: str) -> Any:
    """``data`` as the value of ``fresh``'s kind (a SnapshotError naming ``where`` if it is not)."""
    if isinstance(data, dict) and set(data) == {"float"}:
        try:
            x = float(data["float"])
        except (TypeError, ValueError):
            raise SnapshotError(f"{where}: {data!r} is not a number") from None
        if isinstance(fresh, float) and not math.isfinite(fresh) and x == fresh:
            return x
        raise SnapshotError(f"{where}: {data['float']} where a finite number belongs")
    if _slots(fresh) and not isinstance(fresh, (*_SCALARS, list, tuple)):
        if not isinstance(data, dict) or set(data) != {"slots"} or not isinstance(data["slots"], dict):
            raise SnapshotError(f"{where}: the state of a {type(fresh).__name__} is expected")
        fixed = getattr(type(fresh), "SETTINGS_SLOTS", ())   # what the settings make: must agree
        for n in fixed:
            if n in data["slots"] and _plain(data["slots"][n]) != _plain(_encode(getattr(fresh, n, None))):
                raise SnapshotError(f"{where}.{n}: made with other settings than this detector's")
        for n in getattr(type(fresh), "TIME_SLOTS", ()):     # lists of times (or None: not running)
            v = data["slots"].get(n)
            if isinstance(v, list) and not all(_is_time(x) for x in v):
                raise SnapshotError(f"{where}.{n}: times (numbers) or null are expected, got {v!r}"[:200])
        for n in getattr(type(fresh), "TIME_SCALAR_SLOTS", ()):   # one time, or None
            if n in data["slots"] and not _is_time(data["slots"][n]):
                raise SnapshotError(f"{where}.{n}: a time (a number) or null is expected, "
                                    f"got {data['slots'][n]!r}"[:200])
        return _State({n: _decode(v, getattr(fresh, n, None), f"{where}.{n}")
                       for n, v in data["slots"].items() if _known(fresh, n, where) and n not in fixed})
    if isinstance(fresh, list | tuple):
        if not isinstance(data, list) or len(data) != len(fresh):
            raise SnapshotError(f"{where}: a list of {len(fresh)} values is expected, got {data!r}"[:200])
        items = [_decode(d, f, f"{where}[{i}]") for i, (d, f) in enumerate(zip(data, fresh))]
        return items if isinstance(fresh, list) else tuple(items)
    if fresh is None:                                  # not set yet (a time, a flag): any plain value
        if isinstance(data, _SCALARS) and not (isinstance(data, int) and not -2**62 < data < 2**62):
            return data
        raise SnapshotError(f"{where}: a plain value is expected, got {data!r}"[:200])
    if isinstance(fresh, float):
        if data is None or (isinstance(data, int | float) and not isinstance(data, bool)):
            return None if data is None else float(data)
        raise SnapshotError(f"{where}: a number or null is expected, got {data!r}"[:200])
    if isinstance(fresh, bool | str):
        if type(data) is not type(fresh):
            raise SnapshotError(f"{where}: a {type(fresh).__name__} is expected, got {data!r}"[:200])
        return data
    if isinstance(fresh, int):
        if isinstance(data, bool) or not isinstance(data, int) or not -2 < data < 2**62:
            raise SnapshotError(f"{where}: a whole number is expected, got {data!r}"[:200])
        return data
    raise SnapshotError(f"{where}: cannot be restored")


def _is_time(x: Any) -> bool:
    return x is None or (isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x))


def _known(fresh: Any, name: str, where: str) -> bool:
    if name not in _slots(fresh):
        raise SnapshotError(f"{where}: a {type(fresh).__name__} has no field {name!r}")
    return True


class _State(dict[str, Any]):
    """A decoded slotted object's fields (applied into the fresh object in place)."""


def _holds_state(v: Any) -> bool:
    return isinstance(v, _State) or (isinstance(v, list | tuple) and any(_holds_state(x) for x in v))


def _apply(obj: Any, values: Mapping[str, Any]) -> None:
    for n, v in values.items():
        if isinstance(v, _State):
            _apply(getattr(obj, n), v)
        elif _holds_state(v):
            _apply_seq(getattr(obj, n), v)
        else:
            setattr(obj, n, v)


def _apply_seq(target: Any, values: Any) -> None:
    for t, v in zip(target, values):
        if isinstance(v, _State):
            _apply(t, v)
        elif _holds_state(v):
            _apply_seq(t, v)


def _identity(det: Any) -> dict[str, Any]:
    params = getattr(det.decision, "params", None)
    return {"decision": type(det.decision).__name__, "config": asdict(det.config),
            "params": params.to_dict() if params is not None and hasattr(params, "to_dict") else None}


def detector_snapshot(det: Any) -> dict[str, Any]:
    """The state of a :class:`Detector` (deterministic or filtered) as data."""
    front = det.front
    tracks = []
    for pid, tr in front.tracks.items():
        tr.flush()
        tracks.append([pid, type(tr).__name__, _encode(tr)["slots"]])
    out = {"format": FORMAT, "version": 1, **_identity(det),
           "front": {"t": _encode(front.t), "heard": _encode(front.heard), "tracks": tracks,
                     "gaze": None if front.gaze is None else front.gaze.to_data()},
           "robot": det.robot.snapshot()}
    return {**out, "sha256": _digest(out)}


def _digest(data: Mapping[str, Any]) -> str:
    """SHA-256 of the content (every key but the digest itself), in one canonical form."""
    body = {k: v for k, v in data.items() if k != "sha256"}
    text = json.dumps(_plain(body), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def restore_detector(det: Any, data: Mapping[str, Any]) -> None:
    """Put a snapshot's state into ``det`` (a fresh detector made as the one snapshotted);
    everything is checked first: a SnapshotError leaves ``det`` as it was."""
    try:
        if not isinstance(data, Mapping) or data.get("format") != FORMAT or data.get("version") != 1:
            raise SnapshotError(f"not an {FORMAT} v1 snapshot")
        try:
            intact = data.get("sha256") == _digest(data)
        except (TypeError, ValueError):
            intact = False
        if not intact:
            raise SnapshotError("its content does not match its sha256: changed or damaged since it was "
                                "written")
        mine = _identity(det)
        for key in ("decision", "config", "params"):
            theirs = data.get(key)
            if key == "config" and isinstance(theirs, Mapping):   # one written before a setting existed
                theirs = {**{k: v for k, v in ADDED_SETTINGS.items() if k in mine[key]}, **theirs}
            if _plain(theirs) != _plain(mine[key]):
                raise SnapshotError(f"the snapshot was taken with other {key} "
                                    f"({_difference(theirs, mine[key])}): make the detector with the "
                                    "same settings")
        robot = Robot.restore(det.program, data["robot"])
        front = data["front"]
        t = _decode(front["t"], det.front.t, "front.t")             # -inf in a fresh detector
        heard = _decode(front["heard"], det.front.heard, "front.heard")
        gaze = None
        if det.front.gaze is not None:
            from ..frontend.gaze import GazeConditioner
            gaze = GazeConditioner()
            try:
                gaze.restore(front.get("gaze"), now=t, where="front.gaze")
            except ValueError as exc:
                raise SnapshotError(str(exc)) from None
        elif front.get("gaze") is not None:
            raise SnapshotError("front.gaze: this detector conditions no head poses")
        staged = []
        seen: set[str] = set()
        for k, item in enumerate(front["tracks"]):
            pid, kind, slots = item
            if not isinstance(pid, str) or pid in seen:
                raise SnapshotError(f"front.tracks[{k}]: person id {pid!r} is not a new string")
            seen.add(pid)
            tr = det.front.new_track(pid)
            if kind != type(tr).__name__:
                raise SnapshotError(f"front.tracks[{k}]: a {kind} track, this detector makes "
                                    f"{type(tr).__name__}")
            values = _decode({"slots": slots}, tr, f"front.tracks[{k}] ({pid})")
            staged.append((pid, tr, values))
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise SnapshotError(f"malformed detector snapshot: {str(exc)[:160]}") from None
    # everything checked: now change the detector
    det.front.tracks.clear()
    for pid, tr, values in staged:
        _apply(tr, values)
        det.front.tracks[pid] = tr
    det.front.t, det.front.heard = t, heard
    if gaze is not None and det.front.gaze is not None:
        det.front.gaze.state, det.front.gaze.addressed = gaze.state, gaze.addressed
    det.robot = robot
    det.process = det.front.pipeline(robot.step, timed=det.decision.needs_dt, counts=det.decision.counts)


# perception settings added after snapshots were first written, with the value that gives
# the behaviour from before they existed (a snapshot without them was taken with that)
ADDED_SETTINGS: dict[str, Any] = {"f_gap": 0.0, "s_gap": 0.0, "f_lead_on": None, "f_lead_slack": 0.0}


def _difference(theirs: Any, mine: Any) -> str:
    """Which values differ, in words (at most three named)."""
    if not (isinstance(theirs, Mapping) and isinstance(mine, Mapping)):
        return f"{str(_plain(theirs))[:60]}, this detector's {str(_plain(mine))[:60]}"
    diff = [f"{k} {_shown(theirs.get(k, '(none)'))}, this detector's {_shown(mine.get(k, '(none)'))}"
            for k in sorted(set(theirs) | set(mine), key=str) if _plain(theirs.get(k)) != _plain(mine.get(k))]
    return "; ".join(diff[:3]) + (f"; {len(diff) - 3} more" if len(diff) > 3 else "")


def _shown(x: Any) -> str:
    """A setting's value as a settings file writes it (None, an unset or off setting: off)."""
    return "off" if x is None else repr(_plain(x))


def _plain(x: Any) -> Any:
    """Tuples as lists (what JSON gives back), for comparing."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x
