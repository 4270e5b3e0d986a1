"""The simulator: determinism, labels and truth, and realism against the real Franka data."""

import numpy as np
import pytest

from contactbench.data.recording import GESTURE_IDS
from contactbench.data.robot import RobotModel
from contactbench.data.robots import PANDA
from contactbench.data.sim import (
    DatasetSpec,
    SimulationConfig,
    Touch,
    TouchSite,
    default_dataset,
    generate_dataset,
    gesture_scenario,
    simulate,
    simulate_job,
    touch_sites,
)
from contactbench.data.sim.touches import force_profile
from contactbench.observers.residuals import MomentumObserver

DEFAULT = DatasetSpec()


@pytest.fixture(scope="module")
def pose1():
    """The first two recordings of each gesture at pose 1, and pose 1's free motion, of the built-in dataset."""
    spec = DatasetSpec(poses=("1",))
    jobs = spec.jobs()
    assert [j["name"] for j in jobs] == [j["name"] for j in DEFAULT.jobs() if j["pose"] == "1"]
    picked = [
        j for j in jobs if j["kind"] == "free" or (j["kind"] == "gestures" and j["name"].endswith(("-01", "-02")))
    ]
    recordings = {j["name"]: simulate_job(spec, j) for j in picked}
    return recordings


def gesture_recordings(pose1):
    return [r for name, r in pose1.items() if "free" not in name]


def tau_ext_noise(recordings):
    return np.mean([r.tau_ext[r.contact == 0].std(axis=0) for r in recordings], axis=0)


def tau_J_step_noise(recordings):
    steps = []
    for r in recordings:
        free = r.contact == 0
        steps.append(np.diff(r.tau_J, axis=0)[free[1:] & free[:-1]])
    return np.concatenate(steps).std(axis=0) / np.sqrt(2)


def push_peaks(recordings, gesture=None):
    peaks = []
    for r in recordings:
        for s, e in r.contact_events():
            if gesture is None or r.gesture[s] == gesture:
                base = r.tau_ext[max(0, s - 10):s].mean(axis=0)
                peaks.append(np.abs(r.tau_ext[s:e] - base).max(axis=0))
    return np.array(peaks)


def test_default_dataset_plan():
    jobs = DEFAULT.jobs()
    assert {j["pose"] for j in jobs} == set(PANDA.poses)
    for pose in PANDA.poses:
        touches = [t for j in jobs if j["pose"] == pose and j["kind"] == "gestures" for t in j["plan"]]
        assert len(touches) >= 150
        for gesture in ("ST", "P", "G"):
            spots = {(site.name, direction) for g, site, direction in touches if g == gesture}
            assert len(spots) == 10 * 5  # every site x direction once
        assert sum(j["kind"] == "free" for j in jobs if j["pose"] == pose) >= 1
    assert len({j["name"] for j in jobs}) == len(jobs)


