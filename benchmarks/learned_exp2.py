"""The learned detectors on the built-in dataset's exp2 split (train poses 1-3, test pose 4),
and in binary mode on the real Franka trials.

    .venv/bin/python benchmarks/learned_exp2.py [NAME ...] [--max-epochs N] [--json out.json]

Per model: trainable parameters, training time and epochs, per-window latency (representation +
forward, batch 1, one thread; median of 300 windows), batch scoring windows/s, and pooled
contact / gesture metrics on pose 4 at hop 1 with a 3-window vote (the paper's deployment),
A = 150 ms. Real binary: trained on trials a4 b6 c2 d3 f2, scored on a5 b8 c3 c12 f3.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from realdata import STATIC_TRIALS  # noqa: E402

from contactbench.compare import registry  # noqa: E402
from contactbench.compare.evaluate import evaluate, score_recording, summarise  # noqa: E402
from contactbench.compare.harness import cap_epochs  # noqa: E402
from contactbench.data.importers import read_paper_csv  # noqa: E402
from contactbench.data.sim.builtin import default_dataset  # noqa: E402
from contactbench.representations.windows import window_ends, windows  # noqa: E402

LEARNED = [n for n in registry.names() if registry.entry(n).load().get_tag("family") == "learned"]


def latency(detector, recording, count=300) -> tuple[float, float]:
    """(median per-window latency s at batch 1, batch windows/s)."""
    matrix = detector._channels(recording)
    ends = window_ends(recording.n_samples, 1)[:count]
    batch = windows(matrix, ends)
    times = []
    for i in range(len(ends)):
        start = time.perf_counter()
        detector._predict_proba(detector._represent(batch[i:i + 1]))
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    detector._predict_proba(detector._represent(batch))
    return float(np.median(times)), len(ends) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("names", nargs="*", default=LEARNED)
    parser.add_argument("--max-epochs", type=int, default=150)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    dataset = default_dataset()
    train = [dataset.load(e) for e in dataset.entries if e.pose in ("1", "2", "3")]
    test = [dataset.load(e) for e in dataset.entries if e.pose == "4"]
    real_train = [read_paper_csv(STATIC_TRIALS / f"{n}_labeled_data.csv.gz") for n in ("a4", "b6", "c2", "d3", "f2")]
    real_test = [read_paper_csv(STATIC_TRIALS / f"{n}_labeled_data.csv.gz") for n in ("a5", "b8", "c3", "c12", "f3")]
    rows = {}
    for name in args.names:
        extra = cap_epochs([name], {}, args.max_epochs).get(name, {})
        detector = registry.make(name, **extra)
        start = time.perf_counter()
        detector.fit(train)
        fit_seconds = time.perf_counter() - start
        per_window, throughput = latency(detector, test[0])
        summary = summarise([score_recording(r, detector.process(r)) for r in test])
        real = summarise(evaluate(registry.make(name, **extra), real_test, train=real_train))
        report = getattr(detector, "training_report_", None)
        rows[name] = {
            "parameters": sum(p.numel() for p in detector.network_.parameters())
            if hasattr(detector, "network_")
            else None,
            "fit_s": fit_seconds,
            "epochs": report.epochs if report else None,
            "best_epoch": report.best_epoch if report else None,
            "latency_ms": per_window * 1e3,
            "windows_per_s": throughput,
            "exp2_contact": summary["contact"]["pooled"],
            "exp2_gesture": summary.get("gesture", {}).get("pooled"),
            "exp2_gesture_macro": summary.get("gesture", {}).get("macro"),
            "real_binary_contact": real["contact"]["pooled"],
        }
        c, g, rb = rows[name]["exp2_contact"], rows[name]["exp2_gesture"] or {}, rows[name]["real_binary_contact"]
        print(
            f"{name}: params {rows[name]['parameters']} fit {fit_seconds:.0f} s ({rows[name]['epochs']} epochs), "
            f"latency {per_window * 1e3:.3f} ms, {throughput:.0f} windows/s | "
            f"exp2 ACC {c['acc_pct']:.2f} DFR {c['dfr_pct']:.2f} "
            f"FAR {c['far_pct']:.2f} DD {c['dd_ms']:.1f} RD {c['rd_ms']:.1f} | "
            f"gesture ACC {g.get('gesture_acc_pct', float('nan')):.2f} "
            f"ST {g.get('gesture_error_ST_pct', float('nan')):.1f} P {g.get('gesture_error_P_pct', float('nan')):.1f} "
            f"G {g.get('gesture_error_G_pct', float('nan')):.1f} | "
            f"real binary ACC {rb['acc_pct']:.2f} DFR {rb['dfr_pct']:.2f} "
            f"FAR {rb['far_pct']:.2f} DD {rb['dd_ms']:.1f}",
            flush=True,
        )
        if args.json:
            args.json.write_text(json.dumps(rows, indent=2, default=float))


if __name__ == "__main__":
    main()
