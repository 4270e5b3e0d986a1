"""Where the benchmark scripts read the real Franka recordings: ``$REALDATA`` (the folder the Makefile and the
README name), else ``realdata`` in the working folder. It holds ``tactileGestureDetection_configuration1`` (the
glove-labelled static trials) and ``gaz2019_exciting_trajectory`` (the free-motion log)."""

from __future__ import annotations

import os
from pathlib import Path

REALDATA = Path(os.environ.get("REALDATA", "realdata"))
STATIC_TRIALS = REALDATA / "tactileGestureDetection_configuration1" / "labeled_data"
GAZ_LOG = REALDATA / "gaz2019_exciting_trajectory"
