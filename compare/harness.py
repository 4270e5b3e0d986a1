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

import contextlib
import hashlib
import json
import os
import re
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.compare import registry
from contactbench.compare.evaluate import score_recording
from contactbench.compare.localisation import nameable_bodies
from contactbench.compare.operating import choose_on_training_side, operating_curve, sweepable
from contactbench.compare.protocols import Fold, Protocol, load_protocol
from contactbench.compare.provenance import code_version, recording_index
from contactbench.compare.report import write_report
from contactbench.compare.results import JobResult, Timeline
from contactbench.compare.tuning import threshold_path, tune
from contactbench.data.atomic import plain, read_json, write_json
from contactbench.data.dataset import Dataset
from contactbench.data.errors import ContactbenchError, FormatError
from contactbench.data.recording import safe_name

STREAM_SAMPLES = 300
LOCK = ".compare-run.lock"
JOB_KEY = re.compile(r"[0-9a-f]{20}")


@dataclass(frozen=True)
class Job:
    """One detector on one fold."""

    detector: str
    params: dict[str, Any]
    fold: Fold
    data: tuple[str, ...]  # dataset folders the fold's recordings come from
    index_digest: str
    code: str
    seed: int = 0
    target_far: float | None = 1.0  # tune a model-based detector's threshold scale to this FAR (%) first
    resample: bool = False  # convert recordings to the detector's rate
    models: str | None = None  # folder to keep the fitted detector in (not part of the key)

    def key(self) -> str:
        text = json.dumps({"detector": self.detector, "params": repr(sorted(self.params.items())),
                           "fold": asdict(self.fold), "index": self.index_digest, "code": self.code,
                           "seed": self.seed, "target_far": self.target_far, "resample": self.resample},
                          sort_keys=True)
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
    train: list[str] = field(default_factory=list)  # a user split: these folders train ...
    test: list[str] = field(default_factory=list)  # ... and these test (instead of a protocol)
    resample: bool = False
    save_models: bool = False
    criterion: str = "dfr"  # how each school's representative is chosen on the training side (statistics.CRITERIA)
    seeds: list[int] = field(default_factory=list)  # training seeds of the detectors with a random part (else [seed])


def expand_detectors(
    names: Sequence[str], protocol: Protocol | str | None = None, *, gesture_labels: bool = True,
) -> list[str]:
    """Detector names with ``all`` expanded: the protocol's list if it has one, else every registered detector.

    Without gesture labels on the training side (``gesture_labels=False``) ``all`` leaves
    out the detectors that must learn gestures.
    """
    if isinstance(protocol, str):
        protocol = load_protocol(protocol)
    known = registry.names()
    out: list[str] = []
    for name in (part.strip() for entry in names for part in entry.split(",") if part.strip()):  # -d a,b too
        if name == "all":
            chosen = list(protocol.detectors) if protocol is not None and protocol.detectors else known
            if not gesture_labels:
                chosen = [n for n in chosen if not registry.entry(n).load().get_tag("needs_gesture_labels")]
        else:
            registry.entry(name)  # a clear error for unknown names
            chosen = [name]
        out.extend(n for n in chosen if n not in out)
    if not out:
        raise ContactbenchError("no detectors given (names, or 'all')")
    return out


def cap_epochs(names: Sequence[str], params: dict[str, dict[str, Any]], max_epochs: int) -> dict[str, dict[str, Any]]:
    """Set ``max_epochs`` on every named detector that trains for epochs, unless its params set it."""
    for name in names:
        if "max_epochs" in registry.entry(name).load()._param_names():
            params.setdefault(name, {}).setdefault("max_epochs", max_epochs)
    return params


