"""Identified dynamics: a robot's own link parameters and friction, kept in a checked file.

`IdentifiedDynamics` is what `contactbench.observers.identification` fits from contact-free
recordings with motion (and ``compare identify`` writes): the ten dynamic parameters of every
moving body, a per-joint friction law (`FrictionLaw`), the recordings it came from and its
validation figures. `RobotModel.with_dynamics` applies it to a copy of a nominal model, so every
model-based detector and the simulator can run on it (``dynamics=FILE``).

File format (JSON, ``format = "contactbench-dynamics"``): the fields of `IdentifiedDynamics` as
plain lists, with a SHA-256 of them (``sha256``), checked on load as the kept fitted detectors'
(`contactbench.compare.models`). Loading also checks shapes, finite values and physical
feasibility (positive mass, positive-definite rotational inertia about the CoM satisfying the
triangle inequality); any problem is one `DynamicsFileError` naming the file.

Dynamic parameters per body follow Pinocchio's ``Inertia.toDynamicParameters``: in the joint's
frame, ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (kg, kg m, kg m^2; the
rotational inertia about the joint frame's origin).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.data.errors import ContactbenchError

FORMAT = "contactbench-dynamics"
VERSION = 1
#: Slope of the smoothed sign in the Coulomb term, s/rad: tanh(dq / 0.02 rad/s) = 2 sigmoid(100 dq) - 1.
COULOMB_SLOPE = 100.0
#: Smallest principal inertia about the CoM (kg m^2) and mass (kg) a feasible body may have.
MIN_INERTIA = 1e-7
MIN_MASS = 1e-4


class DynamicsFileError(ContactbenchError, ValueError):
    """An identified-dynamics file that cannot be read, is damaged, or holds infeasible parameters."""


@dataclass(frozen=True, eq=False)
class FrictionLaw:
    """Per-joint link-side friction in the compiled kernel's form, Nm (dq in rad/s).

        tau_f(dq) = p1 / (1 + exp(-p2 (dq + p3))) - offset + viscous dq

    The Gaz et al. 2019 sigmoid is ``viscous = 0`` (its ``offset`` free: it also takes a torque
    sensor's bias); Coulomb + viscous + offset ``f_c tanh(dq / 0.02) + f_v dq + f_o`` is ``p1 = 2 f_c``,
    ``p2 = COULOMB_SLOPE``, ``p3 = 0``, ``offset = f_c - f_o``, ``viscous = f_v``. ``kinds`` names
    each joint's law (``"gaz"`` or ``"coulomb-viscous"``).
    """

    p1: tuple[float, ...]
    p2: tuple[float, ...]
    p3: tuple[float, ...]
    offset: tuple[float, ...]
    viscous: tuple[float, ...]
    kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3", "offset", "viscous"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        object.__setattr__(self, "_offset", self.offset)  # what `RobotModel.friction_parameters` reads

    @classmethod
    def coulomb_viscous(cls, coulomb, viscous, offset) -> FrictionLaw:
        """The law ``f_c tanh(dq / 0.02) + f_v dq + f_o`` per joint."""
        coulomb = np.asarray(coulomb, dtype=np.float64)
        return cls(p1=2.0 * coulomb, p2=np.full(coulomb.shape, COULOMB_SLOPE), p3=np.zeros(coulomb.shape),
                   offset=coulomb - np.asarray(offset, dtype=np.float64), viscous=viscous,
                   kinds=("coulomb-viscous",) * len(coulomb))

    def __call__(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque for joint velocities ``dq`` (rad/s), shape (n,) or (N, n)."""
        argument = np.clip(-self.p2 * (dq + self.p3), -700.0, 700.0)
        return self.p1 / (1.0 + np.exp(argument)) - self.offset + self.viscous * dq

    def scaled(self, factors: np.ndarray) -> FrictionLaw:
        """Friction with every joint's level (sigmoid and viscous) scaled; the offset stays."""
        sigmoid_offset = self.p1 / (1.0 + np.exp(-self.p2 * self.p3))
        return FrictionLaw(p1=self.p1 * factors, p2=self.p2, p3=self.p3,
                           offset=self.offset + (factors - 1.0) * sigmoid_offset, viscous=self.viscous * factors,
                           kinds=self.kinds)

    def digest(self) -> bytes:
        """The bytes of every parameter (for `RobotModel.key`)."""
        return np.concatenate([self.p1, self.p2, self.p3, self.offset, self.viscous]).tobytes()

    def as_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name).tolist() for name in ("p1", "p2", "p3", "offset", "viscous")} | {
            "kinds": list(self.kinds)}


