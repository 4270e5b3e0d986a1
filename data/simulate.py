"""A Franka-like touch simulator: labelled recordings when no robot is at hand.

The plant is a Pinocchio Panda (example-robot-data URDF, fingers locked, hand on)
integrated at 1 kHz under a joint impedance controller. It is deliberately *not*
the detectors' model (DESIGN.md, "Simulator"; observers_background.md §6):

- perturbed inertial parameters (per link mass, CoM, inertia) and Gaz friction
  with spread, optionally a payload the nominal model does not know;
- an unmeasured, coloured high-frequency torque error on the plant (joint
  elasticity and vibration a rigid model lacks), larger while the arm moves;
- torque noise plus a slow offset walk, velocity noise, stale samples of a
  200 Hz logger re-reading a slower state stream, stamp jitter and dropped samples.

The controller follows a Franka's torque interface: the user law (impedance plus
feed-forward) excludes gravity, which the robot adds from its own *nominal* model.
The recorded ``tau_ext`` is Franka-like: a low-pass of tau_J minus the nominal model
torque, so it moves *with* tau_J. Human touches are forces at points on link 7 and
the hand (`touch_sites`): single and double taps, pushes and grabs whose magnitudes
and durations are drawn from `GestureRanges`. The contact label is the applied force
above a small glove-like threshold. Everything is seeded.

Default numbers and where they come from (all are parameters):

===========================  =========================================================
joint impedance               k = 3000..2000 Nm/rad, the internal joint impedance of libfranka's
                              setDefaultBehavior (examples/examples_common.cpp), which holds a static pose
                              as in the real trials; d critically damps pose 1 with the rotor inertia (assumed)
rotor inertia                 0.4..0.1 kg m^2 reflected motor inertia before the link-side sensor (assumed)
tau_J noise                   chosen so std(diff tau_J)/sqrt 2 matches the real trials (DESIGN.md) after stale samples
stale samples                 55 %: 60 % of consecutive tau_J samples are equal in the real 200 Hz trials
tau_ext low-pass              6 Hz: the real tau_ext lags tau_J by 30 ms (6 samples) at gain 0.9
gesture ranges                observers_background.md §6.2 (taps 2-15 N, pushes 5-30 N with 8-12 Hz tremor, grabs)
glove threshold               1 N (the glove sends frames while a finger pressure exceeds its threshold)
===========================  =========================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from data.recording import GESTURE_IDS, Recording, RecordingMeta, Truth

SIMULATOR_VERSION = "1"

#: Pose 1 is the configuration of the real trials in shared/realdata (q_d of every trial).
POSES: dict[str, tuple[float, ...]] = {
    "1": (0.062, 0.688, -0.079, -1.621, 0.028, 2.288, 0.847),
    "2": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),  # libfranka's "ready" pose
    "3": (0.6, 0.25, -0.3, -1.95, 0.2, 2.25, 0.4),  # reaching forward-left, lower
    "4": (-0.7, 0.1, 0.45, -2.45, -0.3, 2.6, 1.3),  # turned right, elbow high
}

#: Sides a human pushes from; the force points away from that side (base frame).
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "left": (0.0, -1.0, 0.0),   # from the robot's left (+y side), pushing towards -y
    "right": (0.0, 1.0, 0.0),
    "front": (-1.0, 0.0, 0.0),  # from the front (+x side), pushing back
    "back": (1.0, 0.0, 0.0),
    "up": (0.0, 0.0, 1.0),      # from below, lifting
}

HAND_LINK = 8  # label of the Franka hand in truth.link (it rides on joint 7)


@dataclass(frozen=True)
class TouchSite:
    """A touch location: a height along a body's z axis in its joint frame.

    The contact point lies at ``radius`` from the axis on the side the human comes
    from, with a small tangential offset, so pushes also twist the joint.
    """

    name: str
    link: int  # 1..7, or HAND_LINK
    height: float  # m along the joint frame's z axis
    radius: float  # m

    @property
    def joint(self) -> int:
        """The joint whose body carries this site."""
        return 7 if self.link == HAND_LINK else self.link


def touch_sites(links: Sequence[int] = (7, HAND_LINK)) -> list[TouchSite]:
    """Ten sites on link 7 and the hand (4 on the link, 6 on the hand), or sites on other links.

    Link 7 spans about z = -0.05 .. 0.107 m (the flange) in joint 7's frame, the hand
    about 0.107 .. 0.23 m (example-robot-data URDF). Other links get two sites at
    their joint frame, 6 cm from the axis.
    """
    sites: list[TouchSite] = []
    for link in links:
        if link == 7:
            sites += [TouchSite(f"link7-{i}", 7, z, 0.045) for i, z in enumerate((-0.02, 0.02, 0.05, 0.085))]
        elif link == HAND_LINK:
            sites += [TouchSite(f"hand-{i}", HAND_LINK, z, 0.035) for i, z in enumerate((0.12, 0.14, 0.16, 0.18, 0.20, 0.22))]
        elif 1 <= link <= 6:
            sites += [TouchSite(f"link{link}-{i}", link, z, 0.06) for i, z in enumerate((-0.03, 0.03))]
        else:
            raise ValueError(f"no touch sites for link {link}")
    return sites


@dataclass(frozen=True)
class GestureRanges:
    """Ranges (low, high) gesture parameters are drawn from, uniformly.

    Sources: observers_background.md §6.2 (its tap, push and grab rows) unless noted.
    """

    tap_duration: tuple[float, float] = (0.06, 0.15)  # s, half-sine contact
    tap_peak: tuple[float, float] = (4.0, 15.0)  # N
    double_tap_gap: tuple[float, float] = (0.10, 0.25)  # s between the two taps
    push_ramp: tuple[float, float] = (0.10, 0.30)  # s up and down
    push_hold: tuple[float, float] = (0.25, 1.2)  # s
    push_force: tuple[float, float] = (4.0, 16.0)  # N sustained; real trials' peak torques (DESIGN.md) bound it
    tremor_freq: tuple[float, float] = (8.0, 12.0)  # Hz, physiological tremor
    tremor_amp: tuple[float, float] = (0.02, 0.05)  # fraction of the level
    grab_squeeze: tuple[float, float] = (10.0, 40.0)  # N per side, opposing
    grab_net: tuple[float, float] = (1.0, 10.0)  # N net pull/lift
    grab_hold: tuple[float, float] = (0.4, 1.5)  # s
    grab_stiffness: tuple[float, float] = (100.0, 1000.0)  # N/m, hand holding the link
    grab_damping: tuple[float, float] = (5.0, 30.0)  # N s/m
    rest: tuple[float, float] = (0.7, 1.5)  # s of no contact between gestures


@dataclass(frozen=True)
class SimulationConfig:
    """Plant, controller and sensor parameters of one simulated robot. Units SI.

    Per-joint tuples list joints 1..7.
    """

    fs_sim: float = 1000.0
    fs_record: float = 200.0
    stiffness: tuple[float, ...] = (3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0)
    damping: tuple[float, ...] = (190.0, 195.0, 145.0, 115.0, 36.0, 35.0, 29.0)
    # reflected motor inertia on the motor side of the link-side torque sensor [assumption: a
    # 1e-5 kg m^2 class rotor behind a ~100:1 gear]; it is what keeps libfranka's gains stable at 1 kHz
    rotor_inertia: tuple[float, ...] = (0.4, 0.4, 0.3, 0.3, 0.1, 0.1, 0.1)
    # plant vs nominal model
    mass_spread: float = 0.05
    com_spread: float = 0.005
    inertia_spread: float = 0.10
    friction_spread: float = 0.30
    payload_error_kg: float = 0.0
    # unmeasured coloured torque on the plant: rest level + level per rad/s^2 of commanded acceleration
    model_error_rest: tuple[float, ...] = (0.02, 0.02, 0.02, 0.015, 0.005, 0.003, 0.002)
    model_error_motion: tuple[float, ...] = (0.35, 0.7, 0.35, 0.35, 0.1, 0.06, 0.05)
    model_error_cutoff: float = 25.0  # Hz
    # sensors
    tau_noise: tuple[float, ...] = (0.12, 0.11, 0.09, 0.035, 0.006, 0.017, 0.021)  # Nm white
    tau_offset_walk: float = 0.003  # Nm / sqrt(s)
    dq_noise: tuple[float, ...] = (3e-4, 3e-4, 3e-4, 3e-4, 1e-4, 1e-4, 1e-4)  # rad/s at rest
    dq_noise_motion: float = 0.004  # extra rad/s per rad/s of commanded speed
    q_noise: float = 2e-6  # rad
    tau_ext_cutoff: float = 6.0  # Hz
    stale_probability: float = 0.55  # at fs_record < fs_sim only
    drop_probability: float = 0.003
    stamp_jitter: float = 2e-6  # s
    glove_threshold: float = 1.0  # N

    def with_(self, **changes: Any) -> SimulationConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    @classmethod
    def ideal(cls, **changes: Any) -> SimulationConfig:
        """Perfect model, no noise, no error, no timing artefacts (for correctness tests)."""
        zero = (0.0,) * 7
        values = dict(
            mass_spread=0.0, com_spread=0.0, inertia_spread=0.0, friction_spread=0.0, model_error_rest=zero,
            model_error_motion=zero, tau_noise=zero, tau_offset_walk=0.0, dq_noise=zero, dq_noise_motion=0.0, q_noise=0.0,
            stale_probability=0.0, drop_probability=0.0, stamp_jitter=0.0,
        )
        values.update(changes)
        return cls(**values)


@dataclass(frozen=True)
class Touch:
    """One scheduled gesture: when, what, where, how hard."""

    start: float  # s
    gesture: str  # ST, DT, P, G
    site: TouchSite
    direction: str
    params: dict[str, float] = field(default_factory=dict)

    def duration(self) -> float:
        """Seconds from first to last applied force."""
        p = self.params
        if self.gesture == "ST":
            return p["duration"]
        if self.gesture == "DT":
            return 2 * p["duration"] + p["gap"]
        return 2 * p["ramp"] + p["hold"]


def draw_touch(rng: np.random.Generator, gesture: str, site: TouchSite, direction: str, start: float,
               ranges: GestureRanges) -> Touch:
    """Draw a gesture's parameters from ``ranges``."""
    def u(bounds: tuple[float, float]) -> float:
        return float(rng.uniform(*bounds))

    if gesture in ("ST", "DT"):
        params = {"duration": u(ranges.tap_duration), "peak": u(ranges.tap_peak)}
        if gesture == "DT":
            params.update(gap=u(ranges.double_tap_gap), peak2=u(ranges.tap_peak))
    elif gesture == "P":
        params = {"ramp": u(ranges.push_ramp), "hold": u(ranges.push_hold), "level": u(ranges.push_force),
                  "tremor_freq": u(ranges.tremor_freq), "tremor_amp": u(ranges.tremor_amp),
                  "phase": u((0.0, 2 * math.pi)), "drift": u((-0.15, 0.15))}
    elif gesture == "G":
        params = {"ramp": u(ranges.push_ramp), "hold": u(ranges.grab_hold), "level": u(ranges.grab_squeeze),
                  "net": u(ranges.grab_net), "stiffness": u(ranges.grab_stiffness), "damping": u(ranges.grab_damping),
                  "tremor_freq": u(ranges.tremor_freq), "tremor_amp": u(ranges.tremor_amp),
                  "phase": u((0.0, 2 * math.pi)), "drift": 0.0}
    else:
        raise ValueError(f"unknown gesture {gesture!r} (ST, DT, P, G)")
    params["tangent"] = u((-0.02, 0.02))  # m, off-axis offset of the contact point
    return Touch(start=start, gesture=gesture, site=site, direction=direction, params=params)


