"""HARK's localized sound sources as a frame source (``--format hark``).

A dump of ``hark_msgs/HarkSource`` messages as ``rostopic echo`` writes them: YAML documents
separated by ``---``, each ``header`` (``stamp: {secs, nsecs}``), ``count``,
``exist_src_num`` and ``src``, a list of ``HarkSourceVal`` (``id``, ``power``, ``x``, ``y``,
``z`` the unit direction, ``azimuth`` and ``elevation`` in degrees). Each message is a frame
at its stamp (seconds; with ``relative``, from the first message's); each source a sound with
its azimuth (turned by ``yaw_deg``) and elevation, ``power``, ``source_id`` (HARK's id) and
``onset`` on the first message it appears in. The YAML is read safely (data, never code).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import TraceError
from ..frame import Sound
from .base import ImportedSource

__all__ = ["HarkSource"]


def _number(d: Any, key: str, low: float = -math.inf, high: float = math.inf) -> float:
    """``d[key]`` as a finite number in [low, high] (a ValueError naming the key; never the value's
    whole text, which YAML aliases can make huge)."""
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{key} is not a number ({type(v).__name__})")
    f = float(v)
    if not (math.isfinite(f) and low <= f <= high):
        raise ValueError(f"{key} = {str(v)[:40]} is not a finite number in {low:g}..{high:g}")
    return f


class HarkSource(ImportedSource):
    record = "message"

    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False, relative: bool = False,
                 yaw_deg: float = 0.0) -> None:
        super().__init__(path, skip_bad_lines=skip_bad_lines, meta={"format": "hark", "relative": relative})
        self.relative, self.yaw_deg = relative, yaw_deg

    def __iter__(self) -> Iterator[tuple[float, list[Any], list[Sound]]]:
        import yaml
        seen: set[Any] = set()
        t0: float | None = None
        s0 = ns0 = 0.0
        last = -math.inf
        with self._open_text() as fh:
            docs = yaml.safe_load_all(fh)
            n = 0
            while True:
                n += 1
                try:
                    doc = next(docs)
                except StopIteration:
                    return
                except yaml.YAMLError as exc:
                    raise TraceError(f"message {n}: not YAML ({str(exc).splitlines()[0][:120]})",
                                     source=self.name) from None
                except UnicodeDecodeError:
                    raise TraceError(f"message {n}: not UTF-8 text", source=self.name) from None
                except (RecursionError, ValueError, OverflowError) as exc:   # nesting; 4,300-digit numbers
                    raise TraceError(f"message {n}: cannot be read ({str(exc)[:120] or 'nested too deeply'})",
                                     source=self.name) from None
                if doc is None:
                    continue
                try:
                    stamp = doc["header"]["stamp"]
                    secs, nsecs = _number(stamp, "secs", 0), _number(stamp, "nsecs", 0, 999_999_999)
                    t = secs + nsecs * 1e-9
                    if t < last:
                        raise ValueError(f"the stamp went backwards ({t:.9f} after {last:.9f})")
                    sounds = []
                    for s in doc.get("src") or []:
                        az = (_number(s, "azimuth") + self.yaw_deg + 180.0) % 360.0 - 180.0
                        sid = s["id"]
                        if isinstance(sid, bool) or not isinstance(sid, int):
                            raise ValueError(f"id is not an integer ({type(sid).__name__})")
                        el = _number(s, "elevation", -90, 90)
                        sounds.append(Sound(azimuth_deg=round(az, 3), elevation_deg=el,
                                            power=_number(s, "power"), source_id=sid, onset=sid not in seen))
                        seen.add(sid)
                except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
                    self._bad(n, f"not a HarkSource message ({exc})")
                    continue
                last = t
                if t0 is None:
                    t0, s0, ns0 = t, secs, nsecs
                # from the first stamp in whole seconds and nanoseconds: no rounding of 1.7e9 s
                time = round((secs - s0) + (nsecs - ns0) * 1e-9, 9) if self.relative else t
                self._seen(time)
                yield time, [], sounds
