"""What one simulated recording holds: a desired trajectory and the touches on it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from contactbench.data.robots import RobotSpec
from contactbench.data.sim.touches import GestureRanges, Touch, TouchSite, draw_touch


@dataclass
class Scenario:
    """A desired trajectory (a held pose, or rest-to-rest moves from it) and a list of touches.

    Parameters
    ----------
    name, pose : str
    q_home : ndarray (n,)
        Starting configuration, rad.
    duration : float
        Seconds simulated.
    touches : list of Touch
    waypoints, move_durations, move_rests
        Rest-to-rest quintic moves: targets (rad), seconds per move, seconds of rest after each.
    move_start : float
        Seconds before the first move.
    robot : str
        Robot table name (metadata of the recording).
    """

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
    robot: str = "panda"


@dataclass(frozen=True)
class Trajectory:
    """Desired joint positions, velocities and accelerations on the simulation grid, (N, n) each."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray

    @property
    def moving(self) -> bool:
        """Whether the trajectory ever moves (a held pose has no feed-forward)."""
        return bool(np.any(self.dq) or np.any(self.ddq))


def quintic_moves(q0: np.ndarray, waypoints: Sequence[np.ndarray], durations: Sequence[float], rests: Sequence[float],
                  t: np.ndarray, start: float = 0.0) -> Trajectory:
    """Rest-to-rest quintic moves through ``waypoints`` on the time grid ``t``."""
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
    return Trajectory(q, dq, ddq)


def free_motion_scenario(
    name: str, robot: RobotSpec, pose: str, rng: np.random.Generator, *, moves: int = 8, span: float = 0.6,
    speed: tuple[float, float] = (0.5, 1.3), rest: tuple[float, float] = (0.2, 0.6),
) -> Scenario:
    """The arm moving between configurations around a pose, no contact.

    Rest-to-rest quintic moves to random configurations within ``span`` rad of the
    pose (and back at the end), inside the robot's joint limits less 0.1 rad, each
    timed so that its fastest joint peaks at a speed drawn from ``speed`` rad/s (a
    quintic peaks at 1.875 distance / duration), at most 90 % of the robot's slowest
    joint's velocity limit.
    """
    home = np.asarray(robot.poses[pose], dtype=np.float64)
    margin = 0.1
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    waypoints = [
        np.clip(home + rng.uniform(-span, span, home.size), lower + margin, upper - margin)
        for _ in range(moves - 1)
    ] + [home]
    top = 0.9 * min(robot.velocity_limit) if robot.velocity_limit else np.inf
    durations, rests, current = [], [], home
    for target in waypoints:
        distance = float(np.abs(target - current).max())
        durations.append(max(0.3, 1.875 * distance / min(rng.uniform(*speed), top)))
        rests.append(float(rng.uniform(*rest)))
        current = target
    start = 0.5
    return Scenario(
        name=name, pose=pose, q_home=home, duration=start + sum(durations) + sum(rests) + 0.3,
        waypoints=waypoints, move_durations=durations, move_rests=rests, move_start=start, robot=robot.name,
    )


def gesture_scenario(
    name: str, robot: RobotSpec, pose: str, rng: np.random.Generator, plan: Sequence[tuple[str, TouchSite, str]],
    ranges: GestureRanges = GestureRanges(), lead_in: float = 1.0,
) -> Scenario:
    """The arm holding a pose while a human performs the planned (gesture, site, direction) touches."""
    touches, start = [], lead_in
    for gesture, site, direction in plan:
        touch = draw_touch(rng, gesture, site, direction, start, ranges)
        touches.append(touch)
        start += touch.duration() + rng.uniform(*ranges.rest)
    return Scenario(name=name, pose=pose, q_home=np.asarray(robot.poses[pose], dtype=np.float64),
                    duration=start + 0.3, touches=touches, robot=robot.name)