def run_job(job: Job) -> JobResult:
    """Fit on the fold's training side, score its test side; a JSON-ready result."""
    import random

    from contactbench.compare.evaluate import conform_rate
    from contactbench.learned.windowed import windows_kept

    random.seed(job.seed)
    np.random.seed(job.seed)
    index = recording_index(job.data)
    detector = registry.make(job.detector, **job.params)
    train = conform_rate(detector, [index[name][0].load(name) for name in job.fold.train], resample=job.resample)
    test = conform_rate(detector, [index[name][0].load(name) for name in job.fold.test], resample=job.resample)
    start = time.perf_counter()
    tuned, operating = None, None
    path = threshold_path(detector)
    if job.target_far is not None and path is not None and path not in job.params:
        tuning = tune(job.detector, detector, train, target_far=job.target_far)
        tuned = tuning.chosen.scale
        operating = {"parameter": path, "threshold": tuned, "far_pct": tuning.chosen.far, "dfr_pct": tuning.chosen.dfr,
                     "dd_ms": tuning.chosen.dd, "chosen_on": "training recordings", "criterion": tuning.criterion}
        detector = registry.make(job.detector, **{**job.params, path: tuned})
    detector.fit(train)
    learned = sweepable(detector) == "contact_threshold"
    if job.target_far is not None and learned and "contact_threshold" not in job.params:
        # a learned detector chooses its probability threshold on its own training side, as the scale above
        operating = choose_on_training_side(detector, train, job.target_far, seed=job.seed)
        if operating is not None:
            detector.with_contact_threshold(operating["threshold"])
    fit_seconds = time.perf_counter() - start
    if job.models is not None:
        _keep_model(job, detector)
    recordings, samples, seconds, duration = [], 0, 0.0, 0.0
    timeline = None
    with windows_kept(detector):  # the curve below sweeps the windows `process` classified
        for recording in test:
            start = time.perf_counter()
            decisions = detector.process(recording)
            seconds += time.perf_counter() - start
            samples += recording.n_samples
            duration += recording.duration
            recordings.append(score_recording(recording, decisions, trained_on=job.fold.train,
                                              nameable=nameable_bodies(detector)))
            if timeline is None:
                timeline = Timeline(recording.name, tuple(decisions.contact.astype(int).tolist()),
                                    tuple(decisions.gesture.astype(int).tolist()))
        curve = operating_curve(detector, test, train=train)  # the test-side curve: figures at every FAR, oracle points
    latencies, cpu = _stream_latency(detector, test[0])
    return JobResult(
        key=job.key(), detector=job.detector, family=detector.get_tag("family"),
        classifies_gestures=bool(detector.get_tag("classifies_gestures")), window=int(detector.get_tag("window")),
        params=plain(detector.leaf_params()), fold=job.fold.name, trained_on=tuple(job.fold.train),
        tuned_threshold_scale=tuned, fit_seconds=fit_seconds, process_seconds=seconds, samples=samples,
        recording_seconds=duration, real_time_factor=seconds / duration if duration else None,
        stream_latency_median_us=float(np.median(latencies)) * 1e6,
        stream_latency_p99_us=float(np.percentile(latencies, 99)) * 1e6,
        stream_cpu_median_us=float(np.median(cpu)) * 1e6, stream_cpu_p99_us=float(np.percentile(cpu, 99)) * 1e6,
        recordings=tuple(recordings), timeline=timeline, operating=plain(operating) if operating else None,
        curve=curve,
    )


