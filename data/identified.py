"""Identified dynamics: a robot's own link parameters and friction, kept in a checked file.

`IdentifiedDynamics` is what `contactbench.observers.identification` fits from contact-free
recordings with motion (and ``compare identify`` writes): the ten dynamic parameters of every
moving body, a per-joint friction law (`FrictionLaw`), the recordings it came from and its
validation figures. `RobotModel.with_dynamics` applies it to a copy of a nominal model, so every
model-based detector and the simulator can run on it (``dynamics=FILE``).

File format (JSON, ``format = "contactbench-dynamics"``): the fields of `IdentifiedDynamics` as
plain lists, with a SHA-256 of them (``sha256``), checked on load as the kept fitted detectors'
(`contactbench.compare.models`). A file is user input: loading checks it field by field, since
a file edited with its digest recomputed passes the SHA-256 (size, known fields, types: real
numbers, not strings or booleans; shapes against the robot's joint count; finite values) and
holds it to physical ranges: each body a positive mass up to `MAX_BODY_MASS`, its CoM within
`MAX_COM` of the joint, a positive-definite rotational inertia about the CoM satisfying the
triangle inequality (`body_problem`); each joint's friction opposing motion, growing with speed
and within the robot's torque limit over its velocity range (`friction_problem`). Any problem is
one `DynamicsFileError` naming the file and the field.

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

from contactbench.data.atomic import parse_json
from contactbench.data.errors import ContactbenchError
from contactbench.data.params import MAX_PAYLOAD_KG

FORMAT = "contactbench-dynamics"
VERSION = 1
#: Slope of the smoothed sign in the Coulomb term, s/rad: tanh(dq / 0.02 rad/s) = 2 sigmoid(100 dq) - 1.
COULOMB_SLOPE = 100.0
#: Smallest principal inertia about the CoM (kg m^2) and mass (kg) a feasible body may have.
MIN_INERTIA = 1e-7
MIN_MASS = 1e-4
#: Bounds a file's bodies are held to: mass (kg), CoM distance from the joint frame (m), principal moment
#: about the CoM (kg m^2); far above any arm link (a Panda link weighs under 5 kg, within 0.4 m of its joint).
MAX_BODY_MASS = 100.0
MAX_COM = 1.0
MAX_BODY_INERTIA = 100.0
#: Steepest friction sigmoid, s/rad (the Coulomb term's is `COULOMB_SLOPE`; Gaz et al.'s fits reach 190).
MAX_SLOPE = 1000.0
#: Limits used where the robot table gives none: rad/s and Nm.
DEFAULT_VELOCITY_LIMIT = 10.0
MAX_TORQUE = 1000.0
MAX_FILE_BYTES = 16 * 2**20
MAX_SOURCES = 10_000
MAX_NAME = 1000
FRICTION_KINDS = ("gaz", "coulomb-viscous")
FIELDS = {"format", "version", "robot", "hand", "inertias", "friction", "payload", "sources", "validation"}
FRICTION_FIELDS = {"p1", "p2", "p3", "offset", "viscous", "kinds"}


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

    def kernel_arrays(self) -> np.ndarray:
        """The law as (5, n) rows p1, p2, p3, offset, viscous (`contactbench.data.robot.FRICTION_ROWS`)."""
        return np.vstack([self.p1, self.p2, self.p3, self.offset, self.viscous])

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

    def physical_problem(self) -> str | None:
        """Why these dynamics are not physical for their robot (`body_problem`, `friction_problem`), or None."""
        from contactbench.data.robots import ROBOTS

        if self.robot not in ROBOTS:
            return f"robot {self.robot!r} is not in the robot table"
        if self.inertias.shape != (ROBOTS[self.robot].n_joints, 10) or not np.all(np.isfinite(self.inertias)):
            return f"inertias of shape {self.inertias.shape} (or not finite) for the {self.robot}"
        for body, parameters in enumerate(self.inertias, start=1):
            problem = body_problem(parameters)
            if problem:
                return f"body {body} is not physical: {problem}"
        problem = friction_problem(self.friction, *_limits(self.robot))
        return None if problem is None else f"friction is not physical: {problem}"

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the file (atomically; an existing file only with ``force``); dynamics that `load` would refuse
        are refused here, before anything is written."""
        from contactbench.data.atomic import write_json

        problem = self.physical_problem()
        if problem:
            raise DynamicsFileError(f"{path}: not written: {problem}")
        return write_json(path, {**self.content(), "sha256": self.sha256}, force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> IdentifiedDynamics:
        """Read and check a file; any problem is one `DynamicsFileError` naming it."""
        path = Path(path)
        try:
            with open(path, "rb") as handle:
                raw = handle.read(MAX_FILE_BYTES + 1)
        except OSError as exc:
            raise DynamicsFileError(f"{path}: cannot read the dynamics file ({exc.strerror or exc})") from None
        if len(raw) > MAX_FILE_BYTES:
            raise DynamicsFileError(f"{path}: larger than {MAX_FILE_BYTES // 2**20} MiB, not a dynamics file")
        return _load(str(path), raw)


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


def _numbers(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A JSON value as a float array of exactly ``shape``: nested lists of real numbers (not booleans or strings)."""
    def walk(item: Any, depth: int) -> None:
        if depth == len(shape):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise DynamicsFileError(f"{where} holds {type(item).__name__} values, expected numbers")
            return
        if not isinstance(item, list) or len(item) != shape[depth]:
            got = f"a list of {len(item)}" if isinstance(item, list) else type(item).__name__
            raise DynamicsFileError(f"{where} has the wrong shape ({got} at depth {depth}), expected {shape}")
        for inner in item:
            walk(inner, depth + 1)

    walk(value, 0)
    try:
        array = np.array(value, dtype=np.float64)
    except OverflowError:
        raise DynamicsFileError(f"{where} holds a number too large for a float") from None
    if not np.all(np.isfinite(array)):
        raise DynamicsFileError(f"{where} holds non-finite values")
    return array


def _limits(robot: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint velocity (rad/s) and torque (Nm) limits of a robot of the table (defaults where it gives none)."""
    from contactbench.data.robots import ROBOTS

    spec = ROBOTS[robot]
    n = spec.n_joints
    velocity = np.asarray(spec.velocity_limit or (DEFAULT_VELOCITY_LIMIT,) * n, dtype=np.float64)
    torque = np.asarray(spec.torque_limit or (MAX_TORQUE,) * n, dtype=np.float64)
    return velocity, torque


def friction_problem(law: FrictionLaw, velocity_limit: np.ndarray, torque_limit: np.ndarray) -> str | None:
    """Why a friction law is not physical for a robot's joints, or None.

    Friction opposes motion and grows with speed (``p1 >= 0``, ``0 < p2 <= MAX_SLOPE``, ``viscous >= 0``),
    its sigmoid is centred within the velocity range (``|p3| <= velocity limit``) and over that range it
    stays within the joint's torque limit (the law is monotonic, so its ends bound it).
    """
    for j in range(len(law.p1)):
        if not law.p1[j] >= 0.0:
            return f"joint {j + 1}: p1 {law.p1[j]:.3g} Nm is negative (friction would push along the motion)"
        if not 0.0 < law.p2[j] <= MAX_SLOPE:
            return f"joint {j + 1}: p2 {law.p2[j]:.3g} s/rad is outside (0, {MAX_SLOPE:g}]"
        if not law.viscous[j] >= 0.0:
            return f"joint {j + 1}: viscous {law.viscous[j]:.3g} Nm s/rad is negative"
        if not abs(law.p3[j]) <= velocity_limit[j]:
            return f"joint {j + 1}: p3 {law.p3[j]:.3g} rad/s is beyond the velocity limit {velocity_limit[j]:g}"
    ends = np.abs(law(np.vstack([-velocity_limit, velocity_limit])))
    worst = np.max(ends, axis=0)
    for j in np.flatnonzero(~(worst <= torque_limit)):
        return (f"joint {j + 1}: friction reaches {worst[j]:.3g} Nm within the velocity limit, beyond the torque "
                f"limit {torque_limit[j]:g} Nm")
    return None


def body_problem(parameters: np.ndarray) -> str | None:
    """`feasibility_problem` with the bounds a file is held to: mass up to `MAX_BODY_MASS`, CoM within
    `MAX_COM` m of the joint, principal moments about the CoM up to `MAX_BODY_INERTIA`."""
    problem = feasibility_problem(parameters, com_bound=MAX_COM)
    if problem:
        return problem
    if not parameters[0] <= MAX_BODY_MASS:
        return f"mass {parameters[0]:.3g} kg is beyond {MAX_BODY_MASS:g} kg"
    largest = float(np.linalg.eigvalsh(rotational_inertia_at_com(parameters))[-1])
    if not largest <= MAX_BODY_INERTIA:
        return f"principal moment {largest:.3g} kg m^2 is beyond {MAX_BODY_INERTIA:g} kg m^2"
    return None


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or len(value) > MAX_SOURCES or not all(
            isinstance(s, str) and len(s) <= MAX_NAME for s in value):
        raise DynamicsFileError(f"{where} must be a list of at most {MAX_SOURCES} names of at most {MAX_NAME} "
                                "characters")
    return tuple(value)


def _payload(value: Any, path: str) -> dict[str, Any]:
    if not isinstance(value, dict) or not set(value) <= {"kg", "com_m"}:
        raise DynamicsFileError(f"{path}: payload must be an object with kg and com_m")
    out: dict[str, Any] = {}
    if "kg" in value:
        kg = _numbers(value["kg"], (), f"{path}: payload kg")
        if not abs(kg) <= MAX_PAYLOAD_KG:
            raise DynamicsFileError(f"{path}: payload kg {float(kg):.3g} is beyond {MAX_PAYLOAD_KG:g} kg")
        out["kg"] = float(kg)
    if value.get("com_m") is not None:
        out["com_m"] = _numbers(value["com_m"], (3,), f"{path}: payload com_m").tolist()
    elif "com_m" in value:
        out["com_m"] = None
    return out


def _read_content(path: str, raw: bytes) -> dict[str, Any]:
    """A file's JSON object, its format, version and SHA-256 checked."""
    content = parse_json(raw, path, "not a readable dynamics file", DynamicsFileError)
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise DynamicsFileError(f"{path}: not a contactbench dynamics file (compare identify writes them)")
    version = content.get("version")
    if isinstance(version, bool) or version != VERSION:
        raise DynamicsFileError(f"{path}: dynamics file version {version!r:.40}, this reads {VERSION}")
    stated = content.pop("sha256", None)
    try:
        digest = _digest(content)
    except (ValueError, RecursionError):
        digest = None
    if not isinstance(stated, str) or stated != digest:
        raise DynamicsFileError(f"{path}: the parameters do not match their SHA-256 (damaged or edited)")
    unknown = set(content) - FIELDS
    if unknown:
        raise DynamicsFileError(f"{path}: unknown fields {sorted(unknown)!r:.80}")
    return content


@lru_cache(maxsize=16)
def _load(path: str, raw: bytes) -> IdentifiedDynamics:
    """The checked dynamics of a file's bytes, cached on them (an edit in place is never served stale)."""
    from contactbench.data.robots import ROBOTS

    content = _read_content(path, raw)
    robot = content.get("robot")
    if not isinstance(robot, str) or robot not in ROBOTS:
        raise DynamicsFileError(f"{path}: robot {robot!r:.40} is not in the robot table")
    hand = content.get("hand")
    if not isinstance(hand, bool):
        raise DynamicsFileError(f"{path}: hand must be true or false")
    n = ROBOTS[robot].n_joints
    inertias = _numbers(content.get("inertias"), (n, 10), f"{path}: inertias")
    friction_content = content.get("friction")
    if not isinstance(friction_content, dict) or not set(friction_content) <= FRICTION_FIELDS:
        raise DynamicsFileError(f"{path}: friction must be an object of {', '.join(sorted(FRICTION_FIELDS))}")
    arrays = {key: _numbers(friction_content.get(key), (n,), f"{path}: friction {key}")
              for key in ("p1", "p2", "p3", "offset", "viscous")}
    kinds = _strings(friction_content.get("kinds", []), f"{path}: friction kinds")
    if kinds and (len(kinds) != n or not set(kinds) <= set(FRICTION_KINDS)):
        raise DynamicsFileError(f"{path}: friction kinds must name {n} laws of {', '.join(FRICTION_KINDS)}")
    validation = content.get("validation", {})
    if not isinstance(validation, dict):
        raise DynamicsFileError(f"{path}: validation must be an object")
    loaded = IdentifiedDynamics(
        robot=robot, hand=hand, inertias=inertias, friction=FrictionLaw(**arrays, kinds=kinds),
        payload=_payload(content.get("payload", {}), path),
        sources=_strings(content.get("sources", []), f"{path}: sources"), validation=validation,
    )
    problem = loaded.physical_problem()
    if problem:
        raise DynamicsFileError(f"{path}: {problem}")
    return loaded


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
