"""Microphone arrays: positions in the array frame (x forward, y left, z up), presets, files."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AudioError, read_small_text

__all__ = ["MicArray", "PRESETS", "SPEED_OF_SOUND"]

SPEED_OF_SOUND = 343.0



@dataclass(frozen=True)
class MicArray:
    """Microphone positions (M x 3, metres) in the array's frame."""
    name: str
    positions: tuple[tuple[float, float, float], ...]

    @property
    def xyz(self) -> np.ndarray:
        return np.asarray(self.positions, dtype=float)

    @property
    def planar(self) -> bool:
        """All microphones in one horizontal plane: elevation is poorly resolved."""
        z = self.xyz[:, 2]
        return bool(np.ptp(z) < 1e-6)

    @classmethod
    def load(cls, path: str | Path) -> MicArray:
        """An array from a JSON or YAML file: {"name": ..., "mics": [[x, y, z], ...]} (metres)."""
        import yaml

        from ioi_fsm.spec.yaml_source import load_data
        try:
            text = read_small_text(str(path), limit=1 << 20, error=AudioError, what="array file")
        except AudioError as exc:
            raise AudioError(f"{path}: {exc.problem}; --array takes kinect7, respeaker4, respeaker6 or "
                             "an array file") from None
        try:
            if str(path).endswith((".yaml", ".yml")):
                data = load_data(text)
            else:
                data = json.loads(text)
            mics = data["mics"]
            pos = tuple((float(m[0]), float(m[1]), float(m[2]) if len(m) > 2 else 0.0) for m in mics)
        except (ValueError, KeyError, TypeError, IndexError, AttributeError, yaml.YAMLError) as exc:
            raise AudioError(f"{path}: an array file is {{\"name\": ..., \"mics\": [[x, y, z], ...]}} "
                             f"in metres ({exc})") from None
        if len(pos) < 2 or not all(math.isfinite(v) for p in pos for v in p):
            raise AudioError(f"{path}: at least two microphones with finite coordinates are needed")
        return cls(str(data.get("name", Path(path).stem)), pos)


def _circle(n: int, r: float, *, centre: bool = False, start_deg: float = 0.0
            ) -> tuple[tuple[float, float, float], ...]:
    ring = tuple((r * math.cos(math.radians(start_deg + k * 360 / n)),
                  r * math.sin(math.radians(start_deg + k * 360 / n)), 0.0) for k in range(n))
    return (((0.0, 0.0, 0.0),) if centre else ()) + ring


PRESETS = {
    # Azure Kinect: centre plus six on a 40 mm circle, 60 deg apart (published coordinates)
    "kinect7": MicArray("kinect7", ((0.0, 0.0, 0.0), (0.0, 0.04, 0.0), (0.0346, 0.02, 0.0),
                                    (0.0346, -0.02, 0.0), (0.0, -0.04, 0.0), (-0.0346, -0.02, 0.0),
                                    (-0.0346, 0.02, 0.0))),
    # ReSpeaker-style circular arrays (radius 32 mm with 4 mics, 46.3 mm with 6)
    "respeaker4": MicArray("respeaker4", _circle(4, 0.032, start_deg=45.0)),
    "respeaker6": MicArray("respeaker6", _circle(6, 0.0463)),
}
