"""Human touches: where (sites on a robot's bodies, sides), what (gesture) and how hard (force profile).

Sites come from the robot table (`contactbench.data.robots.RobotSpec.sites`); body
n + 1 is the hand, which rides on the last joint. A touch is a force pointing away
from the side the human comes from; gestures and their ranges (`GestureRanges`)
follow docs/observers.md §5.2 and docs/gesture_physics.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from contactbench.data.robots import RobotSpec, TouchSites

#: Sides a human pushes from; the force points away from that side (base frame).
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "left": (0.0, -1.0, 0.0),   # from the robot's left (+y side), pushing towards -y
    "right": (0.0, 1.0, 0.0),
    "front": (-1.0, 0.0, 0.0),  # from the front (+x side), pushing back
    "back": (1.0, 0.0, 0.0),
    "up": (0.0, 0.0, 1.0),      # from below, lifting
}

#: Sites of a body the table does not list: two at its joint frame, 6 cm from the axis.
OTHER_LINK_SITES = TouchSites((-0.03, 0.03), 0.06)


@dataclass(frozen=True)
class TouchSite:
    """A touch location: a height along a body's z axis in its joint frame.

    The contact point lies at ``radius`` from the axis on the side the human comes
    from, with a small tangential offset, so pushes also twist the joint.
    """

    name: str
    link: int  # 1..n, or n + 1 for the hand
    height: float  # m along the joint frame's z axis
    radius: float  # m
    joint: int  # the joint whose body carries this site (the hand rides on joint n)


def touch_sites(robot: RobotSpec, links: Sequence[int] | None = None) -> list[TouchSite]:
    """The sites of the given bodies (default: those the robot table lists, the last link and the hand)."""
    hand = robot.hand_link
    sites: list[TouchSite] = []
    for link in sorted(robot.sites) if links is None else links:
        if not 1 <= link <= hand:
            raise ValueError(f"no body {link} on {robot.name} (1..{robot.n_joints}, {hand} = hand)")
        spec = robot.sites.get(link, OTHER_LINK_SITES)
        label = "hand" if link == hand else f"link{link}"
        joint = robot.n_joints if link == hand else link
        sites += [TouchSite(f"{label}-{i}", link, z, spec.radius, joint) for i, z in enumerate(spec.heights)]
    return sites


@dataclass(frozen=True)
class GestureRanges:
    """Ranges (low, high) gesture parameters are drawn from, uniformly.

    Every range has its source in ``docs/gesture_physics.md`` (the table there is
    checked against these values by a test); in short: taps from keystroke studies,
    push levels from the real trials' torques, tremor from physiological-tremor and
    force-steadiness studies, grip forces from grip-strength norms, the holding arm's
    impedance from arm-posture impedance studies, the hand's mass from anthropometry.
    """

    tap_duration: tuple[float, float] = (0.06, 0.15)  # s, half-sine contact
    tap_peak: tuple[float, float] = (4.0, 15.0)  # N
    double_tap_gap: tuple[float, float] = (0.10, 0.25)  # s between the two taps
    push_ramp: tuple[float, float] = (0.10, 0.30)  # s up and down
    push_hold: tuple[float, float] = (0.25, 1.2)  # s
    push_force: tuple[float, float] = (
        4.0,
        16.0,
    )  # N sustained; real trials' peak torques (docs/observers.md §5.3) bound it
    tremor_freq: tuple[float, float] = (8.0, 12.0)  # Hz, physiological tremor
    tremor_amp: tuple[float, float] = (0.02, 0.05)  # fraction of the level
    grab_squeeze: tuple[float, float] = (10.0, 40.0)  # N per side, opposing
    grab_net: tuple[float, float] = (1.0, 10.0)  # N net pull/lift
    grab_hold: tuple[float, float] = (0.4, 1.5)  # s
    grab_stiffness: tuple[float, float] = (100.0, 1000.0)  # N/m, hand holding the link
    grab_damping: tuple[float, float] = (5.0, 30.0)  # N s/m
    grab_twist: tuple[float, float] = (0.1, 0.8)  # N m about the link axis, either sense
    hand_mass: tuple[float, float] = (0.35, 0.6)  # kg, one hand
    hand_weight_share: tuple[float, float] = (0.0, 0.5)  # of the hand's weight left resting on the link
    rest: tuple[float, float] = (0.7, 1.5)  # s of no contact between gestures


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
                  "phase": u((0.0, 2 * math.pi)), "drift": 0.0,
                  "twist": u(ranges.grab_twist) * (1.0 if rng.random() < 0.5 else -1.0),
                  "hand_load": u(ranges.hand_mass) * u(ranges.hand_weight_share) * 9.81}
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