def test_same_seed_same_recording_bit_for_bit():
    spec = DatasetSpec(moving_recordings_per_gesture=0, poses=("2",), touches_per_recording=2, recordings_per_gesture=1)
    job = spec.jobs()[1]
    a, b = simulate_job(spec, job), simulate_job(spec, job)
    for name in ("t", "q", "tau_J", "tau_ext", "contact", "gesture"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    other = simulate_job(DatasetSpec(moving_recordings_per_gesture=0, seed=1, poses=("2",), touches_per_recording=2,
                                     recordings_per_gesture=1), job)
    assert not np.array_equal(other.tau_J, a.tau_J)


def test_labels_and_truth_are_consistent(pose1):
    for name, rec in pose1.items():
        assert rec.fs == 200.0 and rec.meta.pose == "1" and rec.meta.source == "sim"
        if "free" in name:
            assert not rec.contact.any() and not rec.truth.tau_ext.any()
            continue
        gesture = name.split("-")[1]
        assert set(np.unique(rec.gesture)) == {0, GESTURE_IDS[gesture]}
        assert len(rec.contact_events()) == 10
        force = np.linalg.norm(rec.truth.force, axis=1)
        touched = np.abs(rec.truth.tau_ext).max(axis=1) > 0
        assert np.all(touched[rec.contact == 1])  # labelled contact always has a true external torque
        assert set(np.unique(rec.truth.link[touched])) <= {7, 8}
        if gesture != "G":
            assert force[rec.contact == 1].min() > 0.9  # glove threshold 1 N, sampled at 200 Hz


def test_contact_on_link_4_leaves_the_wrist_free():
    nominal = RobotModel.for_robot("panda")
    site = touch_sites(PANDA, (4,))[0]
    rng = np.random.default_rng(0)
    scenario = gesture_scenario("link4", PANDA, "1", rng, [("P", site, "left")])
    rec = simulate(scenario, PANDA, nominal, nominal, SimulationConfig.ideal(), rng)
    peak = np.abs(rec.truth.tau_ext).max(axis=0)
    assert peak[:4].max() > 0.5 and np.all(peak[4:] == 0.0)  # tau_ext = J^T F has no entries beyond link 4
    assert set(np.unique(rec.truth.link)) == {0, 4}


def test_ideal_plant_holds_still_without_touch():
    nominal = RobotModel.for_robot("panda")
    rng = np.random.default_rng(0)
    scenario = gesture_scenario("quiet", PANDA, "3", rng, [])
    rec = simulate(scenario, PANDA, nominal, nominal, SimulationConfig.ideal(), rng)
    np.testing.assert_allclose(rec.q, np.broadcast_to(PANDA.poses["3"], rec.q.shape), atol=1e-12)
    np.testing.assert_allclose(rec.tau_ext, 0.0, atol=1e-9)
    np.testing.assert_allclose(
        rec.tau_J, np.broadcast_to(nominal.gravity(np.array(PANDA.poses["3"])), rec.q.shape), atol=1e-9
    )


def test_gesture_profiles():
    site = TouchSite("s", 7, 0.0, 0.04, 7)
    t = np.arange(0, 3, 1e-3)
    tap = Touch(0.5, "ST", site, "left", {"duration": 0.1, "peak": 10.0, "tangent": 0.0})
    profile = force_profile(tap, t)
    assert profile.max() == pytest.approx(10.0, rel=1e-3)
    assert np.count_nonzero(profile) == pytest.approx(100, abs=1)
    double = Touch(0.5, "DT", site, "left", {"duration": 0.05, "peak": 5.0, "peak2": 6.0, "gap": 0.2, "tangent": 0.0})
    runs = np.flatnonzero(np.diff((force_profile(double, t) > 0).astype(int)) == 1)
    assert runs.size == 2 and (runs[1] - runs[0]) * 1e-3 == pytest.approx(0.25, abs=2e-3)


def test_recording_at_1khz():
    spec = DatasetSpec(moving_recordings_per_gesture=0, poses=("1",), touches_per_recording=1, recordings_per_gesture=1,
                       config=SimulationConfig(fs_record=1000.0))
    rec = simulate_job(spec, spec.jobs()[0])
    assert rec.fs == 1000.0 and abs(np.median(np.diff(rec.t)) - 1e-3) < 1e-6
    assert (np.diff(rec.tau_J, axis=0) == 0).mean() < 0.01  # no stale samples at the native rate


def test_generate_and_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CONTACTBENCH_CACHE", str(tmp_path / "cache"))
    spec = DatasetSpec(moving_recordings_per_gesture=0, poses=("4",), gestures=("ST", "DT"), recordings_per_gesture=1,
                       touches_per_recording=2,
                       free_motion_recordings=0)
    first = default_dataset(spec, n_jobs=1)
    names = sorted(e.name for e in first.entries)
    assert names == ["pose4-DT-01", "pose4-ST-01"]
    stamp = (first.root / "dataset.json").stat().st_mtime_ns
    again = default_dataset(spec, n_jobs=1)
    assert (again.root / "dataset.json").stat().st_mtime_ns == stamp  # generated once
    dt = again.load("pose4-DT-01")
    assert len(dt.contact_events()) == 4 and set(np.unique(dt.gesture)) == {0, 4}
    parallel = generate_dataset(tmp_path / "parallel", spec, n_jobs=2)
    assert parallel.load("pose4-ST-01").tau_J.tobytes() == again.load("pose4-ST-01").tau_J.tobytes()


# ----------------------------------------------------------------------------- realism
def test_noise_levels_match_the_real_trials(pose1, real_trials):
    real = list(real_trials.values())
    sim = gesture_recordings(pose1)
    for figure in (tau_ext_noise, tau_J_step_noise):
        ratio = figure(sim)[:4] / figure(real)[:4]
        assert np.all((ratio > 0.5) & (ratio < 2.0)), (figure.__name__, ratio)


def test_push_peaks_fall_in_the_real_range(pose1, real_trials):
    real = push_peaks(real_trials.values())
    low, high = np.percentile(real, 10, axis=0), np.percentile(real, 90, axis=0)
    pushes = push_peaks(gesture_recordings(pose1), gesture=GESTURE_IDS["P"])
    assert len(pushes) >= 20
    inside = ((pushes[:, :2] >= low[:2]) & (pushes[:, :2] <= high[:2])).any(axis=1)
    assert inside.mean() >= 0.5


def test_free_motion_residual_matches_the_real_log(pose1, free_motion):
    """A K = 25 1/s momentum observer sees residuals of the same size on simulated and real free motion."""
    def p99(recording, model):
        r = MomentumObserver(gain=25.0).run(model, recording)
        start = int(recording.fs)  # skip the first second
        return np.percentile(np.abs(r[start:]), 99, axis=0)

    sim = pose1["pose1-free-01"]
    assert np.abs(sim.dq).max() > 0.8 and not sim.contact.any()
    real = p99(free_motion, RobotModel.for_robot("panda", hand=False))  # the Gaz log has no hand
    simulated = p99(sim, RobotModel.for_robot("panda", hand=True))
    ratio = simulated[:4] / real[:4]
    assert np.all((ratio > 1 / 3) & (ratio < 3)), ratio


def test_gesture_physics_table_lists_every_range_with_its_values():
    import re
    from dataclasses import fields
    from pathlib import Path

    from contactbench.data.sim.touches import GestureRanges

    table = (Path(__file__).resolve().parents[1] / "docs" / "gesture_physics.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", table, flags=re.M))
    ranges = GestureRanges()
    assert set(rows) == {f.name for f in fields(ranges)}
    for name, text in rows.items():
        low, high = (float(v) for v in text.strip().split("-"))
        assert (low, high) == getattr(ranges, name), name


