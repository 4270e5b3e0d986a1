"""The joint torque regressor of a `RobotModel` and its base parameters (the robot's structure, no data).

``tau = Y(q, dq, ddq) pi`` with ``pi`` the 10 dynamic parameters of every body in Pinocchio's order (mass,
first moments m c, rotational inertia about the joint frame); the base parameters (Gautier and Khalil) are the
combinations of ``pi`` the torques depend on, ``beta = pi[base] + K pi[dependent]``. Identification fits them
(`contactbench.observers.identification`); exciting trajectories are optimised for their conditioning
(`contactbench.data.excitation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contactbench.data.robot import RobotModel


def regressor(model: RobotModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """Pinocchio's joint torque regressor stacked over samples, (N n, 10 n): rows sample-major."""
    import pinocchio as pin

    data = model.create_data()
    n = model.n_joints
    out = np.empty((len(q) * n, 10 * n))
    for k in range(len(q)):
        out[k * n:(k + 1) * n] = pin.computeJointTorqueRegressor(model.model, data, q[k], dq[k], ddq[k])
    return out


def link_parameters(model: RobotModel) -> np.ndarray:
    """The model's dynamic parameters of bodies 1..n, (n, 10) (Pinocchio's order)."""
    return np.array([model.model.inertias[j].toDynamicParameters() for j in range(1, model.model.njoints)])


@dataclass(frozen=True)
class BaseParameters:
    """Base parameters: ``beta = pi[base] + K pi[dependent]`` (indices into the 10 n stacked parameters)."""

    base: np.ndarray
    dependent: np.ndarray
    K: np.ndarray

    @property
    def rank(self) -> int:
        return len(self.base)

    def matrix(self, n_parameters: int) -> np.ndarray:
        """The (rank, 10 n) map from the stacked link parameters to the base parameters."""
        B = np.zeros((self.rank, n_parameters))
        B[np.arange(self.rank), self.base] = 1.0
        B[:, self.dependent] = self.K
        return B


def base_parameters(model: RobotModel, *, samples: int = 60, tolerance: float = 1e-8, seed: int = 0) -> BaseParameters:
    """The base parameters of a model: QR with column pivoting of its regressor at random states.

    The structure (which combinations of link parameters affect the torques) does not depend on
    the data, so it is taken at ``samples`` random positions within the joint limits, velocities
    and accelerations; a column is independent when its pivot exceeds ``tolerance`` times the largest.
    """
    from scipy.linalg import qr, solve_triangular

    rng = np.random.default_rng(seed)
    lower, upper = model.model.lowerPositionLimit, model.model.upperPositionLimit
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    n = model.n_joints
    q = rng.uniform(lower, upper, (samples, n))
    W = regressor(model, q, rng.normal(0, 1.5, (samples, n)), rng.normal(0, 5.0, (samples, n)))
    _, R, P = qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > tolerance * d[0]))
    K = solve_triangular(R[:rank, :rank], R[:rank, rank:])
    K[np.abs(K) < 1e-10] = 0.0
    return BaseParameters(base=P[:rank], dependent=P[rank:], K=K)