def _stream_latency(detector, recording) -> tuple[np.ndarray, np.ndarray]:
    """Per-update wall and CPU time (s) of ``update()`` alone over the first samples after a detector's warm-up.

    The first min(N/2, 100) updates are left out (first calls load compiled code and fill caches). Wall
    time includes whatever else the machine runs: on 2 cores shared with other jobs, a descheduled update
    reads 5-20 ms at the p99 where its CPU time (the process's, all threads) is 0.3-0.8 ms.
    """
    detector.reset(recording.meta)
    wall, cpu = [], []
    for k, sample in enumerate(recording.samples()):
        start, start_cpu = time.perf_counter_ns(), time.process_time_ns()
        detector.update(sample)
        end_cpu, end = time.process_time_ns(), time.perf_counter_ns()
        if k >= min(recording.n_samples // 2, 100):
            wall.append(end - start)
            cpu.append(end_cpu - start_cpu)
        if len(wall) >= STREAM_SAMPLES:
            break
    return np.array(wall) * 1e-9, np.array(cpu) * 1e-9


def user_split(config: RunConfig) -> tuple[list[str], Fold]:
    """The dataset roots and the one fold of ``--train ... --test ...``."""
    if not config.train or not config.test:
        raise ContactbenchError("--train and --test go together: folders that train and folders that test")
    roots = [*config.train, *config.test]
    index = recording_index(roots)

    def labelled(folders):
        names = [n for n, (d, e) in index.items() if str(d.root) in map(str, folders) and e.labels.get("labelled")]
        if not names:
            raise ContactbenchError(f"{', '.join(map(str, folders))}: no labelled recordings")
        return tuple(names)

    unlabelled = [n for n, (d, e) in index.items() if not e.labels.get("labelled")]
    if unlabelled:
        print(f"compare: note: left out, no labels: {', '.join(unlabelled[:10])}", file=sys.stderr)
    return roots, Fold("user-split", labelled(config.train), labelled(config.test))


def plan(config: RunConfig) -> list[Job]:
    """The jobs of a run, in a stable order."""
    protocol = None
    if config.train or config.test:
        roots, fold = user_split(config)
        folds = [fold]
    else:
        roots = [config.data]
        protocol = load_protocol(config.protocol)
        folds = protocol.folds_for(Dataset.open(config.data))
    index = recording_index(roots)
    digest = hashlib.sha256()
    for root in roots:
        digest.update((Path(root) / "dataset.json").read_bytes())
    index_digest = digest.hexdigest()[:16]
    code = code_version()
    models = str(Path(config.out) / "models") if config.save_models else None
    jobs = []
    data = tuple(str(Dataset.open(r).root) for r in roots)
    for name in expand_detectors(config.detectors, protocol, gesture_labels=training_has_gestures(index, folds)):
        params = dict(config.params.get(name, {}))
        seeds = [config.seed]
        if "seed" in registry.entry(name).load()._param_names() and "seed" not in params:
            seeds = list(config.seeds) or [config.seed]  # a detector with a random part: once per training seed
        for seed in seeds:
            seeded = {**params, "seed": seed} if "seed" in registry.entry(name).load()._param_names() else params
            for fold in folds:
                jobs.append(Job(name, seeded, fold, data, index_digest, code, seed, config.target_far,
                                config.resample, models))
    return jobs


def training_has_gestures(index: Dataset | dict[str, tuple[Dataset, Any]], folds: Sequence[Fold]) -> bool:
    """Whether every fold's training side holds gesture labels (else gesture learners cannot train)."""
    def entry(name: str):
        return index.entry(name) if isinstance(index, Dataset) else index[name][1]

    def has(name: str) -> bool:
        return any(g != "NC" for g in entry(name).labels.get("gesture_events", {}))

    return all(any(has(name) for name in fold.train) for fold in folds)


def _keep_model(job: Job, detector) -> None:
    """Keep a job's fitted detector under the run folder (where its kind can be kept)."""
    from contactbench.compare.models import model_suffix, save_model

    folder = Path(job.models)
    folder.mkdir(parents=True, exist_ok=True)
    # fold names come from protocol files: one safe path component each
    path = folder / f"{safe_name(job.detector)}--{safe_name(job.fold.name)}{model_suffix(detector)}"
    try:
        save_model(job.detector, detector, path, force=True)
    except ContactbenchError as exc:
        print(f"compare: note: {job.detector} on {job.fold.name}: model not kept ({exc})", file=sys.stderr)


def _digest(content: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def write_job(path: Path, result: JobResult) -> None:
    """A job result with a SHA-256 of its content: a changed digit is found, not reported."""
    content = result.to_dict()
    write_json(path, {**content, "sha256": _digest(content)})


def read_job(path: Path) -> JobResult:
    """A cached job result; `FormatError` naming the file if it is damaged."""
    content = read_json(path, "not a readable job result")
    if not isinstance(content, dict) or content.pop("sha256", None) != _digest(content):
        raise FormatError(f"{path}: the job result does not match its SHA-256 (damaged or edited)")
    return JobResult.from_dict(content, where=str(path))


def execute(
    config: RunConfig, *, progress: Callable[[Iterable, int], Iterable] | None = None,
) -> list[JobResult]:
    """Run (or reuse from the cache) every job of a run; results in plan order."""
    out = Path(config.out)
    jobs = plan(config)
    cache = out / "jobs"
    cache.mkdir(parents=True, exist_ok=True)
    results: dict[str, JobResult] = {}
    todo = []
    for job in jobs:
        path = cache / f"{job.key()}.json"
        if path.is_file():
            try:
                results[job.key()] = read_job(path)
                continue
            except FormatError:
                pass  # a damaged cache entry is recomputed
        todo.append(job)

    def keep(result: JobResult) -> JobResult:
        write_job(cache / f"{result.key}.json", result)  # saved as soon as done: an interrupted run resumes
        results[result.key] = result
        return result

    with _without_restart_warnings():
        finished = _dispatch(start_order(todo), config)
        for result in (progress(finished, len(todo)) if progress else finished):
            keep(result)
    return [results[job.key()] for job in jobs]


def start_order(jobs: Sequence[Job]) -> list[Job]:
    """The jobs dearest first (`Detector.expected_cost`), equally dear ones in plan order.

    With two workers the longest job starting first and the short ones filling in after it
    gives the shortest tail; the order changes no result (each job is seeded and alone).
    """
    return sorted(jobs, key=lambda job: -registry.make(job.detector, **job.params).expected_cost())


def _dispatch(jobs: list[Job], config: RunConfig) -> Iterable[JobResult]:
    if not jobs:
        return iter(())
    if config.scheduler:
        return _on_dask(jobs, config.scheduler)
    if config.jobs > 1:
        from joblib import Parallel, delayed

        return Parallel(n_jobs=config.jobs, return_as="generator_unordered")(delayed(_run_job_in_worker)(job)
                                                                            for job in jobs)
    return (run_job(job) for job in jobs)  # in one process: detectors of one representation share its tensors


@contextlib.contextmanager
def _without_restart_warnings() -> Iterator[None]:
    """While the jobs run, no warning from loky that "a worker stopped while some jobs were given to the
    executor": loky ends a worker whose memory grew past its leak guard after its job and hands the worker's
    queued jobs to a fresh one, so nothing is lost, but it warns each time (a line a user cannot act on)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="A worker stopped while some jobs were given to the executor",
                                category=UserWarning)
        yield


def _run_job_in_worker(job: Job) -> JobResult:
    """`run_job` in a worker process, which then drops its shared training tensors: loky restarts a
    worker whose memory grew by 300 MB, which costs more than the tensors would save."""
    from contactbench.learned.training import clear_tensor_memo

    try:
        return run_job(job)
    finally:
        clear_tensor_memo()


def _on_dask(jobs: list[Job], address: str) -> Iterable[JobResult]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is a declared dependency
        raise ContactbenchError("--scheduler needs dask.distributed") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ContactbenchError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None
    try:
        futures = client.map(_run_job_in_worker, jobs, pure=False)
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()


RUN_FILES = {"run.json", "report.md", "report.html", "metrics.json", "metrics.csv", "jobs", "figures", "models", LOCK}


def check_no_links(out: Path) -> None:
    """Refuse a run folder where a file or folder `run` and `report` write (or read) is a symbolic link:
    writing through it would land in the link's target, outside the folder."""
    if not out.is_dir():
        return
    inside = out.resolve()
    for name in sorted(RUN_FILES):
        path = out / name
        entries = [path, *(path.iterdir() if path.is_dir() and not path.is_symlink() else ())]
        for entry in entries:
            if entry.is_symlink() or not entry.resolve().is_relative_to(inside):
                raise ContactbenchError(f"{out}: {entry.relative_to(out)} is a symbolic link; a run folder must "
                                        "hold its own files (remove the link or choose another folder)")


#: What must agree between a run folder's run.json and a new run into it (adding detectors stays allowed).
SAME_RUN = ("protocol", "data", "train", "test")


def _same_place(a: Any, b: Any) -> bool:
    """Whether two recorded protocol names or data paths name the same thing (paths compared resolved)."""
    def norm(value: Any) -> Any:
        if isinstance(value, list):
            return [norm(v) for v in value]
        if isinstance(value, str) and value and ("/" in value or value.endswith(".toml") or Path(value).exists()):
            return str(Path(value).resolve())
        return value
    return norm(a) == norm(b)


def check_same_run(out: Path, config: RunConfig) -> None:
    """Refuse to replace a finished run of another protocol, data or detector set (one line naming what differs)."""
    try:
        earlier = read_json(out / "run.json")
    except FormatError:
        return  # no readable run.json: an unfinished run, resumed
    if not isinstance(earlier, dict):
        return
    mine = asdict(config)
    for key in SAME_RUN:
        if not _same_place(earlier.get(key), mine[key]):
            raise ContactbenchError(f"--out {out}: holds a run of {key} {one_value(earlier.get(key))}, this run has "
                                    f"{one_value(mine[key])}; choose another folder or use --force to replace it")
    before = earlier.get("detectors")
    dropped = sorted(set(before) - set(config.detectors)) if isinstance(before, list) and all(
        isinstance(d, str) for d in before) else []
    if dropped:
        raise ContactbenchError(f"--out {out}: holds a run with detector(s) {', '.join(dropped[:5])} this run leaves "
                                "out; run them too (adding detectors is fine), choose another folder or use --force")


def one_value(value: Any) -> str:
    """A recorded value shortened for a one-line message."""
    return repr(value)[:80]


def check_run_folder(out: Path, *, force: bool = False, config: RunConfig | None = None) -> None:
    """A run writes only into an empty folder or a folder of an earlier run of the same protocol and data
    (or anywhere with ``force``), never through a symbolic link."""
    if out.exists() and not out.is_dir():
        raise ContactbenchError(f"--out {out}: exists and is not a folder")
    ours = (out / "run.json").is_file() or (out / "jobs").is_dir() or (out / LOCK).exists()  # a run, finished or not
    check_no_links(out)
    if ours and config is not None and not force:
        check_same_run(out, config)
    if force or not out.exists() or ours:
        return
    foreign = sorted(
        p.name for p in out.iterdir() if p.name not in RUN_FILES or p.name in ("report.md", "metrics.json")
    )
    if foreign:
        raise ContactbenchError(f"--out {out}: holds files that are not a contactbench run ({', '.join(foreign[:4])}); "
                                "choose another folder or use --force to write there")


class RunLock:
    """One run at a time per folder: a lock file made with O_EXCL, holding the owner's pid.

    A second run into the same folder refuses with a clear message; a lock left by a
    process that no longer exists (a killed run) is taken over.
    """

    def __init__(self, out: Path):
        self.path = out / LOCK

    def __enter__(self) -> RunLock:
        for _ in range(2):
            try:
                descriptor = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                owner = self._owner()
                if owner is not None and _alive(owner):
                    raise ContactbenchError(f"{self.path.parent}: another compare run (pid {owner}) is writing "
                                            "there; wait for it or use another --out") from None
                self.path.unlink(missing_ok=True)  # stale: its run was killed
                continue
            with os.fdopen(descriptor, "w") as stream:
                stream.write(str(os.getpid()))
            return self
        raise ContactbenchError(f"{self.path}: cannot take the run lock")

    def _owner(self) -> int | None:
        try:
            return int(self.path.read_text().strip())
        except (OSError, ValueError):
            return None

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run(config: RunConfig, *, progress=None, force: bool = False) -> Path:
    """Execute a run and write its report folder; returns the folder."""
    out = Path(config.out)
    check_run_folder(out, force=force, config=config)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with RunLock(out):
            results = execute(config, progress=progress)
            code = code_version()
            write_report(out, results, config, code)
            # written last: a run.json means the report beside it is complete
            write_json(out / "run.json", {**asdict(config), "code_version": code, "jobs": [r.key for r in results]})
    except BaseException:
        jobs = out / "jobs"
        if jobs.is_dir() and not any(jobs.iterdir()):
            jobs.rmdir()  # a failed run leaves no empty folders behind
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    return out


def recorded_code_version(out: str | os.PathLike) -> str | None:
    """The code version a finished run recorded in its ``run.json`` (None when it has none)."""
    try:
        meta = read_json(Path(out) / "run.json")
    except FormatError:
        return None
    version = meta.get("code_version") if isinstance(meta, dict) else None
    return version if isinstance(version, str) else None


def load_results(out: str | os.PathLike) -> tuple[RunConfig, list[JobResult]]:
    """A finished run's config and job results, from its folder (for `compare report`)."""
    out = Path(out)
    check_no_links(out)  # `report` writes its files into this folder
    index = out / "run.json"
    if not index.exists():
        raise ContactbenchError(f"{out}: not a run folder (no run.json)")
    meta = read_json(index)
    if not isinstance(meta, dict) or not isinstance(meta.get("jobs"), list):
        raise FormatError(f"{index}: not a contactbench run (no 'jobs' list)")
    keys = meta.pop("jobs")
    meta.pop("code_version", None)
    bad = [k for k in keys if not (isinstance(k, str) and JOB_KEY.fullmatch(k))]
    if bad:  # a key is a file name under jobs/: never a path
        raise FormatError(f"{index}: job key {str(bad[0])[:60]!r} is not a job key")
    try:
        config = RunConfig(**meta)
    except TypeError as exc:
        raise FormatError(f"{index}: malformed run settings ({exc})") from None
    if (
        not isinstance(config.detectors, list)
        or not isinstance(config.protocol, str)
        or not isinstance(config.seed, int)
    ):
        raise FormatError(f"{index}: malformed run settings")
    results = []
    for key in keys:
        path = out / "jobs" / f"{key}.json"
        if not path.is_file():
            raise ContactbenchError(f"{out}: job result {path.name} is missing; rerun `compare run`")
        results.append(read_job(path))
    return config, results


def load_run(out: str | os.PathLike):
    """Every figure of a finished run as a pandas DataFrame: one row per (detector, fold, recording, metric).

    ``recording`` is ``"all"`` for the fold's pooled figures. Columns: detector, family, fold,
    recording, pose, metric, value.
    """
    import pandas as pd

    from contactbench.compare.metrics import pool

    _, results = load_results(out)
    rows = []
    for job in results:
        scored = [(r.name, r.pose, r.contact, r.gesture) for r in job.recordings]
        contacts = [r.contact for r in job.recordings]
        gestures = [r.gesture for r in job.recordings if r.gesture is not None]
        scored.append(("all", None, pool(contacts), pool(gestures) if gestures else None))
        for name, pose, contact, gesture in scored:
            figures = {**contact.summary(), **(gesture.summary() if gesture is not None else {})}
            rows += [(job.detector, job.family, job.fold, name, pose, metric, float(value))
                     for metric, value in figures.items()]
    return pd.DataFrame(rows, columns=["detector", "family", "fold", "recording", "pose", "metric", "value"])
