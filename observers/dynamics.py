"""Rigid-body dynamics of a torque-sensing arm, built with Pinocchio.

Conventions (observers_background.md §1): link-side dynamics

    M(q) ddq + C(q, dq) dq + g(q) = tau_J - tau_f(dq) + tau_ext,

with tau_J the measured link-side joint torque (gravity included), tau_f the
link-side friction and tau_ext the external joint torque applied *to* the robot
(De Luca sign). ``C`` is Pinocchio's Christoffel-consistent Coriolis matrix, so
dM/dt = C + C^T, which the momentum observer needs.

Shape follows Pinocchio: a `RobotModel` is immutable once built (nominal or
perturbed), and each run keeps its own workspace from `RobotModel.create_data`.
This module depends on numpy and Pinocchio only, so the simulator (``data``) can
use it without an import cycle.
"""

from __future__ import annotations

import copy
import sysconfig
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from data.errors import ContactbenchError

#: Gaz et al. 2019, RA-L 4(4), supplementary Table I: link-side friction of the Panda,
#: tau_f = p1 / (1 + exp(-p2 (dq + p3))) - p1 / (1 + exp(-p2 p3)).
GAZ_P1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
GAZ_P2 = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)
GAZ_P3 = (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526)

PANDA_ARM_JOINTS = tuple(f"panda_joint{j}" for j in range(1, 8))
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
#: Flange (panda_link8) offset along joint 7's z axis, m (example-robot-data URDF).
PANDA_FLANGE_Z = 0.107


class ModelError(ContactbenchError, ValueError):
    """A URDF that cannot be found or built, or a bad model option."""


def panda_urdf() -> Path:
    """The Panda URDF shipped by the PyPI ``example-robot-data`` package (data only, no loader)."""
    roots = {Path(sysconfig.get_paths()[key]) for key in ("purelib", "platlib")}
    for root in roots:
        path = root / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
        if path.is_file():
            return path
    raise ModelError("example-robot-data is not installed: no panda_description/urdf/panda.urdf in site-packages")


@dataclass(frozen=True)
class GazFriction:
    """Smooth, asymmetric link-side friction per joint (Gaz et al. 2019), Nm.

    ``tau_f(0) = 0`` and it saturates at 0.12-0.70 Nm by about 0.2-0.5 rad/s.
    """

    p1: tuple[float, ...] = GAZ_P1
    p2: tuple[float, ...] = GAZ_P2
    p3: tuple[float, ...] = GAZ_P3

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        object.__setattr__(self, "_offset", self.p1 / (1.0 + np.exp(-self.p2 * self.p3)))

    def __call__(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque for joint velocities ``dq`` (rad/s), shape (n,) or (N, n)."""
        return self.p1 / (1.0 + np.exp(-self.p2 * (dq + self.p3))) - self._offset

    def scaled(self, factors: np.ndarray) -> GazFriction:
        """Friction with every joint's saturation level ``p1`` scaled (a plant with more or less friction)."""
        return GazFriction(p1=tuple(self.p1 * factors), p2=tuple(self.p2), p3=tuple(self.p3))


def _link_inertia(urdf: Path, link: str):
    import pinocchio as pin

    node = ET.parse(urdf).getroot().find(f"link[@name='{link}']/inertial")
    if node is None:
        raise ModelError(f"{urdf}: link {link!r} has no <inertial>")
    origin = node.find("origin")
    xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
    inertia = node.find("inertia").attrib
    tensor = np.array([
        [float(inertia["ixx"]), float(inertia["ixy"]), float(inertia["ixz"])],
        [float(inertia["ixy"]), float(inertia["iyy"]), float(inertia["iyz"])],
        [float(inertia["ixz"]), float(inertia["iyz"]), float(inertia["izz"])],
    ])
    return pin.Inertia(float(node.find("mass").get("value")), xyz, tensor)


@lru_cache(maxsize=8)
def _build(urdf: str, lock: tuple[str, ...]):
    import pinocchio as pin

    try:
        full = pin.buildModelFromUrdf(urdf)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"{urdf}: cannot build a model ({exc})") from None
    ids = [full.getJointId(name) for name in lock if full.existJointName(name)]
    return pin.buildReducedModel(full, ids, pin.neutral(full)) if ids else full