def test_a_grab_twists_the_link_and_a_push_does_not():
    from contactbench.data.sim.touches import GestureRanges

    nominal = RobotModel.for_robot("panda")
    site = next(s for s in touch_sites(PANDA) if s.link == 8)  # the hand, on joint 7's axis
    peaks = {}
    for label, twist in (("twist", (0.6, 0.6)), ("none", (0.0, 0.0))):
        ranges = GestureRanges(grab_twist=twist, hand_weight_share=(0.0, 0.0))
        rng = np.random.default_rng(4)
        scenario = gesture_scenario("grab", PANDA, "1", rng, [("G", site, "left")], ranges)
        rec = simulate(scenario, PANDA, nominal, nominal, SimulationConfig.ideal(), rng)
        peaks[label] = np.abs(rec.truth.tau_ext[:, 6]).max()
    # joint 7's axis is the hand's: a 0.6 N m twist shows there almost fully, the squeeze and pull hardly
    assert peaks["twist"] > peaks["none"] + 0.4


@pytest.mark.parametrize("style", ["rest-to-rest", "continuous"])
def test_touches_while_the_arm_moves(style):
    from contactbench.data.sim.scenarios import desired_trajectory, moving_gesture_scenario

    spec = DatasetSpec(poses=("4",), gestures=("P",), recordings_per_gesture=0, touches_per_recording=4,
                       free_motion_recordings=0, moving_recordings_per_gesture=2)
    job = next(j for j in spec.jobs() if j["style"] == style)
    assert job["name"].startswith("pose4-P-move-")
    rng = np.random.default_rng(job["seed"])
    scenario = moving_gesture_scenario(job["name"], PANDA, "4", rng, job["plan"], style=style)
    t = np.arange(0, scenario.duration, 1e-3)
    desired = desired_trajectory(scenario, t)
    assert 0.2 < np.abs(desired.dq).max() <= 1.0 + 1e-9  # up to 1 rad/s, like the free-motion log
    # the velocity and acceleration are the position's derivatives (feed-forward and labels agree)
    np.testing.assert_allclose(np.gradient(desired.q, t, axis=0)[1:-1], desired.dq[1:-1], atol=2e-3)
    np.testing.assert_allclose(np.gradient(desired.dq, t, axis=0)[1:-1], desired.ddq[1:-1], atol=2e-2)
    rec = simulate_job(spec, job)
    assert rec.meta.extra["motion"] == style and len(rec.contact_events()) == 4
    speeds = [np.abs(rec.dq_d[s:e]).max() for s, e in rec.contact_events()]
    assert sum(v > 0.05 for v in speeds) >= (4 if style == "continuous" else 1)  # touched during motion
    assert np.abs(rec.q - rec.q_d).max() < 0.1  # the impedance controller tracks the motion


