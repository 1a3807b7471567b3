"""A robot node's options (``ioi ros1``), from a settings file's ``node:`` section, then the
command line: middleware-neutral, so that every ROS runtime reads the same names.

    node:
      robot_frame: base_link     # the TF frame of the robot (REP 103: x forward, y left, z up)
      target: 0,0,1.2            # where a person looks when looking at the robot (robot frame, m)
      max_age: 0.5               # a transform or HARK message older than this is stale (s)
      hark_topic: /HarkSource    # HARK's localized sources (hark_msgs/HarkSource)
      hark_elevation: true       # false: HARK's bearings only (an array that has no elevation)
      frame_wait_s: 0.1          # a frame waits at most this long (wall s) for its transforms
      reorder_s: 0.0             # frames wait this long for earlier stamps (s; NodeCore)
      jump_s: 1.0                # stamps this far back: the time jumped (a bag loop), reset
      queue_size: 2000           # messages waiting for the node's thread at most
      forget_s: 10.0             # a person not tracked this long: its topics are left
      diagnostics_s: 1.0         # /ioi/diagnostics every this many seconds of stamp time
      snapshot_s: 1.0            # with --snapshot FILE: the state saved every this many seconds
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace
from typing import Any

from ioi_fsm.errors import IoIError
from ioi_fsm.perception.errors import SettingError

__all__ = ["NodeOptions", "RuntimeUnavailable"]


class RuntimeUnavailable(IoIError):
    """The middleware cannot be used here (its library or its master is missing): exit 3."""
    exit_code = 3


@dataclass(frozen=True)
class NodeOptions:
    robot_frame: str = "base_link"
    target: tuple[float, float, float] = (0.0, 0.0, 1.2)
    max_age: float = 0.5
    hark_topic: str = "/HarkSource"
    hark_elevation: bool = True
    frame_wait_s: float = 0.1
    reorder_s: float = 0.0
    jump_s: float = 1.0
    queue_size: int = 2000
    forget_s: float = 10.0
    diagnostics_s: float = 1.0
    snapshot_s: float = 1.0

    def with_text(self, values: dict[str, tuple[str, int | None]], *, source: str) -> NodeOptions:
        """A copy with ``name -> (text, line)`` values (a settings file's, or the command
        line's with line None); a bad one is a SettingError naming the source, line and name."""
        known = {f.name: f for f in fields(self)}
        changes: dict[str, Any] = {}
        for name, (text, line) in values.items():
            where = {"source": source, "line": line, "field": f"node.{name}"}
            if name not in known:
                raise SettingError(f"unknown node option; known: {', '.join(sorted(known))}", **where)
            default = getattr(self, name)
            try:
                changes[name] = _parse(text, default, name)
            except ValueError as exc:
                raise SettingError(str(exc), **where) from None
        return replace(self, **changes)


_TOPIC = re.compile(r"/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*\Z")
_FRAME = re.compile(r"/?[A-Za-z0-9_][A-Za-z0-9_./-]*\Z")


def _parse(text: str, default: Any, name: str = "") -> Any:
    text = str(text).strip()
    if name == "hark_topic":
        if not _TOPIC.match(text):
            raise ValueError(f"not a ROS topic name (/a/b: letters, digits, _), got {text!r}")
        return "/" + text.lstrip("/")          # a relative name is the node's namespace's: the root
    if name == "robot_frame":
        if not _FRAME.match(text):
            raise ValueError(f"not a TF frame name, got {text!r}")
        return text.lstrip("/")
    if isinstance(default, bool):
        if text.lower() in ("true", "yes", "on", "1"):
            return True
        if text.lower() in ("false", "no", "off", "0"):
            return False
        raise ValueError(f"true or false is expected, got {text!r}")
    if isinstance(default, str):
        if not text or any(c.isspace() for c in text):
            raise ValueError(f"a name without spaces is expected, got {text!r}")
        return text
    if isinstance(default, tuple):
        parts = text.split(",")
        if len(parts) != 3:
            raise ValueError(f"expected x,y,z in metres, got {text!r}")
        return tuple(_number(p) for p in parts)
    if isinstance(default, int):
        try:
            n = int(text)
        except ValueError:
            raise ValueError(f"a whole number >= 1 is expected, got {text!r}") from None
        if n < 1:
            raise ValueError(f"a whole number >= 1 is expected, got {text!r}")
        return n
    x = _number(text)
    if not 0 <= x < 1e6:
        raise ValueError(f"a number of seconds from 0 to 1e6 is expected, got {text!r}")
    return x


def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise ValueError(f"a finite number is expected, got {text.strip()!r}")
    return x
