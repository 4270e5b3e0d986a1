"""Rigid-body dynamics of a torque-sensing arm, built with Pinocchio.

Conventions (docs/observers.md §1): link-side dynamics

    M(q) ddq + C(q, dq) dq + g(q) = tau_J - tau_f(dq) + tau_ext,

with tau_J the measured link-side joint torque (gravity included), tau_f the
link-side friction and tau_ext the external joint torque applied *to* the robot
(De Luca sign). ``C`` is Pinocchio's Christoffel-consistent Coriolis matrix, so
dM/dt = C + C^T, which the momentum observer needs.

Shape follows Pinocchio: a `RobotModel` is immutable once built (nominal or
perturbed), and each run keeps its own workspace from `RobotModel.create_data`.
Robots come from the robot table (`contactbench.data.robots`) or any URDF. This
module sits in ``data`` below both the observers and the simulator.
"""

from __future__ import annotations

import copy
import re
import xml.etree.ElementTree as ET
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from contactbench.data.errors import ContactbenchError
from contactbench.data.robots import GAZ_PANDA_FRICTION, ROBOTS, RobotSpec, robot_spec


class ModelError(ContactbenchError, ValueError):
    """A URDF that cannot be found or built, or a bad model option."""


#: Rows of a friction law's `kernel_arrays`: tau_f = p1 / (1 + exp(-p2 (dq + p3))) - offset + viscous dq.
FRICTION_ROWS = ("p1", "p2", "p3", "offset", "viscous")


