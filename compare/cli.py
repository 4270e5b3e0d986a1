"""The ``compare`` command line: thin commands over library functions.

Heavy modules (torch, Pinocchio, matplotlib, pandas) are imported inside the
commands that need them, so ``compare --help`` stays instant. A user mistake ends
in one line on stderr naming the file and what is wrong, and exit status 2.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from contactbench.data.errors import ContactbenchError

app = typer.Typer(
    name="compare",
    help="Compare model-based and learned touch detectors on identical robot recordings.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: flags take no value, and [params] is text, not markup
    context_settings={"max_content_width": 120},
)


SEED_MAX = 2**32 - 1  # numpy's seeds are unsigned 32-bit
MAX_ALLOWABLE_DELAY = 10.0  # s: the paper's A is 0.15 s; a delay beyond 10 s is no detection
DYNAMICS_HELP = "model-based detectors: an identified-dynamics file (compare identify)"


def one_line(text: str) -> str:
    """A message as one printable line: whitespace runs become one space, control characters are escaped."""
    from contactbench.data.errors import printable

    return printable(" ".join(str(text).split()))


def _user_errors(command):
    """Turn a user's mistake (a ContactbenchError, or a file the system refuses) into one line and exit status 2."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except ContactbenchError as exc:
            typer.echo(f"compare: error: {one_line(exc)}", err=True)
            raise typer.Exit(2) from None
        except OSError as exc:  # permission denied, a folder where a file should be, a full disk ...
            where = f"{exc.filename}: " if exc.filename else ""
            typer.echo(f"compare: error: {one_line(where + (exc.strerror or str(exc)))}", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            typer.echo("compare: interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


def _progress(items, description: str):
    """Iterate with a rich progress bar on stderr."""
    items = list(items)
    yield from _progress_n(items, len(items), description)


@functools.lru_cache(maxsize=1)
def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


def _parse_params(pairs: list[str] | None) -> dict[str, Any]:
    from contactbench.compare.options import parse_params

    return parse_params(pairs)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.2f}"
    return str(value)


# ------------------------------------------------------------------- commands
@app.command("import")
@_user_errors
def import_(
    sources: Annotated[list[Path], typer.Argument(
        help="paper CSVs, Gaz log folders, MCAP files, ROS 2 bag folders, .db3 or ROS 1 .bag files, or folders of "
        "them")],
    out: Annotated[Path, typer.Option("--out", "-o", help="dataset folder to write (MCAP files + dataset.json)")],
    namespace: Annotated[Optional[str], typer.Option(
        help="bags: the robot's topic namespace when a bag holds several (e.g. /fr3)")] = None,
    robot: Annotated[Optional[str], typer.Option(
        help="bags: robot of the table (panda, fr3, kinova-jaco2); default from the joint names")] = None,
    urdf: Annotated[Optional[Path], typer.Option(help="bags: the URDF of a robot the table does not know")] = None,
    hand: Annotated[Optional[bool], typer.Option(
        "--hand/--no-hand", help="bags: whether a hand is mounted (default: the robot's)")] = None,
    payload: Annotated[float, typer.Option(help="bags: payload beyond the hand, kg")] = 0.0,
    pose: Annotated[Optional[str], typer.Option(help="bags: pose id of the recordings")] = None,
    trial: Annotated[Optional[str], typer.Option(help="bags: trial id of the recordings")] = None,
    max_gap: Annotated[float, typer.Option(help="bags: a gap longer than this many seconds splits a recording")] = 0.05,
    rate: Annotated[Optional[float], typer.Option(
        help="resample every recording to this many Hz (anti-aliased)")] = None,
    force: Annotated[bool, typer.Option("--force", help="replace recordings that already exist")] = False,
) -> None:
    """Convert real robot logs into MCAP recordings plus a dataset.json index."""
    from contactbench.data.bags import BagOptions
    from contactbench.data.dataset import import_sources
    from contactbench.data.params import MAX_PAYLOAD_KG

    _check_number("--payload", payload, minimum=0.0, maximum=MAX_PAYLOAD_KG)
    _check_number("--max-gap", max_gap, minimum=0.0, maximum=3600.0, strict=True)
    if rate is not None:
        from contactbench.data.resample import RATE_BOUNDS

        _check_number("--rate", rate, minimum=RATE_BOUNDS[0], maximum=RATE_BOUNDS[1])
    if urdf is not None and not urdf.is_file():
        raise ContactbenchError(f"--urdf {urdf}: no such file")
    options = BagOptions(namespace=namespace, robot=robot, urdf=str(urdf) if urdf else None, hand=hand,
                         payload_kg=payload, pose=pose, trial=trial, max_gap=max_gap)
    dataset = import_sources(sources, out, force=force, progress=lambda items: _progress(items, "importing"),
                             bag_options=options, rate=rate)
    size = sum(dataset.path(e).stat().st_size for e in dataset.entries)
    typer.echo(f"{out}: {len(dataset)} recordings, {size / 1e6:.2f} MB, index {out / 'dataset.json'}")


def _check_output_file(option: str, path: Path | None, force: bool) -> None:
    """An output file: not a folder, its folder writable, not overwritten without --force."""
    import os

    from contactbench.data.errors import OutputExistsError

    if path is None:
        return
    if path.is_dir():
        raise ContactbenchError(f"{option} {path}: is a folder, give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: already exists (use --force to overwrite)")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not os.access(parent, os.W_OK):
        raise ContactbenchError(f"{option} {path}: folder {parent} is not writable")


def _check_number(option: str, value: float, *, minimum: float | None = None, maximum: float | None = None,
                  strict: bool = False) -> None:
    """One clear error for a number option that is not finite or out of range (the parameters' `number` check)."""
    from contactbench.data.params import number

    problem = number(minimum, maximum, open_low=strict)(value)
    if problem:
        raise ContactbenchError(f"{option} {value}: {problem}")


@app.command()
@_user_errors
def inspect(file: Annotated[Path, typer.Argument(help="an MCAP recording (or a paper CSV / Gaz log folder)")]) -> None:
    """Print duration, rate, joints, topics, label counts and contact events of a recording."""
    from contactbench.data.describe import describe

    typer.echo(describe(file))


def _csv(value: str | None) -> tuple[str, ...] | None:
    return None if value is None else tuple(v.strip() for v in value.split(",") if v.strip())


@app.command()
@_user_errors
def simulate(
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="dataset folder (default: the built-in dataset's cache folder)")] = None,
    seed: Annotated[int, typer.Option(help="seeds the plant and every recording", min=0, max=SEED_MAX)] = 0,
    robot: Annotated[str, typer.Option(help="robot of the table: panda, fr3, kinova-jaco2")] = "panda",
    poses: Annotated[Optional[str], typer.Option(help="comma-separated pose ids (default: all of the robot's)")] = None,
    gestures: Annotated[Optional[str], typer.Option(
        help="comma-separated gestures among ST,DT,P,G (default ST,P,G)")] = None,
    recordings_per_gesture: Annotated[int, typer.Option(help="recordings per gesture and pose")] = 5,
    touches_per_recording: Annotated[int, typer.Option(help="touches in each recording")] = 10,
    free_motion: Annotated[int, typer.Option(help="free-motion recordings per pose")] = 1,
    links: Annotated[Optional[str], typer.Option(
        help="touched bodies, comma-separated: 1..n links, n + 1 the hand (Panda: 7, 8 by default)")] = None,
    fs: Annotated[float, typer.Option(help="recording rate in Hz: 200 (default) or 1000")] = 200.0,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="parallel processes")] = 2,
    force: Annotated[bool, typer.Option("--force", help="replace an existing dataset folder")] = False,
) -> None:
    """Simulate labelled recordings (the defaults build the built-in dataset)."""

    from contactbench.data.sim.builtin import (
        MAX_RECORDINGS_PER_GESTURE,
        MAX_TOUCHES_PER_RECORDING,
        DatasetSpec,
        default_dataset_path,
        generate_dataset,
    )
    from contactbench.data.sim.plant import SimulationConfig

    if fs not in (200.0, 1000.0):
        raise ContactbenchError(f"--fs {fs:g}: the simulator records at 200 or 1000 Hz")
    counts = (("--recordings-per-gesture", recordings_per_gesture, 1, MAX_RECORDINGS_PER_GESTURE),
              ("--touches-per-recording", touches_per_recording, 1, MAX_TOUCHES_PER_RECORDING),
              ("--free-motion", free_motion, 0, MAX_RECORDINGS_PER_GESTURE))
    for option, value, least, most in counts:
        if value < least:
            raise ContactbenchError(f"{option} {value}: must be at least {least}")
        if value > most:
            raise ContactbenchError(f"{option} {value}: at most {most}")
    from contactbench.compare.options import check_jobs

    check_jobs(jobs)
    spec_args: dict[str, Any] = dict(
        seed=seed, robot=robot, recordings_per_gesture=recordings_per_gesture,
        touches_per_recording=touches_per_recording, free_motion_recordings=free_motion,
        config=SimulationConfig(fs_record=fs),
    )
    if poses:
        spec_args["poses"] = _csv(poses)
    if gestures:
        spec_args["gestures"] = _csv(gestures)
    if links:
        numbers = _csv(links) or ()
        if not numbers or not all(v.isascii() and v.isdigit() and len(v) <= 3 for v in numbers):
            raise ContactbenchError(f"--links {links[:40]!r}: expected comma-separated link numbers (ASCII digits)")
        spec_args["links"] = tuple(int(v) for v in numbers)
    spec = DatasetSpec(**spec_args)
    target = out or default_dataset_path(spec)
    if out is None and (target / "dataset.json").is_file() and not force:
        typer.echo(f"{target}: already generated (use --force to regenerate)")
        return
    start = time.perf_counter()
    dataset = generate_dataset(
        target, spec, n_jobs=jobs, force=force or (out is None and target.exists()),
        progress=lambda items: _progress_n(items, len(spec.jobs()), "simulating"),
    )
    size = sum(dataset.path(e).stat().st_size for e in dataset.entries)
    samples = sum(e.n_samples for e in dataset.entries)
    typer.echo(
        f"{target}: {len(dataset)} recordings, {samples} samples, {size / 1e6:.1f} MB "
        f"in {time.perf_counter() - start:.1f} s"
    )


