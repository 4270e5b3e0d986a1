"""False alarms per minute on the real free-motion log (Gaz et al. 2019), nominal against identified dynamics.

    .venv/bin/python benchmarks/free_motion_false_alarms.py [NAME ...] [--dynamics FILE] [--json out.json]

Each model-based detector is fitted (bias and noise statistics, default threshold scale) on the
built-in dataset's training side of exp2 (static poses 1-3) and, separately, of the motion
protocol (static and moving poses 1-3), then run over the real exciting-trajectory log, which has
no contact: every predicted contact run is a false alarm, and the share of samples flagged is the
false-alarm rate (FAR). Each runs twice: on the nominal URDF and friction table, and on identified
dynamics: the ``--dynamics`` file (`compare identify`; one identified from this very log scores it
in-sample), or else dynamics identified from the contact-free motion recordings of the motion
protocol's training side (the simulator's free motion: what a lab without a real log would use).
The log carries no desired signals and no robot tau_ext, so the learned detectors and the vendor
baseline cannot run on it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from realdata import GAZ_LOG  # noqa: E402

from contactbench.compare import registry  # noqa: E402
from contactbench.compare.metrics import contact_metrics  # noqa: E402
from contactbench.compare.protocols import load_protocol  # noqa: E402
from contactbench.data.errors import ContactbenchError  # noqa: E402
from contactbench.data.importers import read_gaz_log  # noqa: E402
from contactbench.data.sim.builtin import default_dataset  # noqa: E402

DEFAULT = ("momentum", "momentum-velocity", "momentum-envelope", "momentum-band", "sliding-mode", "kalman")


def training_dynamics(dataset, out: Path) -> Path:
    """Dynamics identified from the contact-free recordings with motion of the motion protocol's training side."""
    from contactbench.observers.identification import identify

    [fold] = load_protocol("motion").folds_for(dataset)
    free = [r for r in (dataset.load(n) for n in fold.train)
            if (r.contact is None or not r.contact.any()) and float(np.max(np.abs(r.dq))) > 0.05]
    if not free:
        raise SystemExit("the motion protocol's training side holds no contact-free motion to identify from; "
                         "give --dynamics FILE")
    result = identify(free, validate=0.3)
    return result.dynamics.save(out, force=True)


def model_based(names: list[str]) -> list[str]:
    """The names that run on a robot model (the others are left out, with a line saying so)."""
    chosen = [n for n in names if registry.entry(n).load().get_tag("needs_model")]
    for name in sorted(set(names) - set(chosen)):
        print(f"{name}: runs on no robot model, left out", file=sys.stderr)
    return chosen


def main() -> None:
    from contactbench.compare.identify import dynamics_params

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(DEFAULT))
    parser.add_argument("--dynamics", type=Path, help="identified-dynamics file (default: identified from the "
                                                      "motion protocol's training free motion)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    for name in args.names:
        try:
            registry.entry(name)
        except ContactbenchError as exc:
            raise SystemExit(str(exc)) from None
    names = model_based(args.names)
    dataset = default_dataset()
    log = read_gaz_log(GAZ_LOG)
    dynamics = args.dynamics or training_dynamics(dataset, ROOT / "build" / "free-motion-training-dynamics.json")
    try:
        models = {"nominal": {}, "identified": {n: dynamics_params(n, dynamics) for n in names}}
    except ContactbenchError as exc:
        raise SystemExit(str(exc)) from None
    free = np.zeros(log.n_samples, np.int8)
    rows = []
    for protocol in ("exp2", "motion"):
        [fold] = load_protocol(protocol).folds_for(dataset)
        train = [dataset.load(n) for n in fold.train]
        for name in names:
            row: dict = {"detector": name, "trained_on": protocol}
            for label, params in models.items():
                detector = registry.make(name, **params.get(name, {})).fit(train)
                decisions = detector.process(log)
                counts = contact_metrics(free, decisions.contact, log.t)
                row[label] = {"false_alarms": counts.false_alarms, "false_alarms_per_min": counts.false_alarms_per_min,
                              "far_pct": 100.0 * float(decisions.contact.mean())}
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(f"\nidentified dynamics: {dynamics}")
    print(f"{'detector':<20} {'trained on':<10} {'FA/min nominal':>15} {'identified':>11} {'FAR % nominal':>14} "
          f"{'identified':>11}")
    for row in rows:
        n, i = row["nominal"], row["identified"]
        print(f"{row['detector']:<20} {row['trained_on']:<10} {n['false_alarms_per_min']:>15.1f} "
              f"{i['false_alarms_per_min']:>11.1f} {n['far_pct']:>14.2f} {i['far_pct']:>11.2f}")
    if args.json:
        args.json.write_text(json.dumps({"dynamics": str(dynamics), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
