"""``ioi merge``: put the sounds of an ``ioi ssl`` trace into a vision trace."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .common import refuse_inputs

__all__ = ["register"]


def register(sub: Any) -> None:
    g2 = sub.add_parser("merge", help="put the sounds of an 'ioi ssl' trace into a vision trace",
                        description="Write VISION with its sounds replaced by those of SOUNDS (a "
                        "sounds-only trace from 'ioi ssl'): each frame takes the sounds of the "
                        "audio block whose span contains its time. Ground truth is kept.")
    g2.add_argument("vision", help="ioi-trace with persons (and ground truth)")
    g2.add_argument("sounds", help="sounds-only ioi-trace from 'ioi ssl'")
    g2.add_argument("-o", "--output", required=True, metavar="FILE", help="merged ioi-trace")
    g2.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..io.merge import merge_sounds
    refuse_inputs("-o", args.output, [args.vision, args.sounds])
    n, with_sounds = merge_sounds(args.vision, args.sounds, args.output)
    print(f"wrote {args.output}: {n} frames, {with_sounds} with sounds from {args.sounds}",
          file=sys.stderr)
    return 0
