"""How the localizer's elevation grid was chosen (``elevations_deg`` of
``perception/audio/localizer.py``: the pseudo-spectrum over azimuth x elevation, each azimuth
taken at its best elevation), on the training rooms of the room family only.

The Kinect array is planar, so it resolves elevation poorly; but a talker 1 m away at standing
height is 30-50 deg above an array at table height, and a plane wave steered at elevation 0
then mismatches the phases by the cosine of its elevation. Renders rooms 101-140 (``--train``
101-120 and ``--check`` 121-140, never the reported 1-20) and, for each grid below, computes each
block's pseudo-spectrum once (the localizer of ``ioi ssl`` otherwise: onset-weighted, bins
weighted by their SNR, frequency smoothing, K = 3), chooses the adaptive detector's constants
on the ``--train`` rooms by ``bench/tune_ssl_detector.py``'s rule, and scores them on every
room. The rule (``bench/choose_frequency_smoothing.py``'s, written before this run; a scratch
run of the grids (0) and (0, 30) and (0, 20, 40) on rooms 101-160 preceded it): a grid is
eligible if its constants, chosen at a silent-person rate of at most 5 % on the ``--train``
rooms, stay at most 5 % on the ``--check`` rooms too; the choice is the largest mean recall
over all the rooms among the eligible grids. The grids cost alike: the steering vectors are a
small part of a block's time (``bench/bench_ssl_chain.py``).

    python bench/choose_elevations.py [--train 101-120] [--check 121-140] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tune_ssl_detector import GRID_BEFORE_FOLLOW, forms_main  # noqa: E402

GRIDS = [(0.0,), (0.0, 15.0), (0.0, 30.0), (0.0, 45.0), (0.0, 20.0, 40.0), (0.0, 15.0, 30.0, 45.0)]
FORMS: dict[str, dict[str, object]] = {"el " + ", ".join(f"{e:g}" for e in g): {"elevations_deg": g}
                                       for g in GRIDS}


def main() -> int:
    return forms_main(__doc__, FORMS, grid=GRID_BEFORE_FOLLOW, silent_check=True)


if __name__ == "__main__":
    sys.exit(main())
