"""A learned stage after the localizer: a small circular convolutional network over the
per-band NormMUSIC spectra that gives, per azimuth, the odds that a talker is there (issue 13).

The localizer's NormMUSIC (eq. S1'-S6, its defaults) gives one normalized pseudo-spectrum per
smoothed band c and elevation e, P_c,e(theta) / max P_c, and a weight per band, the SNR of
eq. S4'. Their sum over the bands is the broadband spectrum the detector otherwise reads.
Here the same per-band spectra, each scaled by its weight / ``snr_cap_db``, are the input
channels x_0 (bands x elevations channels over the azimuth grid, wrapped around), optionally
with the previous block's (``context`` 1), and optionally (``levels`` 1) two channels per
band c that are constant over the azimuths and say how its level moves, from the power
P_c(b) of the block's frames b = 0..B-1 (over the band's bins and the microphones):

    L_c = 10 log10 mean_b P_c(b),  u_c = clip((L_c - L_c^prev) / 20, -2, 2)   (0 at the first block)
    v_c = clip((10 log10 mean_{b >= B/2} P_c(b) - 10 log10 mean_{b < B/2} P_c(b)) / 20, -2, 2)   (N0)

(a talker who has just stopped leaves a block whose normalized spectra look like the one
before, only more diffuse; u and v say that the sound fell). Then

    x_{l+1} = relu(W_l *_{d_l} x_l + b_l)   for the hidden layers (circular, dilation d_l)   (N1)
    z = W_L x_L + b_L                         (one output channel, kernel 1)                (N2)

where *_d is a circular 1-D convolution over azimuth with dilation d. z(theta) is the logit of
"a talker within a few degrees of theta is talking in this block". The spectrum handed to the
detector is exp(z(theta)), the odds, in the elevation row where the broadband NormMUSIC
spectrum is largest (the network says whether, the MUSIC spectrum at which elevation), scaled
in the other rows by their broadband level relative to that row:

    S_e(theta) = exp(z(theta)) * B_e(theta) / max_e B_e(theta)                           (N3)

and its detector (``TalkerDetector``) reads p = odds / (1 + odds) at the peaks. The weights
are trained by ``bench/train_ssl_net.py`` on rooms of the room
family that are never reported (seeds 1000-3899), and ship with the package
(``models/kinect7_net.npz``); the file records the array and the localizer's settings it was
trained with, and a localizer with other settings is refused. Inference is numpy (no torch at
run time): each layer is one matrix product per kernel tap, on a slice of its input wrapped
around once.
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SettingError

__all__ = ["DoaNet", "LearnedStage", "TalkerDetector", "BUNDLED", "bundled_path", "level_inputs"]

BUNDLED = "kinect7_net.npz"        # in perception/audio/models/ (package data)
# TalkerDetector's on and keep: chosen on the rooms 101-160 for the bundled network (docs/ssl.md;
# the network of 2026-12-24's sixth session, with eq. N0's levels); a network file may carry its
# own (meta "detector", which bench/train_ssl_net.py writes)
ON, KEEP = 0.03, 0.02
_META_KEYS = ("array", "positions", "fs", "nfft", "band", "freq_window", "freq_stride", "sources",
              "elevations_deg", "snr_cap_db", "azimuth_step_deg", "context")
LEVEL_CLIP, LEVEL_SCALE_DB = 2.0, 20.0   # eq. N0


@dataclass(frozen=True)
class DoaNet:
    """The network's layers and the localizer settings it was trained with.

    ``layers``: (weights (out, in, kernel), bias (out,), dilation) per layer, the last one the
    output (one channel, no relu); ``meta``: the keys of ``_META_KEYS`` (and any provenance)."""
    layers: tuple[tuple[np.ndarray, np.ndarray, int], ...]
    meta: dict[str, Any]

    @classmethod
    def load(cls, path: str | Path | None = None) -> DoaNet:
        """The network in ``path`` (an ``.npz`` written by ``save``), or the bundled one. Anything
        else (another file, a damaged or pickled archive, meta of the wrong types) is refused
        with a ``SettingError`` that names the file."""
        import zipfile
        where = str(path) if path is not None else f"the bundled {BUNDLED}"
        try:
            if path is None:
                bundled = resources.files("ioi_fsm.perception.audio").joinpath("models").joinpath(BUNDLED)
                with bundled.open("rb") as fh:
                    data = _arrays(np.load(fh, allow_pickle=False))
            else:
                data = _arrays(np.load(path, allow_pickle=False))
        except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile) as exc:
            why = ("not an .npz archive, and numpy would have to unpickle it, which is never done"
                   if "pickled" in str(exc) else str(exc) or type(exc).__name__)
            raise SettingError(f"{where}: not a network file, an .npz written by DoaNet.save "
                               f"({why})") from None
        try:
            meta = json.loads(str(data.pop("meta")))
            n, dilations = meta["layers"], meta["dilations"]
            if not (isinstance(n, int) and n >= 1 and isinstance(dilations, list) and len(dilations) == n
                    and all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in dilations)):
                raise ValueError("layers must be a whole number >= 1 and dilations as many whole "
                                 "numbers >= 1")
            raw = [(data[f"w{i}"], data[f"b{i}"]) for i in range(n)]
            if any(not np.issubdtype(a.dtype, np.floating) for pair in raw for a in pair):
                raise ValueError("the weights must be real floating-point arrays")
            # float32, as trained: half the time of float64 per block, the same logits to 1e-5
            layers = tuple((np.ascontiguousarray(w, dtype=np.float32), np.asarray(b_, dtype=np.float32), d)
                           for (w, b_), d in zip(raw, dilations))
        except (KeyError, ValueError, TypeError, AttributeError) as exc:
            raise SettingError(f"{where}: a network file needs meta (layers, dilations) and w0, b0, ...: "
                               f"{exc}") from None
        missing = [k for k in _META_KEYS if k not in meta]
        if missing:
            raise SettingError(f"{where}: the network's meta lacks {', '.join(missing)}")
        bad = _bad_meta(meta)
        if bad:
            raise SettingError(f"{where}: the network's meta has {bad}")
        for i, (w, b, d) in enumerate(layers):
            if w.ndim != 3 or b.shape != (w.shape[0],) or w.shape[2] % 2 != 1:
                raise SettingError(f"{where}: layer {i} has weights {w.shape}, bias {b.shape}, dilation {d}")
            if i and w.shape[1] != layers[i - 1][0].shape[0]:
                raise SettingError(f"{where}: layer {i} takes {w.shape[1]} channels, layer {i - 1} "
                                   f"gives {layers[i - 1][0].shape[0]}")
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise SettingError(f"{where}: layer {i} has weights that are not finite numbers")
        if layers[-1][0].shape[0] != 1:
            raise SettingError(f"{where}: the last layer must give one channel")
        return cls(layers, {**meta, "file": where})

    def save(self, path: str | Path) -> None:
        """Write the network as ``.npz`` (arrays only; no pickled objects)."""
        meta = {k: v for k, v in self.meta.items() if k != "file"}
        meta.update(layers=len(self.layers), dilations=[d for _w, _b, d in self.layers])
        arrays = {f"w{i}": w.astype(np.float32) for i, (w, _b, _d) in enumerate(self.layers)}
        arrays.update({f"b{i}": b.astype(np.float32) for i, (_w, b, _d) in enumerate(self.layers)})
        arrays["meta"] = np.array(json.dumps(meta))
        np.savez(path, **arrays)  # type: ignore[arg-type]

    @property
    def channels(self) -> int:
        """The input channels: bands x elevations, times 1 + context; plus 2 x bands with levels."""
        return int(self.layers[0][0].shape[1])

    @property
    def levels(self) -> int:
        """1 when the network reads eq. N0's level channels, else 0 (meta ``levels``; absent: 0)."""
        return int(self.meta.get("levels", 0))

    def logits(self, x: np.ndarray, const: np.ndarray | None = None) -> np.ndarray:
        """z(theta) of eq. N1-N2 for input channels ``x`` (channels, azimuths); or, with
        ``const``, for the channels of ``x`` followed by channels constant over the azimuths
        with the values ``const`` (eq. N0's): a circular convolution of a constant is the sum of
        its kernel times it, so they are added to the first layer's bias instead of convolved."""
        n_const = 0 if const is None else len(const)
        if x.ndim != 2 or x.shape[0] + n_const != self.channels:
            raise SettingError(f"the network takes ({self.channels}, azimuths) inputs, got "
                               f"{x.shape}{f' and {n_const} constant channels' if n_const else ''}")
        h = np.asarray(x, dtype=np.float32)
        n = h.shape[1]
        last = len(self.layers) - 1
        for i, (w, b, d) in enumerate(self.layers):
            if i == 0 and n_const:
                w0 = w[:, -n_const:, :].sum(axis=2, dtype=np.float64)
                b = (b + w0 @ np.asarray(const, dtype=float)).astype(np.float32)
                w = w[:, :-n_const, :]
            k = w.shape[2]
            half = d * (k // 2)
            if half >= n:
                raise SettingError(f"layer {i} reaches {half} azimuths either side, more than the grid's {n}")
            # wrapped around once, then tap j reads h[:, a + d (j - k // 2)] as a slice
            hp = np.concatenate([h[:, n - half:], h, h[:, :half]], axis=1) if half else h
            acc = np.empty((w.shape[0], n), dtype=np.float32)
            acc[:] = b[:, None]
            for j in range(k):
                acc += w[:, :, j] @ hp[:, j * d:j * d + n]
            h = np.maximum(acc, 0.0) if i < last else acc
        out: np.ndarray = h[0].astype(float)
        return out

    def check(self, *, array_xyz: np.ndarray, fs: float, nfft: int, band: tuple[float, float],
              freq_window: int, freq_stride: int, sources: int, elevations: list[float],
              snr_cap_db: float, azimuth_step_deg: float) -> None:
        """Refuse a localizer whose settings differ from those the network was trained with."""
        m = self.meta
        given = {"fs": fs, "nfft": nfft, "band": list(band), "freq_window": freq_window,
                 "freq_stride": freq_stride, "sources": sources, "elevations_deg": list(elevations),
                 "snr_cap_db": snr_cap_db, "azimuth_step_deg": azimuth_step_deg}
        pos = np.asarray(m["positions"], dtype=float)
        # within 1 mm, as the localizer's own test of the Kinect geometry (smoothed_by_default)
        if pos.shape != array_xyz.shape or not np.allclose(pos, array_xyz, atol=1e-3, rtol=0.0):
            raise SettingError(f"{m.get('file', 'the network')}: the learned method was trained for the "
                               f"{m['array']} array's microphones; this array differs (use method normmusic)")
        wrong = [f"{k} {given[k]!r} (trained with {m[k]!r})" for k in given
                 if not _same(given[k], m[k])]
        if wrong:
            raise SettingError(f"{m.get('file', 'the network')}: the learned method was trained with other "
                               "localizer settings: " + "; ".join(wrong))


def _arrays(loaded: Any) -> dict[str, np.ndarray]:
    """The arrays of an ``np.load`` result that must be an ``.npz`` archive (a ``.npy`` array is not)."""
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise ValueError("a single array, not an .npz archive")
    with loaded as npz:
        return {k: npz[k] for k in npz.files}


def _bad_meta(meta: dict[str, Any]) -> str | None:
    """What is wrong with the types of the settings in a network's meta, or None."""
    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    def numbers(v: Any, n: int | None = None) -> bool:
        return isinstance(v, list) and (n is None or len(v) == n) and all(number(x) for x in v)
    pos = meta["positions"]
    checks = {"positions": isinstance(pos, list) and all(numbers(p, 3) for p in pos),
              "band": numbers(meta["band"], 2), "elevations_deg": numbers(meta["elevations_deg"]),
              "context": meta["context"] in (0, 1) and not isinstance(meta["context"], bool)}
    checks.update({k: number(meta[k]) for k in ("fs", "nfft", "freq_window", "freq_stride",
                                                 "snr_cap_db", "azimuth_step_deg")})
    checks["sources"] = isinstance(meta["sources"], int) and not isinstance(meta["sources"], bool) \
        and meta["sources"] >= 1
    if "block_frames" in meta:
        checks["block_frames"] = number(meta["block_frames"])
    if "levels" in meta:
        checks["levels"] = meta["levels"] in (0, 1) and not isinstance(meta["levels"], bool)
    wrong = [k for k, ok in checks.items() if not ok]
    return f"{', '.join(wrong)} of the wrong type or value" if wrong else None


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-9))


