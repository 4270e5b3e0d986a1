"""The touch simulator: labelled recordings of a robot of the table when no robot is at hand.

``touches``    where and how a human touches (sites, sides, gesture force profiles)
``scenarios``  what a recording holds (a held pose or moves, and the touches on it)
``plant``      the 1 kHz Pinocchio plant under joint impedance, with its model errors
``kernels``    the plant loop's compiled arithmetic between its Pinocchio calls
``sensors``    the logger: stale, dropped and jittered samples, glove labels
``builtin``    the built-in dataset every command falls back to
"""

from contactbench.data.sim.builtin import DatasetSpec, default_dataset, generate_dataset, simulate_job
from contactbench.data.sim.plant import SimulationConfig, simulate
from contactbench.data.sim.scenarios import Scenario, free_motion_scenario, gesture_scenario
from contactbench.data.sim.touches import DIRECTIONS, GestureRanges, Touch, TouchSite, touch_sites

__all__ = [
    "DIRECTIONS", "DatasetSpec", "GestureRanges", "Scenario", "SimulationConfig", "Touch", "TouchSite",
    "default_dataset", "free_motion_scenario", "generate_dataset", "gesture_scenario", "simulate", "simulate_job",
    "touch_sites",
]
