"""The logger: from the plant's 1 kHz trace to a recording, with a real logger's artefacts.

A 200 Hz logger re-reading a slower state stream repeats samples (stale), loses a
few (dropped), and stamps them with jitter; the contact label is the glove's view
(applied force above a threshold) and the gesture label the touch that caused it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from contactbench.data.recording import GESTURE_IDS, Recording, RecordingMeta, Truth

if TYPE_CHECKING:
    from contactbench.data.sim.scenarios import Scenario, Trajectory

SIMULATOR_VERSION = "2"  # 2: grabs twist about the link axis and rest part of the hand's weight on it


class LoggerSettings(Protocol):
    """What the logger reads of a simulation's settings (`contactbench.data.sim.plant.SimulationConfig` has it)."""

    @property
    def fs_sim(self) -> float: ...  # Hz, the plant's integration rate
    @property
    def fs_record(self) -> float: ...  # Hz, the logger's rate
    @property
    def drop_probability(self) -> float: ...  # share of logged samples lost
    @property
    def stale_probability(self) -> float: ...  # share of logged samples that repeat the previous state
    @property
    def stamp_jitter(self) -> float: ...  # s, standard deviation of the stamp noise
    @property
    def glove_threshold(self) -> float: ...  # N, applied force above which the glove reports contact


@dataclass(frozen=True)
class PlantTrace:
    """What the plant produced at every simulation step (1 kHz), before the logger.

    Joint arrays are (N, n): measured ``q``, ``dq``, ``tau_J``; the user torque ``tau_J_d``;
    the Franka-like filtered ``tau_ext``; truth ``true_ext`` (De Luca sign), ``true_link``
    (N,), ``true_force`` (N, 3); ``applied`` (N,) the strongest finger force (N);
    ``touch_points`` the contact point of each touch (by index) in its joint's frame, m (a grab's
    near-side point).
    """

    t: np.ndarray
    desired: Trajectory
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    tau_J_d: np.ndarray
    tau_ext: np.ndarray
    applied: np.ndarray
    true_ext: np.ndarray
    true_link: np.ndarray
    true_force: np.ndarray
    touch_points: dict[int, np.ndarray] = field(default_factory=dict)


def record(scenario: Scenario, trace: PlantTrace, config: LoggerSettings, rng: np.random.Generator) -> Recording:
    """Down-sample the 1 kHz trace to the logger: stale repeats, drops, jitter, labels."""
    t = trace.t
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
    contact = (trace.applied[picks] > config.glove_threshold).astype(np.uint8)
    gesture = np.zeros(picks.size, np.int8)
    for touch in scenario.touches:
        span = (t[picks] >= touch.start) & (t[picks] < touch.start + touch.duration())
        gesture[span & (contact == 1)] = GESTURE_IDS[touch.gesture]
    contact[(gesture == 0)] = 0
    meta = RecordingMeta(
        name=scenario.name, robot=scenario.robot, hand=True, pose=scenario.pose, source="sim", trial=scenario.trial,
        seed=scenario.seed, fs=config.fs_record,
        extra={
            "simulator_version": SIMULATOR_VERSION,
            "motion": scenario.motion,
            "touches": [
                {"start": round(x.start, 6), "gesture": x.gesture, "site": x.site.name, "link": x.site.link,
                 "direction": x.direction, **{k: round(v, 6) for k, v in x.params.items()},
                 **({"point": [round(float(v), 6) for v in trace.touch_points[i]]} if i in trace.touch_points else {})}
                for i, x in enumerate(scenario.touches)
            ],
        },
    )
    return Recording(
        t=stamps, q=trace.q[source], dq=trace.dq[source], q_d=trace.desired.q[picks], dq_d=trace.desired.dq[picks],
        tau_J=trace.tau_J[source], tau_J_d=trace.tau_J_d[source], tau_ext=trace.tau_ext[source], contact=contact,
        gesture=gesture,
        truth=Truth(tau_ext=trace.true_ext[picks], link=trace.true_link[picks], force=trace.true_force[picks]),
        meta=meta,
    )