def feasibility_problem(parameters: np.ndarray, *, com_bound: float | None = None) -> str | None:
    """Why a body's 10 dynamic parameters are not physical, or None.

    Positive mass, CoM within ``com_bound`` m of the joint origin (when given), and a rotational
    inertia about the CoM that is positive definite with principal moments satisfying the triangle
    inequality (each at most the sum of the other two).
    """
    parameters = np.asarray(parameters, dtype=np.float64)
    mass = parameters[0]
    if not mass > MIN_MASS:
        return f"mass {mass:.3g} kg is not positive"
    com = parameters[1:4] / mass
    if com_bound is not None and not np.linalg.norm(com) <= com_bound:
        return f"CoM {np.linalg.norm(com):.3g} m from the joint is beyond {com_bound} m"
    inertia = rotational_inertia_at_com(parameters)
    moments = np.linalg.eigvalsh(inertia)
    if not moments[0] > MIN_INERTIA * 0.5:
        return f"rotational inertia about the CoM is not positive definite (smallest moment {moments[0]:.3g} kg m^2)"
    if not moments[2] <= moments[0] + moments[1] + 1e-9:
        return f"principal moments {np.round(moments, 6).tolist()} break the triangle inequality"
    return None


def rotational_inertia_at_com(parameters: np.ndarray) -> np.ndarray:
    """The (3, 3) rotational inertia about the CoM of 10 dynamic parameters (Steiner), kg m^2."""
    m, h = parameters[0], np.asarray(parameters[1:4])
    ixx, ixy, iyy, ixz, iyz, izz = parameters[4:10]
    origin = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    c = h / m
    return origin - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))


