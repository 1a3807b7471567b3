"""Signals and rooms for audio simulation: speech (espeak-ng when installed, else a speech-like
signal), and pyroomacoustics' image-source room simulation (imported only when used).

No audio data ships with the project and nothing is downloaded: ``speech`` says which
kind of signal it made (``"espeak-ng"`` or ``"speech-like"``).
"""

from __future__ import annotations

import functools
import shutil
import subprocess
import tempfile
import wave
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["speech_like", "espeak", "speech", "room_recording", "write_wav"]

SENTENCES = ("hello robot, can you help me", "what time is it", "please turn on the light",
             "could you bring my glasses", "the weather is nice today", "let us call my daughter")


def speech_like(seconds: float, fs: int = 16000, *, seed: int = 0) -> np.ndarray:
    """Band-limited noise (about 300-3500 Hz, falling above 1 kHz) under a syllable-rate envelope
    (about 4 syllables per second, with pauses between words): a stand-in for speech."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / fs)
    shape = ((f > 300) & (f < 3500)) / np.maximum(1.0, f / 1000.0)
    x = np.fft.irfft(spec * shape, n=n)
    t = np.arange(n) / fs
    rate = 4.0 + rng.uniform(-0.5, 0.5)
    env = np.clip(np.sin(2 * np.pi * rate * t + rng.uniform(0, 6.3)), 0, None) ** 1.5
    words = (np.sin(2 * np.pi * 0.9 * t + rng.uniform(0, 6.3)) > -0.6).astype(float)
    y: np.ndarray = x * env * words
    out: np.ndarray = y / (np.abs(y).max() + 1e-12)
    return out


def espeak(text: str, fs: int = 16000) -> np.ndarray | None:
    """Speech from Debian's espeak-ng (and sox to resample), or None when either is missing.

    A copy of the same sentence made before is returned again (a long session says its few
    sentences many times). The same text gives the same samples: espeak-ng is deterministic,
    and sox resamples without dither (``-D``; its default dither is random)."""
    voice = _espeak(text, fs)
    return None if voice is None else voice.copy()


@functools.lru_cache(maxsize=64)
def _espeak(text: str, fs: int) -> np.ndarray | None:
    if shutil.which("espeak-ng") is None or shutil.which("sox") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        raw, out = Path(tmp) / "raw.wav", Path(tmp) / "out.wav"
        subprocess.run(["espeak-ng", "-w", str(raw), text], check=True, capture_output=True)
        subprocess.run(["sox", "-D", str(raw), "-r", str(fs), "-c", "1", "-b", "16", str(out)],
                       check=True, capture_output=True)
        with wave.open(str(out), "rb") as w:
            data: np.ndarray = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(float)
    voice: np.ndarray = data / (np.abs(data).max() + 1e-12)
    return voice


def speech(seconds: float, fs: int = 16000, *, seed: int = 0) -> tuple[np.ndarray, str]:
    """About ``seconds`` of speech and the kind of signal made ("espeak-ng" or "speech-like")."""
    rng = np.random.default_rng(seed)
    parts: list[np.ndarray] = []
    total = 0
    while total < seconds * fs:
        voice = espeak(SENTENCES[int(rng.integers(len(SENTENCES)))], fs)
        if voice is None:
            return speech_like(seconds, fs, seed=seed), "speech-like"
        parts += [voice, np.zeros(int(0.3 * fs))]
        total += len(voice) + int(0.3 * fs)
    return np.concatenate(parts)[: int(seconds * fs)], "espeak-ng"


def room_recording(array_xyz: np.ndarray, sources: Sequence[tuple[Sequence[float], np.ndarray]], *,
                   fs: int = 16000, room: Sequence[float] = (6.0, 5.0, 2.7), rt60: float = 0.3,
                   snr_db: float = 20.0, array_at: Sequence[float] = (3.0, 2.5, 1.0), seed: int = 0
                   ) -> np.ndarray:
    """What the array hears in a shoebox room (pyroomacoustics image-source method): each source
    is (position in the array's frame, signal); white sensor noise at ``snr_db`` relative to the
    reverberant mixture. Returns channels x samples."""
    import pyroomacoustics as pra

    absorption, max_order = pra.inverse_sabine(rt60, list(room))
    r = pra.ShoeBox(list(room), fs=fs, materials=pra.Material(absorption), max_order=max_order)
    centre = np.asarray(array_at, dtype=float)
    for pos, sig in sources:
        r.add_source((centre + np.asarray(pos, dtype=float)).tolist(), signal=sig)
    r.add_microphone_array(pra.MicrophoneArray((centre[None, :] + array_xyz).T, fs))
    r.simulate()
    x = np.asarray(r.mic_array.signals, dtype=float)
    rng = np.random.default_rng(seed)
    noise: np.ndarray = rng.standard_normal(x.shape) * x.std() * 10 ** (-snr_db / 20)
    out: np.ndarray = x + noise
    return out


def write_wav(path: str | Path, x: np.ndarray, fs: int = 16000) -> None:
    """16-bit PCM, one channel per row, peak-normalised to half scale; the file appears whole
    (``ioi_fsm.atomic``) or not at all."""
    from ..io.atomic import AtomicOutput
    peak = float(np.abs(x).max()) or 1.0
    data = (x / peak * 0.5 * 32767).astype("<i2")
    try:
        with AtomicOutput(path, binary=True) as out, wave.open(out.fh, "wb") as w:
            w.setnchannels(x.shape[0])
            w.setsampwidth(2)
            w.setframerate(fs)
            w.writeframes(data.T.tobytes())
    except OSError as exc:   # say which file (a full disk, a vanished folder)
        if exc.filename is None:
            exc.filename = str(path)
        raise