def _progress_n(items, total: int, description: str):
    """A progress bar over an iterator of known length; one plain line per item on stderr when it is not
    a terminal (a piped or logged run keeps its progress)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if not _stderr_console().is_terminal:
        start = time.perf_counter()
        for done, item in enumerate(items, 1):
            print(f"{description}: {done}/{total} ({time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)
            yield item
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, transient=True, console=_stderr_console()) as progress:
        yield from progress.track(items, total=total, description=description)


def _resolve_data(paths: list[Path] | None) -> list[Path]:
    """The given data paths, or the built-in dataset (generated once when missing)."""
    if paths:
        return paths
    from contactbench.data.sim.builtin import DatasetSpec, default_dataset

    spec = DatasetSpec()
    dataset = default_dataset(
        spec, progress=lambda items: _progress_n(items, len(spec.jobs()), "simulating the built-in dataset"))
    return [dataset.root]


@app.command("list")
@_user_errors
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


@app.command()
@_user_errors
def score(
    detector: Annotated[str, typer.Argument(help="registered detector name (see `compare list`)")],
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
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="detector parameter NAME=VALUE (JSON value)")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="TOML file with [params] for the detector")] = None,
    allowable_delay: Annotated[float, typer.Option("--allowable-delay", help="A in seconds")] = 0.150,
    binary: Annotated[bool, typer.Option(
        "--binary", help="learned detectors: train a 2-class contact detector")] = False,
    resample: Annotated[bool, typer.Option(
        "--resample", help="convert recordings whose rate differs from the detector's")] = False,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --json if it exists")] = False,
) -> None:
    """Fit a detector on --train (or leave-one-out over --data) and print its contact metrics."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import check_recordings, conform_rate, evaluate, summarize
    from contactbench.compare.evaluate import leave_one_out as loo
    from contactbench.data.atomic import write_json
    from contactbench.data.dataset import load_recordings

    _check_number("--allowable-delay", allowable_delay, minimum=0.0, maximum=MAX_ALLOWABLE_DELAY)
    _check_output_file("--json", json_out, force)
    split = train_poses is not None or test_poses is not None
    if sum((leave_one_out, bool(train), split)) > 1:
        raise ContactbenchError("--leave-one-out, --train and --train-poses/--test-poses exclude each other")
    if split and (train_poses is None or test_poses is None):
        raise ContactbenchError("--train-poses and --test-poses go together")
    params = {**_load_config(config, detector), **_parse_params(param), **_dynamics(detector, dynamics)}
    if binary:
        params["binary"] = True
    model = registry.make(detector, **params)
    test, training = load_recordings(_resolve_data(data)), load_recordings(train or [])
    needs_labels = bool(model.get_tag("requires_fit"))
    check_recordings(model, {"--train": (training, needs_labels), "--data": (test, True)}, resample=resample)
    test, training = conform_rate(model, test, resample=resample), conform_rate(model, training, resample=resample)
    if split:
        training, test = _split_by_pose(test, _csv(train_poses), _csv(test_poses))
    if leave_one_out:
        results = loo(model, test, allowable_delay=allowable_delay)
    else:
        results = evaluate(model, test, train=training, allowable_delay=allowable_delay)
    summary = summarize(results)
    _print_contact_table(detector, results, summary)
    if json_out is not None:
        write_json(json_out, {
            "detector": detector, "params": model.leaf_params(), "summary": summary,
            "recordings": {r.name: {"trained_on": list(r.trained_on), **r.contact.summary()} for r in results},
        })


