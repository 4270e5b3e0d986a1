"""What the signals allow: oracle gesture accuracy per gesture and per prefix (`compare.oracle`).

    .venv/bin/python benchmarks/identifiability.py [--out build/identifiability]

On the built-in dataset's exp1, exp2 and lopo (touches pooled over lopo's four folds), an
oracle that knows every touch's onset classifies it from simple statistics of a signal over
the first k x 70 ms (k = 1..6) or over the whole touch: the simulator's true external joint
torque (``truth``) or the measured tau_J and tau_ext minus their static level (``measured``).
It bounds what a detector can reach from those signals and shows how early each gesture
becomes separable. Writes ``identifiability.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contactbench.compare.metrics import ONSET_BIN, ONSET_BINS  # noqa: E402
from contactbench.compare.oracle import SOURCES, accuracy_by_gesture, oracle_predictions  # noqa: E402
from contactbench.compare.protocols import load_protocol  # noqa: E402
from contactbench.data.sim.builtin import default_dataset  # noqa: E402

PROTOCOLS = ("exp1", "exp2", "lopo")
PREFIXES: tuple[int | None, ...] = (*range(1, ONSET_BINS + 1), None)


def pooled_oracle(dataset, recordings, protocol: str, source: str, prefix: int | None, seed: int = 0) -> dict:
    """Oracle accuracy (%) over the test touches of every fold of a protocol: all and per gesture."""
    truth, predicted = [], []
    for fold in load_protocol(protocol).folds_for(dataset):
        right, guess = oracle_predictions([recordings[n] for n in fold.train], [recordings[n] for n in fold.test],
                                          source=source, prefix_bins=prefix, seed=seed)
        truth.append(right)
        predicted.append(guess)
    truth, predicted = np.concatenate(truth), np.concatenate(predicted)
    return {**accuracy_by_gesture(truth, predicted), "touches": int(truth.size)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "identifiability")
    args = parser.parse_args()
    dataset = default_dataset()
    recordings = {e.name: dataset.load(e) for e in dataset.entries}
    results = []
    for protocol in PROTOCOLS:
        for source in SOURCES:
            for prefix in PREFIXES:
                row = {"protocol": protocol, "source": source,
                       "prefix_ms": None if prefix is None else round(1000 * ONSET_BIN * prefix),
                       **pooled_oracle(dataset, recordings, protocol, source, prefix)}
                results.append(row)
                print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "identifiability.json").write_text(json.dumps(results, indent=1))
    lines = ["| protocol | signal | prefix | all % | ST % | P % | G % | touches |", "|---|---|---|---|---|---|---|---|"]
    for row in results:
        prefix = "whole touch" if row["prefix_ms"] is None else f"{row['prefix_ms']} ms"
        lines.append(
            f"| {row['protocol']} | {row['source']} | {prefix} | {row['all']:.1f} | "
            + " | ".join(f"{row.get(g, float('nan')):.1f}" for g in ("ST", "P", "G"))
            + f" | {row['touches']} |"
        )
    (args.out / "identifiability.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
