"""The robot table: every fact contactbench knows about a robot, in one place.

Nothing else in the toolkit names a robot or assumes a joint count: shapes come
from `RobotSpec.n_joints` (or from a recording's arrays), models from
`RobotSpec.urdf_path`, the simulator's per-joint defaults from `RobotSpec.sim`.
A robot that is not in the table is used through its URDF (``--urdf FILE``,
``RecordingMeta.urdf``): `spec_for_urdf` derives what a URDF states (joints,
limits) and leaves the rest unknown.

Entries
-------
``panda``
    Franka Emika Panda, the example-robot-data URDF (fingers locked, hand on).
``fr3``
    Franka Research 3. Same kinematic structure as the Panda; its own joint
    position and velocity limits (Franka's FR3 datasheet, "Robot and interface
    specifications", 2023). **Borrowed from the Panda**: the URDF's link lengths,
    every inertial parameter, the Gaz et al. friction model and the simulator
    defaults. No public identification of FR3 dynamics exists yet.
``kinova-jaco2``
    Kinova Jaco 2 (j2s6s200: 6 joints with joint torque sensors, 2-finger hand),
    the only Kinova arm example-robot-data ships (its Kinova files are the Jaco 2
    of kinova-ros, not a Gen3). Its continuous joints 1, 4, 6 are modelled as
    revolute joints over +-2 pi, so that q has one angle per joint. No
    published friction model: none is applied.
"""

from __future__ import annotations

import math
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path

from contactbench.data.errors import UnknownRobotError

#: Folder of the robot files shipped by the PyPI ``example-robot-data`` package (data only, no loader).
EXAMPLE_ROBOT_DATA = "cmeel.prefix/share/example-robot-data/robots"

#: Gaz et al. 2019, RA-L 4(4), supplementary Table I: link-side friction of the Panda,
#: tau_f = p1 / (1 + exp(-p2 (dq + p3))) - p1 / (1 + exp(-p2 p3)).
GAZ_PANDA_FRICTION = (
    (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489),
    (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336),
    (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526),
)


@dataclass(frozen=True)
class SimDefaults:
    """Per-joint simulator defaults of a robot (SI units; `contactbench.data.sim` reads them).

    stiffness, damping
        Joint impedance the simulated controller holds the pose with (Nm/rad, Nm s/rad).
    rotor_inertia
        Reflected motor inertia before the link-side torque sensor (kg m^2).
    tau_noise
        White torque-sensor noise (Nm).
    dq_noise
        Velocity noise at rest (rad/s).
    model_error_rest, model_error_motion
        Unmeasured coloured torque on the plant: level at rest (Nm) and per rad/s^2 of
        commanded acceleration (Nm s^2/rad).
    """

    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    rotor_inertia: tuple[float, ...]
    tau_noise: tuple[float, ...]
    dq_noise: tuple[float, ...]
    model_error_rest: tuple[float, ...]
    model_error_motion: tuple[float, ...]


@dataclass(frozen=True)
class TouchSites:
    """Where the simulator's human touches a body: heights along its joint's z axis (m) at a radius (m)."""

    heights: tuple[float, ...]
    radius: float


@dataclass(frozen=True)
class RobotSpec:
    """Everything contactbench knows about one robot.

    Attributes
    ----------
    name : str
        Table key (``RecordingMeta.robot``).
    joints : tuple of str
        Arm joint names as the robot publishes them (e.g. on ``/joint_states``), base to tip.
    name_prefixes : tuple of str
        Other stems its joint names are published with: joint j is ``<prefix><j>``, possibly behind
        an arm's own prefix (``left_fr3_joint1``); `robot_for_joint_names` matches them.
    urdf : str
        URDF path, relative to example-robot-data's ``robots`` folder or absolute.
    locked_joints : tuple of str
        URDF joints held at their neutral position (fingers).
    bare_link : str or None
        URDF link of the last body without hand: with ``hand=False`` its inertia alone is kept.
    hand : bool
        Whether the hand is mounted by default.
    flange : float
        Offset of the flange (payload origin) along the last joint's z axis, m.
    friction : tuple (p1, p2, p3) of per-joint tuples, or None
        Gaz et al. link-side friction parameters.
    lower, upper : tuple of float
        Joint position limits, rad.
    velocity_limit, torque_limit : tuple of float
        rad/s and Nm.
    poses : dict
        Named configurations (rad); the simulator's poses.
    rates : tuple of float
        Rates its state is published at, Hz (the first is the native one).
    sites : dict
        Touch sites per body for the simulator; body n + 1 is the hand.
    sim : SimDefaults or None
    surface_spacing : float
        Distance between the contact localiser's candidate points on the surface, m (`data.surface`).
    borrowed : str
        Which facts come from another robot, stated plainly.
    source : str
        Where the numbers come from.
    """

    name: str
    joints: tuple[str, ...]
    urdf: str
    name_prefixes: tuple[str, ...] = ()
    locked_joints: tuple[str, ...] = ()
    bare_link: str | None = None
    hand: bool = True
    flange: float = 0.0
    friction: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
    lower: tuple[float, ...] = ()
    upper: tuple[float, ...] = ()
    velocity_limit: tuple[float, ...] = ()
    torque_limit: tuple[float, ...] = ()
    poses: dict[str, tuple[float, ...]] = field(default_factory=dict)
    rates: tuple[float, ...] = (1000.0,)
    sites: dict[int, TouchSites] = field(default_factory=dict)
    sim: SimDefaults | None = None
    surface_spacing: float = 0.025  # 2.5 cm: below the 5 cm point-error target, ~1,000 points on a Panda
    borrowed: str = ""
    source: str = ""

    @property
    def n_joints(self) -> int:
        """Degrees of freedom n of the arm."""
        return len(self.joints)

    @property
    def hand_link(self) -> int:
        """Body number of the hand in simulator truth (one past the last joint)."""
        return self.n_joints + 1

    def urdf_path(self) -> Path:
        """The URDF file, found in example-robot-data's folder in site-packages unless absolute."""
        path = Path(self.urdf)
        if path.is_absolute():
            if not path.is_file():
                raise UnknownRobotError(f"robot {self.name!r}: URDF {path} not found")
            return path
        for root in {Path(sysconfig.get_paths()[key]) for key in ("purelib", "platlib")}:
            candidate = root / EXAMPLE_ROBOT_DATA / path
            if candidate.is_file():
                return candidate
        raise UnknownRobotError(
            f"robot {self.name!r}: example-robot-data is not installed (no {path} in site-packages)"
        )