@app.command()
@_user_errors
def tune(
    detector: Annotated[str, typer.Argument(help="a detector with a threshold scale (model-based ones)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="TOML file to write the chosen parameters to")],
    data: Annotated[Optional[list[Path]], typer.Option(
        "--data", "-d", help="training recordings (default: the built-in dataset)")] = None,
    train_poses: Annotated[Optional[str], typer.Option(help="use only these poses of --data (comma-separated)")] = None,
    target_far: Annotated[float, typer.Option(help="false-alarm target in %: lowest DFR with FAR at most this")] = 1.0,
    maximize: Annotated[Optional[str], typer.Option(
        help="'acc': pick the best accuracy instead of a FAR target")] = None,
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="detector parameter NAME=VALUE (JSON value)")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="TOML file with [params] to start from")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="PNG of the sweep (default: next to --out)")] = None,
    allowable_delay: Annotated[float, typer.Option("--allowable-delay", help="A in seconds")] = 0.150,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out and --plot")] = False,
) -> None:
    """Sweep a detector's threshold scale on training recordings and write the chosen operating point."""
    from contactbench.compare import registry
    from contactbench.compare.tuning import plot_sweep, write_config
    from contactbench.compare.tuning import tune as run_tune
    from contactbench.data.dataset import load_recordings

    _check_number("--target-far", target_far, minimum=0.0, maximum=100.0)
    _check_number("--allowable-delay", allowable_delay, minimum=0.0, maximum=MAX_ALLOWABLE_DELAY)
    plot = plot or out.with_suffix(".png")
    for option, target in (("--out", out), ("--plot", plot)):
        _check_output_file(option, target, force)
    model = registry.make(detector, **{**_load_config(config, detector), **_parse_params(param),
                                       **_dynamics(detector, dynamics)})
    recordings = load_recordings(_resolve_data(data))
    if train_poses:
        poses = _csv(train_poses)
        recordings = [r for r in recordings if r.meta.pose in poses]
        if not recordings:
            raise ContactbenchError(f"--train-poses {train_poses}: no such recordings")
    result = run_tune(detector, model, recordings, target_far=None if maximize else target_far, maximize=maximize,
                      allowable_delay=allowable_delay)
    existed = {target: target.exists() for target in (out, plot)}
    try:  # both outputs or neither
        plot_sweep(result, plot, force=force)
        write_config(result, out, force=force, allowable_delay=allowable_delay)
    except BaseException:
        for target, was in existed.items():
            if not was:
                target.unlink(missing_ok=True)
        raise
    chosen = result.chosen
    typer.echo(
        f"{detector}: threshold_scale {chosen.scale:g} ({result.criterion}) on {len(recordings)} training recordings: "
        f"ACC {_fmt(chosen.acc)} %, DFR {_fmt(chosen.dfr)} %, FAR {_fmt(chosen.far)} %, DD {_fmt(chosen.dd)} ms"
    )
    typer.echo(f"wrote {out} and {plot}")


