"""Exciting trajectories (data.excitation) and the simulator's recordings of them."""

import numpy as np
import pytest

from contactbench.data.excitation import (
    ExcitationError,
    excitation_bounds,
    limit_violations,
    optimise_trajectory,
    random_trajectory,
    trajectory_condition,
)
from contactbench.data.robot import RobotModel
from contactbench.data.robots import ROBOTS

POSE1 = np.array(ROBOTS["panda"].poses["1"])


@pytest.fixture(scope="module")
def panda():
    return RobotModel.for_robot("panda", hand=True)


@pytest.fixture(scope="module")
def bounds():
    return excitation_bounds("panda")


@pytest.fixture(scope="module")
def optimised(panda, bounds):
    return optimise_trajectory(panda, POSE1, bounds, harmonics=4, periods=1, seed=3)


def test_the_optimised_trajectory_keeps_every_bound_and_rests_at_its_start(optimised, bounds, panda):
    trajectory = optimised.trajectory
    assert limit_violations(trajectory, bounds, panda) == []
    q, dq, ddq = trajectory.evaluate(np.array([0.0, trajectory.duration]))
    np.testing.assert_allclose(q, np.tile(POSE1, (2, 1)), atol=1e-9)
    np.testing.assert_allclose(dq, 0.0, atol=1e-9)
    np.testing.assert_allclose(ddq, 0.0, atol=1e-9)
    # it does move: some joint reaches at least half its speed bound
    t = np.arange(0.0, trajectory.duration, 0.01)
    assert np.max(np.abs(trajectory.evaluate(t)[1]) / bounds.velocity) > 0.5
    # the torque the nominal model needs stays within the robot's limits
    tau = np.array([panda.inverse_dynamics(*state) for state in zip(*trajectory.evaluate(t[::10]))])
    assert np.all(np.abs(tau) < np.asarray(ROBOTS["panda"].torque_limit))


def test_the_optimised_trajectory_is_better_conditioned_than_its_random_start(optimised, panda, bounds):
    start = random_trajectory(panda, POSE1, bounds, harmonics=4, periods=1, seed=3)
    assert limit_violations(start, bounds, panda) == []
    t = np.arange(0.0, 10.0, 0.05)
    before, after = (trajectory_condition(panda, *x.evaluate(t)) for x in (start, optimised.trajectory))
    assert after < 0.5 * before, (before, after)
    assert optimised.condition < optimised.start_condition
    # another seed starts from another series
    other = random_trajectory(panda, POSE1, bounds, harmonics=4, periods=1, seed=4)
    assert not np.allclose(other.a, start.a)


def test_the_floor_holds_between_the_points_it_is_imposed_on(panda, bounds):
    # from pose 4 with seed 1 the optimum dips under the floor between the points SLSQP imposes it on
    pose4 = np.array(ROBOTS["panda"].poses["4"])
    trajectory = optimise_trajectory(panda, pose4, bounds, harmonics=4, periods=1, seed=1).trajectory
    assert limit_violations(trajectory, bounds, panda) == []


@pytest.mark.parametrize("change, match", [
    ({"velocity_share": 0.0}, "exciting trajectory: velocity_share must be > 0, got 0"),
    ({"acceleration": float("nan")}, "acceleration must be finite"),
    ({"margin": 0.6}, "margin must be <= 0.45"),
    ({"harmonics": 1}, "harmonics must be >= 2"),
    ({"harmonics": 2.5}, "harmonics must be a whole number"),
    ({"base_frequency": 5.0}, "base_frequency must be <= 1"),
    ({"periods": 0}, "periods must be >= 1"),
    ({"start": np.zeros(7)}, "start joint 4 at 0.000 rad lies outside"),
    ({"start": np.zeros(6)}, "needs 7 finite joint angles"),
    ({"seed": -1}, "seed"),
])
def test_bad_settings_are_one_clear_error(panda, change, match):
    settings = {k: change.pop(k) for k in ("velocity_share", "acceleration", "margin") if k in change}
    with pytest.raises(ExcitationError, match=match) as error:
        optimise_trajectory(panda, change.pop("start", POSE1), excitation_bounds("panda", **settings),
                            max_iterations=1, **change)
    assert "\n" not in str(error.value)


def test_identification_from_an_exciting_recording_recovers_the_simulated_plant(optimised, panda):
    """A small case: a 12 s simulated recording of the optimised trajectory, the plant's links perturbed as the
    built-in dataset's, its friction a Coulomb + viscous law (the fit's own basis) and its sensors ideal (at the
    default sensors and Gaz friction the identifiable set needs a minute of motion and the sigmoid's shape,
    `benchmarks/identify_report.py`): every base parameter the fit calls identifiable (decided without the truth)
    lies within a third of the plant's perturbation of the nominal one."""
    from contactbench.data.identified import FrictionLaw, IdentifiedDynamics
    from contactbench.data.regressor import base_parameters, link_parameters
    from contactbench.data.sim.builtin import DatasetSpec, dataset_models
    from contactbench.data.sim.plant import SimulationConfig, simulate
    from contactbench.data.sim.scenarios import exciting_scenario
    from contactbench.observers.identification import (
        base_spread,
        identifiable,
        identify,
    )

    spec = DatasetSpec()
    nominal, perturbed = dataset_models(spec)
    friction = FrictionLaw.coulomb_viscous(np.linspace(0.6, 0.2, 7), np.linspace(0.2, 0.05, 7), np.zeros(7))
    plant = nominal.with_dynamics(IdentifiedDynamics("panda", True, link_parameters(perturbed), friction))
    robot = spec.robot_spec
    scenario = exciting_scenario("exciting", robot, "1", optimised.trajectory, lead=1.0)
    assert scenario.motion == "exciting" and scenario.duration == pytest.approx(12.0)
    recording = simulate(scenario, robot, nominal, plant, SimulationConfig.ideal(), np.random.default_rng(5))
    assert not np.any(recording.contact)
    result = identify([recording], validate=0.0, max_samples=3000, nominal=nominal)
    structure = base_parameters(nominal)
    B = structure.matrix(70)
    beta_true, beta_nominal = (B @ link_parameters(m).reshape(-1) for m in (plant, nominal))
    beta = B @ result.dynamics.inertias.reshape(-1)
    config = spec.config
    chosen = identifiable(result.figures["base_standard_errors"],
                          base_spread(nominal, structure, mass=config.mass_spread, com=config.com_spread,
                                      inertia=config.inertia_spread, draws=20))
    assert chosen.sum() >= 8, chosen.sum()
    ratio = np.abs(beta - beta_true)[chosen] / np.abs(beta_nominal - beta_true)[chosen]
    assert np.all(ratio < 1.0 / 3.0), ratio