class NumpyPlantSteps:
    """The plant loop's steps in plain numpy (the formulation before the loop was compiled)."""

    def __init__(self, kernels):
        self.k = kernels

    def sense(self, k, state, series):
        K = self.k
        state[K.QM] = state[K.Q] + series[K.Q_NOISE, k]
        state[K.DQM] = state[K.DQ] + series[K.DQ_NOISE, k]

    def command(self, k, state, series, g, feed_forward, moving, viscous):
        K = self.k
        tau_user = state[K.KP] * (series[K.Q_D, k] - state[K.QM]) + state[K.KD] * (series[K.DQ_D, k] - state[K.DQM])
        if moving:
            tau_user = tau_user + (feed_forward - g)
        tau_motor = tau_user + g
        dq = state[K.DQ]
        friction = state[K.P1] / (1.0 + np.exp(-state[K.P2] * (dq + state[K.P3]))) - state[K.OFFSET]
        if viscous:
            friction = friction + state[K.VISCOUS] * dq
        state[K.TAU_USER], state[K.TAU_MOTOR] = tau_user, tau_motor
        state[K.TAU_IN] = tau_motor + series[K.MODEL_ERROR, k] - friction + state[K.EXT]

    def advance(self, k, state, series, outputs, ddq, model_torque, dt, alpha):
        K = self.k
        measured = state[K.TAU_MOTOR] - state[K.ROTOR] * ddq + series[K.TAU_NOISE, k] + series[K.TAU_OFFSET, k]
        state[K.TAU_EXT] = state[K.TAU_EXT] + alpha * (measured - model_torque - state[K.TAU_EXT])
        outputs[:, k] = state[K.QM], state[K.DQM], measured, state[K.TAU_USER], state[K.TAU_EXT], state[K.EXT]
        state[K.DQ] = state[K.DQ] + ddq * dt
        state[K.Q] = state[K.Q] + state[K.DQ] * dt
        state[K.EXT] = 0.0
        if k + 1 < series.shape[1]:
            self.sense(k + 1, state, series)

    def point_jacobians(self, rotated, translation, J, positions, jacobians):
        positions[:] = rotated + translation
        r, angular = positions - translation, J[3:]
        cross = np.stack([r[:, 1, None] * angular[2] - r[:, 2, None] * angular[1],
                          r[:, 2, None] * angular[0] - r[:, 0, None] * angular[2],
                          r[:, 0, None] * angular[1] - r[:, 1, None] * angular[0]], axis=1)
        jacobians[:] = J[None, :3] - cross

    def push_load(self, magnitude, direction, jacobians, state, force, scratch):
        f = magnitude * direction
        state[self.k.EXT] = state[self.k.EXT] + jacobians[0].T @ f
        force += f

    def grab_load(self, magnitude, axes, params, positions, jacobians, velocity, state, force, scratch):
        level, twist, radius, pull, hand_load, stiffness, damping = params
        grip = magnitude / level
        squeeze, couple = magnitude * axes[1], grip * twist / (2.0 * radius) * axes[2]
        net = grip * (pull * axes[0] - hand_load * np.array([0.0, 0.0, 1.0]) - stiffness * (positions[2] - axes[3])
                      - damping * velocity)
        torque = jacobians[0].T @ (couple - squeeze) + jacobians[1].T @ (squeeze - couple) + jacobians[2].T @ net
        state[self.k.EXT] = state[self.k.EXT] + torque
        force += net


