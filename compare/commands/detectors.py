"""Commands on one or a few detectors: ``list``, ``score``, ``tune``, ``fit``, ``detect``, ``foxglove-layout``.

A detector's parameters come from ``--config``, ``--param`` and ``--dynamics``, read by `compare.options`
(`detector_params` for one detector, `run_params` for several); `registry.make` checks their values.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from contactbench.compare.commands._common import (
    BINARY_HELP,
    CONFIG_HELP,
    DELAY_HELP,
    DETECTOR_HELP,
    DYNAMICS_HELP,
    PARAM_HELP,
    RESAMPLE_HELP,
    check_output_file,
    check_output_files,
    command,
    csv,
    fmt,
    progress,
    resolve_data,
    stderr_console,
)
from contactbench.data.errors import ContactbenchError


@command
def list_(
    params: Annotated[Optional[str], typer.Option(
        "--params", help="print every parameter of this detector, with its default and meaning")] = None,
) -> None:
    """List every registered detector (and, with --params, one detector's parameters)."""
    from contactbench.compare import registry

    if params is not None:
        from contactbench.data.params import describe_params

        detector = registry.make(params)
        rows = describe_params(detector)
        width = max(len(name) for name, _, _ in rows)
        typer.echo(f"{params}: {type(detector).__name__}, set with --param NAME=VALUE (nested parts as part__name)")
        for name, value, doc in rows:
            typer.echo(f"  {name:<{width}}  {value!s:<14}  {doc}")
        return
    rows, broken = registry.listing()
    width = max(len(name) for name, _, _ in rows)
    for name, school, summary in rows:
        typer.echo(f"{name:<{width}}  {school:<11}  {summary}")
    for problem in broken:
        typer.echo(f"warning: {problem}; left out", err=True)


@command
def score(
    detector: Annotated[str, typer.Argument(help=DETECTOR_HELP)],
    data: Annotated[Optional[list[Path]], typer.Option(
        "--data", "-d", help="test recordings: dataset folder(s) or .mcap files (default: the built-in "
        "dataset)")] = None,
    train: Annotated[Optional[list[Path]], typer.Option(
        "--train", "-t", help="training recordings (never scored)")] = None,
    leave_one_out: Annotated[bool, typer.Option(
        "--leave-one-out", help="score each --data recording by a fit on the others")] = False,
    train_poses: Annotated[Optional[str], typer.Option(
        help="split --data by pose: fit on these poses (comma-separated)")] = None,
    test_poses: Annotated[Optional[str], typer.Option(help="split --data by pose: score these poses")] = None,
    param: Annotated[Optional[list[str]], typer.Option("--param", "-p", help=PARAM_HELP)] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help=CONFIG_HELP)] = None,
    allowable_delay: Annotated[float, typer.Option("--allowable-delay", help=DELAY_HELP)] = 0.150,
    binary: Annotated[bool, typer.Option("--binary", help=BINARY_HELP)] = False,
    resample: Annotated[bool, typer.Option("--resample", help=RESAMPLE_HELP)] = False,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --json if it exists")] = False,
) -> None:
    """Fit a detector on --train (or leave-one-out over --data) and print its contact metrics."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import check_recordings, conform_rate, evaluate, summarise
    from contactbench.compare.evaluate import leave_one_out as loo
    from contactbench.compare.options import detector_params
    from contactbench.data.atomic import write_json
    from contactbench.data.dataset import load_recordings

    check_output_file("--json", json_out, force)
    split = train_poses is not None or test_poses is not None
    if sum((leave_one_out, bool(train), split)) > 1:
        raise ContactbenchError("--leave-one-out, --train and --train-poses/--test-poses exclude each other")
    if split and (train_poses is None or test_poses is None):
        raise ContactbenchError("--train-poses and --test-poses go together")
    params = detector_params(detector, param, config, dynamics)
    if binary:
        params["binary"] = True
    model = registry.make(detector, **params)
    test, training = load_recordings(resolve_data(data)), load_recordings(train or [])
    needs_labels = bool(model.get_tag("requires_fit"))
    check_recordings(model, {"--train": (training, needs_labels), "--data": (test, True)}, resample=resample)
    test, training = conform_rate(model, test, resample=resample), conform_rate(model, training, resample=resample)
    if split:
        training, test = _split_by_pose(test, csv(train_poses), csv(test_poses))
    if leave_one_out:
        results = loo(model, test, allowable_delay=allowable_delay)
    else:
        results = evaluate(model, test, train=training, allowable_delay=allowable_delay)
    summary = summarise(results)
    _print_contact_table(detector, results, summary)
    if json_out is not None:
        write_json(json_out, {
            "detector": detector, "params": model.leaf_params(), "summary": summary,
            "recordings": {r.name: {"trained_on": list(r.trained_on), **r.contact.summary()} for r in results},
        })


def _split_by_pose(recordings, train_poses, test_poses):
    """(training, test) recordings of ``--train-poses`` and ``--test-poses`` (the test side labelled)."""
    overlap = set(train_poses) & set(test_poses)
    if overlap:
        raise ContactbenchError(f"pose(s) {', '.join(sorted(overlap))} in both --train-poses and --test-poses")
    train = [r for r in recordings if r.meta.pose in train_poses]
    test = [r for r in recordings if r.meta.pose in test_poses and r.has_labels]
    for option, chosen, wanted in (("--train-poses", train, train_poses), ("--test-poses", test, test_poses)):
        if not chosen:
            found = sorted({str(r.meta.pose) for r in recordings})
            raise ContactbenchError(
                f"{option} {','.join(wanted)}: no such recordings (poses present: {', '.join(found)})")
    return train, test


CONTACT_COLUMNS = {
    "acc_pct": "ACC %", "dfr_pct": "DFR %", "event_recall_pct": "recall %", "far_pct": "FAR %", "dd_ms": "DD ms",
    "rd_ms": "RD ms",
    "missed_onsets": "missed", "onsets": "onsets", "false_alarms_per_min": "FA/min",
}


def _print_contact_table(detector: str, results, summary) -> None:
    """The per-recording contact metrics, their macro and pooled rows, then the gesture, isolation and
    localisation figures the summary holds."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{detector}: contact metrics, A = {summary['allowable_delay_s'] * 1000:.0f} ms")
    table.add_column("recording")
    for title in CONTACT_COLUMNS.values():
        table.add_column(title, justify="right")
    for result in results:
        row = result.contact.summary()
        table.add_row(result.name, *(fmt(row[c]) for c in CONTACT_COLUMNS))
    for label in ("macro", "pooled"):
        row = summary["contact"][label]
        table.add_row(f"[bold]{label}[/bold]", *(fmt(row[c]) for c in CONTACT_COLUMNS))
    console = Console(width=max(100, stderr_console().width))
    console.print(table)
    if "gesture" in summary:
        for label in ("macro", "pooled"):
            row = summary["gesture"][label]
            parts = ", ".join(f"{k.removeprefix('gesture_').removesuffix('_pct')} {fmt(v)} %" for k, v in row.items())
            console.print(f"gesture ({label}): {parts}")
    if "isolation" in summary:
        row = summary["isolation"]["pooled"]
        per_link = ", ".join(f"link {k.removeprefix('isolation_link').removesuffix('_pct')} {fmt(v)} %"
                             for k, v in row.items() if k.startswith("isolation_link"))
        console.print(f"isolation (pooled, per touch): {fmt(row['isolation_acc_pct'])} % of "
                      f"{sum(map(sum, summary['isolation']['confusion']))} isolated touches named on the right body "
                      f"({per_link}); {row['isolation_events_missed']} touches not isolated")
        if row.get("isolation_unseen_touches"):
            console.print(f"isolation on the bodies the detector could name: {fmt(row['isolation_seen_acc_pct'])} %; "
                          f"{row['isolation_unseen_touches']} touches on bodies its training side never touched")
        console.print(f"isolation confusion (rows true body 1-9, columns named): "
                      f"{[row[1:9] for row in summary['isolation']['confusion'][1:9]]}")
    if "localisation" in summary:
        row = summary["localisation"]
        console.print(f"localisation (simulated touches): contact point {fmt(row['point_error_median_cm'])} cm "
                      f"median, {fmt(row['point_error_p90_cm'])} cm p90 over {row['point_error_touches']} touches "
                      f"named on their body; force direction {fmt(row['direction_error_median_deg'])} deg median, "
                      f"{fmt(row['direction_error_p90_deg'])} deg p90")


