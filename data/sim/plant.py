"""A Franka-like touch simulator: labelled recordings when no robot is at hand.

The plant is a Pinocchio model of a robot of the table (the Panda by default:
example-robot-data URDF, fingers locked, hand on) integrated at 1 kHz under a joint
impedance controller. It is deliberately *not*
the detectors' model (docs/observers.md §5):

- perturbed inertial parameters (per link mass, CoM, inertia) and Gaz friction
  with spread, optionally a payload the nominal model does not know;
- an unmeasured, coloured high-frequency torque error on the plant (joint
  elasticity and vibration a rigid model lacks), larger while the arm moves;
- torque noise plus a slow offset walk, velocity noise, stale samples of a
  200 Hz logger re-reading a slower state stream, stamp jitter and dropped samples.

The controller follows a Franka's torque interface: the user law (impedance plus
feed-forward) excludes gravity, which the robot adds from its own *nominal* model.
The recorded ``tau_ext`` is Franka-like: a low-pass of tau_J minus the nominal model
torque, so it moves *with* tau_J. Human touches are forces at points on the robot's
bodies (`touch_sites`): single and double taps, pushes and grabs whose magnitudes
and durations are drawn from `GestureRanges`. The contact label is the applied force
above a small glove-like threshold. Everything is seeded.

Default numbers and where they come from (all are parameters):

===========================  =========================================================
joint impedance (Panda)       k = 3000..2000 Nm/rad, the internal joint impedance of libfranka's
                              setDefaultBehavior (examples/examples_common.cpp), which holds a static pose
                              as in the real trials; d critically damps pose 1 with the rotor inertia (assumed)
rotor inertia                 0.4..0.1 kg m^2 reflected motor inertia before the link-side sensor (assumed)
tau_J noise                   std(diff tau_J)/sqrt 2 as in the real trials, after stale samples (docs/observers.md §4.3)
stale samples                 55 %: 60 % of consecutive tau_J samples are equal in the real 200 Hz trials
tau_ext low-pass              6 Hz: the real tau_ext lags tau_J by 30 ms (6 samples) at gain 0.9
gesture ranges                docs/gesture_physics.md: every range with its source (`GestureRanges`)
glove threshold               1 N (the glove sends frames while a finger pressure exceeds its threshold)
===========================  =========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from contactbench.data.recording import Recording
from contactbench.data.robots import RobotSpec
from contactbench.data.sim.scenarios import Scenario, desired_trajectory
from contactbench.data.sim.sensors import PlantTrace, record
from contactbench.data.sim.touches import DIRECTIONS, Touch, force_profile


@dataclass(frozen=True)
class SimulationConfig:
    """Plant, controller and sensor parameters of one simulated robot. Units SI.

    Per-joint fields take a tuple (joints 1..n), one float for every joint, or None
    for the robot table's default (`contactbench.data.robots.SimDefaults`).
    """

    fs_sim: float = 1000.0
    fs_record: float = 200.0
    stiffness: tuple[float, ...] | float | None = None
    damping: tuple[float, ...] | float | None = None
    # reflected motor inertia on the motor side of the link-side torque sensor: it is what keeps
    # libfranka's gains stable at 1 kHz
    rotor_inertia: tuple[float, ...] | float | None = None
    # plant vs nominal model
    mass_spread: float = 0.05
    com_spread: float = 0.005
    inertia_spread: float = 0.10
    friction_spread: float = 0.30
    payload_error_kg: float = 0.0
    # unmeasured coloured torque on the plant: rest level + level per rad/s^2 of commanded acceleration
    model_error_rest: tuple[float, ...] | float | None = None
    model_error_motion: tuple[float, ...] | float | None = None
    model_error_cutoff: float = 25.0  # Hz
    # sensors
    tau_noise: tuple[float, ...] | float | None = None
    tau_offset_walk: float = 0.003  # Nm / sqrt(s)
    dq_noise: tuple[float, ...] | float | None = None
    dq_noise_motion: float = 0.004  # extra rad/s per rad/s of commanded speed
    q_noise: float = 2e-6  # rad
    tau_ext_cutoff: float = 6.0  # Hz
    stale_probability: float = 0.55  # at fs_record < fs_sim only
    drop_probability: float = 0.003
    stamp_jitter: float = 2e-6  # s
    glove_threshold: float = 1.0  # N

    def per_joint(self, name: str, robot: RobotSpec) -> np.ndarray:
        """A per-joint field as an (n,) array, the robot table's default where it is None."""
        value = getattr(self, name)
        if value is None:
            if robot.sim is None:
                raise ValueError(f"robot {robot.name!r} has no simulator defaults: give {name} explicitly")
            value = getattr(robot.sim, name)
        array = np.broadcast_to(np.asarray(value, dtype=np.float64), (robot.n_joints,))
        return array.copy()

    def with_(self, **changes: Any) -> SimulationConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    @classmethod
    def ideal(cls, **changes: Any) -> SimulationConfig:
        """Perfect model, no noise, no error, no timing artefacts (for correctness tests)."""
        zero = 0.0
        values = dict(
            mass_spread=0.0,
            com_spread=0.0,
            inertia_spread=0.0,
            friction_spread=0.0,
            model_error_rest=zero,
            model_error_motion=zero,
            tau_noise=zero,
            tau_offset_walk=0.0,
            dq_noise=zero,
            dq_noise_motion=0.0,
            q_noise=0.0,
            stale_probability=0.0,
            drop_probability=0.0,
            stamp_jitter=0.0,
        )
        values.update(changes)
        return cls(**values)


