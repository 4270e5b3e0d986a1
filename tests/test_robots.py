"""The robot table, and a second robot end to end: nothing assumes the Panda's 7 joints."""

import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.data.errors import RecordingError, UnknownRobotError
from contactbench.data.robot import RobotModel
from contactbench.data.robots import FR3, KINOVA_JACO2, PANDA, ROBOTS, robot_for_joint_names, robot_spec


def test_table_entries_are_complete_and_consistent():
    for spec in ROBOTS.values():
        n = spec.n_joints
        for name in ("lower", "upper", "velocity_limit", "torque_limit"):
            assert len(getattr(spec, name)) == n, (spec.name, name)
        assert all(lo < hi for lo, hi in zip(spec.lower, spec.upper))
        for pose in spec.poses.values():
            assert len(pose) == n and all(lo <= q <= hi for q, lo, hi in zip(pose, spec.lower, spec.upper)), spec.name
        if spec.sim is not None:
            assert all(len(getattr(spec.sim, f)) == n for f in ("stiffness", "damping", "rotor_inertia", "tau_noise"))
        assert RobotModel.for_robot(spec).n_joints == n
    assert FR3.upper != PANDA.upper and FR3.joints[0] == "fr3_joint1" and "Panda" in FR3.borrowed


def test_continuous_joints_get_one_angle_each():
    model = RobotModel.for_robot("kinova-jaco2")
    assert model.model.nq == model.model.nv == 6
    q = np.asarray(KINOVA_JACO2.poses["1"])
    assert model.gravity(q).shape == (6,) and np.abs(model.gravity(q)).max() > 0.5


def test_robots_are_recognised_by_joint_names_and_unknown_ones_refused():
    assert robot_for_joint_names(FR3.joints) is FR3 and robot_for_joint_names(PANDA.joints) is PANDA
    assert robot_for_joint_names(("a", "b")) is None
    # the stems a robot publishes with are table entries: franka_ros2's "fer" Panda, an arm prefix in front
    assert robot_for_joint_names([f"fer_joint{j}" for j in range(1, 8)]) is PANDA
    assert robot_for_joint_names([f"left_fr3_joint{j}" for j in range(1, 8)]) is FR3
    assert robot_for_joint_names([f"fr3_joint{j}" for j in range(1, 7)]) is None  # one joint short
    assert robot_for_joint_names([f"fer_joint{j}" for j in (1, 2, 3, 4, 5, 7, 6)]) is None  # out of order
    with pytest.raises(UnknownRobotError, match="ur5"):
        robot_spec("ur5")


def test_a_recording_must_have_its_robots_joint_count():
    from conftest import make_recording

    from contactbench.data.recording import RecordingMeta

    with pytest.raises(RecordingError, match="has 6"):
        make_recording(joints=7, meta=RecordingMeta(name="x", robot="kinova-jaco2", fs=100.0))


@pytest.fixture(scope="module")
def jaco():
    from contactbench.data.sim import DatasetSpec, simulate_job

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        robot="kinova-jaco2",
        seed=1,
        poses=("1",),
        recordings_per_gesture=2,
        touches_per_recording=3,
        free_motion_recordings=0,
    )
    recordings = [simulate_job(spec, job) for job in spec.jobs()]
    return [r for r in recordings if r.name.endswith("-01")], [r for r in recordings if r.name.endswith("-02")]


def test_jaco2_simulation_has_six_joints_and_real_touches(jaco):
    train, test = jaco
    for recording in train + test:
        assert recording.n_joints == 6 and recording.meta.robot == "kinova-jaco2"
        assert recording.contact.any() and np.abs(recording.truth.tau_ext).max() > 0.5
        assert set(np.unique(recording.truth.link)) <= {0, 6, 7}  # last link and hand


@pytest.mark.parametrize("name, params", [("momentum", {}), ("stft2dcnn", {"max_epochs": 3, "hop": 2}),
                                          ("lstm", {"max_epochs": 2, "hop": 2})])
def test_detectors_run_end_to_end_on_the_jaco2(jaco, name, params):
    train, test = jaco
    detector = registry.make(name, **params).fit(train)
    for recording in test:
        out = detector.process(recording)
        assert len(out) == recording.n_samples
        if name == "momentum":
            assert out.contact[recording.contact == 1].mean() > 0.5  # the observer finds the touches


def test_the_foxglove_layout_has_a_series_per_joint_of_the_robot():
    import json

    from contactbench.compare.detect import foxglove_layout

    for spec in (PANDA, KINOVA_JACO2):
        plots = json.loads(foxglove_layout(["momentum"], robot=spec.name))["configById"]
        assert len(plots["Plot!residual"]["paths"]) == spec.n_joints
    with pytest.raises(UnknownRobotError, match="ur5"):
        foxglove_layout(["momentum"], robot="ur5")