def run_params(names: list[str], param: list[str] | None,
               config: list[Path] | None = None) -> dict[str, dict[str, Any]]:
    """Per-detector parameters of a run from ``--config`` files and ``--param DETECTOR.NAME=VALUE``.

    ``learned.NAME=VALUE`` sets NAME on every learned detector of the run that has it.
    """
    from contactbench.compare import registry

    params: dict[str, dict[str, Any]] = {}
    for path in config or []:
        named, tuned = _read_config(path)
        if named not in names:
            raise ContactbenchError(f"{path}: configures {named!r}, which this run does not include")
        params.setdefault(named, {}).update(tuned)
    for key, value in _parse_params(param).items():
        name, dot, field = key.partition(".")
        if dot and name == "learned":  # every learned detector of the run that has this parameter
            classes = {n: registry.entry(n).load() for n in names}
            chosen = [n for n, cls in classes.items()
                      if cls.get_tag("family") == "learned" and field in cls._param_names()]
            if not chosen:
                raise ContactbenchError(f"--param {key}: no learned detector of this run has a parameter {field!r}")
            for n in chosen:
                params.setdefault(n, {})[field] = value
            continue
        if not dot or name not in names:
            raise ContactbenchError(f"--param {key}: expected DETECTOR.NAME=VALUE (or learned.NAME=VALUE) "
                                    "for a detector of this run")
        params.setdefault(name, {})[field] = value
    return params