@dataclass(frozen=True)
class GazFriction:
    """Smooth, asymmetric link-side friction per joint (Gaz et al. 2019), Nm.

    ``tau_f(0) = 0`` and it saturates at 0.12-0.70 Nm by about 0.2-0.5 rad/s.

    A friction law is one class with this interface: ``__call__(dq)`` (the torque, Nm),
    ``scaled(factors)`` (a plant with more or less friction), ``digest()`` (bytes for
    `RobotModel.key`) and ``kernel_arrays()``, the per-joint parameters in the form the
    compiled kernels evaluate (`FRICTION_ROWS`; `contactbench.data.kernels.link_friction`:
    Gaz's sigmoid plus ``viscous dq``). `contactbench.data.identified.FrictionLaw` is the other one.
    """

    p1: tuple[float, ...] = GAZ_PANDA_FRICTION[0]
    p2: tuple[float, ...] = GAZ_PANDA_FRICTION[1]
    p3: tuple[float, ...] = GAZ_PANDA_FRICTION[2]

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        # the sigmoid's value at rest, so that tau_f(0) = 0, Nm
        object.__setattr__(self, "offset", self.p1 / (1.0 + np.exp(-self.p2 * self.p3)))

    def __call__(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque for joint velocities ``dq`` (rad/s), shape (n,) or (N, n)."""
        return self.p1 / (1.0 + np.exp(-self.p2 * (dq + self.p3))) - self.offset

    def scaled(self, factors: np.ndarray) -> GazFriction:
        """Friction with every joint's saturation level ``p1`` scaled (a plant with more or less friction)."""
        return GazFriction(p1=tuple(self.p1 * factors), p2=tuple(self.p2), p3=tuple(self.p3))

    def digest(self) -> bytes:
        """The bytes of the parameters (for `RobotModel.key`)."""
        return np.concatenate([self.p1, self.p2, self.p3]).tobytes()

    def kernel_arrays(self) -> np.ndarray:
        """The law as (5, n) rows `FRICTION_ROWS` (p1 Nm, p2 s/rad, p3 rad/s, offset Nm, viscous 0)."""
        return np.vstack([self.p1, self.p2, self.p3, self.offset, np.zeros_like(self.p1)])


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
    """A Pinocchio model of a URDF with ``lock`` joints fixed; continuous joints become revolute.

    Pinocchio gives a continuous joint two configuration coordinates (cos, sin); contactbench
    holds one angle per joint, so such joints are built as revolute over their stated limits.
    """
    import pinocchio as pin

    try:
        text = Path(urdf).read_text()
        if 'type="continuous"' in text:
            full = pin.buildModelFromXML(re.sub(r'type="continuous"', 'type="revolute"', text))
        else:
            full = pin.buildModelFromUrdf(urdf)
    except (OSError, RuntimeError, ValueError) as exc:
        raise ModelError(f"{urdf}: cannot build a model ({exc})") from None
    ids = [full.getJointId(name) for name in lock if full.existJointName(name)]
    return pin.buildReducedModel(full, ids, pin.neutral(full)) if ids else full


class RobotModel:
    """A Pinocchio model of the arm, plus its friction model; immutable once built.

    Build with `RobotModel.for_robot` (the robot table) or `RobotModel.from_urdf`; derive a mismatched
    "true plant" with `perturbed`. Every dynamics call takes an optional
    workspace ``data`` from `create_data` (one per run or thread).

    Attributes
    ----------
    model : pinocchio.Model
    friction : GazFriction, contactbench.data.identified.FrictionLaw or None
        The link-side friction law (see `GazFriction` for the interface a law implements).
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
    def for_robot(
        cls, robot: str | RobotSpec, *, hand: bool | None = None, payload_kg: float = 0.0,
        payload_com: tuple[float, float, float] = (0.0, 0.0, 0.05), friction: bool = True,
    ) -> RobotModel:
        """The model of a robot of the table (`contactbench.data.robots`), locked joints fixed.

        Parameters
        ----------
        robot : str or RobotSpec
        hand : bool, optional
            Keep the hand on the last link (the table's default when None). Without it, the
            last body carries its own inertia only (``bare_link``; Gaz et al. identified
            the Panda's links 1-7 so).
        payload_kg : float
            Extra point-like payload at ``payload_com`` (m, from the flange, in the last joint's frame).
        friction : bool
            Attach the robot's link-side friction model, where the table has one.
        """
        import pinocchio as pin

        spec = robot if isinstance(robot, RobotSpec) else robot_spec(robot)
        hand = spec.hand if hand is None else bool(hand)
        urdf = spec.urdf_path()
        model = copy.deepcopy(_build(str(urdf), spec.locked_joints))
        if model.nv != spec.n_joints:
            raise ModelError(f"{urdf}: {model.nv} joints after locking, robot {spec.name!r} has {spec.n_joints}")
        last = model.njoints - 1
        if not hand and spec.bare_link:
            model.inertias[last] = _link_inertia(urdf, spec.bare_link)
        if payload_kg:
            if not payload_kg > 0:
                raise ModelError(f"payload_kg must be >= 0, got {payload_kg}")
            com = np.asarray(payload_com, dtype=np.float64) + [0.0, 0.0, spec.flange]
            model.inertias[last] = model.inertias[last] + pin.Inertia(payload_kg, com, np.eye(3) * 1e-5)
        name = spec.name + ("" if hand else "-nohand") + (f"+{payload_kg:g}kg" if payload_kg else "")
        model_friction = GazFriction(*spec.friction) if friction and spec.friction is not None else None
        return cls(model, friction=model_friction, name=name, urdf=urdf)

    @classmethod
    def from_urdf(
        cls, path: str | Path, *, lock: tuple[str, ...] = (), friction: GazFriction | None = None
    ) -> RobotModel:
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
        if not meta.urdf:
            robot_spec(meta.robot)  # a clear error for a robot the table does not know
        return _described_model(meta.robot, meta.urdf, meta.hand, float(meta.payload_kg), bool(friction))

    def perturbed(
        self, rng: np.random.Generator, *, mass: float = 0.05, com: float = 0.005, inertia: float = 0.10,
        friction: float = 0.30,
    ) -> RobotModel:
        """A "true plant" copy whose inertial and friction parameters differ from this model.

        Per link: mass x (1 + N(0, ``mass``)), CoM + N(0, ``com``) m per axis, rotational
        inertia about the CoM x (1 + N(0, ``inertia``)) (a positive scale keeps it physical);
        friction saturation x (1 + N(0, ``friction``)), clipped at 0.3. Spreads follow
        docs/observers.md §5.1.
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

    @cached_property
    def key(self) -> str:
        """A digest of everything that shapes the dynamics: every body's inertia and the friction model."""
        import hashlib

        digest = hashlib.sha1(self.name.encode())
        for inertia in self.model.inertias:
            digest.update(np.asarray(inertia.toDynamicParameters(), dtype=np.float64).tobytes())
        digest.update(np.asarray(self.model.armature).tobytes())
        if self.friction is not None:
            digest.update(self.friction.digest())
        return digest.hexdigest()

    def with_dynamics(self, identified) -> RobotModel:
        """A copy on identified link parameters and friction (`contactbench.data.identified.IdentifiedDynamics`).

        Bodies 1..n take the identified dynamic parameters. When this model's hand state differs from
        the identification's, the nominal hand's parameters are added to (or taken from) the last body,
        so a file identified without the hand serves recordings with it.
        """
        import pinocchio as pin

        from contactbench.data.identified import DynamicsFileError

        if identified.n_joints != self.n_joints:
            raise DynamicsFileError(
                f"identified dynamics of {identified.n_joints} joints, model {self.name} has {self.n_joints}")
        model = copy.deepcopy(self.model)
        inertias = np.array(identified.inertias)
        spec = ROBOTS.get(identified.robot)
        hand = not self.name.split("+")[0].endswith("-nohand")
        if spec is not None and hand != identified.hand and spec.bare_link:
            with_hand = RobotModel.for_robot(spec, hand=True, friction=False).model.inertias[self.n_joints]
            bare = RobotModel.for_robot(spec, hand=False, friction=False).model.inertias[self.n_joints]
            sign = 1.0 if hand else -1.0
            inertias[-1] += sign * (with_hand.toDynamicParameters() - bare.toDynamicParameters())
        for j in range(1, model.njoints):
            model.inertias[j] = pin.Inertia.FromDynamicParameters(inertias[j - 1])
        return RobotModel(model, friction=identified.friction, name=f"{self.name}+identified-{identified.sha256[:8]}",
                          urdf=self.urdf)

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

    @cached_property
    def friction_arrays(self) -> np.ndarray:
        """The friction law's `kernel_arrays`, (5, n) rows `FRICTION_ROWS`; zeros without a law."""
        if self.friction is None:
            return np.zeros((len(FRICTION_ROWS), self.n_joints))
        arrays = np.ascontiguousarray(self.friction.kernel_arrays(), dtype=np.float64)
        if arrays.shape != (len(FRICTION_ROWS), self.n_joints):
            raise ModelError(f"{type(self.friction).__name__}.kernel_arrays(): shape {arrays.shape}, "
                             f"expected {(len(FRICTION_ROWS), self.n_joints)}")
        return arrays

    @property
    def friction_parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p1, p2, p3, offset) of the friction law for `contactbench.data.kernels.gaz_friction` (zeros: none)."""
        p1, p2, p3, offset, _ = self.friction_arrays
        return p1, p2, p3, offset

    @cached_property
    def friction_viscous(self) -> np.ndarray | None:
        """The viscous coefficients (Nm s/rad) of the friction law, None when they are all zero."""
        viscous = self.friction_arrays[4]
        return viscous if np.any(viscous) else None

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

    def point_jacobian(
        self, q: np.ndarray, joint: str | int, point: np.ndarray, data=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """World position and (3, n) linear Jacobian of a point fixed to a joint's body.

        Parameters
        ----------
        joint : str or int
            The body's parent joint (name or 1-based index; a hand rides on the last joint).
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

    def point_jacobians(
        self, q: np.ndarray, joint: str | int, points: np.ndarray, data=None
    ) -> tuple[np.ndarray, np.ndarray]:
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


@dataclass(frozen=True)
class DynamicsTerms:
    """A recording's rigid-body terms on one model, per sample: M (N, n, n), C^T dq, g and tau_f (N, n)."""

    M: np.ndarray
    ctdq: np.ndarray
    g: np.ndarray
    friction: np.ndarray

    def row(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sample ``k``'s (M, C^T dq, g, tau_f), as `sample_terms` returns them for one sample."""
        return self.M[k], self.ctdq[k], self.g[k], self.friction[k]


_TERMS: OrderedDict[tuple[str, str], DynamicsTerms] = OrderedDict()
TERMS_CACHE_SIZE = 96  # recordings; about 1.2 MB each at 3,000 samples of a 7-joint arm


@lru_cache(maxsize=1)
def _term_calls():
    """Pinocchio's crba, Coriolis matrix and gravity and the compiled helpers (imported once)."""
    import pinocchio as pin

    from contactbench.data.kernels import link_friction, matrix_product

    return pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity, link_friction, matrix_product


def sample_terms(model: RobotModel, q: np.ndarray, dq: np.ndarray, data) -> tuple[np.ndarray, ...]:
    """M(q), C(q, dq)^T dq, g(q) and tau_f(dq) at one sample, in workspace ``data``.

    The one computation behind both `dynamics_terms` and a streaming estimator step, so batch
    and streaming agree bit for bit.
    """
    crba, coriolis, gravity, link_friction, matrix_product = _term_calls()
    dq = np.ascontiguousarray(dq, dtype=np.float64)
    ctdq, tau_f = np.empty(len(dq)), np.empty(len(dq))
    M = crba(model.model, data, q)
    matrix_product(coriolis(model.model, data, q, dq).T, dq, ctdq)
    g = gravity(model.model, data, q)
    # any law, by its arrays (`GazFriction.kernel_arrays`)
    link_friction(dq, model.friction_arrays, model.friction_viscous is not None, tau_f)
    return M, ctdq, g, tau_f


def dynamics_terms(model: RobotModel, q: np.ndarray, dq: np.ndarray) -> DynamicsTerms:
    """The rigid-body terms of a trajectory on a model, computed once and shared.

    Keyed by the model's parameters and the bytes of q and dq, so every estimator and detector
    that runs on the same recording and model (tuning, fitting, scoring, the hybrid network)
    reuses one Pinocchio pass: kept in this process (the last `TERMS_CACHE_SIZE`) and stored
    under the cache root (``dynamics/``) for the other worker processes of a run. The calls are
    those of a streaming step, so the values are equal.
    """
    import hashlib

    key = (model.key, hashlib.sha1(np.ascontiguousarray(q).tobytes() + np.ascontiguousarray(dq).tobytes()).hexdigest())
    cached = _TERMS.get(key)
    if cached is not None:
        _TERMS.move_to_end(key)
        return cached
    stored = _stored_terms(key)
    if stored is not None:
        return _remember(key, stored)
    data = model.create_data()
    q = np.ascontiguousarray(q, dtype=np.float64)
    dq = np.ascontiguousarray(dq, dtype=np.float64)
    n, joints = q.shape
    M = np.empty((n, joints, joints))
    ctdq = np.empty((n, joints))
    g = np.empty((n, joints))
    friction = np.empty((n, joints))
    for k in range(n):
        M[k], ctdq[k], g[k], friction[k] = sample_terms(model, q[k], dq[k], data)
    terms = DynamicsTerms(M=M, ctdq=ctdq, g=g, friction=friction)
    _store_terms(key, terms)
    return _remember(key, terms)


def _remember(key: tuple[str, str], terms: DynamicsTerms) -> DynamicsTerms:
    for array in (terms.M, terms.ctdq, terms.g, terms.friction):
        array.setflags(write=False)
    _TERMS[key] = terms
    while len(_TERMS) > TERMS_CACHE_SIZE:
        _TERMS.popitem(last=False)
    return terms


TERMS_VERSION = "1"  # of the stored form (and of how the terms are computed)
_TERMS_FIELDS = ("M", "ctdq", "g", "friction")


def _terms_path(key: tuple[str, str]) -> Path:
    from contactbench.data.cache import cache_root

    return cache_root() / "dynamics" / f"{key[0][:20]}-{key[1]}-v{TERMS_VERSION}.npz"


def _stored_terms(key: tuple[str, str]) -> DynamicsTerms | None:
    """Terms another process stored for this (model, trajectory), or None (a damaged file is dropped)."""
    from contactbench.data.cache import load_arrays

    stored = load_arrays(_terms_path(key), _TERMS_FIELDS)
    return DynamicsTerms(**stored) if stored is not None and len(stored) == len(_TERMS_FIELDS) else None


def _store_terms(key: tuple[str, str], terms: DynamicsTerms) -> None:
    """Keep the terms next to the decoded recordings, so every worker process of a run shares one pass
    (a read-only cache only costs the recomputation)."""
    from contactbench.data.cache import store_arrays

    store_arrays(_terms_path(key), {name: getattr(terms, name) for name in _TERMS_FIELDS})


@lru_cache(maxsize=16)
def _described_model(robot: str, urdf: str | None, hand: bool | None, payload_kg: float, friction: bool) -> RobotModel:
    if urdf:
        known = ROBOTS.get(robot)
        table_friction = known.friction if known is not None and friction else None
        return RobotModel.from_urdf(urdf, friction=GazFriction(*table_friction) if table_friction else None)
    spec = robot_spec(robot)
    # a recording that does not say keeps the hand on, as the robots of the table have it
    return RobotModel.for_robot(spec, hand=True if hand is None else hand, payload_kg=payload_kg, friction=friction)


def _restore(model, friction, name, urdf) -> RobotModel:
    return RobotModel(model, friction=friction, name=name, urdf=urdf)
