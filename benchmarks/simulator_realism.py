"""Realism of the built-in dataset against the real Franka data (the figures of tests/test_simulate.py,
on every pose-1 recording rather than the tests' subset).

    .venv/bin/python benchmarks/simulator_realism.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from conftest import FREE_MOTION, TRIALS, trial_csv  # noqa: E402
from test_simulate import push_peaks, tau_ext_noise, tau_J_step_noise  # noqa: E402

from contactbench.data.importers import read_gaz_log, read_paper_csv  # noqa: E402
from contactbench.data.robot import RobotModel  # noqa: E402
from contactbench.data.sim.builtin import default_dataset  # noqa: E402
from contactbench.observers.residuals import MomentumObserver  # noqa: E402


def p99(recording, model) -> np.ndarray:
    residual = MomentumObserver(gain=25.0).run(model, recording)
    return np.percentile(np.abs(residual[int(recording.fs):]), 99, axis=0)


def main() -> None:
    np.set_printoptions(precision=3, suppress=True)
    real = [read_paper_csv(trial_csv(n)) for n in TRIALS]
    dataset = default_dataset()
    sim = [dataset.load(e) for e in dataset.entries if e.pose == "1" and "free" not in e.name]
    print("std tau_ext, no contact     real", tau_ext_noise(real), " sim", tau_ext_noise(sim))
    print("tau_J std(diff)/sqrt 2      real", tau_J_step_noise(real), " sim", tau_J_step_noise(sim))
    peaks = push_peaks(real)
    low, high = np.percentile(peaks, 10, axis=0), np.percentile(peaks, 90, axis=0)
    pushes = push_peaks(sim, gesture=2)
    inside = ((pushes[:, :2] >= low[:2]) & (pushes[:, :2] <= high[:2])).any(axis=1)
    print(f"pushes inside real p10-p90 on j1 or j2: {inside.mean():.0%} of {len(pushes)}")
    print("MO K=25 p99, real free motion", p99(read_gaz_log(FREE_MOTION), RobotModel.for_robot("panda", hand=False)))
    for entry in dataset.entries:
        if "free" in entry.name:
            print(f"MO K=25 p99, {entry.name:14s}  ", p99(dataset.load(entry), RobotModel.for_robot("panda")))


if __name__ == "__main__":
    main()