_PANDA_SITES = {
    7: TouchSites((-0.02, 0.02, 0.05, 0.085), 0.045),  # link 7 spans about z = -0.05 .. 0.107 m (the flange)
    8: TouchSites((0.12, 0.14, 0.16, 0.18, 0.20, 0.22), 0.035),  # the hand, about 0.107 .. 0.23 m
}

_PANDA_SIM = SimDefaults(
    # libfranka setDefaultBehavior's internal joint impedance (examples/examples_common.cpp)
    stiffness=(3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0),
    damping=(190.0, 195.0, 145.0, 115.0, 36.0, 35.0, 29.0),
    rotor_inertia=(0.4, 0.4, 0.3, 0.3, 0.1, 0.1, 0.1),  # assumed: a 1e-5 kg m^2 rotor behind a ~100:1 gear
    tau_noise=(0.12, 0.11, 0.09, 0.035, 0.006, 0.017, 0.021),  # matches the real trials' tau_J noise
    dq_noise=(3e-4, 3e-4, 3e-4, 3e-4, 1e-4, 1e-4, 1e-4),
    model_error_rest=(0.02, 0.02, 0.02, 0.015, 0.005, 0.003, 0.002),
    model_error_motion=(0.35, 0.7, 0.35, 0.35, 0.1, 0.06, 0.05),
)

_PANDA_POSES = {
    "1": (0.062, 0.688, -0.079, -1.621, 0.028, 2.288, 0.847),  # the real trials' configuration (their q_d)
    "2": (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),  # libfranka's "ready" pose
    "3": (0.6, 0.25, -0.3, -1.95, 0.2, 2.25, 0.4),  # reaching forward-left, lower
    "4": (-0.7, 0.1, 0.45, -2.45, -0.3, 2.6, 1.3),  # turned right, elbow high
}

PANDA = RobotSpec(
    name="panda",
    joints=tuple(f"panda_joint{j}" for j in range(1, 8)),
    urdf="panda_description/urdf/panda.urdf",
    name_prefixes=("panda_joint", "fer_joint"),  # franka_ros2 names the Panda "fer"
    locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
    bare_link="panda_link7",
    hand=True,
    flange=0.107,  # panda_link8 along joint 7's z axis (example-robot-data URDF)
    friction=GAZ_PANDA_FRICTION,
    lower=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    upper=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    velocity_limit=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
    torque_limit=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
    poses=_PANDA_POSES,
    rates=(1000.0, 200.0),  # 1 kHz control loop; the paper's logs are 200 Hz
    sites=_PANDA_SITES,
    sim=_PANDA_SIM,
    source="limits: Franka Control Interface documentation (Panda); friction: Gaz et al. 2019",
)

