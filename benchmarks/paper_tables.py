"""Song et al. 2025's EXP1, EXP2 and EXP3 tables, ours beside theirs.

    .venv/bin/python benchmarks/paper_tables.py [--option paper] [--option level-start ...]
        [--max-epochs 150] [--jobs 2] [--out build/ablation]

For each input option (`input_ablation.OPTIONS`; ``paper`` = the paper's exact inputs), the
paper's seven models on EXP1 (pose 1, disjoint recordings) and EXP2 (train poses 1-3, test
pose 4) of the built-in dataset, and the six architecture variants of EXP3 on EXP2; the
paper's budget (150 epochs, early stopping with patience 10). Figures are pooled over the
test recordings at hop 1 with a 3-window vote, A = 150 ms; gesture figures over samples in
true and predicted contact, as the paper's. Cells are shared with `input_ablation.py`
(same cache); ``--out/paper_tables.md`` holds the tables. The paper's numbers are from its
Tables II and III (paper_song2025_tactile_gestures.tex).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from input_ablation import OPTIONS, ROOT, _cell, _datasets  # noqa: E402

# Table II of Song et al. 2025: ACC, DFR, FAR (%), DD, RD (ms), gesture ACC, per-gesture DFR ST, P, G (%)
PAPER = {
    "exp1": {
        "lstm": (95.84, 2.88, 4.09, 58.19, 65.0, 80.34, 28.57, 8.14, 22.29),
        "stft2dcnn": (95.98, 3.01, 3.65, 45.12, 75.00, 95.72, 1.35, 9.12, 2.37),
        "stft3dcnn": (94.42, 0.84, 6.17, 57.80, 72.50, 93.05, 0.0, 14.37, 6.47),
        "stt2dcnn": (96.42, 0.47, 4.39, 64.64, 0.0, 88.76, 25.00, 6.49, 1.78),
        "stt3dcnn": (94.69, 0.13, 6.22, 61.83, 75.00, 94.26, 3.23, 7.49, 6.50),
        "rt2dcnn": (96.92, 4.36, 2.22, 68.20, 53.74, 92.36, 5.31, 11.86, 5.74),
        "rt3dcnn": (96.12, 0.81, 4.30, 61.00, 81.66, 91.58, 9.52, 8.77, 6.95),
    },
    "exp2": {
        "lstm": (94.45, 0.38, 7.14, 47.30, 64.99, 74.90, 38.57, 8.85, 27.87),
        "stft2dcnn": (95.64, 2.04, 4.57, 47.61, 70.00, 95.76, 3.85, 7.77, 1.11),
        "stft3dcnn": (96.22, 1.64, 4.15, 51.45, 56.67, 93.08, 1.27, 10.30, 9.18),
        "stt2dcnn": (95.81, 1.26, 4.43, 52.12, 39.99, 92.25, 8.16, 10.14, 4.95),
        "stt3dcnn": (95.62, 1.02, 4.95, 51.48, 85.00, 95.92, 2.78, 7.81, 1.65),
        "rt2dcnn": (93.85, 1.96, 6.94, 61.41, 75.00, 71.17, 36.73, 8.07, 41.67),
        "rt3dcnn": (92.59, 0.19, 8.39, 51.89, 32.51, 71.67, 45.83, 4.23, 34.93),
    },
}
# Table III: contact and gesture accuracy (%) of the architecture variants on EXP2; None: not reported
PAPER_EXP3 = {
    "stft2dcnn": ("28+1", 95.64, 95.76), "stft3dcnn": ("7+1", 96.22, 93.08), "stft3dcnn-4+7": ("4+7", None, None),
    "stt2dcnn": ("28+1", 95.81, 92.25), "stt3dcnn-7+1": ("7+1", 92.50, 86.05), "stt3dcnn": ("4+7", 95.62, 95.92),
}
COLUMNS = ("acc_pct", "dfr_pct", "far_pct", "dd_ms", "rd_ms", "gesture_acc_pct",
           "gesture_error_ST_pct", "gesture_error_P_pct", "gesture_error_G_pct")
TITLES = ("ACC", "DFR", "FAR", "DD ms", "RD ms", "gesture ACC", "ST err", "P err", "G err")


def _fmt(value) -> str:
    return "-" if value is None or value != value else f"{value:.2f}"


def cells_needed(options: list[str], experiments: tuple[str, ...] = ("exp1", "exp2", "exp3")) -> list[tuple[str, str, str]]:
    """(network, option, split) of every table cell of the chosen experiments."""
    needed = []
    for option in options:
        for split, models in PAPER.items():
            if split in experiments:
                needed += [(network, option, split) for network in models]
        if "exp3" in experiments:
            needed += [(network, option, "exp2") for network in PAPER_EXP3 if network not in PAPER["exp2"]]
    return needed


def tables(rows: dict[tuple[str, str, str], dict], option: str) -> str:
    """EXP1/EXP2 (Table II layout, ours / paper per cell) and EXP3 (Table III) for one input option."""
    out = [f"### Inputs: {option} ({OPTIONS[option] or 'the paper exact inputs'})", "",
           "| experiment | model | " + " | ".join(f"{t} ours / paper" for t in TITLES) + " | epochs |",
           "|" + "---|" * (len(TITLES) + 3)]
    for split, models in PAPER.items():
        for network, paper in models.items():
            row = rows.get((network, option, split), {})
            cells = [f"{_fmt(row.get(k))} / {_fmt(v)}" for k, v in zip(COLUMNS, paper)]
            out.append(f"| {split.upper()} | {network} | " + " | ".join(cells) + f" | {row.get('epochs', '-')} |")
    out += ["", "| model | conv. structure | CD ACC ours / paper | GC ACC ours / paper |", "|---|---|---|---|"]
    for network, (structure, cd, gc) in PAPER_EXP3.items():
        row = rows.get((network, option, "exp2"), {})
        out.append(f"| {network} | {structure} | {_fmt(row.get('acc_pct'))} / {_fmt(cd)} | "
                   f"{_fmt(row.get('gesture_acc_pct'))} / {_fmt(gc)} |")
    return "\n".join(out)


def _cached(cells: Path, max_epochs: int) -> dict[tuple[str, str, str], Path]:
    """Every cached cell at this budget, keyed (network, option, split)."""
    out = {}
    for path in cells.glob(f"*-{max_epochs}.json"):
        row = json.loads(path.read_text())
        out[(row["network"], row["option"], row["split"])] = path
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--option", action="append", choices=list(OPTIONS))
    parser.add_argument("--experiments", default="exp1,exp2,exp3", help="which tables to fill (the rest stay '-')")
    parser.add_argument("--max-epochs", type=int, default=150)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--real", type=Path, default=ROOT / "build" / "real-static")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "ablation")
    args = parser.parse_args()
    options = args.option or ["paper"]
    _datasets(args.real)
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    rows, todo = {}, []
    for network, option, split in cells_needed(options, tuple(args.experiments.split(","))):
        path = cells / f"{network}-{option}-{split}-{args.max_epochs}.json"
        if path.is_file():
            rows[(network, option, split)] = json.loads(path.read_text())
        else:
            todo.append((network, option, split, args.max_epochs, str(args.real), str(path)))
    print(f"{len(rows)} cells cached, {len(todo)} to run on {args.jobs} processes", flush=True)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(_cell, todo):
            rows[(row["network"], row["option"], row["split"])] = row
    rows.update({key: json.loads(path.read_text()) for key, path in _cached(cells, args.max_epochs).items()
                 if key not in rows})
    text = "\n\n".join(tables(rows, option) for option in options) + "\n"
    (args.out / "paper_tables.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