class RobotModel:
    """A Pinocchio model of the arm, plus its friction model; immutable once built.

    Build with `RobotModel.panda` or `RobotModel.from_urdf`; derive a mismatched
    "true plant" with `perturbed`. Every dynamics call takes an optional
    workspace ``data`` from `create_data` (one per run or thread).

    Attributes
    ----------
    model : pinocchio.Model
    friction : GazFriction or None
    name : str
    """

    def __init__(self, model, *, friction: GazFriction | None, name: str, urdf: Path):
        self.model = model
        self.friction = friction
        self.name = name
        self.urdf = urdf
        self._data = model.createData()

    # ------------------------------------------------------------ construction
    @classmethod
    def panda(
        cls, *, hand: bool = True, payload_kg: float = 0.0, payload_com: tuple[float, float, float] = (0.0, 0.0, 0.05),
        friction: bool = True,
    ) -> RobotModel:
        """The example-robot-data Panda with its fingers locked.

        Parameters
        ----------
        hand : bool
            Keep the 0.73 kg Franka hand (and fingers) on link 7, as on a real Franka with its hand.
            Without it, link 7 carries its own inertia only (Gaz et al. identified links 1-7 so).
        payload_kg : float
            Extra point-like payload at ``payload_com`` (m, in the flange frame).
        friction : bool
            Attach the Gaz et al. link-side friction model.
        """
        import pinocchio as pin

        urdf = panda_urdf()
        model = copy.deepcopy(_build(str(urdf), PANDA_FINGERS))
        j7 = model.getJointId("panda_joint7")
        if not hand:
            model.inertias[j7] = _link_inertia(urdf, "panda_link7")
        if payload_kg:
            if payload_kg < 0:
                raise ModelError(f"payload_kg must be >= 0, got {payload_kg}")
            com = np.asarray(payload_com, dtype=np.float64) + [0.0, 0.0, PANDA_FLANGE_Z]
            model.inertias[j7] = model.inertias[j7] + pin.Inertia(payload_kg, com, np.eye(3) * 1e-5)
        name = "panda" + ("" if hand else "-nohand") + (f"+{payload_kg:g}kg" if payload_kg else "")
        return cls(model, friction=GazFriction() if friction else None, name=name, urdf=urdf)

    @classmethod
    def from_urdf(cls, path: str | Path, *, lock: tuple[str, ...] = (), friction: GazFriction | None = None) -> RobotModel:
        """Any URDF, with the named joints locked at their neutral position."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: URDF not found")
        return cls(copy.deepcopy(_build(str(path), tuple(lock))), friction=friction, name=path.stem, urdf=path)

    @classmethod
    def for_recording(cls, meta, *, friction: bool = True) -> RobotModel:
        """The nominal model a recording's metadata describes (robot, hand, payload, URDF).

        Models are immutable, so one instance per description is built and shared
        (every estimator keeps its own workspace).
        """
        if not meta.urdf and meta.robot not in ("panda", "fr3"):
            raise ModelError(f"recording {meta.name!r}: no built-in model of robot {meta.robot!r}")
        return _described_model(meta.robot, meta.urdf, meta.hand is not False, float(meta.payload_kg), bool(friction))

    def perturbed(
        self, rng: np.random.Generator, *, mass: float = 0.05, com: float = 0.005, inertia: float = 0.10,
        friction: float = 0.30,
    ) -> RobotModel:
        """A "true plant" copy whose inertial and friction parameters differ from this model.

        Per link: mass x (1 + N(0, ``mass``)), CoM + N(0, ``com``) m per axis, rotational
        inertia about the CoM x (1 + N(0, ``inertia``)) (a positive scale keeps it physical);
        friction saturation x (1 + N(0, ``friction``)), clipped at 0.3. Spreads follow
        observers_background.md §6.1.
        """
        import pinocchio as pin

        model = copy.deepcopy(self.model)
        for j in range(1, model.njoints):
            nominal = model.inertias[j]
            m = nominal.mass * max(0.5, 1.0 + rng.normal(0.0, mass))
            c = nominal.lever + rng.normal(0.0, com, 3)
            rotational = nominal.inertia * max(0.5, 1.0 + rng.normal(0.0, inertia))
            model.inertias[j] = pin.Inertia(m, c, rotational)
        plant_friction = None
        if self.friction is not None:
            plant_friction = self.friction.scaled(np.clip(1.0 + rng.normal(0.0, friction, self.n_joints), 0.3, None))
        return RobotModel(model, friction=plant_friction, name=self.name + "-perturbed", urdf=self.urdf)

    def without_friction(self) -> RobotModel:
        """The same rigid body with no friction model."""
        return RobotModel(self.model, friction=None, name=self.name, urdf=self.urdf)

    # --------------------------------------------------------------- dynamics
    @property
    def n_joints(self) -> int:
        """Degrees of freedom n."""
        return int(self.model.nv)

    def create_data(self):
        """A fresh Pinocchio workspace for this model."""
        return self.model.createData()

    def mass_matrix(self, q: np.ndarray, data=None) -> np.ndarray:
        """M(q), symmetric (n, n), kg m^2."""
        import pinocchio as pin

        data = data or self._data
        M = pin.crba(self.model, data, q)
        return np.triu(M) + np.triu(M, 1).T  # older Pinocchio fills only the upper triangle

    def coriolis(self, q: np.ndarray, dq: np.ndarray, data=None) -> np.ndarray:
        """Christoffel-consistent C(q, dq), so that dM/dt = C + C^T."""
        import pinocchio as pin

        return pin.computeCoriolisMatrix(self.model, data or self._data, q, dq).copy()

    def gravity(self, q: np.ndarray, data=None) -> np.ndarray:
        """g(q), Nm."""
        import pinocchio as pin

        return pin.computeGeneralizedGravity(self.model, data or self._data, q).copy()

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray, data=None) -> np.ndarray:
        """C(q, dq) dq + g(q), Nm."""
        import pinocchio as pin

        return pin.nonLinearEffects(self.model, data or self._data, q, dq).copy()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, data=None) -> np.ndarray:
        """M ddq + C dq + g (RNEA), Nm; friction not included."""
        import pinocchio as pin

        return pin.rnea(self.model, data or self._data, q, dq, ddq).copy()

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, data=None) -> np.ndarray:
        """ddq from the net joint torque ``tau`` (ABA), rad/s^2."""
        import pinocchio as pin

        return pin.aba(self.model, data or self._data, q, dq, tau).copy()

    def friction_torque(self, dq: np.ndarray) -> np.ndarray:
        """Link-side friction tau_f(dq), zeros without a friction model."""
        return np.zeros_like(dq) if self.friction is None else self.friction(dq)

    def momentum(self, q: np.ndarray, dq: np.ndarray, data=None) -> np.ndarray:
        """Generalized momentum p = M(q) dq."""
        return self.mass_matrix(q, data) @ dq

    # ------------------------------------------------------------- kinematics
    def joint_id(self, name_or_index: str | int) -> int:
        """Pinocchio joint id of a joint name or 1-based joint index."""
        if isinstance(name_or_index, (int, np.integer)):
            if not 1 <= int(name_or_index) <= self.n_joints:
                raise ModelError(f"{self.name}: joint index {name_or_index} outside 1..{self.n_joints}")
            return int(name_or_index)
        if not self.model.existJointName(name_or_index):
            raise ModelError(f"{self.name}: no joint named {name_or_index!r}")
        return int(self.model.getJointId(name_or_index))

    def frame_jacobian(self, q: np.ndarray, frame: str, data=None) -> np.ndarray:
        """(6, n) Jacobian of a named frame, linear part first, in world-aligned axes at the frame origin."""
        import pinocchio as pin

        if not self.model.existFrame(frame):
            raise ModelError(f"{self.name}: no frame named {frame!r}")
        data = data or self._data
        fid = self.model.getFrameId(frame)
        return pin.computeFrameJacobian(self.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()

    def point_jacobian(self, q: np.ndarray, joint: str | int, point: np.ndarray, data=None) -> tuple[np.ndarray, np.ndarray]:
        """World position and (3, n) linear Jacobian of a point fixed to a joint's body.

        Parameters
        ----------
        joint : str or int
            The body's parent joint (name or 1-based index; the Panda hand rides on joint 7).
        point : ndarray, shape (3,)
            The point in that joint's frame, m.

        Returns
        -------
        position : ndarray (3,)
        J : ndarray (3, n)
            ``tau_ext = J.T @ F`` for a force F (N, world frame) applied at the point.
        """
        positions, jacobians = self.point_jacobians(q, joint, np.asarray(point, dtype=np.float64)[None, :], data)
        return positions[0], jacobians[0]

    def point_jacobians(self, q: np.ndarray, joint: str | int, points: np.ndarray, data=None) -> tuple[np.ndarray, np.ndarray]:
        """`point_jacobian` for several points (k, 3) on one body: positions (k, 3), Jacobians (k, 3, n)."""
        import pinocchio as pin

        data = data or self._data
        jid = self.joint_id(joint)
        pin.computeJointJacobians(self.model, data, q)
        placement = data.oMi[jid]
        positions = points @ placement.rotation.T + placement.translation
        J = pin.getJointJacobian(self.model, data, jid, pin.LOCAL_WORLD_ALIGNED)
        linear, angular = J[:3], J[3:]
        r = positions - placement.translation
        # v_point = v + omega x r = v - [r]x omega
        cross = np.stack([
            r[:, 1, None] * angular[2] - r[:, 2, None] * angular[1],
            r[:, 2, None] * angular[0] - r[:, 0, None] * angular[2],
            r[:, 0, None] * angular[1] - r[:, 1, None] * angular[0],
        ], axis=1)
        return positions, linear[None] - cross

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, joints={self.n_joints}, friction={self.friction is not None})"

    def __reduce__(self):  # the model pickles; the cached workspace is rebuilt
        return (_restore, (self.model, self.friction, self.name, self.urdf))


@lru_cache(maxsize=16)
def _described_model(robot: str, urdf: str | None, hand: bool, payload_kg: float, friction: bool) -> RobotModel:
    if urdf:
        return RobotModel.from_urdf(urdf, friction=GazFriction() if friction and robot == "panda" else None)
    return RobotModel.panda(hand=hand, payload_kg=payload_kg, friction=friction)


def _restore(model, friction, name, urdf) -> RobotModel:
    return RobotModel(model, friction=friction, name=name, urdf=urdf)
