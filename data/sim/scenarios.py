"""What one simulated recording holds: a desired trajectory and the touches on it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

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
    sines : list of (amplitude (n,) rad, frequency Hz, phase (n,) rad)
        Continuous motion added to the moves: sums of sines about the home pose, faded in
        and out (quintic smoothsteps over `SINE_FADE` s) inside ``sine_span`` (start, stop).
    exciting : FourierTrajectory, optional
        An exciting trajectory (`contactbench.data.excitation`) run from ``move_start`` s, at rest at its
        start (``q_home``) before and after.
    motion : str
        ``"static"``, ``"free"``, ``"rest-to-rest"``, ``"continuous"`` or ``"exciting"`` (recording metadata).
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
    sines: list[tuple[np.ndarray, float, np.ndarray]] = field(default_factory=list)
    sine_span: tuple[float, float] = (0.0, 0.0)
    exciting: Any = None
    motion: str = "static"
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


SINE_FADE = 1.0  # s, fade of continuous motion (starts and ends at rest)


def sine_motion(sines: Sequence[tuple[np.ndarray, float, np.ndarray]], span: tuple[float, float], t: np.ndarray,
                joints: int) -> Trajectory:
    """Sums of sines faded in and out over `SINE_FADE` s inside ``span``; exact derivatives."""
    q, dq, ddq = (np.zeros((t.size, joints)) for _ in range(3))
    start, stop = span
    if not sines or stop <= start:
        return Trajectory(q, dq, ddq)
    fade = min(SINE_FADE, (stop - start) / 2)
    # envelope: a quintic smoothstep up over `fade` after start and down before stop (its first and
    # second derivatives vanish at both ends, so the motion starts and ends at rest without a jerk step)
    x_in = np.clip((t - start) / fade, 0.0, 1.0)
    x_out = np.clip((stop - t) / fade, 0.0, 1.0)

    def smooth(x):
        return 10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4), (60 * x - 180 * x**2 + 120 * x**3)

    e_in, d_in, dd_in = smooth(x_in)
    e_out, d_out, dd_out = smooth(x_out)
    de_in, dde_in = d_in / fade, dd_in / fade**2
    de_out, dde_out = -d_out / fade, dd_out / fade**2
    e = e_in * e_out
    de = de_in * e_out + e_in * de_out
    dde = dde_in * e_out + 2 * de_in * de_out + e_in * dde_out
    for amplitude, frequency, phase in sines:
        w = 2 * np.pi * frequency
        arg = w * t[:, None] + phase[None]
        s, c = amplitude * np.sin(arg), amplitude * w * np.cos(arg)
        a = -amplitude * w * w * np.sin(arg)
        q += e[:, None] * s
        dq += de[:, None] * s + e[:, None] * c
        ddq += dde[:, None] * s + 2 * de[:, None] * c + e[:, None] * a
    return Trajectory(q, dq, ddq)


def desired_trajectory(scenario: Scenario, t: np.ndarray) -> Trajectory:
    """The scenario's desired joint trajectory on the time grid ``t``: its exciting trajectory, or its moves
    plus its sines."""
    if scenario.exciting is not None:
        return Trajectory(*scenario.exciting.evaluate(t - scenario.move_start))
    moves = quintic_moves(scenario.q_home, scenario.waypoints, scenario.move_durations, scenario.move_rests, t,
                          scenario.move_start)
    if not scenario.sines:
        return moves
    extra = sine_motion(scenario.sines, scenario.sine_span, t, scenario.q_home.size)
    return Trajectory(moves.q + extra.q, moves.dq + extra.dq, moves.ddq + extra.ddq)


def _timed_moves(robot: RobotSpec, home: np.ndarray, rng: np.random.Generator, *, moves: int, span: float,
                 speed: tuple[float, float], rest: tuple[float, float]) -> tuple[list, list, list]:
    """Waypoints within ``span`` rad of ``home`` (inside the limits less 0.1 rad, the last back home),
    each move timed so that its fastest joint peaks at a speed from ``speed`` rad/s (a quintic peaks at
    1.875 distance / duration), at most 90 % of the slowest joint's velocity limit."""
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
    return waypoints, durations, rests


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
    waypoints, durations, rests = _timed_moves(robot, home, rng, moves=moves, span=span, speed=speed, rest=rest)
    start = 0.5
    return Scenario(
        name=name, pose=pose, q_home=home, duration=start + sum(durations) + sum(rests) + 0.3,
        waypoints=waypoints, move_durations=durations, move_rests=rests, move_start=start, robot=robot.name,
        motion="free",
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


def moving_gesture_scenario(
    name: str, robot: RobotSpec, pose: str, rng: np.random.Generator, plan: Sequence[tuple[str, TouchSite, str]],
    ranges: GestureRanges = GestureRanges(), *, style: str = "rest-to-rest", lead_in: float = 1.0,
    speed: tuple[float, float] = (0.3, 1.0), span: float = 0.4,
) -> Scenario:
    """The arm moving around a pose while a human performs the planned touches, as in `gesture_scenario`.

    ``style="rest-to-rest"``: quintic moves within ``span`` rad of the pose with peak joint
    speeds from ``speed`` rad/s and short rests (0.1-0.4 s), so touches fall on moves and
    rests alike; ``"continuous"``: two sines per joint (0.15-0.6 Hz) whose summed peak speed
    stays within ``speed[1]`` rad/s, faded in and out, never at rest. The motion runs from
    0.5 s until the last touch has ended (the bias window of the observers sees motion).
    """
    static = gesture_scenario(name, robot, pose, rng, plan, ranges, lead_in)
    home, stop = static.q_home, static.duration - 0.3
    if style == "rest-to-rest":
        waypoints, durations, rests = [], [], []
        while 0.5 + sum(durations) + sum(rests) < stop:
            more = _timed_moves(robot, home, rng, moves=2, span=span, speed=speed, rest=(0.1, 0.4))
            waypoints += more[0]
            durations += more[1]
            rests += more[2]
        return Scenario(name=name, pose=pose, q_home=home, duration=0.5 + sum(durations) + sum(rests) + 0.3,
                        touches=static.touches, waypoints=waypoints, move_durations=durations, move_rests=rests,
                        move_start=0.5, motion="rest-to-rest", robot=robot.name)
    if style != "continuous":
        raise ValueError(f"motion style must be 'rest-to-rest' or 'continuous', got {style!r}")
    margin = 0.1
    room = np.minimum(home - np.asarray(robot.lower), np.asarray(robot.upper) - home) - margin
    sines = []
    for _ in range(2):
        frequency = float(rng.uniform(0.15, 0.6))
        peak = rng.uniform(0.5, 1.0, home.size) * speed[1] / 2  # two sines: each at most half the top speed
        amplitude = np.minimum(peak / (2 * np.pi * frequency), np.maximum(room, 0.0) / 2)
        sines.append((amplitude, frequency, rng.uniform(0, 2 * np.pi, home.size)))
    return Scenario(name=name, pose=pose, q_home=home, duration=static.duration + 1.0, touches=static.touches,
                    sines=sines, sine_span=(0.5, static.duration + 0.7), motion="continuous", robot=robot.name)


def exciting_scenario(name: str, robot: RobotSpec, pose: str, trajectory, *, lead: float = 0.5) -> Scenario:
    """The arm running an exciting trajectory (`contactbench.data.excitation.FourierTrajectory`) from rest at
    its start, no contact: ``lead`` s at rest before and after its whole periods."""
    return Scenario(name=name, pose=pose, q_home=np.asarray(trajectory.start, dtype=np.float64),
                    duration=2 * lead + trajectory.duration, move_start=lead, exciting=trajectory,
                    robot=robot.name, motion="exciting")
