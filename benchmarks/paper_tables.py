"""Song et al. 2025's EXP1, EXP2 and EXP3 tables, ours beside theirs.

    .venv/bin/python benchmarks/paper_tables.py [--option paper] [--option level-start ...]
        [--experiments exp1,exp2,exp3,seeds] [--seeds 0,1,2] [--leaky stt3dcnn,stft2dcnn] [--leaky-seeds 0]
        [--max-epochs 150] [--jobs 2] [--out build/ablation] [--cached-only]

For each input option (`input_ablation.OPTIONS`; ``paper`` = the paper's exact inputs), the
paper's seven models on EXP1 (pose 1, disjoint recordings) and EXP2 (train poses 1-3, test
pose 4) of the built-in dataset, and the six architecture variants of EXP3 on EXP2; the
paper's budget (150 epochs, early stopping with patience 10). Figures are pooled over the
test recordings at hop 1 with a 3-window vote, A = 150 ms; gesture figures over samples in
true and predicted contact, as the paper's. Cells are shared with `input_ablation.py`
(same cache); ``--out/paper_tables.md`` holds the tables. The paper's numbers are from its
Tables II and III (paper_song2025_tactile_gestures.tex).

The ``seeds`` table repeats EXP2 for ``--seed-networks`` once per training seed (``--seeds``,
default 0,1,2) and gives mean +- sd (min-max of gesture ACC) over seeds, then the same networks
trained on the paper code's offline split (``split="leaky-random-windows"`` of
`learned.network_detector.NetworkDetector`: windows of poses 1-3 shuffled across recordings, seed 42,
64/16/20 % train/validation/test), which LEAKS overlapping windows of one recording into
validation and test. Each leaky network is scored twice: on pose 4 as every other row (what
leaky early stopping changes), and on its own held-out random windows (what the paper code's
offline test measures). Rows marked LEAKY never measure generalisation to new recordings.

``--cached-only`` trains nothing: the tables are rendered from the cells already under
``--out/cells`` (a missing cell stays '-', a seeds row counts only the seeds it has).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from input_ablation import OPTIONS, ROOT, _cell, _datasets, run_cell  # noqa: E402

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


def cells_needed(
    options: list[str], experiments: tuple[str, ...] = ("exp1", "exp2", "exp3")
) -> list[tuple[str, str, str]]:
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


LEAKY = "leaky-random-windows"
#: Columns of the seeds table: (title, key in a cell row); ``leaky_windows`` rows use their window figures.
SEED_COLUMNS = (("ACC", "acc_pct"), ("DFR", "dfr_pct"), ("FAR", "far_pct"), ("DD ms", "dd_ms"),
                ("gesture ACC", "gesture_acc_pct"), ("per-touch gesture ACC", "gesture_event_acc_pct"))


def seeded_cells(networks: list[str], leaky: list[str], seeds: list[int],
                 leaky_seeds: list[int] | None = None) -> list[tuple[str, str, int]]:
    """(network, split mode, seed) of every cell of the seeds table, on EXP2 with the paper's inputs."""
    leaky_seeds = seeds if leaky_seeds is None else leaky_seeds
    return [(n, "recording", s) for n in networks for s in seeds] + [(n, LEAKY, s) for n in leaky for s in leaky_seeds]


def seeded_path(cells: Path, network: str, mode: str, seed: int, max_epochs: int) -> Path:
    """Where a seeds-table cell is cached; seed 0 on the recording split is the EXP2 cell of Table II."""
    if mode == "recording" and seed == 0:
        return cells / f"{network}-paper-exp2-{max_epochs}.json"
    return cells / (f"{network}-paper-exp2-{max_epochs}-seed{seed}" + ("-leaky.json" if mode == LEAKY else ".json"))


