"""Commands over many detectors and folds: ``run``, ``report``, ``study``, ``bench``.

A run's per-detector ``--param`` and ``--config`` are read by `compare.options.run_params`; its numeric
options, like every command's, by `compare.options.option_constraints` before it starts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from contactbench.compare.commands._common import (
    DYNAMICS_HELP,
    RESAMPLE_HELP,
    check_output_file,
    command,
    csv,
    one_line,
    progress_n,
    resolve_data,
    stderr_console,
)
from contactbench.data.errors import ContactbenchError


@command
def run(
    detectors: Annotated[list[str], typer.Option(
        "--detectors", "-d", help="detector names or 'all' (repeatable)")] = ["all"],
    protocol: Annotated[str, typer.Option(
        help="built-in exp1, exp2, exp3, lopo, motion, real-contact, real-loto, real-locations, poses, locations, "
        "robots, or a protocol .toml file")] = "exp2",
    data: Annotated[Optional[Path], typer.Option(help="dataset folder (default: the built-in dataset)")] = None,
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="report folder (default reports/<protocol>)")] = None,
    seed: Annotated[int, typer.Option(help="seeds every detector that takes one (0 to 2**32 - 1)")] = 0,
    seeds: Annotated[Optional[str], typer.Option(
        help="training seeds, e.g. 0,1,2: every detector with a random part runs once per seed (figures: mean, sd, "
        "min-max over seeds)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="parallel worker processes (joblib)")] = 1,
    scheduler: Annotated[Optional[str], typer.Option(help="address of a Dask scheduler to run the jobs on")] = None,
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="DETECTOR.NAME=VALUE (JSON value); learned.NAME=VALUE sets it on every learned "
        "detector")] = None,
    config: Annotated[Optional[list[Path]], typer.Option(
        "--config", help="tuned TOML files (compare tune --out)")] = None,
    max_epochs: Annotated[Optional[int], typer.Option(
        help="cap the training epochs of every learned detector (paper: 150)")] = None,
    target_far: Annotated[float, typer.Option(
        help="both schools choose their threshold on the training side to this FAR % (model-based: the threshold "
        "scale; learned: the contact probability)")] = 1.0,
    no_tune: Annotated[bool, typer.Option(
        "--no-tune", help="keep the default decisions: model-based default thresholds, learned argmax "
        "(the paper's)")] = False,
    criterion: Annotated[str, typer.Option(
        help="how each school's representative is chosen on the training side: dfr (lowest DFR at the target FAR) or "
        "dd (shortest delay there)")] = "dfr",
    train: Annotated[Optional[list[Path]], typer.Option(
        "--train", "-t", help="a split of your own: these dataset folders train (with --test)")] = None,
    test: Annotated[Optional[list[Path]], typer.Option("--test", help="... and these dataset folders test")] = None,
    resample: Annotated[bool, typer.Option("--resample", help=RESAMPLE_HELP)] = False,
    save_models: Annotated[bool, typer.Option(
        "--save-models", help="keep every job's fitted detector under <out>/models/")] = False,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help=(
        "write into --out even if it holds other files or a run of another protocol, data or detector set"))] = False,
) -> None:
    """Fit and score detectors under a protocol (or --train/--test folders) and write the report (cached, resumable)."""
    from contactbench.compare import registry
    from contactbench.compare.harness import (
        RunConfig,
        cap_epochs,
        expand_detectors,
        recording_index,
        training_has_gestures,
        user_split,
    )
    from contactbench.compare.harness import run as run_all
    from contactbench.compare.identify import run_dynamics_params
    from contactbench.compare.options import check_scheduler, run_params
    from contactbench.compare.protocols import load_protocol
    from contactbench.data.recording import safe_name

    check_scheduler(scheduler)
    seed_list = _seed_list(seeds)
    if seed_list:
        seed = seed_list[0]
    split = bool(train or test)
    if split:
        probe = RunConfig(detectors=[], protocol="user-split", data="", out="", train=[str(p) for p in train or []],
                          test=[str(p) for p in test or []])
        roots, fold = user_split(probe)
        spec, root, folds = None, roots[0], [fold]
    else:
        spec = load_protocol(protocol)
        if data is None and spec.requires_data:
            raise ContactbenchError(f"--protocol {protocol} needs --data: {spec.requires_data}")
        root = str(resolve_data([data] if data else None)[0])
        roots = [root]
        from contactbench.data.dataset import Dataset

        folds = spec.folds_for(Dataset.open(root))
    names = expand_detectors(detectors, spec, gesture_labels=training_has_gestures(recording_index(roots), folds))
    params = run_params(names, param, config)
    for name, value in (run_dynamics_params(names, dynamics) if names else {}).items():
        params.setdefault(name, {}).update(value)
    if max_epochs is not None:
        cap_epochs(names, params, max_epochs)
    for name in names:  # every value checked before any job starts
        registry.make(name, **params.get(name, {}))
    target = out or Path("reports") / safe_name(spec.name if spec else "user-split")  # a name, never a path
    config_ = RunConfig(detectors=names, protocol="user-split" if split else protocol, data=str(root), out=str(target),
                        seed=seed, jobs=jobs, scheduler=scheduler, params=params,
                        target_far=None if no_tune else target_far, train=[str(p) for p in train or []],
                        test=[str(p) for p in test or []], resample=resample, save_models=save_models,
                        criterion=criterion, seeds=seed_list)
    folder = run_all(config_, progress=lambda items, total: progress_n(items, total, "(detector, fold) jobs"),
                     force=force)
    typer.echo(f"report: {folder / 'report.html'} (also report.md, metrics.json, metrics.csv)")


def _seed_list(text: str | None) -> list[int]:
    """``--seeds 0,1,2``: distinct whole numbers in 0..SEED_MAX, in the given order (empty: the one --seed)."""
    from contactbench.data.params import SEED_MAX

    if text is None:
        return []
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts or not all(p.isascii() and p.isdigit() and len(p) <= 10 and int(p) <= SEED_MAX for p in parts):
        raise ContactbenchError(f"--seeds {text[:40]!r}: give whole numbers 0..{SEED_MAX} separated by commas, "
                                "e.g. 0,1,2")
    values = [int(p) for p in parts]
    if len(set(values)) != len(values):
        raise ContactbenchError(f"--seeds {text!r}: a seed is given twice")
    return values


@command
def report(run_dir: Annotated[Path, typer.Argument(help="a `compare run` output folder")]) -> None:
    """Rebuild a run's report from its cached job results."""
    from contactbench.compare.harness import load_results, recorded_code_version
    from contactbench.compare.report import write_report

    config_, results = load_results(run_dir)
    write_report(run_dir, results, config_, recorded_code_version(run_dir) or "unknown (run.json records none)")
    typer.echo(f"report: {run_dir / 'report.html'}")


