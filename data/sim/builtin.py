"""The built-in simulated dataset every command falls back to.

`DatasetSpec` says what a simulated dataset holds; `generate_dataset` writes it
(MCAP files plus ``dataset.json``) deterministically from its seed, and
`default_dataset` returns the cached default one, generating it once.

Default contents, per pose (the Panda's 4 poses of the robot table): for each gesture ST,
P and G, 5 recordings of 10 touches each, so that the 50 touches of a gesture cover
every one of the 10 sites x 5 directions once, in a seeded random order; 2 recordings
of 10 touches per gesture while the arm moves (``-move-01`` rest-to-rest, ``-move-02``
continuous; peak joint speeds up to 1 rad/s); plus one free-motion recording (no
contact). All recordings of a dataset share one "true"
plant: the same robot, perturbed once from the nominal model by the seed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.data.atomic import atomic_folder
from contactbench.data.cache import cache_root
from contactbench.data.dataset import Dataset, DatasetEntry
from contactbench.data.errors import ContactbenchError
from contactbench.data.params import SEED, check_values, number
from contactbench.data.recording import safe_name
from contactbench.data.robots import ROBOTS, RobotSpec
from contactbench.data.sim.plant import SimulationConfig, simulate
from contactbench.data.sim.scenarios import (
    exciting_scenario,
    free_motion_scenario,
    gesture_scenario,
    moving_gesture_scenario,
)
from contactbench.data.sim.sensors import SIMULATOR_VERSION
from contactbench.data.sim.touches import DIRECTIONS, GestureRanges, touch_sites

#: Motion of the moving recordings, in turn: quintic moves with rests, and continuous sums of sines.
MOTION_STYLES = ("rest-to-rest", "continuous")
#: Most touches in one simulated recording (about 2.5 s each with the pause after it: 200 last about 8 min).
MAX_TOUCHES_PER_RECORDING = 200
#: Most simulated recordings per gesture type and pose (and free-motion recordings per pose).
MAX_RECORDINGS_PER_GESTURE = 1000


@dataclass(frozen=True)
class DatasetSpec:
    """What a simulated dataset holds.

    Parameters
    ----------
    seed : int
        Seeds the plant and every recording.
    robot : str
        Robot table name (`contactbench.data.robots.ROBOTS`).
    poses : tuple of str, optional
        Keys of the robot's poses (default: all of them).
    gestures : tuple of str
        Gesture types (ST, DT, P, G); one type per recording, as in Song et al. 2025.
    recordings_per_gesture : int
        Recordings per gesture type and pose.
    touches_per_recording : int
    free_motion_recordings : int
        Free-motion (no contact) recordings per pose.
    moving_recordings_per_gesture : int
        Recordings per gesture type and pose in which the arm moves while touched
        (``pose<p>-<G>-move-<k>``), alternately rest-to-rest and continuous motion.
    links : tuple of int, optional
        Touched bodies, 1..n and n + 1 for the hand (default: the robot table's touch sites,
        the Panda's link 7 and hand).
    config : SimulationConfig
    ranges : GestureRanges
    prefix : str
        Starts every recording name (so that datasets of several specs combine, see
        `contactbench.data.dataset.combine_datasets`).
    extra_poses : tuple of (str, tuple of float)
        Poses beside the robot table's, by name and joint angles (rad); name them in
        ``poses`` to simulate them (e.g. `workspace_poses`).
    exciting_recordings : int
        Contact-free recordings of an optimised exciting trajectory (`contactbench.data.excitation`,
        default settings), ``pose<p>-exciting-<k>``, each starting from the poses in turn (the identification's
        data; none in the built-in dataset).
    """

    seed: int = 0
    robot: str = "panda"
    poses: tuple[str, ...] | None = None
    gestures: tuple[str, ...] = ("ST", "P", "G")
    recordings_per_gesture: int = 5
    touches_per_recording: int = 10
    free_motion_recordings: int = 1
    moving_recordings_per_gesture: int = 2
    links: tuple[int, ...] | None = None
    config: SimulationConfig = field(default_factory=SimulationConfig)
    ranges: GestureRanges = field(default_factory=GestureRanges)
    prefix: str = ""
    extra_poses: tuple[tuple[str, tuple[float, ...]], ...] = ()
    exciting_recordings: int = 0

    def __post_init__(self) -> None:
        check_values({"seed": self.seed}, {"seed": SEED}, error=ContactbenchError)
        check_values({"exciting_recordings": self.exciting_recordings},
                     {"exciting_recordings": number(0, MAX_RECORDINGS_PER_GESTURE, integer=True)},
                     error=ContactbenchError)
        if self.robot not in ROBOTS or ROBOTS[self.robot].sim is None:
            known = [name for name, spec in ROBOTS.items() if spec.sim is not None]
            raise ContactbenchError(f"robot {self.robot!r}: the simulator knows {', '.join(known)}")
        if self.prefix and (self.prefix != safe_name(self.prefix) or "/" in self.prefix):
            raise ContactbenchError(f"prefix {self.prefix[:40]!r}: must be a plain name part")
        table = ROBOTS[self.robot]
        for name, q in self.extra_poses:
            if name in table.poses or not name or name != safe_name(name):
                raise ContactbenchError(f"extra pose {name!r}: a plain name not among {self.robot}'s own poses")
            q = np.asarray(q, dtype=float)
            if q.shape != (table.n_joints,) or not np.all(np.isfinite(q)) \
                    or np.any(q < np.asarray(table.lower)) or np.any(q > np.asarray(table.upper)):
                raise ContactbenchError(
                    f"extra pose {name!r}: needs {table.n_joints} finite angles within the joint limits"
                )
        poses = self.robot_spec.poses
        if self.poses is None:
            object.__setattr__(self, "poses", tuple(poses))
        unknown = [p for p in self.poses if p not in poses]
        if unknown:
            raise ContactbenchError(f"unknown pose(s) {', '.join(unknown)} of {self.robot} (known: {', '.join(poses)})")
        if self.links is not None:
            hand = self.robot_spec.hand_link
            bad = [link for link in self.links if not 1 <= link <= hand]
            if bad:
                raise ContactbenchError(f"no body {bad[0]} on {self.robot} (1..{hand - 1} links, {hand} the hand)")
        bad = [g for g in self.gestures if g not in ("ST", "DT", "P", "G")]
        if bad:
            raise ContactbenchError(f"unknown gesture(s) {', '.join(bad)} (ST, DT, P, G)")

    @property
    def robot_spec(self) -> RobotSpec:
        """The robot table entry of this dataset's robot, with the extra poses added."""
        table = ROBOTS[self.robot]
        if not self.extra_poses:
            return table
        return dataclasses.replace(table, poses={**table.poses, **{name: tuple(q) for name, q in self.extra_poses}})

    def key(self) -> str:
        """A short hash of everything that shapes the data (spec and simulator version)."""
        spec = _without_defaults(asdict(self), ("prefix", "extra_poses", "exciting_recordings"))
        text = json.dumps({"spec": spec, "version": SIMULATOR_VERSION}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def jobs(self) -> list[dict[str, Any]]:
        """One job per recording, each with its own seed (order-independent)."""
        sites = touch_sites(self.robot_spec, self.links)
        combos = [(site, direction) for site in sites for direction in DIRECTIONS]
        per = self.touches_per_recording
        # (kind, recordings per gesture, name infix, seed tags of the site order and of the recording)
        kinds = (("gestures", self.recordings_per_gesture, "", 1, 2),
                 ("moving", self.moving_recordings_per_gesture, "move-", 4, 5))
        jobs = []
        for p_index, pose in enumerate(self.poses):
            for kind, count, infix, order_tag, seed_tag in kinds:
                for g_index, gesture in enumerate(self.gestures):
                    order = np.random.default_rng([self.seed, p_index, g_index, order_tag]).permutation(len(combos))
                    for r in range(count):
                        picks = [combos[order[(r * per + i) % len(combos)]] for i in range(per)]
                        job = {
                            "name": f"{self.prefix}pose{pose}-{gesture}-{infix}{r + 1:02d}",
                            "pose": pose,
                            "kind": kind,
                            "plan": [(gesture, site, direction) for site, direction in picks],
                            "seed": [self.seed, p_index, g_index, r, seed_tag],
                        }
                        if kind == "moving":
                            job["style"] = MOTION_STYLES[r % len(MOTION_STYLES)]
                        jobs.append(job)
            for r in range(self.free_motion_recordings):
                jobs.append({
                    "name": f"{self.prefix}pose{pose}-free-{r + 1:02d}", "pose": pose, "kind": "free",
                    "seed": [self.seed, p_index, 99, r, 3],
                })
        for r in range(self.exciting_recordings):
            pose = self.poses[r % len(self.poses)]
            jobs.append({
                "name": f"{self.prefix}pose{pose}-exciting-{r + 1:02d}", "pose": pose, "kind": "exciting",
                "seed": [self.seed, 98, r, 6],
                "trajectory_seed": int(np.random.SeedSequence([self.seed, 98, r]).generate_state(1)[0]),
            })
        return jobs


def _without_defaults(spec: dict[str, Any], later: tuple[str, ...]) -> dict[str, Any]:
    """A spec's fields less those added later and left at their default (the ``later`` top-level fields when
    empty, the config's touch surface when ``"primitive"``): older datasets keep their key and files."""
    for name in later:
        if not spec[name]:
            del spec[name]
    if spec["config"].get("touch_surface") == "primitive":
        del spec["config"]["touch_surface"]
    return spec


WORKSPACE_MARGIN = 0.1  # of each joint's range kept clear of its limits
WORKSPACE_FLOOR = 0.15  # m: every joint origin after the shoulder stays this far above the base plane
WORKSPACE_GRAVITY_SHARE = 0.7  # of each joint's torque limit the gravity torque may take


def workspace_poses(
    robot: str, count: int, seed: int = 0, *, prefix: str = "r", around: dict[str, tuple[float, ...]] | None = None,
    radius: tuple[float, float] = (0.2, 1.6),
) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """Seeded random poses of a robot's workspace, named ``<prefix>01``, ``<prefix>02``, ...

    Joint angles are drawn uniformly inside the limits less `WORKSPACE_MARGIN` of each range
    or, with ``around``, at a joint-space distance from ``radius[0]`` to ``radius[1]`` rad
    (evenly spread over the poses) in a random direction from those poses in turn. A pose is
    kept when every joint origin from the third on lies `WORKSPACE_FLOOR` above the base
    plane (the arm clear of its table) and the gravity torque stays within
    `WORKSPACE_GRAVITY_SHARE` of the torque limits.
    """
    import pinocchio as pin

    from contactbench.data.robot import RobotModel

    if not 1 <= count <= 99:
        raise ContactbenchError(f"workspace poses: {count} asked, 1..99 allowed")
    table = ROBOTS[robot]
    model = RobotModel.for_robot(robot, hand=True)
    data = model.create_data()
    lower, upper = np.asarray(table.lower), np.asarray(table.upper)
    span = upper - lower
    low, high = lower + WORKSPACE_MARGIN * span, upper - WORKSPACE_MARGIN * span
    limit = WORKSPACE_GRAVITY_SHARE * np.asarray(table.torque_limit)
    rng = np.random.default_rng([seed, 11])
    centres = [np.asarray(q, dtype=float) for q in (around or {}).values()]
    radii = np.linspace(radius[0], radius[1], count)
    poses = []
    for _ in range(10000 * count):
        if centres:
            k = len(poses)
            step = rng.normal(size=len(low))
            q = centres[k % len(centres)] + radii[k] * step / np.linalg.norm(step)
            if np.any(q < low) or np.any(q > high):
                continue
        else:
            q = rng.uniform(low, high)
        pin.forwardKinematics(model.model, data, q)
        heights = [data.oMi[j].translation[2] for j in range(3, model.model.njoints)]
        if min(heights) > WORKSPACE_FLOOR and np.all(np.abs(model.gravity(q, data)) < limit):
            poses.append((f"{prefix}{len(poses) + 1:02d}", tuple(round(float(v), 4) for v in q)))
            if len(poses) == count:
                return tuple(poses)
    raise ContactbenchError(f"workspace poses: found {len(poses)} of {count} clear poses of {robot}")


def dataset_models(spec: DatasetSpec):
    """Nominal model (the robot's own) and the dataset's true plant."""
    from contactbench.data.robot import RobotModel

    nominal = RobotModel.for_robot(spec.robot, hand=True)
    payload = spec.config.payload_error_kg
    base = RobotModel.for_robot(spec.robot, hand=True, payload_kg=payload) if payload else nominal
    config = spec.config
    plant = base.perturbed(
        np.random.default_rng([spec.seed, 7]), mass=config.mass_spread, com=config.com_spread,
        inertia=config.inertia_spread, friction=config.friction_spread,
    )
    return nominal, plant


def simulate_job(spec: DatasetSpec, job: dict[str, Any], models=None):
    """Simulate one recording of a dataset spec."""
    nominal, plant = models or dataset_models(spec)
    rng = np.random.default_rng(job["seed"])
    robot = spec.robot_spec
    if job["kind"] == "free":
        scenario = free_motion_scenario(job["name"], robot, job["pose"], rng)
    elif job["kind"] == "exciting":
        from contactbench.data.excitation import excitation_bounds, optimise_trajectory

        excitation = optimise_trajectory(nominal, robot.poses[job["pose"]], excitation_bounds(spec.robot),
                                         seed=job["trajectory_seed"])
        scenario = exciting_scenario(job["name"], robot, job["pose"], excitation.trajectory)
    elif job["kind"] == "moving":
        scenario = moving_gesture_scenario(job["name"], robot, job["pose"], rng, job["plan"], spec.ranges,
                                           style=job["style"])
    else:
        scenario = gesture_scenario(job["name"], robot, job["pose"], rng, job["plan"], spec.ranges)
    scenario.trial = job["name"]
    scenario.seed = spec.seed
    return simulate(scenario, robot, nominal, plant, spec.config, rng)


def _write_job(spec: DatasetSpec, job: dict[str, Any], folder: str) -> dict[str, Any]:
    from contactbench.data.mcap_io import write_mcap

    recording = simulate_job(spec, job)
    file = f"{job['name']}.mcap"
    write_mcap(recording, Path(folder) / file, force=True)
    return asdict(DatasetEntry.describe(recording, file))


def generate_dataset(
    out: str | os.PathLike, spec: DatasetSpec = DatasetSpec(), *, n_jobs: int = 1, force: bool = False,
    progress: Callable[[Iterable], Iterable] | None = None,
) -> Dataset:
    """Simulate a whole dataset into ``out`` (built in a temporary folder, then renamed).

    Parameters
    ----------
    out : path-like
        Target folder; an existing one is only replaced with ``force=True``.
    n_jobs : int
        Parallel worker processes (joblib); results do not depend on it.
    progress : callable, optional
        Wraps the iterable of finished recordings (e.g. a progress bar).
    """
    from joblib import Parallel, delayed

    with atomic_folder(out, force=force) as staging:
        jobs = spec.jobs()
        runner = Parallel(n_jobs=n_jobs, return_as="generator")
        results = runner(delayed(_write_job)(spec, job, str(staging)) for job in jobs)
        entries = [DatasetEntry(**entry) for entry in (progress(results) if progress else results)]
        dataset = Dataset(root=staging, entries=entries)
        dataset.save_index()
        written = _without_defaults(asdict(spec), ("exciting_recordings",))
        (staging / "simulation.json").write_text(json.dumps({
            "spec": written, "key": spec.key(), "simulator_version": SIMULATOR_VERSION,
        }, indent=2) + "\n")
    return Dataset.open(out)


def default_dataset_path(spec: DatasetSpec = DatasetSpec()) -> Path:
    """Cache folder of a spec's dataset (named by its key, so a changed simulator regenerates)."""
    return cache_root() / f"sim-{spec.key()}"


def default_dataset(
    spec: DatasetSpec = DatasetSpec(), *, n_jobs: int = 2, progress: Callable[[Iterable], Iterable] | None = None,
) -> Dataset:
    """The built-in dataset, generated once into the cache when missing."""
    path = default_dataset_path(spec)
    if not (path / "dataset.json").is_file():
        generate_dataset(path, spec, n_jobs=n_jobs, force=path.exists(), progress=progress)
    return Dataset.open(path)
