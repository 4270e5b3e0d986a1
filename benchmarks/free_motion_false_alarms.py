"""False alarms per minute on the real free-motion log (Gaz et al. 2019), which no detector has seen.

    .venv/bin/python benchmarks/free_motion_false_alarms.py [NAME ...] [--json out.json]

Each model-based detector is fitted (bias and noise statistics, default threshold scale) on the
built-in dataset's training side of exp2 (static poses 1-3) and, separately, of the motion
protocol (static and moving poses 1-3), then run over the real exciting-trajectory log, which has
no contact: every predicted contact run is a false alarm. The log carries no desired signals and
no robot tau_ext, so the learned detectors and the vendor baseline cannot run on it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contactbench.compare import registry  # noqa: E402
from contactbench.compare.metrics import contact_metrics  # noqa: E402
from contactbench.compare.protocols import load_protocol  # noqa: E402
from contactbench.data.importers import read_gaz_log  # noqa: E402
from contactbench.data.sim.builtin import default_dataset  # noqa: E402

GAZ = ROOT.parent / "shared" / "realdata" / "gaz2019_exciting_trajectory"
DEFAULT = ("momentum", "momentum-velocity", "momentum-band", "sliding-mode", "kalman")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(DEFAULT))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    dataset = default_dataset()
    log = read_gaz_log(GAZ)
    free = np.zeros(log.n_samples, np.int8)
    rows = []
    for protocol in ("exp2", "motion"):
        [fold] = load_protocol(protocol).folds_for(dataset)
        train = [dataset.load(n) for n in fold.train]
        for name in args.names:
            detector = registry.make(name).fit(train)
            decisions = detector.process(log)
            counts = contact_metrics(free, decisions.contact, log.t)
            row = {
                "detector": name,
                "trained_on": protocol,
                "false_alarms": counts.false_alarms,
                "false_alarms_per_min": counts.false_alarms_per_min,
                "on_pct": 100.0 * float(decisions.contact.mean()),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