class LearnedStage:
    """The network and the previous block's input (``context`` 1): one per stream, held by the
    localizer of method ``learned`` (``Localizer.reset`` between streams)."""

    def __init__(self, net: DoaNet) -> None:
        self.net = net
        self.context = int(net.meta["context"])
        self.levels = net.levels
        self._prev: np.ndarray | None = None
        self._prev_level: np.ndarray | None = None

    @classmethod
    def for_localizer(cls, loc: Any, net: DoaNet | None = None) -> LearnedStage:
        """The network ``net``, or that of ``loc.net`` (a file, a loaded ``DoaNet``, or None:
        the bundled one), checked against ``loc``'s settings."""
        if net is None:
            net = loc.net if isinstance(loc.net, DoaNet) else DoaNet.load(loc.net)
        net.check(array_xyz=loc.array.xyz, fs=loc.fs, nfft=loc.nfft, band=loc.band,
                  freq_window=loc.freq_window, freq_stride=loc.freq_stride, sources=loc.sources,
                  elevations=loc.elevations, snr_cap_db=loc.snr_cap_db, azimuth_step_deg=loc.azimuth_step_deg)
        stage = cls(net)
        for i, (w, _b, d) in enumerate(net.layers):
            if d * (w.shape[2] // 2) >= len(loc.azimuths):
                raise SettingError(f"{net.meta['file']}: layer {i} reaches {d * (w.shape[2] // 2)} azimuths "
                                   f"either side, more than the grid's {len(loc.azimuths)}")
        n_bands = len(loc._windows[0])
        want = n_bands * len(loc.elevations) * (1 + stage.context) + 2 * n_bands * stage.levels
        if net.channels != want:
            other = want + 2 * n_bands * (1 - 2 * stage.levels)      # with the other levels setting
            if net.channels == other:
                raise SettingError(f"{net.meta['file']}: its meta says levels {stage.levels}, but its first "
                                   f"layer takes {net.channels} input channels, as levels "
                                   f"{1 - stage.levels} would (a damaged or edited file)")
            raise SettingError(f"the network takes {net.channels} input channels, this localizer "
                               f"gives {want}")
        return stage

    def reset(self) -> None:
        self._prev = None
        self._prev_level = None

    def spectrum(self, bands: np.ndarray, power: np.ndarray | None = None) -> np.ndarray:
        """Eq. N3 from one block's weighted per-band spectra ``bands`` (bands, elevations,
        azimuths; each P_c / max P_c times w_c / snr_cap_db) and, for a network with levels,
        its frames' band power ``power`` (bands, frames; eq. N0's P_c(b))."""
        x = bands.reshape(-1, bands.shape[-1])
        parts = [x]
        if self.context:
            parts.append(np.zeros_like(x) if self._prev is None else self._prev)
        self._prev = x
        if self.levels:
            if power is None or power.shape[0] != bands.shape[0]:
                raise SettingError("this network reads the band power of the block's frames (eq. N0)")
            uv, self._prev_level = level_inputs(power, self._prev_level)
        inp = np.concatenate(parts) if len(parts) > 1 else x
        z = self.net.logits(inp, uv if self.levels else None)
        b = bands.sum(axis=0)                                   # the broadband NormMUSIC, (E, A)
        rel = b / np.maximum(b.max(axis=0, keepdims=True), 1e-300)
        out: np.ndarray = np.exp(np.clip(z, -50.0, 50.0))[None, :] * rel
        return out


def level_inputs(power: np.ndarray, prev_level: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. N0: from one block's band power per frame ``power`` (bands, frames) and
    the block before's L (bands,) or None, the channels [u; v] (2 x bands,) and this block's L
    (a block of one frame has v = 0)."""
    p = np.asarray(power, dtype=float)
    if p.ndim != 2 or p.shape[1] < 1:
        raise SettingError(f"eq. N0 takes the band power of a block's frames (bands, frames), got {p.shape}")
    tiny = np.finfo(float).tiny           # digital silence: the lowest level, not -inf
    level = 10.0 * np.log10(p.mean(axis=1) + tiny)
    u = np.zeros_like(level) if prev_level is None else (level - prev_level) / LEVEL_SCALE_DB
    half = p.shape[1] // 2
    v = (np.zeros_like(level) if half == 0 else      # one frame has no halves: no change within it
         10.0 * (np.log10(p[:, half:].mean(axis=1) + tiny) - np.log10(p[:, :half].mean(axis=1) + tiny)))
    uv = np.clip(np.concatenate([u, v / LEVEL_SCALE_DB]), -LEVEL_CLIP, LEVEL_CLIP)
    return uv, level


@dataclass
class _Talker:
    id: int
    azimuth: float


class TalkerDetector:
    """Sources from the learned method's odds (``Localizer(method="learned")``), block by block.

    Per block, up to ``candidates`` peaks of the odds at least ``min_interval_deg`` apart; with
    p = odds / (1 + odds), a peak is a source when p >= ``on``, or p >= ``keep`` within
    ``min_interval_deg`` of a source of the block before (a hysteresis: a talker found goes on
    at a lower probability). A source within ``min_interval_deg`` of one of the block before
    keeps its id (the nearest); otherwise it is an onset with a new id. ``power`` is the odds
    in dB. The defaults were chosen on the rooms 101-160 for the bundled network
    (``bench/train_ssl_net.py``; docs/ssl.md). Ids count from 1 per
    detector. Same output as the other detectors."""

    def __init__(self, *, on: float = ON, keep: float = KEEP, candidates: int = 6,
                 min_interval_deg: float = 20.0) -> None:
        for name, v in (("on", on), ("keep", keep)):
            if not _real(v) or not 0 < v < 1:
                raise SettingError(f"{name} must be a probability between 0 and 1, got {v!r}")
        if keep > on:
            raise SettingError(f"keep ({keep}) must be at most on ({on})")
        if not isinstance(candidates, int | np.integer) or isinstance(candidates, bool) or candidates < 1:
            raise SettingError(f"candidates must be a whole number >= 1, got {candidates!r}")
        if not _real(min_interval_deg) or not 0 < min_interval_deg <= 180:
            raise SettingError(f"min_interval_deg must be in (0, 180], got {min_interval_deg!r}")
        self.on, self.keep = float(on), float(keep)
        self.candidates, self.min_interval = int(candidates), float(min_interval_deg)
        self._last: list[_Talker] = []
        self._next = 1
        self.ended: list[int] = []

    @classmethod
    def for_net(cls, net: DoaNet, *, min_interval_deg: float = 20.0) -> TalkerDetector:
        """The detector with the ``on`` and ``keep`` a network file carries (meta "detector"),
        else the defaults (chosen for the bundled network)."""
        chosen = net.meta.get("detector") or {}
        if not isinstance(chosen, dict):
            raise SettingError(f"{net.meta.get('file', 'the network')}: its detector settings must be "
                               f"a mapping with on and keep, got {chosen!r}"[:300])
        try:
            return cls(on=chosen.get("on", ON), keep=chosen.get("keep", KEEP),
                       min_interval_deg=min_interval_deg)
        except SettingError as exc:
            if "min_interval_deg" in exc.problem:
                raise
            raise SettingError(f"{net.meta.get('file', 'the network')}: its detector settings: {exc.problem}"
                               ) from None

    def observe(self, t: float, spectrum: np.ndarray, localizer: Any) -> list[dict[str, Any]]:
        """Sources in the block at ``t`` (dicts with source_id, azimuth_deg, elevation_deg,
        power, onset)."""
        from .localizer import peaks
        found = peaks(spectrum, localizer.azimuths, self.candidates, elevations=localizer.elevations,
                      min_separation_deg=self.min_interval)
        out: list[dict[str, Any]] = []
        now: list[_Talker] = []
        for az, el, odds in found:
            p = odds / (1.0 + odds)
            was = any(_angle(az, s.azimuth) < self.min_interval for s in self._last)
            if not (p >= self.on or (p >= self.keep and was)):
                continue
            near = [s for s in self._last if _angle(az, s.azimuth) < self.min_interval
                    and all(s.id != n.id for n in now)]
            if near:
                src = min(near, key=lambda s: _angle(az, s.azimuth))
                src.azimuth = az
                onset = False
            else:
                src = _Talker(self._next, az)
                self._next += 1
                onset = True
            now.append(src)
            out.append({"source_id": src.id, "azimuth_deg": az, "elevation_deg": el,
                        "power": round(10.0 * math.log10(max(odds, 1e-300)), 2), "onset": onset})
        self.ended = [s.id for s in self._last if all(s.id != n.id for n in now)]
        self._last = now
        return out


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def _real(v: Any) -> bool:
    """A finite real number (numpy's too), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_) and math.isfinite(v)


def bundled_path() -> Path | None:
    """The bundled network's file, where it is one on disk (to keep an output off it)."""
    try:
        path = Path(str(resources.files("ioi_fsm.perception.audio").joinpath("models").joinpath(BUNDLED)))
    except (TypeError, ValueError, ModuleNotFoundError):   # pragma: no cover - a zipped install
        return None
    return path if path.exists() else None