def _seeded_cell(args) -> dict:
    network, mode, seed, max_epochs, real_folder, path = args
    import torch

    torch.set_num_threads(1)
    row = run_cell(network, "paper", "exp2", max_epochs, real_folder, extra={"seed": seed, "split": mode})
    Path(path).write_text(json.dumps(row, indent=1))
    print(f"{network:10s} {mode:21s} seed {seed} ACC {row['acc_pct']:.2f} "
          f"G {row.get('gesture_acc_pct', float('nan')):.2f} ({row['seconds']:.0f} s, epochs {row['epochs']})",
          flush=True)
    return row


def _spread(values: list[float]) -> str:
    values = [v for v in values if v is not None and v == v]
    if len(values) < 2:
        return _fmt(values[0] if values else None)  # one seed: no spread to show
    return f"{np.mean(values):.2f} +- {np.std(values, ddof=1):.2f}"


def seeds_table(rows: dict[tuple[str, str, int], dict], networks: list[str], leaky: list[str],
                seeds: list[int], leaky_seeds: list[int] | None = None) -> str:
    """EXP2 over training seeds (mean +- sd, sample sd), recording split and the leaky window split."""
    head = " | ".join(t for t, _ in SEED_COLUMNS)
    out = [f"### EXP2 over training seeds {','.join(map(str, seeds))} (paper inputs; mean +- sd over seeds)", "",
           "Rows marked LEAKY use the paper code's offline split (windows shuffled across recordings, seed 42): "
           "overlapping windows of one recording sit in train, validation and test; they do not measure "
           "generalisation to a new recording and are never a default.", "",
           f"| model | split | test side | seeds | {head} | gesture ACC per seed | paper-code eval: ACC / gesture ACC "
           "| epochs | paper ACC / gesture ACC |",
           "|" + "---|" * (len(SEED_COLUMNS) + 8)]
    lines = [(n, "recording", "pose 4 recordings") for n in networks]
    lines += [line for n in leaky for line in ((n, LEAKY, "pose 4 recordings"), (n, LEAKY, "its random 20 % windows"))]
    for network, mode, side in lines:
        cells = [rows[(network, mode, s)] for s in (leaky_seeds or seeds if mode == LEAKY else seeds)
                 if (network, mode, s) in rows]
        windowed = side.startswith("its")
        source = [c.get("leaky_windows", {}) for c in cells] if windowed else cells
        figures = [_spread([c.get(key) for c in source]) if not (windowed and key in ("dd_ms", "gesture_event_acc_pct"))
                   else "-" for _, key in SEED_COLUMNS]
        per_seed = ", ".join(_fmt(c.get("gesture_acc_pct")) for c in source)
        if windowed:  # the 4-class window accuracy the paper code's training scripts print
            code = f"4-class ACC {_spread([c.get('class_acc_pct') for c in source])}"
        else:
            code = (f"{_spread([c.get('paper_code', {}).get('acc_pct') for c in cells])} / "
                    f"{_spread([c.get('paper_code', {}).get('gesture_acc_pct') for c in cells])}")
        epochs = ", ".join(str(e) for c in cells for e in c["epochs"])
        paper = PAPER["exp2"].get(network)
        label = f"{LEAKY} (LEAKY)" if mode == LEAKY else "recording (ours)"
        out.append(f"| {network} | {label} | {side} | {len(cells)} | " + " | ".join(figures) +
                   f" | {per_seed or '-'} | {code} | {epochs or '-'} | "
                   f"{_fmt(paper[0]) if paper else '-'} / {_fmt(paper[5]) if paper else '-'} |")
    out += ["", "Pose-4 rows: pooled over the pose-4 recordings at hop 1 with a 3-window vote, A = 150 ms; "
            "'paper-code eval': the macro average over recordings at A = 100 ms (the paper code's "
            "allowable_delay = 20 samples). Window rows: each held-out window (step 14, the paper's "
            "any-contact window label) counts once, no vote, no delay (the paper code's offline test)."]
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
    parser.add_argument("--experiments", default="exp1,exp2,exp3,seeds",
                        help="which tables to fill (the rest stay '-')")
    parser.add_argument("--seeds", default="0,1,2", help="training seeds of the seeds table")
    parser.add_argument("--seed-networks", default="stft2dcnn,stt3dcnn,lstm", help="networks of the seeds table")
    parser.add_argument("--leaky", default="stt3dcnn,stft2dcnn",
                        help="networks of the seeds table also trained on the paper code's LEAKY window split")
    parser.add_argument("--leaky-seeds", help="training seeds of the leaky rows (default: --seeds)")
    parser.add_argument("--max-epochs", type=int, default=150)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--real", type=Path, default=ROOT / "build" / "real-static")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "ablation")
    parser.add_argument("--cached-only", action="store_true",
                        help="train nothing: render the tables from the cells already under --out/cells")
    args = parser.parse_args()
    options = args.option or ["paper"]
    experiments = tuple(args.experiments.split(","))
    seeds = [int(s) for s in args.seeds.split(",")]
    leaky_seeds = seeds if args.leaky_seeds is None else [int(s) for s in args.leaky_seeds.split(",")]
    networks, leaky = args.seed_networks.split(","), [n for n in args.leaky.split(",") if n]
    cells = args.out / "cells"
    if args.cached_only and not cells.is_dir():
        parser.error(f"--cached-only: {cells} holds no cells (run without --cached-only first)")
    if not args.cached_only:
        _datasets(args.real)
        cells.mkdir(parents=True, exist_ok=True)
    rows, todo, seeded, seeded_todo = {}, [], {}, []
    for network, option, split in cells_needed(options, experiments):
        path = cells / f"{network}-{option}-{split}-{args.max_epochs}.json"
        if path.is_file():
            rows[(network, option, split)] = json.loads(path.read_text())
        else:
            todo.append((network, option, split, args.max_epochs, str(args.real), str(path)))
    if "seeds" in experiments:
        for network, mode, seed in seeded_cells(networks, leaky, seeds, leaky_seeds):
            path = seeded_path(cells, network, mode, seed, args.max_epochs)
            if path.is_file():
                seeded[(network, mode, seed)] = json.loads(path.read_text())
            elif not any(t[-1] == str(path) for t in todo):
                seeded_todo.append((network, mode, seed, args.max_epochs, str(args.real), str(path)))
    if args.cached_only:
        missing = [Path(t[-1]).name for t in (*todo, *seeded_todo)]
        print(f"{len(rows) + len(seeded)} cells cached; --cached-only leaves out {len(missing)}"
              + (f": {', '.join(missing)}" if missing else ""), flush=True)
        todo, seeded_todo = [], []
    print(f"{len(rows) + len(seeded)} cells cached, {len(todo) + len(seeded_todo)} to run on {args.jobs} processes",
          flush=True)
    seeded_todo.sort(key=lambda cell: cell[2])  # seed by seed: an interrupted run leaves whole seeds
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        seeded_rows = pool.map(_seeded_cell, seeded_todo)  # the seeds table first: it is the one asked for
        for row in pool.map(_cell, todo):
            rows[(row["network"], row["option"], row["split"])] = row
        for args_, row in zip(seeded_todo, seeded_rows):
            seeded[args_[:3]] = row
    rows.update({key: json.loads(path.read_text()) for key, path in _cached(cells, args.max_epochs).items()
                 if key not in rows})
    for network in networks:  # seed 0 of the recording split is Table II's EXP2 cell
        if (network, "recording", 0) in seeded_cells(networks, leaky, seeds) and (network, "paper", "exp2") in rows:
            seeded.setdefault((network, "recording", 0), rows[(network, "paper", "exp2")])
    parts = [tables(rows, option) for option in options if set(experiments) & {"exp1", "exp2", "exp3"}]
    if "seeds" in experiments:
        parts.append(seeds_table(seeded, networks, leaky, seeds, leaky_seeds))
    text = "\n\n".join(parts) + "\n"
    (args.out / "paper_tables.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