@command
def tune(
    detector: Annotated[str, typer.Argument(help="a detector with a threshold scale (model-based ones)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="TOML file to write the chosen parameters to")],
    data: Annotated[Optional[list[Path]], typer.Option(
        "--data", "-d", help="training recordings (default: the built-in dataset)")] = None,
    train_poses: Annotated[Optional[str], typer.Option(help="use only these poses of --data (comma-separated)")] = None,
    target_far: Annotated[float, typer.Option(help="false-alarm target in %: lowest DFR with FAR at most this")] = 1.0,
    maximize: Annotated[Optional[str], typer.Option(
        help="'acc': pick the best accuracy instead of a FAR target")] = None,
    param: Annotated[Optional[list[str]], typer.Option("--param", "-p", help=PARAM_HELP)] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="TOML file with [params] to start from")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="PNG of the sweep (default: next to --out)")] = None,
    allowable_delay: Annotated[float, typer.Option("--allowable-delay", help=DELAY_HELP)] = 0.150,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out and --plot")] = False,
) -> None:
    """Sweep a detector's threshold scale on training recordings and write the chosen operating point."""
    from contactbench.compare import registry
    from contactbench.compare.options import detector_params
    from contactbench.compare.tuning import plot_sweep, write_config
    from contactbench.compare.tuning import tune as run_tune
    from contactbench.data.atomic import atomic_outputs
    from contactbench.data.dataset import load_recordings

    plot = plot or out.with_suffix(".png")
    check_output_files({"--out": out, "--plot": plot}, force)
    model = registry.make(detector, **detector_params(detector, param, config, dynamics))
    recordings = load_recordings(resolve_data(data))
    if train_poses:
        poses = csv(train_poses) or ()
        recordings = [r for r in recordings if r.meta.pose in poses]
        if not recordings:
            raise ContactbenchError(f"--train-poses {train_poses}: no such recordings")
    result = run_tune(detector, model, recordings, target_far=None if maximize else target_far, maximize=maximize,
                      allowable_delay=allowable_delay)
    with atomic_outputs([out, plot], force=force) as (out_tmp, plot_tmp):  # both files replaced, or neither
        plot_sweep(result, plot_tmp, force=True)
        write_config(result, out_tmp, force=True, allowable_delay=allowable_delay)
    chosen = result.chosen
    typer.echo(
        f"{detector}: threshold_scale {chosen.scale:g} ({result.criterion}) on {len(recordings)} training recordings: "
        f"ACC {fmt(chosen.acc)} %, DFR {fmt(chosen.dfr)} %, FAR {fmt(chosen.far)} %, DD {fmt(chosen.dd)} ms"
    )
    typer.echo(f"wrote {out} and {plot}")