def force_profile(touch: Touch, t: np.ndarray) -> np.ndarray:
    """Applied force magnitude (N) of a touch at absolute times ``t`` (0 outside it).

    Taps are half-sines; pushes and grabs ramp up and down with raised cosines, hold
    with tremor and a slow drift.
    """
    p = touch.params
    tau = t - touch.start
    out = np.zeros_like(t)

    def half_sine(offset: float, duration: float, peak: float) -> None:
        inside = (tau >= offset) & (tau < offset + duration)
        out[inside] += peak * np.sin(np.pi * (tau[inside] - offset) / duration)

    if touch.gesture == "ST":
        half_sine(0.0, p["duration"], p["peak"])
    elif touch.gesture == "DT":
        half_sine(0.0, p["duration"], p["peak"])
        half_sine(p["duration"] + p["gap"], p["duration"], p["peak2"])
    else:
        ramp, hold, level = p["ramp"], p["hold"], p["level"]
        total = 2 * ramp + hold
        inside = (tau >= 0) & (tau < total)
        x = tau[inside]
        envelope = np.where(
            x < ramp, 0.5 - 0.5 * np.cos(np.pi * x / ramp),
            np.where(x < ramp + hold, 1.0, 0.5 + 0.5 * np.cos(np.pi * (x - ramp - hold) / ramp)),
        )
        shape = 1.0 + p["drift"] * (x / total) + p["tremor_amp"] * np.sin(2 * np.pi * p["tremor_freq"] * x + p["phase"])
        out[inside] = level * envelope * shape
    return out