def _colored_noise(rng: np.random.Generator, n: int, joints: int, cutoff: float, fs: float) -> np.ndarray:
    """Unit-variance white noise through a first-order low-pass at ``cutoff`` Hz."""
    from scipy.signal import lfilter

    a = math.exp(-2 * math.pi * cutoff / fs)
    white = rng.normal(size=(n, joints))
    colored = lfilter([1.0 - a], [1.0, -a], white, axis=0)
    return colored / math.sqrt((1.0 - a) / (1.0 + a))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def simulate(scenario: Scenario, robot: RobotSpec, nominal, plant, config: SimulationConfig,
             rng: np.random.Generator) -> Recording:
    """Integrate one scenario and return its recording.

    Parameters
    ----------
    scenario : Scenario
    robot : RobotSpec
        The robot table entry (per-joint simulator defaults).
    nominal : contactbench.data.robot.RobotModel
        The robot's own model (gravity compensation, Franka-like tau_ext).
    plant : contactbench.data.robot.RobotModel
        The "true" robot that is integrated.
    config : SimulationConfig
    rng : numpy.random.Generator
        Source of every random number of this recording.
    """
    import pinocchio as pin

    T = 1.0 / config.fs_sim
    n = int(round(scenario.duration * config.fs_sim))
    t = np.arange(n) * T
    joints = nominal.n_joints
    desired = desired_trajectory(scenario, t)
    q_d, dq_d, ddq_d = desired.q, desired.dq, desired.ddq
    per_joint = {name: config.per_joint(name, robot) for name in (
        "stiffness", "damping", "rotor_inertia", "model_error_rest", "model_error_motion", "tau_noise", "dq_noise")}

    # Everything random is drawn up front, in a fixed order.
    accel_level = np.abs(ddq_d)
    model_error = _colored_noise(rng, n, joints, config.model_error_cutoff, config.fs_sim) * (
        per_joint["model_error_rest"] + per_joint["model_error_motion"] * accel_level
    )
    tau_noise = rng.normal(size=(n, joints)) * per_joint["tau_noise"]
    offset = np.cumsum(rng.normal(size=(n, joints)), axis=0) * config.tau_offset_walk * math.sqrt(T)
    dq_noise = rng.normal(size=(n, joints)) * (per_joint["dq_noise"] + config.dq_noise_motion * np.abs(dq_d))
    q_noise = rng.normal(size=(n, joints)) * config.q_noise

    # Human forces per touch at the 1 kHz grid.
    profiles = [force_profile(touch, t) for touch in scenario.touches]
    active = [np.flatnonzero(p > 0) for p in profiles]
    spans = [(int(a[0]), int(a[-1]) + 1) if a.size else (0, 0) for a in active]
    applied = np.zeros(n)  # the glove's view: strongest finger force
    for p in profiles:
        applied = np.maximum(applied, p)

    Kp, Kd, rotor = per_joint["stiffness"], per_joint["damping"], per_joint["rotor_inertia"]
    model_n = nominal.model
    drive = plant.model.copy()  # link plus rotor: what the motor torque accelerates
    drive.armature = rotor
    nominal_data, plant_data, drive_data = nominal.create_data(), plant.create_data(), drive.createData()
    rnea, gravity, aba = pin.rnea, pin.computeGeneralizedGravity, pin.aba
    friction = plant.friction_torque
    alpha = 1.0 - math.exp(-2 * math.pi * config.tau_ext_cutoff * T)
    moving = desired.moving

    q = scenario.q_home.astype(np.float64).copy()
    dq = np.zeros(joints)
    # start in equilibrium: the impedance spring holds the plant's gravity error
    q = q + (plant.gravity(q) - nominal.gravity(q)) / Kp
    tau_ext_filtered = plant.gravity(q) - nominal.gravity(q)

    rec_q, rec_dq, rec_tau = np.empty((n, joints)), np.empty((n, joints)), np.empty((n, joints))
    rec_taud, rec_ext = np.empty((n, joints)), np.empty((n, joints))
    true_ext, true_force, true_link = np.zeros((n, joints)), np.zeros((n, 3)), np.zeros(n, np.int16)
    touch_state: dict[int, dict[str, Any]] = {}
    zero = np.zeros(joints)

    for k in range(n):
        q_m = q + q_noise[k]
        dq_m = dq + dq_noise[k]
        # Franka torque interface: the user law excludes gravity; the robot adds its nominal gravity
        g_nom = gravity(model_n, nominal_data, q_m).copy()
        tau_user = Kp * (q_d[k] - q_m) + Kd * (dq_d[k] - dq_m)
        if moving:
            tau_user += rnea(model_n, nominal_data, q_m, dq_d[k], ddq_d[k]) - g_nom
        tau_motor = tau_user + g_nom

        ext = zero
        for i, touch in enumerate(scenario.touches):
            lo, hi = spans[i]
            if lo <= k < hi:
                ext_i, force_i = _touch_torque(touch, i, profiles[i][k], q, dq, plant, plant_data, touch_state)
                ext = ext + ext_i
                true_force[k] += force_i
                true_link[k] = touch.site.link
        true_ext[k] = ext

        ddq = aba(drive, drive_data, q, dq, tau_motor + model_error[k] - friction(dq) + ext)
        tau_J = tau_motor - rotor * ddq  # what reaches the link, measured by the joint torque sensor
        tau_J_meas = tau_J + tau_noise[k] + offset[k]
        model_torque = rnea(model_n, nominal_data, q_m, dq_m, ddq_d[k])
        tau_ext_filtered = tau_ext_filtered + alpha * (tau_J_meas - model_torque - tau_ext_filtered)

        rec_q[k] = q_m
        rec_dq[k] = dq_m
        rec_tau[k] = tau_J_meas
        rec_taud[k] = tau_user
        rec_ext[k] = tau_ext_filtered
        dq = dq + ddq * T
        q = q + dq * T

    trace = PlantTrace(t=t, desired=desired, q=rec_q, dq=rec_dq, tau_J=rec_tau, tau_J_d=rec_taud, tau_ext=rec_ext,
                       applied=applied, true_ext=true_ext, true_link=true_link, true_force=true_force,
                       touch_points={i: entry["points"][0] for i, entry in touch_state.items()})
    return record(scenario, trace, config, rng)