@command
def study(
    names: Annotated[list[str], typer.Argument(help="motion, poses, locations, robots, or all", metavar="STUDY")],
    out: Annotated[Path, typer.Option("--out", "-o", help="folder of the study pages")] = Path("reports/studies"),
    detectors: Annotated[Optional[str], typer.Option(
        "--detectors", "-d", help="comma-separated detector names (default: a cross-section of both schools)")] = None,
    max_epochs: Annotated[Optional[int], typer.Option(
        help="training cap of every learned detector (default 30)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="parallel jobs and simulation processes")] = 2,
    seed: Annotated[int, typer.Option(
        help="seeds the data, the random poses and every detector (0 to 2**32 - 1)")] = 0,
    size: Annotated[str, typer.Option(help="full, or small (a few recordings per part: a quick check)")] = "full",
    realdata: Annotated[Optional[Path], typer.Option(
        help="folder of the real recordings (default: $REALDATA, else ./realdata)")] = None,
) -> None:
    """Run generalisation studies (cached, resumable) and write <out>/index.html with a computed answer per question."""
    from contactbench.compare import registry
    from contactbench.compare.studies import STUDY_DETECTORS, STUDY_EPOCHS, StudySettings, run_studies

    chosen = csv(detectors) or STUDY_DETECTORS
    for name in chosen:
        registry.entry(name)  # a clear error for unknown names
    settings_args: dict[str, Any] = {"out": str(out), "detectors": tuple(chosen), "jobs": jobs, "seed": seed,
                                     "size": size, "max_epochs": STUDY_EPOCHS if max_epochs is None else max_epochs}
    if realdata is not None:
        if not realdata.is_dir():
            raise ContactbenchError(f"--realdata {realdata}: no such folder")
        settings_args["realdata"] = str(realdata)
    index = run_studies(names, StudySettings(**settings_args),
                        progress=lambda items, total, description: progress_n(items, total, description),
                        echo=typer.echo)
    typer.echo(f"studies: {index}")


@command
def bench(
    detectors: Annotated[list[str], typer.Option("--detectors", "-d", help="detector names or 'all'")] = ["all"],
    data: Annotated[Optional[Path], typer.Option(help="dataset folder (default: the built-in dataset)")] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --json if it exists")] = False,
) -> None:
    """Streaming latency (median, p99) and batch throughput of each detector on this machine."""
    check_output_file("--json", json_out, force)
    from rich.console import Console
    from rich.table import Table

    from contactbench.compare.bench import bench as run_bench
    from contactbench.compare.harness import expand_detectors

    rows = run_bench(expand_detectors(detectors), resolve_data([data] if data else None)[0],
                     progress=lambda items, total: progress_n(items, total, "benchmarking"))
    table = Table(title="compare bench: time per update() and batch throughput (this machine); "
                        "pinocchio = the bare crba, Coriolis and gravity calls of one observer step; "
                        "momentum observer = MomentumObserver.update alone; batch = process() with the recording's "
                        "rigid-body terms shared")
    for column in ("detector", "update median us", "x pinocchio", "update p99 us", "batch samples/s", "200 Hz",
                   "1 kHz"):
        table.add_column(column, justify="left" if column == "detector" else "right")
    for row in rows:
        if "skipped" in row:
            table.add_row(row["detector"], "-", "-", "-", "-", "-", "-")
            continue
        ratio = f"{row['ratio_to_pinocchio']:.2f}" if "ratio_to_pinocchio" in row else "1.00"
        table.add_row(row["detector"], f"{row['median_us']:.1f}", ratio, f"{row['p99_us']:.1f}",
                      f"{row['batch_samples_per_s']:.0f}", "yes" if row["meets_200hz"] else "no",
                      "yes" if row["meets_1khz"] else "no")
    Console(width=max(120, stderr_console().width)).print(table)
    for row in rows:
        if "skipped" in row:
            typer.echo(f"{row['detector']}: not benchmarked ({one_line(row['skipped'])})", err=True)
    if json_out:
        from contactbench.data.atomic import write_json

        write_json(json_out, rows)