# ------------------------------------------------------------------ trajectories
def quintic_moves(q0: np.ndarray, waypoints: Sequence[np.ndarray], durations: Sequence[float], rests: Sequence[float],
                  t: np.ndarray, start: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired q, dq, ddq of rest-to-rest quintic moves through ``waypoints`` (1 kHz grid ``t``)."""
    n = t.size
    q = np.tile(q0, (n, 1)).astype(np.float64)
    dq = np.zeros((n, q0.size))
    ddq = np.zeros((n, q0.size))
    current, t_move = np.asarray(q0, dtype=np.float64), start
    for target, duration, rest in zip(waypoints, durations, rests):
        target = np.asarray(target, dtype=np.float64)
        s = np.clip((t - t_move) / duration, 0.0, 1.0)[:, None]
        inside = ((t >= t_move) & (t < t_move + duration))[:, None]
        after = (t >= t_move + duration)[:, None]
        delta = target - current
        pos = current + delta * (10 * s**3 - 15 * s**4 + 6 * s**5)
        vel = delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        acc = delta * (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        q = np.where(inside, pos, np.where(after, target, q))
        dq = np.where(inside, vel, np.where(after, 0.0, dq))
        ddq = np.where(inside, acc, np.where(after, 0.0, ddq))
        current, t_move = target, t_move + duration + rest
    return q, dq, ddq


def _colored_noise(rng: np.random.Generator, n: int, joints: int, cutoff: float, fs: float) -> np.ndarray:
    """Unit-variance white noise through a first-order low-pass at ``cutoff`` Hz."""
    from scipy.signal import lfilter

    a = math.exp(-2 * math.pi * cutoff / fs)
    white = rng.normal(size=(n, joints))
    colored = lfilter([1.0 - a], [1.0, -a], white, axis=0)
    return colored / math.sqrt((1.0 - a) / (1.0 + a))


# ------------------------------------------------------------------ simulation
@dataclass
class Scenario:
    """What one recording holds: a desired trajectory and a list of touches."""

    name: str
    pose: str
    q_home: np.ndarray
    duration: float
    touches: list[Touch] = field(default_factory=list)
    waypoints: list[np.ndarray] = field(default_factory=list)
    move_durations: list[float] = field(default_factory=list)
    move_rests: list[float] = field(default_factory=list)
    move_start: float = 0.0
    trial: str | None = None
    seed: int | None = None


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def simulate(scenario: Scenario, nominal, plant, config: SimulationConfig, rng: np.random.Generator) -> Recording:
    """Integrate one scenario and return its recording.

    Parameters
    ----------
    scenario : Scenario
    nominal : observers.dynamics.RobotModel
        The robot's own model (gravity compensation, Franka-like tau_ext).
    plant : observers.dynamics.RobotModel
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
    q_d, dq_d, ddq_d = quintic_moves(
        scenario.q_home, scenario.waypoints, scenario.move_durations, scenario.move_rests, t, scenario.move_start
    )

    # Everything random is drawn up front, in a fixed order.
    accel_level = np.abs(ddq_d)
    model_error = _colored_noise(rng, n, joints, config.model_error_cutoff, config.fs_sim) * (
        np.asarray(config.model_error_rest) + np.asarray(config.model_error_motion) * accel_level
    )
    tau_noise = rng.normal(size=(n, joints)) * np.asarray(config.tau_noise)
    offset = np.cumsum(rng.normal(size=(n, joints)), axis=0) * config.tau_offset_walk * math.sqrt(T)
    dq_noise = rng.normal(size=(n, joints)) * (np.asarray(config.dq_noise) + config.dq_noise_motion * np.abs(dq_d))
    q_noise = rng.normal(size=(n, joints)) * config.q_noise

    # Human forces per touch at the 1 kHz grid.
    profiles = [force_profile(touch, t) for touch in scenario.touches]
    active = [np.flatnonzero(p > 0) for p in profiles]
    spans = [(int(a[0]), int(a[-1]) + 1) if a.size else (0, 0) for a in active]
    applied = np.zeros(n)  # the glove's view: strongest finger force
    for p in profiles:
        applied = np.maximum(applied, p)

    Kp = np.asarray(config.stiffness)
    Kd = np.asarray(config.damping)
    rotor = np.asarray(config.rotor_inertia)
    model_n = nominal.model
    drive = plant.model.copy()  # link plus rotor: what the motor torque accelerates
    drive.armature = rotor
    nominal_data, plant_data, drive_data = nominal.create_data(), plant.create_data(), drive.createData()
    rnea, gravity, aba = pin.rnea, pin.computeGeneralizedGravity, pin.aba
    friction = plant.friction_torque
    alpha = 1.0 - math.exp(-2 * math.pi * config.tau_ext_cutoff * T)
    moving = bool(np.any(dq_d) or np.any(ddq_d))

    q = scenario.q_home.astype(np.float64).copy()
    dq = np.zeros(joints)
    # start in equilibrium: the impedance spring holds the plant's gravity error
    q = q + (plant.gravity(q) - nominal.gravity(q)) / Kp
    tau_ext_filtered = plant.gravity(q) - nominal.gravity(q)

    rec_q = np.empty((n, joints)); rec_dq = np.empty((n, joints)); rec_tau = np.empty((n, joints))
    rec_taud = np.empty((n, joints)); rec_ext = np.empty((n, joints))
    true_ext = np.zeros((n, joints)); true_force = np.zeros((n, 3)); true_link = np.zeros(n, np.int16)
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

    return _record(scenario, config, rng, t, q_d, dq_d, rec_q, rec_dq, rec_tau, rec_taud, rec_ext,
                   applied, true_ext, true_link, true_force)


def _touch_torque(touch: Touch, index: int, magnitude: float, q, dq, plant, data, state):
    """External joint torque and net force of one touch (plant kinematics, De Luca sign)."""
    site = touch.site
    direction = np.asarray(DIRECTIONS[touch.direction])
    if index not in state:
        state[index] = _contact_points(touch, q, plant, data)
    entry = state[index]
    positions, jacobians = plant.point_jacobians(q, site.joint, entry["points"], data)
    if touch.gesture != "G":
        force = magnitude * direction
        return jacobians[0].T @ force, force
    p = touch.params
    grip = magnitude / p["level"]
    squeeze = magnitude * entry["squeeze_axis"]  # the axis points to the human: this presses the near side in
    # the holding hand: a net pull plus a spring-damper about where the grab began, both fading with the grip
    velocity = jacobians[2] @ dq
    net = grip * (p["net"] * direction - p["stiffness"] * (positions[2] - entry["rest"]) - p["damping"] * velocity)
    torque = jacobians[0].T @ (-squeeze) + jacobians[1].T @ squeeze + jacobians[2].T @ net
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
    entry: dict[str, Any] = {}
    if touch.gesture == "G":
        points += [center - site.radius * side + tangent, center]
        entry.update(squeeze_axis=side, rest=center.copy())
    entry["points"] = np.array([placement.actInv(p) for p in points])
    return entry


def _record(scenario, config, rng, t, q_d, dq_d, q, dq, tau, tau_d, tau_ext, applied, true_ext, true_link, true_force):
    """Down-sample the 1 kHz stream to the logger: stale repeats, drops, jitter, labels."""
    step = int(round(config.fs_sim / config.fs_record))
    picks = np.arange(0, t.size, step)
    keep = rng.random(picks.size) >= config.drop_probability
    keep[0] = True
    picks = picks[keep]
    source = picks.copy()
    if step > 1 and config.stale_probability > 0:
        stale = rng.random(picks.size) < config.stale_probability
        stale[0] = False
        last = 0
        for i in range(picks.size):
            if stale[i]:
                source[i] = source[last]
            else:
                last = i
    bound = 0.4 / config.fs_record  # jitter never reorders samples
    stamps = t[picks] + np.clip(rng.normal(0.0, config.stamp_jitter, picks.size), -bound, bound)
    stamps -= stamps[0]
    contact = (applied[picks] > config.glove_threshold).astype(np.uint8)
    gesture = np.zeros(picks.size, np.int8)
    for touch in scenario.touches:
        span = (t[picks] >= touch.start) & (t[picks] < touch.start + touch.duration())
        gesture[span & (contact == 1)] = GESTURE_IDS[touch.gesture]
    contact[(gesture == 0)] = 0
    meta = RecordingMeta(
        name=scenario.name, robot="panda", hand=True, pose=scenario.pose, source="sim", trial=scenario.trial,
        seed=scenario.seed, fs=config.fs_record,
        extra={
            "simulator_version": SIMULATOR_VERSION,
            "motion": "free" if scenario.waypoints else "static",
            "touches": [
                {"start": round(x.start, 6), "gesture": x.gesture, "site": x.site.name, "link": x.site.link,
                 "direction": x.direction, **{k: round(v, 6) for k, v in x.params.items()}}
                for x in scenario.touches
            ],
        },
    )
    return Recording(
        t=stamps, q=q[source], dq=dq[source], q_d=q_d[picks], dq_d=dq_d[picks], tau_J=tau[source],
        tau_J_d=tau_d[source], tau_ext=tau_ext[source], contact=contact, gesture=gesture,
        truth=Truth(tau_ext=true_ext[picks], link=true_link[picks], force=true_force[picks]), meta=meta,
    )


# -------------------------------------------------------------------- scenarios
JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])  # Panda URDF limits, rad
JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def free_motion_scenario(
    name: str, pose: str, rng: np.random.Generator, *, moves: int = 8, span: float = 0.6,
    speed: tuple[float, float] = (0.5, 1.3), rest: tuple[float, float] = (0.2, 0.6),
) -> Scenario:
    """The arm moving between configurations around a pose, no contact.

    Rest-to-rest quintic moves to random configurations within ``span`` rad of the
    pose (and back at the end), each timed so that its fastest joint peaks at a
    speed drawn from ``speed`` rad/s (a quintic peaks at 1.875 distance / duration).
    """
    home = np.asarray(POSES[pose], dtype=np.float64)
    margin = 0.1
    waypoints = [
        np.clip(home + rng.uniform(-span, span, home.size), JOINT_LOWER + margin, JOINT_UPPER - margin)
        for _ in range(moves - 1)
    ] + [home]
    durations, rests, current = [], [], home
    for target in waypoints:
        distance = float(np.abs(target - current).max())
        durations.append(max(0.3, 1.875 * distance / rng.uniform(*speed)))
        rests.append(float(rng.uniform(*rest)))
        current = target
    start = 0.5
    return Scenario(
        name=name, pose=pose, q_home=home, duration=start + sum(durations) + sum(rests) + 0.3,
        waypoints=waypoints, move_durations=durations, move_rests=rests, move_start=start,
    )


def gesture_scenario(
    name: str, pose: str, rng: np.random.Generator, plan: Sequence[tuple[str, TouchSite, str]],
    ranges: GestureRanges = GestureRanges(), lead_in: float = 1.0,
) -> Scenario:
    """The arm holding a pose while a human performs the planned (gesture, site, direction) touches."""
    touches, start = [], lead_in
    for gesture, site, direction in plan:
        touch = draw_touch(rng, gesture, site, direction, start, ranges)
        touches.append(touch)
        start += touch.duration() + rng.uniform(*ranges.rest)
    return Scenario(name=name, pose=pose, q_home=np.asarray(POSES[pose], dtype=np.float64),
                    duration=start + 0.3, touches=touches)
