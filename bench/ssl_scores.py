"""How ``bench/validate_ssl.py`` scores a room of the family (its module text says what each
figure means), and how the family's scripts read a range of room seeds: shared with
``bench/train_ssl_net.py``, ``bench/ssl_mismatch.py`` and the tests."""

from __future__ import annotations

import argparse
import math
import statistics

__all__ = ["err", "auroc", "score_room", "speech_labels", "seed_range"]


def err(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def speech_labels(scene, active: list[list[bool]], judged: list[list[dict]]  # type: ignore[no-untyped-def]
                   ) -> list[tuple[float, bool]]:
    """(speech_prob, is speech) of each reported source near exactly one kind of true source:
    speech is a talking speaker or the TV; other is the radio or the fan."""
    out = []
    tv = [s.azimuth_deg for s in scene.sources if s.kind == "tv"]
    other = [s.azimuth_deg for s in scene.sources if s.kind in ("radio", "fan")]
    for act, sounds in zip(active, judged):
        talking = [s.azimuth_deg for s, a in zip(scene.speakers, act) if a] + tv
        for snd in sounds:
            az = snd["azimuth_deg"]
            is_speech = any(err(az, q) <= 10 for q in talking)
            is_other = any(err(az, q) <= 10 for q in other)
            if is_speech != is_other:
                out.append((snd["speech_prob"], is_speech))
    return out


def auroc(rows: list[tuple[float, bool]]) -> float:
    """The area under the ROC curve of (score, label) pairs (Mann-Whitney, ties half)."""
    pos = [p for p, lab in rows if lab]
    neg = [p for p, lab in rows if not lab]
    if not pos or not neg:
        return math.nan
    wins = sum((p > q) + 0.5 * (p == q) for p in pos for q in neg)
    return wins / (len(pos) * len(neg))


def score_room(scene, active: list[list[bool]], audible: list[list[bool]],  # type: ignore[no-untyped-def]
           found: list[list[float]]) -> dict[str, float]:
    """One room's figures for one method (see the module's text): ``active`` says which
    speakers talk in each block, ``audible`` which are heard at all (the others are silent)."""
    speakers = scene.speakers
    silent = [s.azimuth_deg for s in scene.sources if s.kind == "silent"]
    noise = [s.azimuth_deg for s in scene.sources if s.kind in ("radio", "tv", "fan")]  # always on
    hits = pairs = reported = good = quiet_false = quiet_blocks = 0
    # where those come from: a speaker in the block after their last talking one, a silent person
    tail_false = tail_blocks = person_false = person_blocks = 0
    errors: list[float] = []
    for b, (act, heard, got) in enumerate(zip(active, audible, found)):
        on = [s.azimuth_deg for s, a in zip(speakers, act) if a]
        quiet = silent + [s.azimuth_deg for s, a in zip(speakers, heard) if not a]
        stray = [g for g in got if not any(err(g, o) <= 10 for o in on + noise)]
        if quiet:   # a source near a person who is not talking, and near no active source
            quiet_blocks += 1
            quiet_false += any(any(err(g, q) <= 10 for q in quiet) for g in stray)
        if silent:
            person_blocks += 1
            person_false += any(any(err(g, q) <= 10 for q in silent) for g in stray)
        for s, a_before, h in zip(speakers, active[b - 1] if b else [], heard):
            if a_before and not h:
                tail_blocks += 1
                tail_false += any(err(g, s.azimuth_deg) <= 10 for g in stray)
        if not on:
            continue
        for az in on:
            pairs += 1
            near = [err(g, az) for g in got if err(g, az) <= 10]
            if near:
                hits += 1
                errors.append(min(near))
        reported += len(got)
        good += sum(any(err(g, az) <= 10 for az in on) for g in got)
    interfered = scene.interferer in ("radio", "tv")
    recall = hits / pairs if pairs else math.nan
    return {"recall": recall, "recall_interfered": recall if interfered else math.nan,
            "precision": good / reported if reported else math.nan,
            "error_deg": statistics.fmean(errors) if errors else math.nan,
            "silent_false": quiet_false / quiet_blocks if quiet_blocks else math.nan,
            "after_turn_false": tail_false / tail_blocks if tail_blocks else math.nan,
            "silent_person_false": person_false / person_blocks if person_blocks else math.nan,
            "blocks": len(active)}


def seed_range(text: str, *, what: str = "seeds", example: str = "1000-3799",
               most: int | None = None) -> range:
    """An argparse type: FIRST-LAST (or one seed) as a range, 0 <= FIRST <= LAST, at most
    ``most`` seeds; "1000-" (no last) and underscores ("1_000") are refused."""
    a, dash, b = text.partition("-")
    try:
        if (dash and not b) or "_" in text:
            raise ValueError(text)
        lo, hi = int(a), int(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {what} FIRST-LAST, e.g. {example} "
                                         f"(or one {what[:-1]})") from None
    if lo < 0 or hi < lo or (most is not None and hi - lo >= most):
        raise argparse.ArgumentTypeError(f"{text!r}: expected FIRST-LAST with 0 <= FIRST <= LAST"
                                         + (f", at most {most} {what}" if most is not None else ""))
    return range(lo, hi + 1)
