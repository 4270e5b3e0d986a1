"""A Franka-like touch simulator: labelled recordings when no robot is at hand.

The plant is a Pinocchio model of a robot of the table (the Panda by default:
example-robot-data URDF, fingers locked, hand on) integrated at 1 kHz under a joint
impedance controller; the loop's arithmetic between its Pinocchio calls runs in compiled
kernels (`contactbench.data.sim.kernels`). It is deliberately *not*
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
touch surface                 the table's cylinder around each body's axis (``touch_surface="primitive"``, the
                              built-in dataset's), or the collision mesh where the finger's push line meets it
                              (``"mesh"``), the force then kept in a fingertip's friction cone (`FINGER_FRICTION`)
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

#: Where simulated touches land (`SimulationConfig.touch_surface`).
TOUCH_SURFACES = ("primitive", "mesh")
#: Friction coefficient of a fingertip on the robot's painted metal and plastic shells: a push whose line
#: meets the surface more obliquely than atan(mu) slides until its force lies on the cone (dry fingertip on
#: steel and polymers 0.5-1; Derler and Gerhardt, "Tribology of skin", Tribology Letters 45, 2012).
FINGER_FRICTION = 0.8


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
    # where a touch lands: on the robot table's cylinder around the body's axis ("primitive") or on the
    # collision mesh where the finger's push line enters it ("mesh", `_contact_points`)
    touch_surface: str = "primitive"

    def __post_init__(self) -> None:
        if self.touch_surface not in TOUCH_SURFACES:
            raise ValueError(f"touch_surface must be one of {', '.join(TOUCH_SURFACES)}, got {self.touch_surface!r}")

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
    from contactbench.data.sim.kernels import first_order_lowpass

    a = math.exp(-2 * math.pi * cutoff / fs)
    white = rng.normal(size=(n, joints))
    colored = np.empty_like(white)
    first_order_lowpass(white, 1.0 - a, a, colored)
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

    from contactbench.data.sim import kernels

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
    nominal_data, drive_data = nominal.create_data(), drive.createData()
    alpha = 1.0 - math.exp(-2 * math.pi * config.tau_ext_cutoff * T)
    moving = desired.moving

    q = scenario.q_home.astype(np.float64).copy()
    # start in equilibrium: the impedance spring holds the plant's gravity error
    q = q + (plant.gravity(q) - nominal.gravity(q)) / Kp
    friction = plant.friction_arrays
    viscous = bool(np.any(friction[4]))

    # the loop's state and constants, its inputs and outputs, in the compiled kernels' layout
    state = np.zeros((len(kernels.STATE_ROWS), joints))
    state[kernels.Q] = q
    state[kernels.TAU_EXT] = plant.gravity(q) - nominal.gravity(q)
    state[[kernels.KP, kernels.KD, kernels.ROTOR]] = Kp, Kd, rotor
    state[kernels.P1:kernels.VISCOUS + 1] = friction
    series = np.stack([q_noise, dq_noise, q_d, dq_d, ddq_d, model_error, tau_noise, offset])
    outputs = np.empty((len(kernels.OUTPUTS), n, joints))
    loads = _TouchLoads(scenario.touches, profiles, plant, state, n, robot, config.touch_surface)
    # the touches active at each step (indices into scenario.touches), None where none is
    touching: list[tuple[int, ...] | None] = [None] * n
    for i, (lo, hi) in enumerate(spans):
        for k in range(lo, hi):
            touching[k] = (touching[k] or ()) + (i,)
    q, dq, q_m, dq_m, tau_in = (state[row] for row in (kernels.Q, kernels.DQ, kernels.QM, kernels.DQM,
                                                        kernels.TAU_IN))
    rnea, gravity, aba = pin.rnea, pin.computeGeneralizedGravity, pin.aba
    sense, command, advance = kernels.sense, kernels.command, kernels.advance

    sense(0, state, series)
    for k, (active_touches, dq_d_k, ddq_d_k) in enumerate(zip(touching, dq_d, ddq_d)):
        # Franka torque interface: the user law excludes gravity; the robot adds its nominal gravity
        g_nom = gravity(model_n, nominal_data, q_m)
        feed_forward = rnea(model_n, nominal_data, q_m, dq_d_k, ddq_d_k) if moving else g_nom
        model_torque = rnea(model_n, nominal_data, q_m, dq_m, ddq_d_k)  # of tau_ext: measured signals only
        if active_touches:
            loads(k, active_touches)
        command(k, state, series, g_nom, feed_forward, moving, viscous)
        ddq = aba(drive, drive_data, q, dq, tau_in)
        advance(k, state, series, outputs, ddq, model_torque, T, alpha)

    trace = PlantTrace(t=t, desired=desired, q=outputs[kernels.OUT_Q], dq=outputs[kernels.OUT_DQ],
                       tau_J=outputs[kernels.OUT_TAU_J], tau_J_d=outputs[kernels.OUT_TAU_J_D],
                       tau_ext=outputs[kernels.OUT_TAU_EXT], applied=applied,
                       true_ext=outputs[kernels.OUT_TRUE_EXT], true_link=loads.true_link, true_force=loads.true_force,
                       touch_points={i: contact.points[0] for i, contact in loads.contacts.items()})
    return record(scenario, trace, config, rng)


@dataclass
class _Contact:
    """A touch's contact, fixed at first contact: its points in the body frame (m) and the loads' axes."""

    joint: int  # Pinocchio joint id of the touched body
    points: np.ndarray  # (k, 3): the contact point; a grab's far point and the hand's anchor follow
    axes: np.ndarray  # (4, 3): the pull's direction, and a grab's squeeze and twist axes and anchor (world, m)
    params: np.ndarray  # a grab's `contactbench.data.sim.kernels.grab_load` parameters
    positions: np.ndarray  # (k, 3) scratch: the points in the world frame
    jacobians: np.ndarray  # (k, 3, n) scratch: their linear Jacobians
    scratch: np.ndarray  # (7, n) scratch of the load kernels
    grab: bool
    anchor_jacobian: np.ndarray  # (3, n): a grab's hand anchor's row of ``jacobians`` (a view)


class _TouchLoads:
    """The touches' loads on the plant, step by step (plant kinematics, De Luca sign).

    Calling it with a step and the touches active at that step adds their joint torques to
    the state's external torque row (`contactbench.data.sim.kernels.EXT`) and records the true net force and
    touched link of the step; each touch's contact is fixed at its first active step.
    """

    def __init__(self, touches: list[Touch], profiles: list[np.ndarray], plant, state: np.ndarray, n: int,
                 robot: RobotSpec, surface: str):
        import pinocchio as pin

        from contactbench.data.sim import kernels

        self.kernels = kernels
        self.touches, self.profiles, self.plant, self.state = touches, profiles, plant, state
        self.robot, self.surface = robot, surface
        self.data = plant.create_data()
        self.contacts: dict[int, _Contact] = {}
        self.true_force, self.true_link = np.zeros((n, 3)), np.zeros(n, np.int16)
        self._joint_jacobians, self._joint_jacobian = pin.computeJointJacobians, pin.getJointJacobian
        self._frame = pin.LOCAL_WORLD_ALIGNED
        self._q, self._dq = state[kernels.Q], state[kernels.DQ]

    def __call__(self, k: int, active: tuple[int, ...]) -> None:
        model, data, q, kernels = self.plant.model, self.data, self._q, self.kernels
        self._joint_jacobians(model, data, q)
        for i in active:
            touch = self.touches[i]
            contact = self.contacts.get(i)
            if contact is None:
                contact = self.contacts[i] = _contact(touch, q, self.plant, data, self.robot, self.surface)
            placement = data.oMi[contact.joint]
            J = self._joint_jacobian(model, data, contact.joint, self._frame)
            kernels.point_jacobians(contact.points.dot(placement.rotation.T), placement.translation, J,
                                    contact.positions, contact.jacobians)
            if contact.grab:
                velocity = contact.anchor_jacobian.dot(self._dq)  # ndarray.dot: the BLAS call of @, less overhead
                kernels.grab_load(self.profiles[i][k], contact.axes, contact.params, contact.positions,
                                  contact.jacobians, velocity, self.state, self.true_force[k], contact.scratch)
            else:
                kernels.push_load(self.profiles[i][k], contact.axes[0], contact.jacobians, self.state,
                                  self.true_force[k], contact.scratch)
            self.true_link[k] = touch.site.link


def _contact(touch: Touch, q, plant, data, robot: RobotSpec, surface: str) -> _Contact:
    """A touch's `_Contact` from its `_contact_points`."""
    entry = _contact_points(touch, q, plant, data, robot, surface)
    points = entry["points"]
    axes = np.zeros((4, 3))
    axes[0] = entry["direction"]
    params = np.zeros(7)
    if touch.gesture == "G":
        axes[1:] = entry["squeeze_axis"], entry["twist_axis"], entry["rest"]
        p = touch.params
        params[:] = p["level"], p["twist"], touch.site.radius, p["net"], p["hand_load"], p["stiffness"], p["damping"]
    jacobians = np.empty((len(points), 3, plant.n_joints))
    return _Contact(joint=plant.joint_id(touch.site.joint), points=points, axes=axes, params=params,
                    positions=np.empty(points.shape), jacobians=jacobians, scratch=np.empty((7, plant.n_joints)),
                    grab=touch.gesture == "G", anchor_jacobian=jacobians[-1])


