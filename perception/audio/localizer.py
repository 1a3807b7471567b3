"""Sound source localization from a microphone array: MUSIC, NormMUSIC and SRP-PHAT.

For any array geometry (microphone positions in metres, in the array's frame: x forward,
y left, z up), on STFT frames grouped in blocks:

* with ``equalize="running"`` (not the default), each microphone's STFT frames scaled first
  by its gain equalized over the stream (eq. S0, ``channels.GainEqualizer``), and with
  ``faulty="drop"`` (the default) a failed microphone left out (eq. C1, ``channels``);
* the spatial covariance per frequency bin, averaged over the block's frames:
      R(f) = 1/B sum_b X_b(f) X_b(f)^H                                            (S1)
  or, with ``weighting="onset"`` (the default for MUSIC and NormMUSIC; SRP-PHAT takes none),
  weighted toward the frames where the bin's power rises (the precedence effect: at an onset the direct sound
  arrives before its reflections, so a rising bin is dominated by the direct path):
      w_b(f) = min(10, max(0, P_b(f) / mean(P_{b-3..b-1}(f)) - 1)) + 1e-3,
      P_b(f) = ||X_b(f)||^2,   R(f) = sum_b w_b X_b X_b^H / sum_b w_b              (S1')
  over the block's own frames (the mean of the up to three frames before; the first frame
  has none: weight 1e-3), so a block's spectrum depends on its samples alone. The rise 1, the
  three frames, the cap 10 and the floor 1e-3 are round values; the rise was compared with
  0.5 and 1.5 on the training rooms (``bench/choose_onset_weighting.py``)
* MUSIC (Schmidt 1986): the noise subspace E_n(f) is spanned by the M - K eigenvectors
  of R(f) with the smallest eigenvalues; for a far-field steering vector
      a_f(theta)_m = exp(-j 2 pi f tau_m(theta)),  tau_m = -(p_m . u(theta)) / c    (S2)
  the narrowband pseudo-spectrum is P_f(theta) = 1 / ||E_n(f)^H a_f(theta)||^2 and the
  broadband one their sum over the band (incoherent)                               (S3)
* NormMUSIC: each P_f is divided by its maximum over the grid before the sum, so that
  no frequency dominates                                                           (S4)
  or, with ``bin_weighting="snr"`` (the default for NormMUSIC), each bin's normalized spectrum is
  weighted by its signal-to-noise ratio in dB, read from its eigenvalues (descending
  l_1 >= ... >= l_M), so that a bin where only the sensor noise or a diffuse field is heard
  votes less:
      P(theta) = sum_f w_f P_f(theta) / max P_f,
      w_f = min(20, max(0, 10 log10(l_1(f) / mean(l_{K+1..M}(f)))))               (S4')
  (``snr_cap_db``; 20 dB was chosen over flat, 30 and 50 dB on the training rooms:
  ``bench/choose_bin_weighting.py``, docs/ssl.md)
* frequency smoothing (MUSIC and NormMUSIC; ``freq_window`` W, ``freq_stride`` S): the
  covariances of W adjacent bins of the band are averaged into one, formed every S bins and
  steered at its centre bin c (F bins in the band):
      R~(c) = 1/W sum_{f = lo(c)}^{lo(c) + W - 1} R(f),
      lo(c) = min(max(c - floor(W / 2), 0), F - W),  c = floor(S / 2), floor(S / 2) + S, ...  (S6)
  across the Kinect array's 80 mm a 31.25 Hz bin moves a source's phases by at most 0.046
  rad, so adjacent bins see it nearly alike, and W bins give up to W times the snapshots; a
  stride S decomposes F / S covariances instead of F. W = S = 1 is eq. S1 or S1' alone
  (pyroomacoustics' form). The defaults for NormMUSIC (``SMOOTHING``, only on the Kinect array
  at 31.25 Hz bins) were chosen on the training rooms (``bench/choose_frequency_smoothing.py``,
  docs/ssl.md)
* SRP-PHAT: the steered response power of the PHAT-weighted cross-spectra,
      P(theta) = sum_f sum_{i<j} Re(C_ij(f) conj(a_f(theta)_i) a_f(theta)_j),
      C_ij(f) = 1/B sum_b X_i X_j^* / |X_i X_j^*|                                    (S5)

Steering vectors are precomputed for the grid; a block is a few batched numpy calls
(no Python loop over frequencies or grid points). ``peaks`` returns up to K local maxima.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SettingError
from .arrays import PRESETS, SPEED_OF_SOUND, MicArray
from .channels import EQ_GROUP, FAULTY, ChannelEvent, ChannelWatch, GainEqualizer, group_power

__all__ = ["Localizer", "METHODS", "WEIGHTINGS", "EQUALIZE", "BIN_WEIGHTINGS", "SMOOTHING", "ELEVATIONS",
           "onset_weights", "peaks", "smoothed_by_default", "stft_block"]

METHODS = ("music", "normmusic", "srp", "learned")
NORMALIZED = ("normmusic", "learned")   # the methods that compute NormMUSIC's bands (eq. S4, S4')
WEIGHTINGS = ("onset", "none")
BIN_WEIGHTINGS = ("snr", "flat")
# NormMUSIC's frequency smoothing (eq. S6), (window W, stride S) in bins: chosen on the training
# rooms by bench/choose_frequency_smoothing.py (docs/ssl.md), with the Kinect array and bins of
# REFERENCE_BIN_HZ (16 kHz, nfft 512), and the default only there: at other bin widths the same
# span in Hz gave ghost sources opposite a plane wave in up to a quarter of the blocks (a
# review's runs: W = 5 at 48 kHz, W = 20 at nfft 2048), and with the ReSpeaker presets the
# smoothing doubled the share of blocks with a source near a silent person on the training rooms
SMOOTHING = (5, 4)
REFERENCE_BIN_HZ = 16000 / 512
# NormMUSIC's elevation grid (deg) where SMOOTHING is the default: a talker 1 m away at standing
# height is 30-50 deg above an array at table height, and steering only at 0 deg mismatches
# its phases; the planar array resolves elevation poorly, so each azimuth takes its best
# elevation. Chosen on the training rooms with the detector's constants (bench/choose_elevations.py,
# docs/ssl.md); elsewhere the grid is 0 deg alone
ELEVATIONS = (0.0, 30.0)


def smoothed_by_default(array: MicArray, fs: float, nfft: int) -> bool:
    """Whether NormMUSIC smooths by default: bins of REFERENCE_BIN_HZ and the geometry SMOOTHING
    was chosen on (the ``kinect7`` preset's: the same distances between microphones within 1 mm,
    wherever the array sits and however its microphones are numbered)."""
    if abs(fs / nfft - REFERENCE_BIN_HZ) > 1e-9:
        return False
    ref, xyz = PRESETS["kinect7"].xyz, array.xyz
    if xyz.shape != ref.shape:
        return False

    def distances(p: np.ndarray) -> np.ndarray:
        return np.sort(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2).ravel())

    return bool(np.allclose(distances(xyz), distances(ref), atol=1e-3, rtol=0.0))


EQUALIZE = ("none", "running")   # the microphones' gains: as given, or equalized over the stream (eq. S0)

# The steering vectors' memory limit (the default grid and band take about 10 MB).
MAX_STEERING_BYTES = 1 << 30


def stft_block(x: np.ndarray, nfft: int) -> np.ndarray:
    """STFT of a block of samples (channels x samples), hop nfft / 2, Hann window:
    (frames, channels, bins)."""
    hop = nfft // 2
    n_frames = 1 + (x.shape[1] - nfft) // hop
    if n_frames < 1:
        raise SettingError(f"a block needs at least {nfft} samples, got {x.shape[1]}")
    idx = np.arange(nfft)[None, :] + hop * np.arange(n_frames)[:, None]
    frames = x[:, idx] * np.hanning(nfft)[None, None, :]          # (channels, frames, nfft)
    out: np.ndarray = np.fft.rfft(frames, axis=2).transpose(1, 0, 2)  # (frames, channels, bins)
    return out


@dataclass
class Localizer:
    """One array, one grid, one band: the precomputed steering vectors, and a block -> spectrum.

    A localizer is a stream's: it keeps eq. S0's gains (``equalize``), eq. C1's verdicts on the
    microphones (``faulty``, ``channel_events``, ``channels_in_use``) and the learned method's
    previous block. Give it each block of samples once (``spectrum``, or ``band_inputs`` /
    ``band_spectra``: each call is a block for eq. C1) and ``reset()`` it between streams."""
    array: MicArray
    fs: int = 16000
    nfft: int = 512
    band: tuple[float, float] = (300.0, 3500.0)
    azimuth_step_deg: float = 1.0
    elevations_deg: Sequence[float] | None = None  # None: ELEVATIONS where chosen (NormMUSIC), else (0,)
    method: str = "music"
    sources: int | None = None   # K, the signal subspace's dimension (MUSIC); None: 1, or the
                                 # network's (3 for the bundled one) with method learned
    c: float = SPEED_OF_SOUND
    weighting: str | None = None  # "onset" (eq. S1') or "none" (eq. S1); None: onset, none for SRP
    bin_weighting: str | None = None  # "snr" (eq. S4') or "flat" (S4); None: snr for NormMUSIC, else flat
    snr_cap_db: float = 20.0      # the cap on a bin's weight in eq. S4', dB
    freq_window: int | None = None  # W of eq. S6, bins; None: SMOOTHING's where chosen (NormMUSIC), else 1
    freq_stride: int | None = None  # S of eq. S6, bins; None: the same, at most W
    # method "learned": a network file or a loaded learned.DoaNet (None: the bundled one)
    net: Any = field(default=None, repr=False)
    equalize: str = "none"        # "running": each microphone's gain equalized (eq. S0); "none"
    faulty: str = "drop"          # a failed microphone (eq. C1, ``channels``): "drop" leaves it out,
                                  # "keep" only reports it
    drop_mics: tuple[int, ...] = ()   # microphones (0-based) left out from the start, for good
    _a: np.ndarray = field(init=False, repr=False)
    _a_conj: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise SettingError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.weighting is None:
            self.weighting = "none" if self.method == "srp" else "onset"
        if self.weighting not in WEIGHTINGS:
            raise SettingError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {self.weighting!r}")
        if self.method == "srp" and self.weighting != "none":
            raise SettingError("the onset weighting is for MUSIC and NormMUSIC: SRP-PHAT's PHAT "
                               "already weighs every frame alike (weighting none)")
        if self.bin_weighting is None:
            self.bin_weighting = "snr" if self.method in NORMALIZED else "flat"
        if self.bin_weighting not in BIN_WEIGHTINGS:
            raise SettingError(f"bin weighting must be one of {', '.join(BIN_WEIGHTINGS)}, "
                               f"got {self.bin_weighting!r}")
        if self.method not in NORMALIZED and self.bin_weighting != "flat":
            raise SettingError("the bins' SNR weighting is NormMUSIC's (eq. S4'): MUSIC and SRP-PHAT "
                               "take bin weighting flat")
        if self.method == "learned" and (self.bin_weighting != "snr" or self.weighting != "onset"):
            raise SettingError("the learned method reads NormMUSIC with the onset weighting and the bins' "
                               "SNR weighting it was trained with (weighting onset, bin weighting snr)")
        if self.equalize not in EQUALIZE:
            raise SettingError(f"equalize must be one of {', '.join(EQUALIZE)}, got {self.equalize!r}")
        self._eq = GainEqualizer()                 # eq. S0's window of the stream's blocks
        if self.method != "learned" and self.net is not None:
            raise SettingError("a network file is for the learned method (method learned)")
        if (isinstance(self.snr_cap_db, bool) or not isinstance(self.snr_cap_db, int | float)
                or not math.isfinite(self.snr_cap_db) or self.snr_cap_db <= 0):
            raise SettingError(f"snr_cap_db must be a finite number > 0 (dB), got {self.snr_cap_db!r}")
        network = None
        if self.method == "learned":   # loaded once, ``net`` kept as given; its settings: defaults
            from .learned import DoaNet
            network = self.net if isinstance(self.net, DoaNet) else DoaNet.load(self.net)
            if self.sources is None:
                self.sources = network.meta["sources"]
        self.sources = _whole("sources", 1 if self.sources is None else self.sources, low=1)
        self.nfft = _whole("nfft", self.nfft, low=2)
        if (isinstance(self.fs, bool) or not isinstance(self.fs, int | float | np.integer | np.floating)
                or not math.isfinite(self.fs) or self.fs <= 0):
            raise SettingError(f"fs must be a sample rate > 0 (Hz), got {self.fs!r}")
        for name in ("freq_window", "freq_stride"):
            if getattr(self, name) is not None:
                setattr(self, name, _whole(name, getattr(self, name), low=1))
        if self.method == "srp" and {self.freq_window, self.freq_stride} - {None, 1}:
            raise SettingError("frequency smoothing averages covariances (MUSIC and NormMUSIC): SRP-PHAT "
                               "takes freq_window 1 and freq_stride 1")
        m = len(self.array.positions)
        if not 1 <= self.sources < m:
            raise SettingError(f"sources must be between 1 and {m - 1} for {m} microphones")
        if self.faulty not in FAULTY:
            raise SettingError(f"faulty must be one of {', '.join(FAULTY)}, got {self.faulty!r}")
        if isinstance(self.drop_mics, str | bytes) or not isinstance(self.drop_mics, Iterable):
            raise SettingError(f"drop_mics must be a sequence of microphone numbers (e.g. (3,)), got "
                               f"{self.drop_mics!r}")
        drop = tuple(self.drop_mics)
        if not all(isinstance(c, int | np.integer) and not isinstance(c, bool) and 0 <= c < m for c in drop) \
                or len(set(drop)) != len(drop):
            raise SettingError(f"drop_mics must be distinct microphone numbers 0-{m - 1}, got {drop!r}")
        # left out, at least three microphones stay, and MUSIC's noise subspace keeps two
        # dimensions (one gives phantom peaks: detection.default_subspace): MUSIC and NormMUSIC
        # then take K = min(sources, microphones in use - 2), the learned method's network its
        # own K, so it needs sources + 2
        fewest = self.sources + 2 if self.method == "learned" else 3
        if drop and m - len(drop) < fewest:
            raise SettingError(f"{len(drop)} of {m} microphones left out leave {m - len(drop)}: the "
                               + (f"learned method reads spectra of {self.sources} sources and needs "
                                  f"{fewest}" if self.method == "learned" else "localizer needs three"))
        self.drop_mics = tuple(sorted(int(c) for c in drop))
        self._watch = ChannelWatch(m, drop=self.faulty == "drop", fixed=self.drop_mics, min_kept=fewest)
        freqs = np.fft.rfftfreq(self.nfft, 1.0 / self.fs)
        self.bins = np.flatnonzero((freqs >= self.band[0]) & (freqs <= self.band[1]))
        if self.bins.size == 0:
            raise SettingError(f"no STFT bin in the band {self.band} Hz at fs={self.fs}, nfft={self.nfft}")
        n_bins = self.bins.size
        # the defaults: SMOOTHING and ELEVATIONS where they were chosen (else none and 0 deg), within
        # the band, S at most W
        smooth = (self.method in NORMALIZED
                  and smoothed_by_default(self.array, self.fs, self.nfft))
        if self.elevations_deg is None:
            self.elevations_deg = ELEVATIONS if smooth else (0.0,)
        els = tuple(self.elevations_deg)
        if not els or not all(isinstance(e, int | float) and not isinstance(e, bool) and math.isfinite(e)
                              and -90.0 <= e <= 90.0 for e in els):
            raise SettingError(f"elevations_deg must be one or more angles in -90..90 deg, got {els!r}")
        if len(set(els)) != len(els):
            raise SettingError(f"elevations_deg lists an angle twice: {els!r}")
        self.elevations_deg = els
        ref_w, ref_s = SMOOTHING if smooth else (1, 1)
        w = min(n_bins, ref_w) if self.freq_window is None else self.freq_window
        s = min(w, ref_s) if self.freq_stride is None else self.freq_stride
        band = f"({self.band[0]:g}-{self.band[1]:g} Hz at fs={self.fs}, nfft={self.nfft})"
        bins_text = f"{n_bins} bin{'s' if n_bins != 1 else ''}"
        if w > n_bins:
            raise SettingError(f"freq_window {w} is wider than the band's {bins_text} {band}: take at most "
                               f"{n_bins}, a wider band or a larger nfft")
        if s > n_bins:
            raise SettingError(f"freq_stride {s} is longer than the band's {bins_text} {band}: take at most "
                               f"{n_bins}")
        self.freq_window, self.freq_stride = w, s
        centres = np.arange(s // 2, n_bins, s)
        lo = np.clip(centres - w // 2, 0, n_bins - w)
        # eq. S6: the bins [lo, hi) of each centre, and W; None without smoothing
        self._windows = None if w == s == 1 else (lo, lo + w, w)
        f = freqs[self.bins[centres]]
        if not (math.isfinite(self.azimuth_step_deg) and self.azimuth_step_deg > 0):
            raise SettingError(f"azimuth_step_deg must be a finite number > 0, got {self.azimuth_step_deg}")
        n_grid = math.ceil(360.0 / self.azimuth_step_deg) * len(self.elevations_deg)
        need = 2 * 16 * f.size * n_grid * m   # the steering vectors and their conjugates, complex128
        if need > MAX_STEERING_BYTES:
            raise SettingError(f"the steering vectors would take {need / 2**30:.1f} GiB ({f.size} bins of "
                               f"the band x {n_grid} directions x {m} microphones); at most "
                               f"{MAX_STEERING_BYTES / 2**30:.0f} GiB: take a smaller nfft, a narrower band "
                               "or a coarser azimuth step")
        self.azimuths = np.arange(0.0, 360.0, self.azimuth_step_deg)
        az = np.radians(self.azimuths)
        el = np.radians(np.asarray(self.elevations_deg, dtype=float))
        az_g, el_g = np.meshgrid(az, el)                                  # (E, A)
        u = np.stack([np.cos(el_g) * np.cos(az_g), np.cos(el_g) * np.sin(az_g), np.sin(el_g)], -1)
        self.grid = u.reshape(-1, 3)                                      # (G, 3)
        tau = -(self.grid @ self.array.xyz.T) / self.c                   # (G, M), eq. S2
        self._a = np.exp(-2j * np.pi * f[:, None, None] * tau[None, :, :])  # (F, G, M)
        self._a_conj = np.ascontiguousarray(self._a.conj())
        self._use: tuple[np.ndarray | None, np.ndarray, np.ndarray] = (None, self._a, self._a_conj)
        self._k = self.sources           # the K in use (eq. C1 may leave fewer microphones)
        self._in_use(self._watch.out)
        self._shape = (len(el), len(az))
        self._learned: Any = None
        if self.method == "learned":
            from .learned import LearnedStage
            self._learned = LearnedStage.for_localizer(self, network)

    @property
    def learned(self) -> Any:
        """The learned method's stage (``learned.LearnedStage``: its network in ``.net``), or None."""
        return self._learned

    def reset(self, *, keep_gains: bool = False) -> None:
        """Forget the stream so far: the previous block (the learned method reads it beside each
        block's own spectra) and, with ``equalize="running"``, eq. S0's window of the blocks'
        levels, unless ``keep_gains`` (a gap within one stream, as the robot's own turn: the
        microphones are the same). One localizer per stream, reset between streams."""
        if self._learned is not None:
            self._learned.reset()
        if not keep_gains:
            self._eq.reset()
            self._watch.reset()
            self._in_use(self._watch.out)

    @property
    def channel_events(self) -> list[ChannelEvent]:
        """Eq. C1's verdicts on the stream's microphones so far (``channels.ChannelEvent``)."""
        return self._watch.events

    @property
    def sources_in_use(self) -> int:
        """The K of MUSIC and NormMUSIC now: ``sources``, or fewer with microphones left out
        (at most those in use less two)."""
        return self._k

    @property
    def channels_unjudged(self) -> int:
        """The stream's blocks with sound in which fewer than half the microphones heard
        anything, so that eq. C1 could judge none (``channels.ChannelWatch.unjudged``)."""
        return self._watch.unjudged

    @property
    def channels_in_use(self) -> tuple[int, ...]:
        """The microphones (0-based) the localization uses now."""
        return self._channels

    def _in_use(self, out: frozenset[int]) -> None:
        """Slice the steering vectors to the microphones in use (all: the arrays themselves)."""
        m, k = len(self.array.positions), int(self.sources or 1)
        self._k = k if self.method == "learned" or not out else max(1, min(k, m - len(out) - 2))
        self._channels = tuple(c for c in range(m) if c not in out)
        if not out:
            self._use = (None, self._a, self._a_conj)
            return
        keep = np.array(self._channels)
        self._use = (keep, np.ascontiguousarray(self._a[:, :, keep]),
                     np.ascontiguousarray(self._a_conj[:, :, keep]))

    @property
    def elevations(self) -> list[float]:
        """The elevation grid in degrees (the rows of a spectrum), once resolved."""
        return list(self.elevations_deg or (0.0,))

    def spectrum(self, x: np.ndarray) -> np.ndarray:
        """The pseudo-spectrum of one block of samples (channels x samples): (elevations, azimuths)."""
        spec = self._block_stft(x)                                       # (B, M, F)
        out: np.ndarray = self.spectrum_stft(spec)
        return out

    def spectrum_stft(self, spec: np.ndarray, *, weights: np.ndarray | None = None) -> np.ndarray:
        """The pseudo-spectrum from STFT frames (frames, channels, bins of the band): of all the
        array's microphones (those in use are taken) or of those in use. ``weights`` (bins x
        frames): eq. S1''s w_b(f) computed elsewhere (another rise or history:
        ``bench/choose_onset_weighting.py``), for the onset weighting. Eq. C1 does not see
        these frames: the watch judges the blocks of samples given to ``spectrum``,
        ``band_inputs`` and ``band_spectra``, one call per block of a stream."""
        m, use = len(self.array.positions), len(self.channels_in_use)
        if (spec.ndim != 3 or spec.shape[1] not in (m, use) or spec.shape[2] != self.bins.size
                or not spec.shape[0]):
            raise SettingError(f"expected STFT frames (frames, channels, bins) of the array's {m} "
                               f"microphones" + (f" or of the {use} in use" if use != m else "")
                               + f" and the band's {self.bins.size} bins, one frame or more, got shape "
                               f"{spec.shape}")
        spec = self._kept(spec)
        p = self._spectra(spec, weights)
        if self.method == "srp":
            srp: np.ndarray = p.reshape(self._shape)
            return srp
        if self._learned is not None:                                    # eq. N0-N3 (learned.py)
            bands = p.reshape(p.shape[0], *self._shape) / self.snr_cap_db
            power = self.band_power(spec) if self._learned.levels else None
            learned: np.ndarray = self._learned.spectrum(bands, power)
            return learned
        out: np.ndarray = p.sum(axis=0).reshape(self._shape)
        return out

    def band_spectra(self, x: np.ndarray) -> np.ndarray:
        """NormMUSIC's per-band spectra of one block of samples, the learned method's input
        (bands, elevations, azimuths): each band's P_c / max P_c, times its eq. S4' weight (with
        ``bin_weighting`` snr; flat: times 1), over ``snr_cap_db``. Their sum over the bands is
        NormMUSIC's broadband spectrum, over ``snr_cap_db``."""
        return self.band_inputs(x)[0]

    def band_inputs(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the learned method reads of one block of samples, from one STFT: the per-band
        spectra of ``band_spectra`` and the frames' band power of ``band_power`` (eq. N0)."""
        if self.method not in NORMALIZED:
            raise SettingError("per-band spectra are NormMUSIC's (method normmusic or learned)")
        spec = self._block_stft(x)
        if not np.isfinite(spec).all():
            raise SettingError("a block with samples that are not finite numbers")
        p = self._spectra(spec, None)
        out: np.ndarray = p.reshape(p.shape[0], *self._shape) / self.snr_cap_db
        return out, self.band_power(spec)

    def band_power(self, spec: np.ndarray) -> np.ndarray:
        """The power of each STFT frame in each smoothed band, over its bins and the microphones
        (bands, frames): eq. N0's P_c(b), from frames (frames, channels, bins of the band); with
        microphones left out, the sum over those in use scaled to the array's M."""
        spec = self._kept(spec)
        pw = (spec.real ** 2 + spec.imag ** 2).sum(axis=1).T             # (F, B)
        m = len(self.array.positions)
        if spec.shape[1] != m:
            pw = pw * (m / spec.shape[1])
        if self._windows is None:
            out: np.ndarray = pw
            return out
        lo, hi, width = self._windows
        cs = np.concatenate([np.zeros_like(pw[:1]), np.cumsum(pw, axis=0)])
        banded: np.ndarray = (cs[hi] - cs[lo]) / width
        return banded

    def _block_stft(self, x: np.ndarray) -> np.ndarray:
        """The band's STFT frames of one block of samples (channels x samples): (B, M, F)."""
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[0] != len(self.array.positions):
            raise SettingError(f"expected a block of {len(self.array.positions)} channels x samples, "
                               f"got an array of shape {x.shape}")
        out: np.ndarray = stft_block(np.asarray(x, dtype=float), self.nfft)[:, :, self.bins]
        before = self._watch.out
        changes = self._watch.observe(group_power(out, EQ_GROUP))
        if changes and self._watch.out != before:
            self._in_use(self._watch.out)      # eq. C1 changed the microphones in use
            self._eq.reset()                   # eq. S0 starts again over them
        out = self._kept(out)
        if self.equalize == "running":
            out = self._eq(out)
        return out

    def _kept(self, spec: np.ndarray) -> np.ndarray:
        """STFT frames (frames, channels, bins) of the microphones in use: all M sliced, those
        already sliced as they are."""
        keep = self._use[0]
        if keep is None or spec.shape[1] != len(self.array.positions):
            return spec
        out: np.ndarray = spec[:, keep, :]
        return out

    def _spectra(self, spec: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
        """SRP-PHAT's spectrum (G,), or MUSIC's and NormMUSIC's per band (bands, G), unsummed."""
        _keep, a, a_conj = self._use
        x = spec.transpose(2, 1, 0)                                      # (F, M, B)
        if self.method == "srp":
            w = x / np.maximum(np.abs(x), np.finfo(float).tiny)          # PHAT weighting, at any level
            c = (w @ w.conj().transpose(0, 2, 1)) / x.shape[2]           # eq. S5, (F, M, M)
            # sum over all pairs i, j of C_ij conj(a_i) a_j: conj(a) C a per grid point (the
            # diagonal adds a constant, and the i > j half mirrors the i < j half)
            ca = a_conj @ c                                              # (F, G, M)
            srp: np.ndarray = np.einsum("fgm,fgm->g", ca, a).real
            return srp
        elif self.weighting == "onset":
            w = weights if weights is not None else onset_weights(
                np.einsum("fmb,fmb->fb", x.real, x.real) + np.einsum("fmb,fmb->fb", x.imag, x.imag))
            r = ((x * w[:, None, :]) @ x.conj().transpose(0, 2, 1)) / w.sum(axis=1)[:, None, None]
        else:
            r = (x @ x.conj().transpose(0, 2, 1)) / x.shape[2]           # eq. S1, (F, M, M)
        if self._windows is not None:                                # eq. S6
            lo, hi, width = self._windows
            cs = np.concatenate([np.zeros_like(r[:1]), np.cumsum(r, axis=0)])
            r = (cs[hi] - cs[lo]) / width
        _w, v = np.linalg.eigh(r)                                    # ascending eigenvalues
        k = self._k
        es = v[:, :, r.shape[1] - k:]                                # signal subspace (F, M, K)
        # ||E_n^H a||^2 = ||a||^2 - ||E_s^H a||^2, and ||a||^2 = M: K columns, not M - K
        proj = (a_conj @ es).view(np.float64)                        # (F, G, 2K): re, im
        denom = r.shape[1] - np.einsum("fgk,fgk->fg", proj, proj)    # |.|^2 summed (contiguous)
        pf = 1.0 / np.maximum(denom, 1e-9)                           # eq. S3, per bin
        if self.method in NORMALIZED:
            pf = pf / pf.max(axis=1, keepdims=True)                  # eq. S4
            if self.bin_weighting == "snr":                          # eq. S4'
                m = r.shape[1]
                noise = np.maximum(_w[:, : m - k].mean(axis=1), 1e-300)
                snr_db = 10.0 * np.log10(np.maximum(_w[:, -1], 1e-300) / noise)
                pf = pf * np.clip(snr_db, 0.0, self.snr_cap_db)[:, None]
        # a bin without energy (digital silence) has no direction: without this, its
        # eigenvectors are arbitrary and flat NormMUSIC gave it the top level everywhere,
        # which the detector's floors then learnt
        pf = np.where((_w[:, -1] > 0.0)[:, None], pf, 0.0)
        bands: np.ndarray = pf
        return bands


def _whole(name: str, v: object, *, low: int) -> int:
    """A whole-number option (an int or a numpy integer, not a bool) of at least ``low``, as an int."""
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
        raise SettingError(f"{name} must be a whole number >= {low}, got {v!r}")
    return int(v)


def onset_weights(power: np.ndarray, *, rise: float = 1.0, history: int = 3, cap: float = 10.0,
                  floor: float = 1e-3) -> np.ndarray:
    """Eq. S1''s weights of a block's frames per bin: ``power`` (bins x frames) -> the same
    shape; each frame's power over the mean of the up to ``history`` frames before it, minus
    ``rise``, clipped to 0..``cap``, plus ``floor``."""
    f, b = power.shape
    cs = np.concatenate([np.zeros((f, 1)), np.cumsum(power, axis=1)], axis=1)   # sums of the first j
    j = np.arange(1, b)
    lo = np.maximum(0, j - history)
    ref = np.empty_like(power)
    ref[:, 0] = power[:, 0]
    ref[:, 1:] = (cs[:, j] - cs[:, lo]) / (j - lo)
    # the smallest positive float, not a fixed 1e-30: a quiet recording (float samples near
    # 1e-20 of full scale) has powers below 1e-30, and its weights must be those of any level
    with np.errstate(over="ignore"):   # after digital silence: inf, clipped to the cap below
        ratio = power / np.maximum(ref, np.finfo(float).tiny)
    out: np.ndarray = np.clip(ratio - rise, 0.0, cap) + floor
    return out


def peaks(spectrum: np.ndarray, azimuths: np.ndarray, k: int, *, elevations: Sequence[float] = (0.0,),
          min_separation_deg: float = 20.0) -> list[tuple[float, float, float]]:
    """Up to k local maxima (azimuth_deg, elevation_deg, value), strongest first, at least
    ``min_separation_deg`` apart in azimuth (the circular azimuth grid wraps around)."""
    if spectrum.shape[0] != len(elevations):
        raise SettingError(f"the spectrum has {spectrum.shape[0]} elevation rows, {len(elevations)} "
                           "elevations given (pass elevations=localizer.elevations)")
    best_el = spectrum.argmax(axis=0)                        # per azimuth, the best elevation
    prof = spectrum[best_el, np.arange(spectrum.shape[1])]
    left, right = np.roll(prof, 1), np.roll(prof, -1)
    cand = np.flatnonzero((prof >= left) & (prof > right))
    cand = cand[np.argsort(prof[cand])[::-1]]
    out: list[tuple[float, float, float]] = []
    for i in cand:
        az = float(azimuths[i])
        if all(abs((az - o[0] + 180.0) % 360.0 - 180.0) >= min_separation_deg for o in out):
            out.append((az, float(elevations[best_el[i]]), float(prof[i])))
            if len(out) == k:
                break
    return out


# --------------------------------------------------------------------------- tracking