@app.command()
@_user_errors
def run(
    detectors: Annotated[list[str], typer.Option(
        "--detectors", "-d", help="detector names or 'all' (repeatable)")] = ["all"],
    protocol: Annotated[str, typer.Option(
        help="built-in exp1, exp2, exp3, lopo, motion, real-contact, real-loto, real-locations, poses, locations, "
        "robots, or a protocol .toml file")] = "exp2",
    data: Annotated[Optional[Path], typer.Option(help="dataset folder (default: the built-in dataset)")] = None,
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="report folder (default reports/<protocol>)")] = None,
    seed: Annotated[int, typer.Option(help="seeds every detector that takes one", min=0, max=SEED_MAX)] = 0,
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
    resample: Annotated[bool, typer.Option(
        "--resample", help="convert recordings whose rate differs from a detector's")] = False,
    save_models: Annotated[bool, typer.Option(
        "--save-models", help="keep every job's fitted detector under <out>/models/")] = False,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="write into --out even if it holds files of other origin")] = False,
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
    from contactbench.compare.options import check_jobs, check_scheduler
    from contactbench.compare.protocols import load_protocol
    from contactbench.data.recording import safe_name

    check_jobs(jobs)
    if max_epochs is not None and max_epochs < 1:
        raise ContactbenchError(f"--max-epochs {max_epochs}: must be at least 1")
    check_scheduler(scheduler)
    _check_number("--target-far", target_far, minimum=0.0, maximum=100.0)
    from contactbench.compare.statistics import CRITERIA

    if criterion not in CRITERIA:
        raise ContactbenchError(f"--criterion {criterion}: must be one of {', '.join(CRITERIA)}")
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
        root = _resolve_data([data] if data else None)[0]
        roots = [root]
        from contactbench.data.dataset import Dataset

        folds = spec.folds_for(Dataset.open(root))
    names = expand_detectors(detectors, spec, gesture_labels=training_has_gestures(recording_index(roots), folds))
    params = run_params(names, param, config)
    for name, value in _run_dynamics(names, dynamics).items():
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
    folder = run_all(config_, progress=lambda items, total: _progress_n(items, total, "(detector, fold) jobs"),
                     force=force)
    typer.echo(f"report: {folder / 'report.html'} (also report.md, metrics.json, metrics.csv)")


def _seed_list(text: str | None) -> list[int]:
    """``--seeds 0,1,2``: distinct whole numbers in 0..SEED_MAX, in the given order (empty: the one --seed)."""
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


@app.command()
@_user_errors
def report(run_dir: Annotated[Path, typer.Argument(help="a `compare run` output folder")]) -> None:
    """Rebuild a run's report from its cached job results."""
    from contactbench.compare.harness import load_results, recorded_code_version
    from contactbench.compare.report import write_report

    config_, results = load_results(run_dir)
    write_report(run_dir, results, config_, recorded_code_version(run_dir) or "unknown (run.json records none)")
    typer.echo(f"report: {run_dir / 'report.html'}")


