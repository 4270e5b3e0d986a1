"""Commands that make, read and label recordings: ``import``, ``inspect``, ``simulate``, ``label``, ``excite``,
``identify``.

Their numeric options are held by `compare.options.option_constraints`, checked before a command runs.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from contactbench.compare.commands._common import (
    check_output_files,
    command,
    csv,
    progress,
    progress_n,
)
from contactbench.data.errors import ContactbenchError


@command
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

    if urdf is not None and not urdf.is_file():
        raise ContactbenchError(f"--urdf {urdf}: no such file")
    options = BagOptions(namespace=namespace, robot=robot, urdf=str(urdf) if urdf else None, hand=hand,
                         payload_kg=payload, pose=pose, trial=trial, max_gap=max_gap)
    dataset = import_sources(sources, out, force=force, progress=lambda items: progress(items, "importing"),
                             bag_options=options, rate=rate)
    size = sum(dataset.path(e).stat().st_size for e in dataset.entries)
    typer.echo(f"{out}: {len(dataset)} recordings, {size / 1e6:.2f} MB, index {out / 'dataset.json'}")


@command
def inspect(file: Annotated[Path, typer.Argument(help="an MCAP recording (or a paper CSV / Gaz log folder)")]) -> None:
    """Print duration, rate, joints, topics, label counts and contact events of a recording."""
    from contactbench.data.describe import describe

    typer.echo(describe(file))


@command
def simulate(
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="dataset folder (default: the built-in dataset's cache folder)")] = None,
    seed: Annotated[int, typer.Option(help="seeds the plant and every recording (0 to 2**32 - 1)")] = 0,
    robot: Annotated[str, typer.Option(help="robot of the table: panda, fr3, kinova-jaco2")] = "panda",
    poses: Annotated[Optional[str], typer.Option(help="comma-separated pose ids (default: all of the robot's)")] = None,
    gestures: Annotated[Optional[str], typer.Option(
        help="comma-separated gestures among ST,DT,P,G (default ST,P,G)")] = None,
    recordings_per_gesture: Annotated[int, typer.Option(help="recordings per gesture and pose")] = 5,
    touches_per_recording: Annotated[int, typer.Option(help="touches in each recording")] = 10,
    free_motion: Annotated[int, typer.Option(help="free-motion recordings per pose")] = 1,
    exciting: Annotated[int, typer.Option(
        help="contact-free recordings of an optimised exciting trajectory (compare excite's defaults), from the "
        "poses in turn: the data for compare identify")] = 0,
    links: Annotated[Optional[str], typer.Option(
        help="touched bodies, comma-separated: 1..n links, n + 1 the hand (Panda: 7, 8 by default)")] = None,
    fs: Annotated[float, typer.Option(help="recording rate in Hz: 200 or 1000")] = 200.0,
    touch_surface: Annotated[str, typer.Option(
        help="where touches land: primitive (the robot table's cylinder around each body's axis, as the built-in "
        "dataset) or mesh (the collision mesh, where the push's line enters it: for scoring localisation)")
    ] = "primitive",
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="parallel processes")] = 2,
    force: Annotated[bool, typer.Option("--force", help="replace an existing dataset folder")] = False,
) -> None:
    """Simulate labelled recordings (the defaults build the built-in dataset)."""
    from contactbench.data.sim.builtin import DatasetSpec, default_dataset_path, generate_dataset
    from contactbench.data.sim.plant import SimulationConfig

    spec_args: dict[str, Any] = dict(
        seed=seed, robot=robot, recordings_per_gesture=recordings_per_gesture,
        touches_per_recording=touches_per_recording, free_motion_recordings=free_motion,
        exciting_recordings=exciting, config=SimulationConfig(fs_record=fs, touch_surface=touch_surface),
    )
    if poses:
        spec_args["poses"] = csv(poses)
    if gestures:
        spec_args["gestures"] = csv(gestures)
    if links:
        numbers = csv(links) or ()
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
        progress=lambda items: progress_n(items, len(spec.jobs()), "simulating"),
    )
    size = sum(dataset.path(e).stat().st_size for e in dataset.entries)
    samples = sum(e.n_samples for e in dataset.entries)
    typer.echo(
        f"{target}: {len(dataset)} recordings, {samples} samples, {size / 1e6:.1f} MB "
        f"in {time.perf_counter() - start:.1f} s"
    )


@command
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


@command
def excite(
    out: Annotated[Path, typer.Option("--out", "-o", help="CSV to write: t_s, then q, dq, ddq of every joint")],
    robot: Annotated[str, typer.Option(help="robot of the table: panda, fr3, kinova-jaco2")] = "panda",
    start: Annotated[Optional[str], typer.Option(
        help="rest configuration: a pose id of the robot table or comma-separated angles in rad (default: its "
        "first pose)")] = None,
    seed: Annotated[int, typer.Option(help="seeds the random start of the optimisation (0 to 2**32 - 1)")] = 0,
    harmonics: Annotated[int, typer.Option(help="harmonics per joint")] = 5,
    base_frequency: Annotated[float, typer.Option(help="base frequency, Hz (the period is its inverse)")] = 0.1,
    periods: Annotated[int, typer.Option(help="whole periods to write")] = 2,
    velocity_share: Annotated[float, typer.Option(help="share of each joint's velocity limit allowed")] = 0.5,
    acceleration: Annotated[float, typer.Option(help="acceleration bound of every joint, rad/s^2")] = 3.0,
    margin: Annotated[float, typer.Option(help="share of each joint's range kept clear of its limits")] = 0.1,
    floor: Annotated[float, typer.Option(
        help="height above the base plane every joint origin from the third on keeps, m")] = 0.15,
    rate: Annotated[float, typer.Option(help="samples per second of the CSV")] = 1000.0,
    json_out: Annotated[Optional[Path], typer.Option(
        "--json", help="also write the Fourier coefficients and figures to this JSON file")] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out and --json")] = False,
) -> None:
    """Optimise an exciting trajectory for compare identify: a Fourier series per joint, minimum regressor
    condition number within the joint limits and the velocity and acceleration bounds, at rest at its start."""
    import numpy as np

    from contactbench.data.atomic import atomic_outputs, write_json
    from contactbench.data.excitation import MAX_SAMPLES, excitation_bounds, optimise_trajectory
    from contactbench.data.robot import RobotModel
    from contactbench.data.robots import robot_spec

    check_output_files({"--out": out, "--json": json_out}, force)
    samples = int(periods / base_frequency * rate) + 1
    if samples > MAX_SAMPLES:
        raise ContactbenchError(f"--periods {periods} of 1/--base-frequency {base_frequency:g} s at --rate {rate:g} "
                                f"Hz: {samples:,} samples, more than the {MAX_SAMPLES:,} one CSV may hold; fewer "
                                "periods or a lower rate")
    table = robot_spec(robot)
    if start is None or start in table.poses:
        q0 = np.asarray(table.poses[start] if start else next(iter(table.poses.values())), dtype=float)
    else:
        try:
            q0 = np.array([float(v) for v in csv(start) or ()])
        except ValueError:
            q0 = np.empty(0)
        if q0.size != table.n_joints:
            raise ContactbenchError(f"--start {start[:40]!r}: neither a pose of {robot} ({', '.join(table.poses)}) "
                                    f"nor {table.n_joints} comma-separated angles in rad")
    model = RobotModel.for_robot(robot, hand=table.hand)
    bounds = excitation_bounds(robot, velocity_share=velocity_share, acceleration=acceleration, margin=margin,
                               floor=floor)
    result = optimise_trajectory(model, q0, bounds, base_frequency=base_frequency, harmonics=harmonics,
                                 periods=periods, seed=seed)
    trajectory = result.trajectory
    t = np.arange(0.0, trajectory.duration + 0.5 / rate, 1.0 / rate)
    q, dq, ddq = trajectory.evaluate(t)
    names = [f"{kind}{j + 1}" for kind in ("q", "dq", "ddq") for j in range(model.n_joints)]
    peak = {"speed_rad_s": np.abs(dq).max(axis=0).tolist(), "acceleration_rad_s2": np.abs(ddq).max(axis=0).tolist(),
            "q_min_rad": q.min(axis=0).tolist(), "q_max_rad": q.max(axis=0).tolist()}
    with atomic_outputs([out] if json_out is None else [out, json_out], force=force) as staged:  # both or neither
        np.savetxt(staged[0], np.column_stack([t, q, dq, ddq]), delimiter=",", fmt="%.9g",
                   header=",".join(["t_s", *names]), comments="")
        if json_out is not None:
            write_json(staged[1], {"robot": robot, "seed": seed, "condition_number": result.condition,
                                   "random_start_condition_number": result.start_condition, **trajectory.as_dict(),
                                   "bounds": {"lower_rad": bounds.lower.tolist(), "upper_rad": bounds.upper.tolist(),
                                              "velocity_rad_s": bounds.velocity.tolist(),
                                              "acceleration_rad_s2": bounds.acceleration.tolist(), "floor_m": floor},
                                   "peaks": peak})
    typer.echo(f"exciting trajectory for {robot}: {trajectory.duration:.3g} s ({periods} x "
               f"{1 / base_frequency:.3g} s), regressor condition number {result.start_condition:.1f} (random "
               f"start) -> {result.condition:.1f} in {result.seconds:.1f} s ({result.iterations} iterations)")
    typer.echo("peak speed rad/s " + " ".join(f"{v:.2f}" for v in peak["speed_rad_s"]) + "; peak acceleration "
               "rad/s^2 " + " ".join(f"{v:.2f}" for v in peak["acceleration_rad_s2"]))
    typer.echo(f"wrote {out}: start at rest at q(0), run it whole, record q, dq, tau_J and give the recording to "
               "compare identify")


@command
def identify(
    data: Annotated[list[Path], typer.Argument(help="contact-free recordings with motion: Gaz log folders, "
                                                    "dataset folders, .mcap files, bags")],
    out: Annotated[Path, typer.Option("--out", "-o", help="identified-dynamics file to write (JSON)")],
    validate: Annotated[float, typer.Option(help="held-back fraction at the end of every recording")] = 0.3,
    max_samples: Annotated[int, typer.Option(help="samples the fit uses (subsampled evenly)")] = 6000,
    cutoff: Annotated[Optional[float], typer.Option(
        help=("zero-phase low-pass of velocity and torque for the fit, Hz (default 10; the validation figures "
              "always at 20)"))] = None,
    friction_basis: Annotated[str, typer.Option(
        help=("friction columns per joint in the base-parameter fit: coulomb-viscous, sigmoid (plus the friction "
              "table's sigmoid shape) or auto (per joint the lower error on the fitting part's last fifth)"))] = "auto",
    json_out: Annotated[Optional[Path], typer.Option("--json", help="also write the figures to this JSON file")] = None,
    force: Annotated[bool, typer.Option("--force", help="overwrite --out and --json")] = False,
) -> None:
    """Identify the robot's dynamics (base parameters, feasible links, payload, friction) from free motion."""
    from contactbench.compare.identify import run_identify, table_lines
    from contactbench.data.atomic import write_json

    check_output_files({"--out": out, "--json": json_out}, force)
    result, elapsed = run_identify(data, out, validate=validate, max_samples=max_samples, cutoff=cutoff,
                                   friction_basis=friction_basis, force=force)
    figures = result.figures
    typer.echo(f"identified {', '.join(result.dynamics.sources)}: base parameters {figures['rank']} of "
               f"{figures['n_parameters']}, regressor condition number {figures['condition_number']:.1f}, "
               f"{figures['fit_samples']} samples, friction {', '.join(result.dynamics.friction.kinds)}; "
               f"fit's friction basis {', '.join(figures['friction_basis'])}")
    payload = result.dynamics.payload
    typer.echo(f"payload on the last link over the nominal: {payload['kg']:+.3f} kg")
    for line in table_lines(result):
        typer.echo(line)
    if json_out is not None:
        write_json(json_out, {"out": str(out), "sha256": result.dynamics.sha256, "wall_s": elapsed, **figures},
                   force=force)
    typer.echo(f"wrote {out} ({elapsed:.1f} s)")