def _touch_torque(touch: Touch, index: int, magnitude: float, q, dq, plant, data, state):
    """External joint torque and net force of one touch (plant kinematics, De Luca sign)."""
    site = touch.site
    if index not in state:
        state[index] = _contact_points(touch, q, plant, data)
    entry = state[index]
    direction = entry["direction"]
    positions, jacobians = plant.point_jacobians(q, site.joint, entry["points"], data)
    if touch.gesture != "G":
        force = magnitude * direction
        return jacobians[0].T @ force, force
    p = touch.params
    grip = magnitude / p["level"]
    side = entry["squeeze_axis"]  # points to the human, across the link axis
    squeeze = magnitude * side  # presses the near side in, the far side back: no net force
    # the wrapped hand twists about the link axis: a couple of tangential forces at the two sides
    # (moment 2 r f along the axis, no net force), so a grab loads the joint along that axis
    tangent = entry["twist_axis"]
    couple = grip * p["twist"] / (2.0 * touch.site.radius) * tangent
    # the holding hand: a net pull, part of its own weight, and a spring-damper about where the
    # grab began (the arm's impedance), all fading with the grip
    velocity = jacobians[2] @ dq
    net = grip * (p["net"] * direction - p["hand_load"] * np.array([0.0, 0.0, 1.0])
                  - p["stiffness"] * (positions[2] - entry["rest"]) - p["damping"] * velocity)
    torque = jacobians[0].T @ (couple - squeeze) + jacobians[1].T @ (squeeze - couple) + jacobians[2].T @ net
    return torque, net


def _contact_points(touch: Touch, q, plant, data) -> dict[str, Any]:
    """Fix a touch's contact point(s) in the body frame at first contact.

    The point lies on the side the human comes from, ``radius`` from the body's z
    axis, shifted tangentially; a grab adds the opposite point and the hand's anchor.
    """
    import pinocchio as pin

    site = touch.site
    direction = np.asarray(DIRECTIONS[touch.direction])
    pin.forwardKinematics(plant.model, data, q)
    placement = data.oMi[site.joint]
    center = placement.act(np.array([0.0, 0.0, site.height]))
    axis = placement.rotation[:, 2]
    side = -direction - np.dot(-direction, axis) * axis
    side = _unit(side) if np.linalg.norm(side) > 1e-6 else _unit(np.cross(axis, [1.0, 0.0, 0.0]))
    tangent = _unit(np.cross(axis, side)) * touch.params["tangent"]
    points = [center + site.radius * side + tangent]
    entry: dict[str, Any] = {"direction": direction}
    if touch.gesture == "G":
        points += [center - site.radius * side + tangent, center]
        # the couple's direction, fixed with the contact (computed here once, not per 1 kHz step)
        entry.update(squeeze_axis=side, axis=axis.copy(), rest=center.copy(), twist_axis=np.cross(axis, side))
    entry["points"] = np.array([placement.actInv(p) for p in points])
    return entry