@app.command()
@_user_errors
def study(
    names: Annotated[list[str], typer.Argument(help="motion, poses, locations, robots, or all", metavar="STUDY")],
    out: Annotated[Path, typer.Option("--out", "-o", help="folder of the study pages")] = Path("reports/studies"),
    detectors: Annotated[Optional[str], typer.Option(
        "--detectors", "-d", help="comma-separated detector names (default: a cross-section of both schools)")] = None,
    max_epochs: Annotated[Optional[int], typer.Option(
        help="training cap of every learned detector (default 30)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="parallel jobs and simulation processes")] = 2,
    seed: Annotated[int, typer.Option(
        help="seeds the data, the random poses and every detector", min=0, max=SEED_MAX)] = 0,
    size: Annotated[str, typer.Option(help="full, or small (a few recordings per part: a quick check)")] = "full",
    realdata: Annotated[Optional[Path], typer.Option(
        help="folder of the real recordings (default: the Makefile's REALDATA folder)")] = None,
) -> None:
    """Run generalisation studies (cached, resumable) and write <out>/index.html with a computed answer per question."""
    from contactbench.compare import registry
    from contactbench.compare.studies import STUDY_DETECTORS, STUDY_EPOCHS, StudySettings, run_studies

    chosen = _csv(detectors) or STUDY_DETECTORS
    for name in chosen:
        registry.entry(name)  # a clear error for unknown names
    settings_args: dict[str, Any] = {"out": str(out), "detectors": tuple(chosen), "jobs": jobs, "seed": seed,
                                     "size": size, "max_epochs": STUDY_EPOCHS if max_epochs is None else max_epochs}
    if realdata is not None:
        if not realdata.is_dir():
            raise ContactbenchError(f"--realdata {realdata}: no such folder")
        settings_args["realdata"] = str(realdata)
    index = run_studies(names, StudySettings(**settings_args),
                        progress=lambda items, total, description: _progress_n(items, total, description),
                        echo=typer.echo)
    typer.echo(f"studies: {index}")


@app.command()
@_user_errors
def bench(
    detectors: Annotated[list[str], typer.Option("--detectors", "-d", help="detector names or 'all'")] = ["all"],
    data: Annotated[Optional[Path], typer.Option(help="dataset folder (default: the built-in dataset)")] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
) -> None:
    """Streaming latency (median, p99) and batch throughput of each detector on this machine."""
    from rich.console import Console
    from rich.table import Table

    from contactbench.compare.bench import bench as run_bench
    from contactbench.compare.harness import expand_detectors

    rows = run_bench(expand_detectors(detectors), _resolve_data([data] if data else None)[0],
                     progress=lambda items, total: _progress_n(items, total, "benchmarking"))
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
    Console(width=max(120, _stderr_console().width)).print(table)
    for row in rows:
        if "skipped" in row:
            typer.echo(f"{row['detector']}: not benchmarked ({one_line(row['skipped'])})", err=True)
    if json_out:
        from contactbench.data.atomic import write_json

        write_json(json_out, rows)


@app.command()
@_user_errors
def fit(
    detector: Annotated[str, typer.Argument(help="registered detector name (see `compare list`)")],
    train: Annotated[list[Path], typer.Option(
        "--train", "-t", help="training recordings: dataset folder(s) or .mcap files")],
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="model file: MODEL.pt for network detectors, MODEL.skops for knn and minirocket, "
        "MODEL.json otherwise")],
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="detector parameter NAME=VALUE (JSON value)")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", help="TOML file with [params] for the detector")] = None,
    binary: Annotated[bool, typer.Option(
        "--binary", help="learned detectors: train a 2-class contact detector")] = False,
    resample: Annotated[bool, typer.Option(
        "--resample", help="convert recordings whose rate differs from the detector's")] = False,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out if it exists")] = False,
) -> None:
    """Fit a detector on training recordings and keep it (load it with `compare detect --model`)."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import check_recordings, conform_rate
    from contactbench.compare.models import save_model
    from contactbench.data.dataset import load_recordings

    _check_output_file("--out", out, force)
    params = {**_load_config(config, detector), **_parse_params(param), **_dynamics(detector, dynamics)}
    if binary:
        params["binary"] = True
    model = registry.make(detector, **params)
    recordings = load_recordings(train)
    check_recordings(model, {"--train": (recordings, bool(model.get_tag("requires_fit")))}, resample=resample)
    recordings = conform_rate(model, recordings, resample=resample)
    model.fit(recordings)
    save_model(detector, model, out, force=force)
    typer.echo(f"{detector}: fitted on {len(recordings)} recordings, kept in {out}")


@app.command()
@_user_errors
def detect(
    detectors: Annotated[Optional[list[str]], typer.Argument(
        help="registered detector names, fitted on --train")] = None,
    data: Annotated[list[Path], typer.Option(
        "--data", "-d", help="recordings to run on: dataset folder(s) or .mcap files (labels not needed)")] = ...,
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="folder for one MCAP (+ Parquet and CSV) per recording")] = ...,
    model: Annotated[Optional[list[Path]], typer.Option(
        "--model", "-m", help="a model file from `compare fit` (repeatable)")] = None,
    train: Annotated[Optional[list[Path]], typer.Option(
        "--train", "-t", help="training recordings for the named detectors")] = None,
    param: Annotated[Optional[list[str]], typer.Option(
        "--param", "-p", help="DETECTOR.NAME=VALUE for a named detector")] = None,
    resample: Annotated[bool, typer.Option(
        "--resample", help="convert recordings whose rate differs from a detector's")] = False,
    tables: Annotated[bool, typer.Option(
        "--tables/--no-tables", help="also write <name>.parquet and <name>.csv")] = True,
    dynamics: Annotated[Optional[Path], typer.Option("--dynamics", help=DYNAMICS_HELP)] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite existing output files")] = False,
) -> None:
    """Run detectors on recordings and write their decisions: MCAP for Foxglove, Parquet/CSV for pandas."""
    from contactbench.compare import registry
    from contactbench.compare.detect import write_detections
    from contactbench.compare.evaluate import conform_rate
    from contactbench.compare.models import load_model
    from contactbench.data.dataset import load_recordings

    named = list(detectors or [])
    if not named and not model:
        raise ContactbenchError("give detector names (with --train) or --model files")
    if named and not train:
        raise ContactbenchError(f"--train: needed to fit {', '.join(named)} (or give --model files from `compare fit`)")
    params: dict[str, dict[str, Any]] = {}
    for key, value in _parse_params(param).items():
        name, dot, field = key.partition(".")
        if not dot or name not in named:
            raise ContactbenchError(f"--param {key}: expected DETECTOR.NAME=VALUE for a named detector")
        params.setdefault(name, {})[field] = value
    for name, value in _run_dynamics(named, dynamics).items():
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
                               progress=lambda items: _progress(items, "detecting"))
    typer.echo(f"{out}: {len(written)} files for {len(recordings)} recordings x {len(fitted)} detectors "
               f"(topics /contactbench/detections/<detector>)")


@app.command()
@_user_errors
def label(
    recording: Annotated[Path, typer.Argument(help="an .mcap recording")],
    intervals: Annotated[Path, typer.Option(help="CSV with columns start_s, end_s, gesture (ST, P, G, DT or 1..4)")],
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="labelled copy (default: replace the recording, with --force)")] = None,
    absolute: Annotated[bool, typer.Option(
        "--absolute", help="stamps are absolute (epoch) seconds, not seconds from the start")] = False,
    force: Annotated[bool, typer.Option("--force", help="overwrite the output (or the recording itself)")] = False,
) -> None:
    """Write contact and gesture labels into a recording from a CSV of touch intervals."""
    from contactbench.data.labels import apply_intervals, read_intervals
    from contactbench.data.mcap_io import read_mcap, write_mcap

    target = out or recording
    if target.exists() and not force:
        raise ContactbenchError(f"{target}: already exists (give --out NEW.mcap, or --force to relabel in place)")
    source = read_mcap(recording)
    labelled = apply_intervals(source, read_intervals(intervals), absolute=absolute)
    write_mcap(labelled, target, force=True)
    events = labelled.label_summary()
    typer.echo(f"{target}: {events['contact_events']} contact events, {events['contact_samples']} samples in contact")


@app.command("foxglove-layout")
@_user_errors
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


def _split_by_pose(recordings, train_poses, test_poses):
    overlap = set(train_poses) & set(test_poses)
    if overlap:
        raise ContactbenchError(f"pose(s) {', '.join(sorted(overlap))} in both --train-poses and --test-poses")
    train = [r for r in recordings if r.meta.pose in train_poses]
    test = [r for r in recordings if r.meta.pose in test_poses and r.has_labels]
    for label, chosen, wanted in (("--train-poses", train, train_poses), ("--test-poses", test, test_poses)):
        if not chosen:
            found = sorted({str(r.meta.pose) for r in recordings})
            raise ContactbenchError(
                f"{label} {','.join(wanted)}: no such recordings (poses present: {', '.join(found)})")
    return train, test


def _read_config(path: Path) -> tuple[str | None, dict[str, Any]]:
    """(detector name, [params]) of a TOML config as `compare tune` writes it (`compare.options.read_config`)."""
    from contactbench.compare.options import read_config

    return read_config(path)


def _load_config(path: Path | None, detector: str) -> dict[str, Any]:
    """The [params] of a config for ``detector`` (empty without a file)."""
    if path is None:
        return {}
    named, params = _read_config(path)
    if named is not None and named != detector:
        raise ContactbenchError(f"{path}: configures detector {named!r}, not {detector!r}")
    return params


CONTACT_COLUMNS = {
    "acc_pct": "ACC %", "dfr_pct": "DFR %", "event_recall_pct": "recall %", "far_pct": "FAR %", "dd_ms": "DD ms",
    "rd_ms": "RD ms",
    "missed_onsets": "missed", "onsets": "onsets", "false_alarms_per_min": "FA/min",
}


def _print_contact_table(detector: str, results, summary) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{detector}: contact metrics, A = {summary['allowable_delay_s'] * 1000:.0f} ms")
    table.add_column("recording")
    for title in CONTACT_COLUMNS.values():
        table.add_column(title, justify="right")
    for result in results:
        row = result.contact.summary()
        table.add_row(result.name, *(_fmt(row[c]) for c in CONTACT_COLUMNS))
    for label in ("macro", "pooled"):
        row = summary["contact"][label]
        table.add_row(f"[bold]{label}[/bold]", *(_fmt(row[c]) for c in CONTACT_COLUMNS))
    console = Console(width=max(100, _stderr_console().width))
    console.print(table)
    if "gesture" in summary:
        for label in ("macro", "pooled"):
            row = summary["gesture"][label]
            parts = ", ".join(f"{k.removeprefix('gesture_').removesuffix('_pct')} {_fmt(v)} %" for k, v in row.items())
            console.print(f"gesture ({label}): {parts}")
    if "isolation" in summary:
        row = summary["isolation"]["pooled"]
        per_link = ", ".join(f"link {k.removeprefix('isolation_link').removesuffix('_pct')} {_fmt(v)} %"
                             for k, v in row.items() if k.startswith("isolation_link"))
        console.print(f"isolation (pooled, per touch): {_fmt(row['isolation_acc_pct'])} % of "
                      f"{sum(map(sum, summary['isolation']['confusion']))} isolated touches named on the right body "
                      f"({per_link}); {row['isolation_events_missed']} touches not isolated")
        if row.get("isolation_unseen_touches"):
            console.print(f"isolation on the bodies the detector could name: {_fmt(row['isolation_seen_acc_pct'])} %; "
                          f"{row['isolation_unseen_touches']} touches on bodies its training side never touched")
        console.print(f"isolation confusion (rows true body 1-9, columns named): "
                      f"{[row[1:9] for row in summary['isolation']['confusion'][1:9]]}")
    if "localisation" in summary:
        row = summary["localisation"]
        console.print(f"localisation (simulated touches): contact point {_fmt(row['point_error_median_cm'])} cm "
                      f"median, {_fmt(row['point_error_p90_cm'])} cm p90 over {row['point_error_touches']} touches "
                      f"named on their body; force direction {_fmt(row['direction_error_median_deg'])} deg median, "
                      f"{_fmt(row['direction_error_p90_deg'])} deg p90")


def _dynamics(detector: str, path: Path | None) -> dict[str, str]:
    from contactbench.compare.identify import dynamics_params

    return dynamics_params(detector, path)


def _run_dynamics(names: list[str], path: Path | None) -> dict[str, dict[str, str]]:
    from contactbench.compare.identify import run_dynamics_params

    return run_dynamics_params(names, path) if names else {}


@app.command()
@_user_errors
def identify(
    data: Annotated[list[Path], typer.Argument(help="contact-free recordings with motion: Gaz log folders, "
                                                    "dataset folders, .mcap files, bags")],
    out: Annotated[Path, typer.Option("--out", "-o", help="identified-dynamics file to write (JSON)")],
    validate: Annotated[float, typer.Option(help="held-back fraction at the end of every recording")] = 0.3,
    max_samples: Annotated[int, typer.Option(help="samples the fit uses (subsampled evenly)")] = 6000,
    cutoff: Annotated[Optional[float], typer.Option(
        help="zero-phase low-pass of velocity and torque, Hz (default 10: the fit; validation always at 20)")] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out and --json")] = False,
) -> None:
    """Identify the robot's dynamics (base parameters, feasible links, payload, friction) from free motion."""
    from contactbench.compare.identify import run_identify, table_lines
    from contactbench.data.atomic import write_json

    _check_number("--validate", validate, minimum=0.0, maximum=0.9)
    from contactbench.data.resample import RATE_BOUNDS

    if cutoff is not None:  # at most the Nyquist frequency of any rate read
        _check_number("--cutoff", cutoff, minimum=0.0, maximum=RATE_BOUNDS[1] / 2, strict=True)
    if max_samples < 100:
        raise ContactbenchError(f"--max-samples {max_samples}: must be at least 100")
    _check_output_file("--json", json_out, force)
    result, elapsed = run_identify(data, out, validate=validate, max_samples=max_samples, cutoff=cutoff, force=force)
    figures = result.figures
    typer.echo(f"identified {', '.join(result.dynamics.sources)}: base parameters {figures['rank']} of "
               f"{figures['n_parameters']}, regressor condition number {figures['condition_number']:.1f}, "
               f"{figures['fit_samples']} samples, friction {', '.join(result.dynamics.friction.kinds)}")
    payload = result.dynamics.payload
    typer.echo(f"payload on the last link over the nominal: {payload['kg']:+.3f} kg")
    for line in table_lines(result):
        typer.echo(line)
    if json_out is not None:
        write_json(json_out, {"out": str(out), "sha256": result.dynamics.sha256, "wall_s": elapsed, **figures},
                   force=force)
    typer.echo(f"wrote {out} ({elapsed:.1f} s)")


def main() -> None:
    """Console-script entry point (``compare``, or ``contactbench`` where ImageMagick owns ``compare``)."""
    name = Path(sys.argv[0]).name
    app(prog_name=name if name in ("compare", "contactbench") else "compare")


if __name__ == "__main__":
    sys.exit(main())