@command
def fit(
    detector: Annotated[str, typer.Argument(help=DETECTOR_HELP)],
    train: Annotated[list[Path], typer.Option(
        "--train", "-t", help="training recordings: dataset folder(s) or .mcap files")],
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="model file: MODEL.pt for network detectors, MODEL.skops for knn and minirocket, "
        "MODEL.json otherwise")],
    param: Annotated[Optional[list[str]], typer.Option("--param", "-p", help=PARAM_HELP)] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help=CONFIG_HELP)] = None,
    binary: Annotated[bool, typer.Option("--binary", help=BINARY_HELP)] = False,
    resample: Annotated[bool, typer.Option("--resample", help=RESAMPLE_HELP)] = False,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out if it exists")] = False,
) -> None:
    """Fit a detector on training recordings and keep it (load it with `compare detect --model`)."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import check_recordings, conform_rate
    from contactbench.compare.models import save_model
    from contactbench.compare.options import detector_params
    from contactbench.data.dataset import load_recordings

    check_output_file("--out", out, force)
    params = detector_params(detector, param, config, dynamics)
    if binary:
        params["binary"] = True
    model = registry.make(detector, **params)
    recordings = load_recordings(train)
    check_recordings(model, {"--train": (recordings, bool(model.get_tag("requires_fit")))}, resample=resample)
    recordings = conform_rate(model, recordings, resample=resample)
    model.fit(recordings)
    save_model(detector, model, out, force=force)
    typer.echo(f"{detector}: fitted on {len(recordings)} recordings, kept in {out}")


@command
def detect(
    detectors: Annotated[Optional[list[str]], typer.Argument(
        help="registered detector names, fitted on --train")] = None,
    data: Annotated[list[Path], typer.Option(
        "--data", "-d", help="recordings to run on: dataset folder(s) or .mcap files (labels not needed)")] = ...,  # type: ignore[assignment]
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="folder for one MCAP (+ Parquet and CSV) per recording")] = ...,  # type: ignore[assignment]
    model: Annotated[Optional[list[Path]], typer.Option(
        "--model", "-m", help="a model file from `compare fit` (repeatable)")] = None,
    train: Annotated[Optional[list[Path]], typer.Option(
        "--train", "-t", help="training recordings for the named detectors")] = None,
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="DETECTOR.NAME=VALUE for a named detector; learned.NAME=VALUE sets it on every "
        "learned one")] = None,
    resample: Annotated[bool, typer.Option("--resample", help=RESAMPLE_HELP)] = False,
    tables: Annotated[bool, typer.Option(
        "--tables/--no-tables", help="also write <name>.parquet and <name>.csv")] = True,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite existing output files")] = False,
) -> None:
    """Run detectors on recordings and write their decisions: MCAP for Foxglove, Parquet/CSV for pandas."""
    from contactbench.compare import registry
    from contactbench.compare.detect import write_detections
    from contactbench.compare.evaluate import conform_rate
    from contactbench.compare.identify import run_dynamics_params
    from contactbench.compare.models import load_model
    from contactbench.compare.options import run_params
    from contactbench.data.dataset import load_recordings

    named = list(detectors or [])
    if not named and not model:
        raise ContactbenchError("give detector names (with --train) or --model files")
    if named and not train:
        raise ContactbenchError(f"--train: needed to fit {', '.join(named)} (or give --model files from `compare fit`)")
    params = run_params(named, param)
    for name, value in (run_dynamics_params(named, dynamics) if named else {}).items():
        params.setdefault(name, {}).update(value)
    fitted = {}
    training = load_recordings(train or [])
    for name in named:
        detector = registry.make(name, **params.get(name, {}))
        fitted[name] = detector.fit(conform_rate(detector, training, resample=resample))
    for path in model or []:
        name, detector = load_model(path)
        if name in fitted:
            raise ContactbenchError(f"{path}: a second {name!r}; every detector must appear once")
        fitted[name] = detector
    recordings = load_recordings(data)
    written = write_detections(fitted, recordings, out, tables=tables, force=force, resample=resample,
                               progress=lambda items: progress(items, "detecting"))
    typer.echo(f"{out}: {len(written)} files for {len(recordings)} recordings x {len(fitted)} detectors "
               f"(topics /contactbench/detections/<detector>)")


@command
def foxglove_layout(
    out: Annotated[Path, typer.Option("--out", "-o", help="layout JSON file to write (import it in Foxglove)")],
    force: Annotated[bool, typer.Option("--force", help="overwrite --out if it exists")] = False,
) -> None:
    """Write the Foxglove layout: tau_J, tau_ext and residuals against labels and every detector's decisions."""
    from contactbench.compare.detect import foxglove_layout as layout
    from contactbench.data.atomic import atomic_output

    with atomic_output(out, force=force) as tmp:
        tmp.write_text(layout())
    typer.echo(f"wrote {out}")
