"""Merging a sounds-only trace (``ioi ssl``) into a vision trace (``ioi merge``)."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import msgspec

from .trace import TraceReader, TraceWriter

__all__ = ["merge_sounds"]


def merge_sounds(vision: str | Path, sounds: str | Path, out: str | Path) -> tuple[int, int]:
    """Write ``vision`` with its sounds replaced by those of a sounds-only trace (``ioi ssl``):
    each frame takes the sounds of the audio block whose span contains its time (blocks are
    centred at their ``t`` and as long as the step between them). Both are read as streams.
    Returns (frames written, frames that got sounds)."""
    audio = iter(TraceReader(sounds))
    cur = next(audio, None)
    nxt = next(audio, None)
    vis = TraceReader(vision)
    frames = iter(vis)
    first = next(frames, None)  # reading the first frame reads the header (and its meta)
    n = with_sounds = 0
    last_block: Any = None
    with TraceWriter(out, meta={**vis.meta, "sounds_from": str(sounds)}) as w:
        for frame in itertools.chain([first] if first is not None else [], frames):
            t, persons = frame[0], frame[1]
            given = frame[3] if len(frame) > 3 else None   # the application's inputs are kept
            # advance to the block whose span (midway to its neighbours) contains t
            while cur is not None and nxt is not None and t >= (cur[0] + nxt[0]) / 2:
                cur, nxt = nxt, next(audio, None)
            block = cur[2] if cur is not None and abs(t - cur[0]) <= _half_span(cur, nxt) else []
            if block and block is last_block:  # a later frame of the same block: no new onset
                block = [msgspec.structs.replace(s, onset=False) if s.onset else s for s in block]
            else:
                last_block = block
            w.frame(t, persons, block, given)
            n += 1
            with_sounds += bool(block)
        for tr in vis.truths:  # complete once the vision trace has been read
            w.truth(tr)
        for cue in vis.cue_truths:
            w.cue_truth(cue)
    return n, with_sounds


def _half_span(cur: Any, nxt: Any) -> float:
    """Half a block's length: half the step to the next block (the last block: 0.5 s)."""
    return (nxt[0] - cur[0]) / 2 if nxt is not None else 0.5