def test_compiled_plant_loop_matches_its_numpy_formulation(monkeypatch):
    """Pushes, taps and grabs while the arm moves, through the compiled kernels and through plain numpy."""
    from contactbench.data.sim import kernels
    from contactbench.data.sim.builtin import dataset_models

    spec = DatasetSpec(poses=("1",), gestures=("ST", "P", "G"), touches_per_recording=2, recordings_per_gesture=1,
                       moving_recordings_per_gesture=1, free_motion_recordings=0)
    jobs = [j for j in spec.jobs() if j["kind"] == "moving"]
    models = dataset_models(spec)
    compiled = [simulate_job(spec, job, models) for job in jobs]
    steps = NumpyPlantSteps(kernels)
    for name in ("sense", "command", "advance", "point_jacobians", "push_load", "grab_load"):
        monkeypatch.setattr(kernels, name, getattr(steps, name))
    reference = [simulate_job(spec, job, models) for job in jobs]
    for a, b in zip(compiled, reference):
        assert a.truth.link.any() and np.array_equal(a.contact, b.contact) and np.array_equal(a.t, b.t)
        assert np.array_equal(a.truth.link, b.truth.link)
        # bit for bit where numpy's exp and small matrix-vector products sum as a plain loop does (AVX2 machines);
        # a SIMD exp (AVX-512) may differ in the last bit, which the stable closed loop keeps at that level
        for field in ("q", "dq", "tau_J", "tau_J_d", "tau_ext"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12, atol=1e-12, err_msg=field)
        for field in ("tau_ext", "force"):
            np.testing.assert_allclose(getattr(a.truth, field), getattr(b.truth, field), rtol=1e-12, atol=1e-12)


def test_model_error_low_pass_is_scipys_lfilter_bit_for_bit():
    from scipy.signal import lfilter

    from contactbench.data.sim.kernels import first_order_lowpass

    x = np.random.default_rng(0).normal(size=(5000, 7))
    x[:3, 1] = 0.0
    for pole in (0.0, 0.5, np.exp(-2 * np.pi * 25.0 / 1000.0)):
        out = np.empty_like(x)
        first_order_lowpass(x, 1.0 - pole, pole, out)
        assert out.tobytes() == lfilter([1.0 - pole], [1.0, -pole], x, axis=0).tobytes()


def test_a_ray_enters_a_body_where_its_collision_surface_is():
    from contactbench.data.surface import robot_surface, surface_hit

    surface = robot_surface(PANDA, spacing=0.03)
    for body in (3, 7, 8):
        rows = np.flatnonzero(surface.body == body)[::5]
        landed = 0
        for k in rows:
            point, inward = surface.points[k], surface.normals[k]
            hit = surface_hit(PANDA, body, point - 0.5 * inward, inward)
            assert hit is not None
            depth = np.dot(hit[0] - (point - 0.5 * inward), inward)
            assert depth <= 0.5 + 1e-9 and np.isclose(np.linalg.norm(hit[1]), 1.0)  # the first entry, not past it
            landed += bool(np.linalg.norm(hit[0] - point) < 1e-9)
        assert landed >= 0.7 * len(rows), (body, landed, len(rows))  # elsewhere another of its shapes lies in front
        k = rows[0]
        assert surface_hit(PANDA, body, surface.points[k] - 0.5 * surface.normals[k], -surface.normals[k]) is None
    with pytest.raises(ValueError, match="body 12"):
        surface_hit(PANDA, 12, np.zeros(3), np.ones(3))
    for origin, direction in ((np.zeros(3), np.zeros(3)), ([np.nan, 0.0, 0.0], np.ones(3)), (np.zeros(2), np.ones(3))):
        with pytest.raises(ValueError, match="finite nonzero direction"):  # not a silent miss
            surface_hit(PANDA, 3, origin, direction)