def test_the_built_in_dataset_has_no_exciting_recordings_and_its_key_is_unchanged():
    from contactbench.data.sim.builtin import DatasetSpec

    spec = DatasetSpec()
    assert not [job for job in spec.jobs() if job["kind"] == "exciting"]
    assert spec.key() == DatasetSpec(exciting_recordings=0).key() != DatasetSpec(exciting_recordings=1).key()
    jobs = [job for job in DatasetSpec(exciting_recordings=2, poses=("1", "3")).jobs() if job["kind"] == "exciting"]
    assert [(job["name"], job["pose"]) for job in jobs] == [("pose1-exciting-01", "1"), ("pose3-exciting-02", "3")]
    assert jobs[0]["trajectory_seed"] != jobs[1]["trajectory_seed"]


def test_compare_excite_writes_a_trajectory_within_its_bounds_and_refuses_bad_values(tmp_path):
    import json

    from typer.testing import CliRunner

    from contactbench.compare.cli import app

    runner = CliRunner()
    out, figures = tmp_path / "exciting.csv", tmp_path / "exciting.json"
    result = runner.invoke(app, ["excite", "--out", str(out), "--json", str(figures), "--start", "2",
                                 "--harmonics", "3", "--periods", "1", "--rate", "100", "--acceleration", "2"])
    assert result.exit_code == 0, result.output
    assert "condition number" in result.output
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (1001, 22) and out.read_text().startswith("t_s,q1,")
    np.testing.assert_allclose(table[0, 1:8], ROBOTS["panda"].poses["2"], atol=1e-9)
    bounds = excitation_bounds("panda", acceleration=2.0)
    assert np.all(np.abs(table[:, 15:]) <= 2.0 + 1e-9)
    assert np.all(table[:, 1:8] >= bounds.lower - 1e-9) and np.all(table[:, 1:8] <= bounds.upper + 1e-9)
    kept = json.loads(figures.read_text())
    assert kept["condition_number"] < kept["random_start_condition_number"]
    for args, message in ((["--harmonics", "1"], "--harmonics must be >= 2"),
                          (["--start", "1,2"], "--start '1,2': neither a pose of panda (1, 2, 3, 4) nor 7 comma"),
                          (["--start", "5"], "--start '5': neither a pose of panda"),
                          (["--start", "home"], "--start 'home': neither a pose of panda"),
                          (["--base-frequency", "2"], "--base-frequency must be <= 1"),
                          (["--periods", "100", "--base-frequency", "0.02", "--rate", "10000"],
                           "50,000,001 samples, more than the 5,000,000")):
        refused = runner.invoke(app, ["excite", "--out", str(tmp_path / "other.csv"), *args])
        assert refused.exit_code == 2 and message in refused.output, refused.output
        assert refused.output.count("\n") == 1 and not (tmp_path / "other.csv").exists()


def test_the_motion_study_identifies_from_exciting_trajectories_at_the_training_poses_only(tmp_path):
    from contactbench.compare.studies import StudySettings, identify_training_side
    from contactbench.data.identified import IdentifiedDynamics
    from contactbench.data.sim.builtin import DatasetSpec, generate_dataset

    spec = DatasetSpec(poses=("1", "4"), gestures=("ST",), recordings_per_gesture=1, touches_per_recording=1,
                       free_motion_recordings=0, moving_recordings_per_gesture=1)
    data = generate_dataset(tmp_path / "data", spec)
    assert not [e for e in data.entries if "exciting" in e.name]
    path = identify_training_side(StudySettings(out=str(tmp_path / "out"), detectors=("momentum",)), data, spec)
    assert IdentifiedDynamics.load(path).sources == ("pose1-exciting-01",)  # pose 4 is the motion fold's test side


def test_compare_excite_writes_its_two_files_together_or_neither(tmp_path):
    from typer.testing import CliRunner

    from contactbench.compare.cli import app

    runner = CliRunner()
    out = tmp_path / "exciting.csv"
    same = runner.invoke(app, ["excite", "--out", str(out), "--json", str(out)])
    assert same.exit_code == 2 and "the same file as --out" in same.output, same.output
    (tmp_path / "file").write_text("")
    blocked = runner.invoke(app, ["excite", "--out", str(out), "--json", str(tmp_path / "file" / "x.json"),
                                  "--harmonics", "2", "--periods", "1", "--rate", "10"])
    assert blocked.exit_code == 2 and blocked.output.count("\n") == 1, blocked.output
    assert not out.exists()  # the JSON could not be written: no CSV either
    short = runner.invoke(app, ["excite", "--out", str(out), "--base-frequency", "0.3", "--harmonics", "2",
                                "--rate", "10"])
    assert short.exit_code == 0 and "6.67 s (2 x 3.33 s)" in short.output, short.output