def _contact_points(touch: Touch, q, plant, data, robot: RobotSpec, surface: str) -> dict[str, Any]:
    """Fix a touch's contact point(s) in the body frame at first contact.

    The point lies on the side the human comes from, ``radius`` from the body's z
    axis, shifted tangentially; a grab adds the opposite point and the hand's anchor.
    With ``surface="mesh"`` each point is instead where the finger, moving along the push through
    that tangential line, enters the body's collision mesh (`_mesh_point`), and a push's force is
    kept inside the fingertip's friction cone there.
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
    if surface == "mesh":
        points[0], inward = _mesh_point(robot, site.link, placement, center + tangent, direction)
        if touch.gesture != "G":  # a grab holds the body from both sides: its pull is not one fingertip's
            entry["direction"] = _inside_cone(direction, inward, FINGER_FRICTION)
    if touch.gesture == "G":
        far = center - site.radius * side + tangent
        if surface == "mesh":
            far = _mesh_point(robot, site.link, placement, center + tangent, -direction)[0]
        points += [far, center]
        # the couple's direction, fixed with the contact (computed here once, not per 1 kHz step)
        entry.update(squeeze_axis=side, axis=axis.copy(), rest=center.copy(), twist_axis=np.cross(axis, side))
    entry["points"] = np.array([placement.actInv(p) for p in points])
    return entry


def _mesh_point(robot: RobotSpec, body: int, placement, through: np.ndarray,
                direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a finger moving along ``direction`` (world) on the line through ``through`` (world, m) meets the body.

    The first entry of that line into the body's collision surface (`data.surface.surface_hit`); where the line
    misses the body, the surface point facing the push nearest the line. Returns the point and the inward
    normal, world frame.
    """
    from contactbench.data.surface import robot_surface, surface_hit

    rotation = placement.rotation
    start = placement.actInv(through - 2.0 * direction)  # 2 m back: outside any body of an arm
    along = rotation.T @ direction
    hit = surface_hit(robot, body, start, along)
    if hit is None:
        samples = robot_surface(robot, spacing=0.005)
        rows = (samples.body == body) & (samples.normals @ along > 0)
        if not rows.any():  # no face turns towards the push (a cylinder pushed along its axis): the nearest point
            rows = samples.body == body
        relative = samples.points[rows] - placement.actInv(through)
        apart = np.linalg.norm(relative - np.outer(relative @ along, along), axis=1)
        nearest = int(np.argmin(apart))
        hit = samples.points[rows][nearest], samples.normals[rows][nearest]
    return placement.act(hit[0]), rotation @ hit[1]


def _inside_cone(direction: np.ndarray, inward: np.ndarray, mu: float) -> np.ndarray:
    """The push ``direction`` (unit) where it lies inside the friction cone about ``inward``, else on the cone.

    A finger pushing more obliquely slides until friction holds: the force then lies on the cone's edge,
    in the plane of the push and the normal.
    """
    half_angle = math.atan(mu)
    along = float(direction @ inward)
    if along >= math.cos(half_angle):
        return direction
    tangent = direction - along * inward
    length = float(np.linalg.norm(tangent))
    if length < 1e-12:
        return inward.copy()
    return math.cos(half_angle) * inward + math.sin(half_angle) * tangent / length