@pytest.mark.parametrize("gesture", ["ST", "P", "G"])
def test_touches_land_on_the_collision_mesh_with_a_force_a_fingertip_can_push(gesture):
    from contactbench.data.sim.plant import FINGER_FRICTION
    from contactbench.data.surface import robot_surface

    spec = DatasetSpec(seed=3, poses=("1", "4"), gestures=(gesture,), recordings_per_gesture=1, touches_per_recording=8,
                       free_motion_recordings=0, moving_recordings_per_gesture=0, links=(3, 5, 7, 8),
                       config=SimulationConfig(touch_surface="mesh"))
    plain = DatasetSpec(**{**spec.__dict__, "config": SimulationConfig()})
    assert spec.key() != plain.key() == DatasetSpec(**{**spec.__dict__, "config": SimulationConfig(
        touch_surface="primitive")}).key()
    fine = robot_surface(PANDA, spacing=0.005)
    model = RobotModel.for_robot("panda", hand=True)
    cosines = []
    for job in spec.jobs():
        rec, cylinder = simulate_job(spec, job), simulate_job(plain, job)
        for touch, old in zip(rec.meta.extra["touches"], cylinder.meta.extra["touches"]):
            rows = fine.body == touch["link"]
            gaps = np.linalg.norm(fine.points[rows] - touch["point"], axis=1)
            assert gaps.min() < 0.006, touch  # on the body's surface, within the samples' spacing
            assert np.linalg.norm(np.subtract(touch["point"], old["point"])) > 1e-4  # not the table's cylinder
            inside = (rec.truth.link == touch["link"]) & (np.linalg.norm(rec.truth.force, axis=1) > 1.0)
            inside &= (rec.t >= touch["start"]) & (rec.t < touch["start"] + 0.4)
            if gesture == "G" or not inside.any():
                continue
            force = rec.truth.force[inside][0]
            model.point_jacobian(rec.q[inside][0], min(touch["link"], 7), np.asarray(touch["point"]))
            normal = model._data.oMi[min(touch["link"], 7)].rotation @ fine.normals[rows][np.argmin(gaps)]
            cosines.append(force @ normal / np.linalg.norm(force))
    if gesture != "G":
        # inside the fingertip's cone about the nearest sample's normal (at an edge that is the next face's)
        assert len(cosines) >= 8 and np.mean(np.array(cosines) >= np.cos(np.arctan(FINGER_FRICTION)) - 0.02) >= 0.75


def test_a_push_outside_the_fingertips_cone_slides_onto_it():
    from contactbench.data.sim.plant import _inside_cone

    inward = np.array([0.0, 0.0, 1.0])
    steep = np.array([0.0, 0.6, 0.8])  # 37 degrees off the normal: inside a cone of mu 0.8 (38.7 degrees)
    assert np.array_equal(_inside_cone(steep, inward, 0.8), steep)
    oblique = np.array([1.0, 0.0, 0.2]) / np.linalg.norm([1.0, 0.0, 0.2])
    slid = _inside_cone(oblique, inward, 0.8)
    assert np.isclose(np.linalg.norm(slid), 1.0) and np.isclose(slid @ inward, np.cos(np.arctan(0.8)))
    assert slid[1] == 0.0 and slid[0] > 0  # in the plane of the push and the normal, on the push's side
    assert np.allclose(_inside_cone(-inward, inward, 0.8), inward)  # a pull straight out: along the normal


def test_a_bad_touch_surface_is_refused_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from contactbench.compare.cli import app

    with pytest.raises(ValueError, match="touch_surface"):
        SimulationConfig(touch_surface="cylinder")
    result = CliRunner().invoke(app, ["simulate", "--out", str(tmp_path / "d"), "--touch-surface", "cylinder"])
    assert result.exit_code != 0 and "--touch-surface" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "d").exists()


def test_a_robot_without_meshes_takes_its_touches_on_the_tables_cylinders():
    from contactbench.data.robots import ROBOTS
    from contactbench.data.sim.touches import OTHER_LINK_SITES

    robot = ROBOTS["fr3"]  # its meshes do not load here: the table's primitive surface stands in
    spec = DatasetSpec(robot="fr3", seed=2, gestures=("P",), recordings_per_gesture=1, touches_per_recording=10,
                       free_motion_recordings=0, moving_recordings_per_gesture=0, links=(2, 4, 7, 8),
                       config=SimulationConfig(touch_surface="mesh"))
    for job in spec.jobs()[:2]:
        for touch in simulate_job(spec, job).meta.extra["touches"]:
            radius = robot.sites.get(touch["link"], OTHER_LINK_SITES).radius
            assert abs(np.hypot(*touch["point"][:2]) - radius) < 0.01 * radius + 1e-3, touch  # on the cylinder