@dataclass(frozen=True, eq=False)
class IdentifiedDynamics:
    """A robot's identified link parameters and friction, immutable.

    Attributes
    ----------
    robot : str
        Robot of the table the parameters are for (joint count and nominal model).
    hand : bool
        Whether the identified last body includes the hand. Applied to a model with the other
        hand state, the nominal hand's parameters are added or removed.
    inertias : ndarray, shape (n, 10)
        Dynamic parameters of bodies 1..n (module docstring), payload included in the last.
    friction : FrictionLaw
    payload : dict
        The last body's identified extra mass (kg) and its CoM (m, joint frame) over the nominal's.
    sources : tuple of str
        Names of the recordings it was fitted on.
    validation : dict
        Figures of the held-back part (RMS torque error per joint, Nm; condition number ...).
    """

    robot: str
    hand: bool
    inertias: np.ndarray
    friction: FrictionLaw
    payload: dict[str, Any] = field(default_factory=dict)
    sources: tuple[str, ...] = ()
    validation: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        inertias = np.array(self.inertias, dtype=np.float64)
        inertias.setflags(write=False)
        object.__setattr__(self, "inertias", inertias)

    @property
    def n_joints(self) -> int:
        return int(self.inertias.shape[0])

    def content(self) -> dict[str, Any]:
        """The file's content without its SHA-256."""
        return {"format": FORMAT, "version": VERSION, "robot": self.robot, "hand": bool(self.hand),
                "inertias": self.inertias.tolist(), "friction": self.friction.as_dict(),
                "payload": _plain(self.payload), "sources": list(self.sources), "validation": _plain(self.validation)}

    @property
    def sha256(self) -> str:
        return _digest(self.content())

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the file (atomically; an existing file only with ``force``)."""
        from contactbench.data.atomic import write_json

        return write_json(path, {**self.content(), "sha256": self.sha256}, force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> IdentifiedDynamics:
        """Read and check a file; any problem is one `DynamicsFileError` naming it."""
        path = Path(path)
        try:
            stat = path.stat()
        except OSError as exc:
            raise DynamicsFileError(f"{path}: cannot read the dynamics file ({exc.strerror or exc})") from None
        return _load(str(path), stat.st_mtime_ns, stat.st_size)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    return value


def _digest(content: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def _array(content: dict, key: str, shape: tuple[int, ...], path: str) -> np.ndarray:
    try:
        array = np.asarray(content[key], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise DynamicsFileError(f"{path}: {key} is missing or not numbers") from None
    if array.shape != shape:
        raise DynamicsFileError(f"{path}: {key} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise DynamicsFileError(f"{path}: {key} holds non-finite values")
    return array


@lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int, size: int) -> IdentifiedDynamics:
    from contactbench.data.robots import ROBOTS

    try:
        content = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DynamicsFileError(f"{path}: not a readable dynamics file ({type(exc).__name__})") from None
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise DynamicsFileError(f"{path}: not a contactbench dynamics file (compare identify writes them)")
    if content.get("version") != VERSION:
        raise DynamicsFileError(f"{path}: dynamics file version {content.get('version')!r}, this reads {VERSION}")
    stated = content.pop("sha256", None)
    if stated != _digest(content):
        raise DynamicsFileError(f"{path}: the parameters do not match their SHA-256 (damaged or edited)")
    robot = content.get("robot")
    if robot not in ROBOTS:
        raise DynamicsFileError(f"{path}: robot {robot!r} is not in the robot table")
    n = ROBOTS[robot].n_joints
    inertias = _array(content, "inertias", (n, 10), path)
    friction_content = content.get("friction")
    if not isinstance(friction_content, dict):
        raise DynamicsFileError(f"{path}: friction is missing")
    arrays = {key: _array(friction_content, key, (n,), path + " friction")
              for key in ("p1", "p2", "p3", "offset", "viscous")}
    if np.any(arrays["p2"] < 0):
        raise DynamicsFileError(f"{path}: friction p2 must be >= 0")
    for body, parameters in enumerate(inertias, start=1):
        problem = feasibility_problem(parameters)
        if problem:
            raise DynamicsFileError(f"{path}: body {body} is not physical: {problem}")
    kinds = friction_content.get("kinds", [])
    return IdentifiedDynamics(
        robot=robot, hand=bool(content.get("hand")), inertias=inertias,
        friction=FrictionLaw(**arrays, kinds=tuple(str(k) for k in kinds)),
        payload=dict(content.get("payload") or {}), sources=tuple(str(s) for s in content.get("sources", [])),
        validation=dict(content.get("validation") or {}),
    )


def identified_model(nominal, path: str | os.PathLike):
    """``nominal.with_dynamics`` of a checked file, one instance per (model, file version) (models are immutable)."""
    loaded = IdentifiedDynamics.load(path)
    return _applied(nominal, loaded)


@lru_cache(maxsize=16)
def _applied(nominal, loaded: IdentifiedDynamics):
    if loaded.robot != _robot_of(nominal):
        raise DynamicsFileError(
            f"dynamics identified for robot {loaded.robot!r}, the recording is of {_robot_of(nominal)!r}")
    return nominal.with_dynamics(loaded)


def _robot_of(model) -> str:
    from contactbench.data.robots import ROBOTS

    stem = model.name.split("+")[0].removesuffix("-nohand")
    return stem if stem in ROBOTS else model.name