FR3 = RobotSpec(
    name="fr3",
    joints=tuple(f"fr3_joint{j}" for j in range(1, 8)),
    urdf=PANDA.urdf,
    name_prefixes=("fr3_joint",),
    locked_joints=PANDA.locked_joints,
    bare_link=PANDA.bare_link,
    hand=True,
    flange=PANDA.flange,
    friction=GAZ_PANDA_FRICTION,
    lower=(-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
    upper=(2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
    velocity_limit=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
    torque_limit=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
    poses={"ready": _PANDA_POSES["2"]},
    rates=(1000.0,),
    sites=_PANDA_SITES,
    sim=_PANDA_SIM,
    borrowed="kinematics, inertial parameters, friction and simulator defaults are the Panda's",
    source="limits: Franka Research 3 datasheet (robot and interface specifications)",
)

_TWO_PI = 2.0 * math.pi

KINOVA_JACO2 = RobotSpec(
    name="kinova-jaco2",
    joints=tuple(f"j2s6s200_joint_{j}" for j in range(1, 7)),
    urdf="kinova_description/robots/kinova.urdf",
    bare_link="j2s6s200_link_6",
    hand=True,
    flange=-0.16,  # j2s6s200_end_effector lies 0.16 m along -z of joint 6 (example-robot-data URDF)
    friction=None,
    lower=(-_TWO_PI, 0.820304748437, 0.331612557879, -_TWO_PI, 0.523598775598, -_TWO_PI),
    upper=(_TWO_PI, 5.46288055874, 5.9515727493, _TWO_PI, 5.75958653158, _TWO_PI),
    velocity_limit=(0.628, 0.628, 0.628, 0.838, 0.838, 0.838),
    torque_limit=(40.0, 80.0, 40.0, 20.0, 20.0, 20.0),
    # Kinova's Jaco 2 "home" (275, 167.5, 57.5, 240, 82.5, 75 deg), and a second pose reaching forward
    poses={"1": (4.80, 2.92, 1.00, 4.19, 1.44, 1.31), "2": (4.2, 3.3, 1.4, 4.6, 1.9, 0.8)},
    rates=(100.0,),
    sites={6: TouchSites((-0.02, -0.06), 0.04), 7: TouchSites((-0.12, -0.15, -0.18), 0.04)},
    sim=SimDefaults(
        stiffness=(300.0, 600.0, 300.0, 100.0, 100.0, 100.0),  # assumed: a stiff position hold within 20-80 Nm
        damping=(12.0, 24.0, 12.0, 3.0, 3.0, 3.0),
        rotor_inertia=(0.05, 0.05, 0.05, 0.02, 0.02, 0.02),  # assumed
        tau_noise=(0.1, 0.1, 0.1, 0.05, 0.05, 0.05),  # assumed, of the Panda's order
        dq_noise=(3e-4, 3e-4, 3e-4, 1e-4, 1e-4, 1e-4),
        model_error_rest=(0.02, 0.02, 0.02, 0.005, 0.005, 0.005),
        model_error_motion=(0.2, 0.3, 0.2, 0.05, 0.05, 0.05),
    ),
    borrowed="simulator impedance, noise and rotor inertia are assumptions, not measurements",
    source="kinematics, inertia, limits: example-robot-data kinova.urdf (kinova-ros j2s6s200)",
)

ROBOTS: dict[str, RobotSpec] = {spec.name: spec for spec in (PANDA, FR3, KINOVA_JACO2)}

#: The robot a recording is of when its metadata does not say, and the robot of the paper's data
#: (Song et al. 2025's CSV trials and Gaz et al. 2019's logs are Panda recordings).
DEFAULT_ROBOT = PANDA.name


def robot_spec(name: str) -> RobotSpec:
    """The table entry of a robot name; a clear error lists the known ones."""
    if not isinstance(name, str) or name not in ROBOTS:
        raise UnknownRobotError(f"unknown robot {name!r} (known: {', '.join(ROBOTS)}; otherwise give its URDF)")
    return ROBOTS[name]


def robot_for_joint_names(names: list[str] | tuple[str, ...]) -> RobotSpec | None:
    """The table robot whose joint names are ``names`` (in order), if any.

    Exactly its `RobotSpec.joints` first; otherwise one of its `RobotSpec.name_prefixes` numbered
    1..n for all its n joints, each name possibly behind an arm's prefix (``left_fr3_joint1``).
    """
    names = tuple(names)
    for spec in ROBOTS.values():
        if names == spec.joints:
            return spec
    for spec in ROBOTS.values():
        for prefix in spec.name_prefixes:
            expected = [f"{prefix}{j}" for j in range(1, spec.n_joints + 1)]
            if len(names) == spec.n_joints and all(name.endswith(want) for name, want in zip(names, expected)):
                return spec
    return None


def spec_for_urdf(path: str | Path, *, name: str | None = None) -> RobotSpec:
    """A table entry for any URDF: its movable joints (base to tip) and their limits; no friction, no simulator."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise UnknownRobotError(f"{path}: not a readable URDF ({exc})") from None
    joints, lower, upper, velocity, effort = [], [], [], [], []
    for joint in root.iter("joint"):
        if joint.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        limit = joint.find("limit")
        attrs = limit.attrib if limit is not None else {}
        joints.append(joint.get("name", ""))
        lower.append(float(attrs.get("lower", -_TWO_PI)))
        upper.append(float(attrs.get("upper", _TWO_PI)))
        velocity.append(float(attrs.get("velocity", "nan")))
        effort.append(float(attrs.get("effort", "nan")))
    if not joints:
        raise UnknownRobotError(f"{path}: the URDF has no movable joint")
    return RobotSpec(
        name=name or path.stem, joints=tuple(joints), urdf=str(path.resolve()), hand=False, lower=tuple(lower),
        upper=tuple(upper), velocity_limit=tuple(velocity), torque_limit=tuple(effort),
        source=f"the URDF {path.name}",
    )
