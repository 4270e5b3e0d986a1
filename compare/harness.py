"""`compare run`: every (detector, fold) job of a protocol, cached, in parallel, resumable.

A job fits a fresh detector on its fold's training recordings (a model-based
detector first has its threshold scale tuned there to a false-alarm target, as
`compare tune` does, unless the run fixes it), scores every test
recording with ``process()``, and measures its cost (fit time, batch real-time
factor, streaming latency). Its result is a JSON document cached under
``<out>/jobs/<key>.json``; the key hashes the detector's parameters, the fold's
recordings (with the dataset index), and the code version, so a rerun or an added
detector computes only what is missing and an interrupted run resumes.

Jobs run serially, in joblib worker processes (``jobs > 1``), or on an existing
Dask cluster (``scheduler="tcp://..."``); results do not depend on which.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from compare import registry
from compare.evaluate import score_recording
from compare.protocols import EXP3_DETECTORS, Fold, folds
from data.atomic import plain, write_json
from data.dataset import Dataset
from data.errors import ContactbenchError

PACKAGES = ("data", "observers", "representations", "learned", "compare")
STREAM_SAMPLES = 300


def code_version() -> str:
    """Hash of the toolkit's source files: results are recomputed whenever the code changes."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@dataclass(frozen=True)
class Job:
    """One detector on one fold."""

    detector: str
    params: dict[str, Any]
    fold: Fold
    data: str
    index_digest: str
    code: str
    seed: int = 0
    target_far: float | None = 1.0  # tune a model-based detector's threshold scale to this FAR (%) first

    def key(self) -> str:
        text = json.dumps({"detector": self.detector, "params": repr(sorted(self.params.items())),
                           "fold": asdict(self.fold), "index": self.index_digest, "code": self.code,
                           "seed": self.seed, "target_far": self.target_far}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass
class RunConfig:
    """What `run` was asked to do (written to ``run.json``)."""

    detectors: list[str]
    protocol: str
    data: str
    out: str
    seed: int = 0
    jobs: int = 1
    scheduler: str | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    target_far: float | None = 1.0


def expand_detectors(names: Sequence[str], protocol: str) -> list[str]:
    """Detector names with ``all`` expanded (for ``exp3``: the architecture variants)."""
    known = registry.names()
    out: list[str] = []
    for name in names:
        if name == "all":
            if protocol == "exp3":
                chosen = list(EXP3_DETECTORS)
            elif protocol.startswith("real"):  # contact labels only: skip what must learn gestures
                chosen = [n for n in known if not registry.entry(n).load().get_tag("needs_gesture_labels")]
            else:
                chosen = known
        else:
            registry.entry(name)  # a clear error for unknown names
            chosen = [name]
        out.extend(n for n in chosen if n not in out)
    if not out:
        raise ContactbenchError("no detectors given (names, or 'all')")
    return out


def _serialise_gesture(counts) -> dict[str, list] | None:
    if counts is None:
        return None
    return {"confusion": counts.confusion.tolist(), "contact_tp": counts.contact_tp.tolist(),
            "contact_fn": counts.contact_fn.tolist()}


def run_job(job: Job) -> dict[str, Any]:
    """Fit on the fold's training side, score its test side; a JSON-ready result."""
    import random

    random.seed(job.seed)
    np.random.seed(job.seed)
    dataset = Dataset.open(job.data)
    train = [dataset.load(name) for name in job.fold.train]
    test = [dataset.load(name) for name in job.fold.test]
    detector = registry.make(job.detector, **job.params)
    start = time.perf_counter()
    tuned = None
    if job.target_far is not None and "threshold_scale" in detector.get_params() and "threshold_scale" not in job.params:
        from compare.tuning import tune

        tuned = tune(job.detector, detector, train, target_far=job.target_far).chosen.scale
        detector = registry.make(job.detector, **{**job.params, "threshold_scale": tuned})
    detector.fit(train)
    fit_seconds = time.perf_counter() - start
    recordings, samples, seconds, duration = [], 0, 0.0, 0.0
    timeline = None
    for recording in test:
        start = time.perf_counter()
        decisions = detector.process(recording)
        seconds += time.perf_counter() - start
        samples += recording.n_samples
        duration += recording.duration
        result = score_recording(recording, decisions, trained_on=job.fold.train)
        recordings.append({
            "name": recording.name, "pose": recording.meta.pose, "contact": asdict(result.contact),
            "gesture": _serialise_gesture(result.gesture),
        })
        if timeline is None:
            timeline = {"recording": recording.name, "contact": decisions.contact.astype(int).tolist(),
                        "gesture": decisions.gesture.astype(int).tolist()}
    latencies = _stream_latency(detector, test[0])
    return {
        "key": job.key(), "detector": job.detector, "family": detector.get_tag("family"),
        "classifies_gestures": bool(detector.get_tag("classifies_gestures")),
        "window": detector.get_tag("window"), "params": plain(detector.get_params()), "fold": job.fold.name,
        "trained_on": list(job.fold.train), "tuned_threshold_scale": tuned, "fit_seconds": fit_seconds, "process_seconds": seconds,
        "samples": samples, "recording_seconds": duration, "real_time_factor": seconds / duration if duration else None,
        "stream_latency_us": {"median": float(np.median(latencies)) * 1e6, "p99": float(np.percentile(latencies, 99)) * 1e6},
        "recordings": recordings, "timeline": timeline,
    }


def _stream_latency(detector, recording) -> np.ndarray:
    """Per-update wall time over the first samples after a detector's warm-up."""
    detector.reset(recording.meta)
    times = []
    for k, sample in enumerate(recording.samples()):
        start = time.perf_counter()
        detector.update(sample)
        if k >= min(recording.n_samples // 2, 100):
            times.append(time.perf_counter() - start)
        if len(times) >= STREAM_SAMPLES:
            break
    return np.array(times)


def plan(config: RunConfig) -> list[Job]:
    """The jobs of a run, in a stable order."""
    dataset = Dataset.open(config.data)
    index_digest = hashlib.sha256((dataset.root / "dataset.json").read_bytes()).hexdigest()[:16]
    code = code_version()
    jobs = []
    for name in expand_detectors(config.detectors, config.protocol):
        params = dict(config.params.get(name, {}))
        if "seed" in registry.entry(name).load()._param_names():
            params.setdefault("seed", config.seed)
        for fold in folds(config.protocol, dataset):
            jobs.append(Job(name, params, fold, str(dataset.root), index_digest, code, config.seed, config.target_far))
    return jobs


def execute(
    config: RunConfig, *, progress: Callable[[Iterable, int], Iterable] | None = None,
) -> list[dict[str, Any]]:
    """Run (or reuse from the cache) every job of a run; results in plan order."""
    out = Path(config.out)
    cache = out / "jobs"
    cache.mkdir(parents=True, exist_ok=True)
    jobs = plan(config)
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for job in jobs:
        path = cache / f"{job.key()}.json"
        if path.is_file():
            try:
                results[job.key()] = json.loads(path.read_text())
                continue
            except json.JSONDecodeError:
                pass  # a damaged cache entry is recomputed
        todo.append(job)

    def keep(result: dict[str, Any]) -> dict[str, Any]:
        write_json(cache / f"{result['key']}.json", result)  # saved as soon as done: an interrupted run resumes
        results[result["key"]] = result
        return result

    # learned jobs first: the long ones start early and the short ones fill in (a shorter tail)
    todo.sort(key=lambda job: registry.entry(job.detector).load().get_tag("family") != "learned")
    finished = _dispatch(todo, config)
    for result in (progress(finished, len(todo)) if progress else finished):
        keep(result)
    return [results[job.key()] for job in jobs]


def _dispatch(jobs: list[Job], config: RunConfig) -> Iterable[dict[str, Any]]:
    if not jobs:
        return iter(())
    if config.scheduler:
        return _on_dask(jobs, config.scheduler)
    if config.jobs > 1:
        from joblib import Parallel, delayed

        return Parallel(n_jobs=config.jobs, return_as="generator_unordered")(delayed(run_job)(job) for job in jobs)
    return (run_job(job) for job in jobs)


def _on_dask(jobs: list[Job], address: str) -> Iterable[dict[str, Any]]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is a declared dependency
        raise ContactbenchError("--scheduler needs dask.distributed") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ContactbenchError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None
    try:
        futures = client.map(run_job, jobs, pure=False)
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()


def run(config: RunConfig, *, progress=None) -> Path:
    """Execute a run and write its report folder; returns the folder."""
    from compare.report import write_report

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    results = execute(config, progress=progress)
    write_json(out / "run.json", {**asdict(config), "code_version": code_version(),
                                  "jobs": [r["key"] for r in results]})
    write_report(out, results, config)
    return out


def load_results(out: str | os.PathLike) -> tuple[RunConfig, list[dict[str, Any]]]:
    """A finished run's config and job results, from its folder (for `compare report`)."""
    out = Path(out)
    try:
        meta = json.loads((out / "run.json").read_text())
    except FileNotFoundError:
        raise ContactbenchError(f"{out}: not a run folder (no run.json)") from None
    except json.JSONDecodeError as exc:
        raise ContactbenchError(f"{out / 'run.json'}: not valid JSON ({exc})") from None
    keys = meta.pop("jobs")
    meta.pop("code_version", None)
    results = []
    for key in keys:
        path = out / "jobs" / f"{key}.json"
        if not path.is_file():
            raise ContactbenchError(f"{out}: job result {path.name} is missing; rerun `compare run`")
        results.append(json.loads(path.read_text()))
    return RunConfig(**meta), results
