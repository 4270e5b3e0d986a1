"""Cost against a recording's length: `compare import` and `compare detect` on a real trial repeated 1x, 10x, 100x.

    .venv/bin/python benchmarks/long_bags.py [--repeats 1,10,100] [--trial a5] [--detector momentum] [--out DIR]

Writes a franka_ros2 bag (joint-state topics, MCAP storage, contact labels on ``/contact``) of one real
static trial played ``k`` times in a row, then runs each command in a fresh process: ``compare import
BAG``, then ``compare detect DETECTOR`` fitted on the 1x import, with and without the Parquet/CSV tables.
Prints the CPU (model and vector units) and a Markdown table: samples, wall and CPU seconds (user +
system of the process, robust to other processes on a shared machine), samples per CPU second, and peak
resident memory (``ru_maxrss``); a last row gives the marginal cost between the shortest and the longest
bag (samples per CPU second and bytes of peak memory per sample), which leaves out the fixed cost of
starting Python and loading the libraries.
Bags and datasets stay in ``--out`` (default build/long-bags; the bags are reused by later runs).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests")]

from bag_writers import write_ros2_bag  # noqa: E402
from conftest import trial_csv  # noqa: E402

from contactbench.data.importers import read_paper_csv  # noqa: E402
from contactbench.data.recording import Recording  # noqa: E402


def repeated(trial: Recording, times: int) -> Recording:
    """``trial`` played ``times`` times in a row, one sample period between the copies."""
    step = float(np.median(np.diff(trial.t)))
    span = trial.t[-1] - trial.t[0] + step
    fields = ("q", "dq", "tau_J", "q_d", "dq_d", "tau_J_d", "tau_ext", "contact", "gesture")
    arrays = {name: None if getattr(trial, name) is None else np.concatenate([getattr(trial, name)] * times)
              for name in fields}
    return Recording(t=np.concatenate([trial.t - trial.t[0] + k * span for k in range(times)]), meta=trial.meta,
                     **arrays)


#: Runs a command and prints its output, then [exit status, CPU s, peak RSS KiB]. It starts the command from a
#: fresh small interpreter: a child's ru_maxrss counts the memory of the process it was forked from.
LAUNCHER = """import json, os, subprocess, sys
process = subprocess.Popen(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
output = process.stdout.read()
_, status, usage = os.wait4(process.pid, 0)
sys.stdout.write(output.decode(errors="replace"))
print(json.dumps([status, usage.ru_utime + usage.ru_stime, usage.ru_maxrss]))
"""


def run(args: list[str]) -> tuple[float, float, float, str]:
    """Wall s, CPU s (user + system) and peak RSS (MB) of one ``compare`` command in a fresh process."""
    import json

    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", LAUNCHER, sys.executable, "-m", "contactbench.compare.cli", *args],
                          capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    output, _, last = done.stdout.rstrip("\n").rpartition("\n")
    status, cpu, rss = json.loads(last)
    if status:
        raise SystemExit(f"compare {' '.join(args)} failed:\n{output[-2000:]}")
    return wall, cpu, rss / 1024, output


def cpu_name() -> str:
    """The CPU's model name and its wide vector units (from /proc/cpuinfo; "unknown CPU" elsewhere)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown CPU"
    name = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), "?")
    flags = set(next((line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), []))
    units = [unit for unit, flag in (("AVX2", "avx2"), ("FMA", "fma"), ("AVX-512", "avx512f"), ("AMX", "amx_tile"))
             if flag in flags]
    return f"{name} ({', '.join(units) or 'no AVX2'})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", default="1,10,100", help="comma-separated multiples of the trial")
    parser.add_argument("--trial", default="a5", help="real static trial to repeat")
    parser.add_argument("--detector", default="momentum", help="model-based detector for `compare detect`")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "long-bags")
    args = parser.parse_args()
    repeats = sorted({int(k) for k in args.repeats.split(",")} | {1})
    args.out.mkdir(parents=True, exist_ok=True)
    trial = read_paper_csv(trial_csv(args.trial))
    rows: dict[str, list[tuple[int, float, float, float]]] = {}
    for k in repeats:
        bag = args.out / f"{args.trial}x{k}"
        if not (bag / "metadata.yaml").exists():
            shutil.rmtree(bag, ignore_errors=True)
            write_ros2_bag(bag, repeated(trial, k), layout="convenience", storage="mcap",
                           names=[f"panda_joint{j}" for j in range(1, 8)], labels=True)
        samples = trial.n_samples * k
        data = args.out / f"dataset-x{k}"
        shutil.rmtree(data, ignore_errors=True)
        rows.setdefault("import", []).append((samples, *run(["import", str(bag), "--out", str(data)])[:3]))
        train = args.out / "dataset-x1"
        for tables in ("--tables", "--no-tables"):
            out = args.out / f"detect-x{k}{tables.replace('--', '-')}"
            shutil.rmtree(out, ignore_errors=True)
            wall, cpu, rss, _ = run(["detect", args.detector, "--train", str(train), "--data", str(data),
                                     "--out", str(out), tables])
            rows.setdefault(f"detect {args.detector} {tables}", []).append((samples, wall, cpu, rss))
    times = ", ".join(map(str, repeats))
    print(f"Trial {args.trial} ({trial.n_samples} samples at {trial.fs:g} Hz) repeated {times}x; "
          f"{os.cpu_count()} CPUs: {cpu_name()}")
    print("\n| command | samples | wall s | CPU s | samples/CPU s | peak RSS MB |")
    print("|---|---|---|---|---|---|")
    for command, results in rows.items():
        for samples, wall, cpu, rss in results:
            print(f"| {command} | {samples:,} | {wall:.1f} | {cpu:.1f} | {samples / cpu:,.0f} | {rss:.0f} |")
        (n0, _, c0, r0), (n1, _, c1, r1) = results[0], results[-1]
        if n1 > n0:
            print(f"| {command}, marginal {n0:,} -> {n1:,} | | | | {(n1 - n0) / max(c1 - c0, 1e-9):,.0f} | "
                  f"{(r1 - r0) * 2**20 / (n1 - n0):,.0f} B/sample |")


if __name__ == "__main__":
    main()
