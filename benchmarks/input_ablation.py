"""Ablation of the learned detectors' input options (issue: inputs that survive a new pose).

    .venv/bin/python benchmarks/input_ablation.py [--networks stft2dcnn,lstm] [--max-epochs 150]
        [--jobs 2] [--out build/ablation]

Every option of `learned.windowed.WindowedDetector` / `NetworkDetector` against the paper's
exact inputs, on the built-in dataset's exp1, exp2 and lopo (pooled over its four folds) and
on the real Franka trials (real-contact fixed split, binary). Pooled figures, A = 150 ms,
hop 1, 3-window vote. Each cell is cached as JSON under ``--out/cells`` (a rerun resumes);
``--out/ablation.md`` and ``ablation.json`` hold the table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from realdata import STATIC_TRIALS  # noqa: E402

from contactbench.observers import MomentumObserver  # noqa: E402

OPTIONS = {
    "paper": {},
    "level-start": {"static_level": "start"},
    "level-tracker": {"static_level": "tracker"},
    "start+standardize": {"static_level": "start", "standardize": True},
    "start+momentum": {"static_level": "start", "tau_ext_source": MomentumObserver(gain=25.0)},
    "start+stratified": {"static_level": "start", "validation": "stratified"},
    "start+balanced": {"static_level": "start", "class_weight": "balanced"},
}
SPLITS = ("exp1", "exp2", "lopo", "real")


def _datasets(real_folder: Path):
    from contactbench.data.dataset import Dataset
    from contactbench.data.sim.builtin import default_dataset

    return default_dataset(), Dataset.open(real_folder)


#: The paper code's allowable delay: 20 samples at 200 Hz (paper_code_notes.md §5), not the paper's 150 ms.
PAPER_CODE_ALLOWABLE_DELAY = 0.100


def run_cell(network: str, option: str, split: str, max_epochs: int, real_folder: str,
             extra: dict | None = None) -> dict:
    """Train and score one (network, option, split) cell; pooled figures over its folds.

    ``extra``: more detector parameters (``seed``, ``split``). Beside the pooled figures at
    A = 150 ms, ``paper_code`` holds the macro average over test recordings at A = 100 ms (the
    paper code's evaluation), ``training`` each fold's best epoch and loss curves, and a detector
    trained on the leaky window split adds
    ``leaky_windows``: window-level figures on its held-out random windows (`window_figures`).
    """
    from contactbench.compare import registry
    from contactbench.compare.evaluate import score_recording, summarise
    from contactbench.compare.protocols import load_protocol

    sim, real = _datasets(Path(real_folder))
    dataset, protocol = (real, "real-contact") if split == "real" else (sim, split)
    detector = registry.make(network, max_epochs=max_epochs, **OPTIONS[option], **(extra or {}))
    scores, code_scores, epochs, curves, held, start = [], [], [], [], [], time.perf_counter()
    for fold in load_protocol(protocol).folds_for(dataset):
        train = [dataset.load(n) for n in fold.train]
        test = [dataset.load(n) for n in fold.test]
        fitted = detector.clone().fit(train)
        epochs.append(fitted.training_report_.epochs)
        curves.append({k: getattr(fitted.training_report_, k) for k in ("best_epoch", "train_loss", "validation_loss")})
        for recording in test:
            decisions = fitted.process(recording)
            scores.append(score_recording(recording, decisions))
            code_scores.append(score_recording(recording, decisions, allowable_delay=PAPER_CODE_ALLOWABLE_DELAY))
        held.append(getattr(fitted, "leaky_test_windows_", None))
    summary, code = summarise(scores), summarise(code_scores)
    row = {"network": network, "option": option, "split": split, "epochs": epochs,
           "seconds": time.perf_counter() - start, **summary["contact"]["pooled"], **(extra or {}),
           "paper_code": {**code["contact"]["macro"], **code.get("gesture", {}).get("macro", {})},
           "training": curves}
    if "gesture" in summary:
        row.update(summary["gesture"]["pooled"])
    if all(h is not None for h in held):
        row["leaky_windows"] = window_figures(np.concatenate([h["labels"] for h in held]),
                                              np.concatenate([h["predicted"] for h in held]))
    return row


def window_figures(labels: np.ndarray, predicted: np.ndarray) -> dict[str, float]:
    """Window-level figures (%), as the paper code's offline test: each window counts once, no vote, no delay.

    Contact is "class is not NC (0)": ``acc_pct``, ``dfr_pct`` (contact windows called NC),
    ``far_pct`` (NC windows called contact); ``class_acc_pct``, the 4-class accuracy its training
    scripts print; ``gesture_acc_pct`` over windows in true and predicted contact.
    """
    touched, called = labels != 0, predicted != 0
    both = touched & called

    def pct(hits, count) -> float:
        return float(100.0 * hits / count) if count else float("nan")

    return {"windows": int(labels.size), "acc_pct": pct((touched == called).sum(), labels.size),
            "dfr_pct": pct((touched & ~called).sum(), touched.sum()), "far_pct": pct((~touched & called).sum(),
                                                                                       (~touched).sum()),
            "class_acc_pct": pct((labels == predicted).sum(), labels.size),
            "gesture_acc_pct": pct((labels[both] == predicted[both]).sum(), both.sum())}


def _cell(args) -> dict:
    network, option, split, max_epochs, real_folder, path = args
    import torch

    torch.set_num_threads(1)
    row = run_cell(network, option, split, max_epochs, real_folder)
    Path(path).write_text(json.dumps(row, indent=1))
    print(f"{network:10s} {option:18s} {split:5s} ACC {row['acc_pct']:.2f} DFR {row['dfr_pct']:.2f} "
          f"FAR {row['far_pct']:.2f} G {row.get('gesture_acc_pct', float('nan')):.2f} "
          f"({row['seconds']:.0f} s, epochs {row['epochs']})", flush=True)
    return row


def table(rows: list[dict]) -> str:
    """Markdown: one line per (network, option), columns per split."""
    def cell(row, key):
        value = row.get(key) if row else None
        return "-" if value is None else f"{value:.1f}"

    head = ("| network | option | " + " | ".join(
        f"{s} contact ACC | {s} DFR | {s} FAR" + ("" if s == "real" else f" | {s} gesture ACC | {s} per-touch ACC")
        for s in SPLITS) + " |")
    columns = sum(3 if s == "real" else 5 for s in SPLITS) + 2
    lines = [head, "|" + "---|" * columns]
    by_key = {(r["network"], r["option"], r["split"]): r for r in rows}
    for network in dict.fromkeys(r["network"] for r in rows):
        for option in [o for o in OPTIONS if any(r["option"] == o and r["network"] == network for r in rows)]:
            cells = []
            for split in SPLITS:
                row = by_key.get((network, option, split))
                keys = ("acc_pct", "dfr_pct", "far_pct") + (() if split == "real" else
                                                            ("gesture_acc_pct", "gesture_event_acc_pct"))
                cells += [cell(row, k) for k in keys]
            lines.append(f"| {network} | {option} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", default="stft2dcnn,lstm")
    parser.add_argument("--options", default=",".join(OPTIONS))
    parser.add_argument("--splits", default=",".join(SPLITS))
    parser.add_argument("--max-epochs", type=int, default=150)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--real", type=Path, default=ROOT / "build" / "real-static",
                        help="imported real trials (compare import ... --out DIR)")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "ablation")
    args = parser.parse_args()
    if not (args.real / "dataset.json").is_file():
        import subprocess

        compare = str(Path(sys.executable).with_name("compare"))
        subprocess.run([compare, "import", str(STATIC_TRIALS.parent), "--out", str(args.real)], check=True)
    _datasets(args.real)  # generate the built-in dataset once, before the workers
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    todo, rows = [], []
    for network in args.networks.split(","):
        for option in args.options.split(","):
            for split in args.splits.split(","):
                path = cells / f"{network}-{option}-{split}-{args.max_epochs}.json"
                if path.is_file():
                    rows.append(json.loads(path.read_text()))
                else:
                    todo.append((network, option, split, args.max_epochs, str(args.real), str(path)))
    print(f"{len(rows)} cells cached, {len(todo)} to run on {args.jobs} processes", flush=True)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows += list(pool.map(_cell, todo))
    (args.out / "ablation.json").write_text(json.dumps(rows, indent=1))
    (args.out / "ablation.md").write_text(table(rows) + "\n")
    print(table(rows))


if __name__ == "__main__":
    main()
