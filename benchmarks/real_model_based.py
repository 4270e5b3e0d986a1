"""Model-based detectors on the real Franka data: tuned on five static trials, scored on the
other five, and run on the real free-motion log (false alarms per minute).

    .venv/bin/python benchmarks/real_model_based.py [--target-far 1]

Prints a Markdown table. Trials: train a4 b6 c2 d3 f2 (links 7, 6, 5, 4, 2), test a5 b8 c3 c12 f3
(links 7, 6, 5, 5, 2); A = 150 ms; pooled counts over the test trials.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from realdata import GAZ_LOG, STATIC_TRIALS  # noqa: E402

from contactbench.compare import registry  # noqa: E402
from contactbench.compare.evaluate import evaluate, summarise  # noqa: E402
from contactbench.compare.tuning import tune  # noqa: E402
from contactbench.data.importers import read_gaz_log, read_paper_csv  # noqa: E402

TRAIN = ("a4", "b6", "c2", "d3", "f2")
TEST = ("a5", "b8", "c3", "c12", "f3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--target-far", type=float, default=1.0)
    args = parser.parse_args()
    static = STATIC_TRIALS
    train = [read_paper_csv(static / f"{n}_labeled_data.csv.gz") for n in TRAIN]
    test = [read_paper_csv(static / f"{n}_labeled_data.csv.gz") for n in TEST]
    free = read_gaz_log(GAZ_LOG)
    print("| detector | tuned scale | train FAR % | ACC % | DFR % | FAR % | DD ms | RD ms | missed | "
          "free motion: FA/min | free motion: FAR % |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in registry.names():
        detector = registry.make(name)
        if detector.get_tag("family") not in ("model-based", "baseline") or detector.get_tag("classifies_gestures"):
            continue
        result = tune(name, detector, train, target_far=args.target_far)
        tuned = registry.make(name, **result.params)
        pooled = summarise(evaluate(tuned, test, train=train))["contact"]["pooled"]
        if name == "franka-threshold":
            free_fa = free_far = math.nan  # the Gaz log carries no tau_ext
        else:
            moving = summarise(evaluate(tuned, [free], train=train))["contact"]["pooled"]
            free_fa, free_far = moving["false_alarms_per_min"], moving["far_pct"]
        print(f"| {name} | {result.chosen.scale:g} | {result.chosen.far:.2f} | {pooled['acc_pct']:.2f} | "
              f"{pooled['dfr_pct']:.2f} | {pooled['far_pct']:.2f} | {pooled['dd_ms']:.1f} | {pooled['rd_ms']:.1f} | "
              f"{pooled['missed_onsets']}/{pooled['onsets']} | {free_fa:.1f} | {free_far:.1f} |")


if __name__ == "__main__":
    main()
