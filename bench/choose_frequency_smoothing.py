"""How NormMUSIC's frequency smoothing was chosen (eq. S6 of ``perception/audio/localizer.py``:
the covariances of W adjacent bins averaged into one, one every S bins), on the training rooms
of the room family only.

Renders rooms 101-140 (``--train`` 101-120 and ``--check`` 121-140, never the reported 1-20)
and, for each (W, S) below, computes each block's pseudo-spectrum once (the localizer of ``ioi
ssl`` otherwise: onset-weighted, bins weighted by their SNR, K = 3), chooses the adaptive
detector's constants on the ``--train`` rooms by ``bench/tune_ssl_detector.py``'s rule, and
scores them on every room. The rule (written after a scratch run of most of these forms on the
same training rooms, before any held-out figure):

* the candidates are the localizer without smoothing (W = S = 1, the defaults before) and the
  forms with a stride of at least 2, which decompose at most half as many covariances: the
  chain's real-time factor with silero sits at its 0.02 target (docs/performance.md), so a
  form that costs more per block than the one it replaces is not a candidate;
* a form is eligible if its constants, chosen at a silent-person rate of at most 5 % on the
  ``--train`` rooms, stay at most 5 % on the ``--check`` rooms too;
* the choice: the largest mean recall over all the rooms among the eligible forms.

    python bench/choose_frequency_smoothing.py [--train 101-120] [--check 121-140] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tune_ssl_detector import GRID_BEFORE_FOLLOW, forms_main  # noqa: E402

SHAPES = [(1, 1), (2, 2), (3, 2), (4, 2), (5, 2), (6, 2), (7, 2), (3, 3), (5, 3), (6, 3), (7, 3),
          (9, 3), (4, 4), (5, 4), (8, 4), (5, 5)]
# at elevation 0 alone, as the smoothing was chosen (2026-12-24, before the elevation grid)
FORMS: dict[str, dict[str, object]] = {f"W={w}, S={s}": {"freq_window": w, "freq_stride": s,
                                                         "elevations_deg": (0.0,)} for w, s in SHAPES}


def main() -> int:
    return forms_main(__doc__, FORMS, grid=GRID_BEFORE_FOLLOW, silent_check=True)


if __name__ == "__main__":
    sys.exit(main())
