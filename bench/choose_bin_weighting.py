"""How NormMUSIC's bin weighting was chosen (eq. S4' of ``perception/audio/localizer.py``), on
the training rooms of the room family only.

Renders rooms 101-140 (``--train`` 101-120 and ``--check`` 121-140, never the reported 1-20)
and, for flat bins (eq. S4) and the SNR weighting with caps of 20, 30 and 50 dB, computes
each block's pseudo-spectrum once (the localizer of ``ioi ssl`` otherwise: onset-weighted,
K = 3; without frequency smoothing, eq. S6, which came after), chooses the adaptive
detector's constants on the ``--train`` rooms by ``bench/tune_ssl_detector.py``'s rule (the
grid of the time: the largest recall among the sets with a source near a silent person in at
most 5 % of blocks), and scores those constants on every room. The choice: the largest mean
recall over all the rooms (both sets, so that a form is not chosen on the rooms its constants
were fitted to alone). Two other forms (the dB
less 5, the dB squared) were compared in a scratch script only (docs/ssl.md).

    python bench/choose_bin_weighting.py [--train 101-120] [--check 121-140] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tune_ssl_detector import GRID_BEFORE_SMOOTHING, forms_main  # noqa: E402

# without frequency smoothing (eq. S6) and on the grid of the time, as the weighting was chosen
# (2026-12-23, before the smoothing and the elevation grid)
WHOLE = {"freq_window": 1, "freq_stride": 1, "elevations_deg": (0.0,)}
FORMS: dict[str, dict[str, object]] = {
    "flat": {"bin_weighting": "flat", **WHOLE},
    **{f"snr, cap {c} dB": {"bin_weighting": "snr", "snr_cap_db": float(c), **WHOLE} for c in (20, 30, 50)}}


def main() -> int:
    return forms_main(__doc__, FORMS, grid=GRID_BEFORE_SMOOTHING)


if __name__ == "__main__":
    sys.exit(main())
