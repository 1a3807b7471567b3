"""A frame source for a made-up format, ``csv-frames``: one CSV row per person per frame.

    t,id,x,y,z,yaw,pitch,sound_az
    0.0,alice,2.0,0.5,1.2,3.0,-4.0,
    0.0,,,,,,,40.0              <- a row with no id: a sound only

Ground truth rows: ``truth,<id>,<start>,<end>,<kind>``. One module, one registration.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ioi_fsm.perception.errors import TraceError
from ioi_fsm.perception.frame import Person, Sound, Truth
from ioi_fsm.perception.io.sources import register_source


class CsvFrames:
    def __init__(self, path: str | Path, *, skip_bad_lines: bool = False) -> None:
        self.path = Path(path)
        self.skip_bad_lines = skip_bad_lines
        self.meta: dict[str, Any] = {"format": "csv-frames"}
        self.truths: list[Truth] = []
        self.skipped: list[tuple[int, str]] = []
        self._first: float | None = None
        self._last: float | None = None

    @property
    def name(self) -> str:
        return str(self.path)

    @property
    def duration(self) -> float:
        return 0.0 if self._first is None or self._last is None else self._last - self._first

    def __iter__(self) -> Iterator[tuple[float, list[Person], list[Sound]]]:
        t0: float | None = None
        persons: list[Person] = []
        sounds: list[Sound] = []
        with open(self.path, newline="", encoding="utf-8") as fh:
            for n, row in enumerate(csv.reader(fh), start=1):
                if n == 1 or not row:
                    continue
                try:
                    if row[0] == "truth":
                        self.truths.append(Truth(row[1], float(row[2]), float(row[3]), row[4], n))
                        continue
                    t = float(row[0])
                    if t0 is not None and t != t0:
                        yield t0, persons, sounds
                        persons, sounds = [], []
                    t0 = t
                    self._first = t if self._first is None else self._first
                    self._last = t
                    if row[1]:
                        where = (float(row[2]), float(row[3]), float(row[4]))
                        persons.append(Person(id=row[1], position=where, yaw_deg=float(row[5]),
                                              pitch_deg=float(row[6])))
                    if row[7]:
                        sounds.append(Sound(azimuth_deg=float(row[7])))
                except (IndexError, ValueError) as exc:
                    if not self.skip_bad_lines:
                        raise TraceError(f"not a csv-frames row ({exc})", source=self.name, line=n) from None
                    self.skipped.append((n, str(exc)))
        if t0 is not None:
            yield t0, persons, sounds


register_source("csv-frames", CsvFrames, suffixes=(".csv",), doc="made-up CSV rows (tests)")
