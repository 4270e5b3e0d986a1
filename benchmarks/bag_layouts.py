"""Bags as a lab records them, written from the real trials, then imported: one row per layout and storage.

    .venv/bin/python benchmarks/bag_layouts.py [--out build/example-bags]

Writes franka_ros2 ``robot_state`` and joint-state-topic bags (sqlite3 and mcap storage, namespace
``/fr3`` with FR3 joint names, 1 % of the desired-state messages dropped), a franka_ros ROS 1 bag, and
a plain ``/joint_states`` bag of the 1 kHz simulator, then times `read_bag` on each and prints a
Markdown table (samples, gaps, seconds to import). The bags stay in ``--out`` for the README's commands.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests")]

from bag_writers import write_ros1_bag, write_ros2_bag  # noqa: E402
from conftest import trial_csv  # noqa: E402

from contactbench.data.bags import BagOptions, gap_count, read_bag  # noqa: E402
from contactbench.data.importers import read_paper_csv  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "example-bags")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    trial = read_paper_csv(trial_csv("a5"))
    rng = np.random.default_rng(0)
    dropped = set(rng.choice(np.arange(5, trial.n_samples - 5), size=trial.n_samples // 100, replace=False).tolist())
    fr3 = [f"fr3_joint{j}" for j in range(1, 8)]
    rows = []
    jobs = []
    for storage in ("sqlite3", "mcap"):
        jobs.append(
            (
                f"fr3-robot_state-{storage}",
                "franka_ros2 robot_state, /fr3",
                storage,
                lambda p, s=storage: write_ros2_bag(
                    p, trial, layout="robot_state", storage=s, namespace="/fr3", names=fr3, labels=True
                ),
                BagOptions(),
            )
        )
        jobs.append(
            (
                f"panda-topics-{storage}",
                "franka_ros2 joint-state topics, 1 % dropped",
                storage,
                lambda p, s=storage: write_ros2_bag(
                    p,
                    trial,
                    layout="convenience",
                    storage=s,
                    names=[f"panda_joint{j}" for j in range(1, 8)],
                    drop={"desired_joint_states": dropped},
                    labels=True,
                ),
                BagOptions(),
            )
        )
    jobs.append(("panda-franka_states.bag", "franka_ros FrankaState (ROS 1)", "rosbag1",
                 lambda p: write_ros1_bag(p, trial), BagOptions()))
    from contactbench.data.sim import DatasetSpec, SimulationConfig, simulate_job

    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=4,
        poses=("1",),
        gestures=("P",),
        recordings_per_gesture=1,
        touches_per_recording=4,
        free_motion_recordings=0,
        config=SimulationConfig(fs_record=1000.0),
    )
    khz = simulate_job(spec, spec.jobs()[0])
    jobs.append(("sim-joint_states-1khz", "plain /joint_states, 1 kHz simulator", "mcap", lambda p: write_ros2_bag(
        p, khz, layout="joint_states", storage="mcap", names=[f"panda_joint{j}" for j in range(1, 8)]), BagOptions()))
    for name, layout, storage, write, options in jobs:
        path = args.out / name
        if not path.exists():
            write(path)
        start = time.perf_counter()
        recordings = read_bag(path, options)
        seconds = time.perf_counter() - start
        samples = sum(r.n_samples for r in recordings)
        gaps = sum(gap_count(r) for r in recordings)
        dropped_samples = sum(r.meta.extra.get("incomplete_samples_dropped", 0) for r in recordings)
        rows.append(f"| {layout} | {storage} | {recordings[0].meta.robot} | {samples} | {gaps} | {dropped_samples} | "
                    f"{seconds:.2f} | {samples / seconds:,.0f} |")
    print("| bag layout | storage | robot | samples | gaps | incomplete samples dropped | import s | samples/s |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
