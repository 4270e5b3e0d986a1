"""Generalisation studies: the questions Song et al. 2025 leave open, each a protocol on data made for it.

    compare study motion|poses|locations|robots|all [--out reports/studies]

A study builds (once, cached) the recordings it needs, runs the chosen detectors under its
protocol file through the harness (so each run is a full, cached, resumable `compare run`
report of its own), then writes a page with its own table and figure and a paragraph that
answers its question from the figures. `write_index` links every study from one page.

- ``motion``: touches while the arm moves (built-in dataset, ``motion`` protocol): static
  against moving test recordings, and false alarms per minute on the real free-motion log
  (Gaz et al. 2019) of the model-based detectors fitted on static only and on static + moving;
  the model-based detectors also on dynamics identified from an exciting trajectory recorded at each of the
  training side's poses (simulated beside the dataset, as a lab records one before it trusts a residual; the
  training side's free motion where the data is not simulated) and, on the log's held-back 30 %, on dynamics
  identified from its first 70 %.
- ``poses``: trained on the 4 built-in poses, tested on seeded random poses (half near the
  built-in ones, half anywhere in the workspace), against the joint-space distance to the
  nearest training pose.
- ``locations``: trained on touches on link 7 and the hand, tested on links 2-6 (simulated),
  and on the real trials trained on a/b (links 7, 6) and tested on c-f (``real-locations``).
- ``robots``: the detectors on a simulated second robot (the Kinova arm of the robot table),
  model-based ones unchanged with thresholds tuned on its own training recordings, learned
  ones retrained there; networks trained on the Panda are tried on it as they are.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from contactbench.compare import plots
from contactbench.compare.options import EPOCHS, JOBS, STUDY_SIZE
from contactbench.compare.rendering import escape_md, format_rounded, markdown_table, markdown_table_html, page_head
from contactbench.compare.summary import figure_of, group_figures, motion_group, summarise
from contactbench.data.atomic import read_json
from contactbench.data.detector import SCHOOLS
from contactbench.data.errors import ContactbenchError
from contactbench.data.params import SEED, Constraint, check_values

STUDIES = ("motion", "poses", "locations", "robots")
#: What each study asks.
QUESTIONS = {
    "motion": "Do the detectors still work when the robot moves while it is touched?",
    "poses": "How far from its training poses does each detector keep working?",
    "locations": ("Does a detector trained on touches on link 7 and the hand find touches on other links, "
                  "and name them?"),
    "robots": "Do the detectors carry over to another robot?",
}
#: A cross-section of both schools and the vendor baseline; `--detectors` takes any.
STUDY_DETECTORS = ("franka-threshold", "momentum", "momentum-velocity", "momentum-envelope", "sliding-mode",
                   "momentum-isolation", "stft2dcnn", "lstm")
STUDY_EPOCHS = 30  # the studies' training cap (the paper trains up to 150 with early stopping)
REAL_TRIALS = "tactileGestureDetection_configuration1"
GAZ_LOG = "gaz2019_exciting_trajectory"
POSE_BINS = (0.0, 0.6, 1.2, 1.8, math.inf)  # rad, joint-space distance to the nearest training pose


def _detector_names(value: Any) -> str | None:
    """The studies' detectors: a non-empty tuple of names."""
    if isinstance(value, tuple) and value and all(isinstance(name, str) for name in value):
        return None
    return "must name at least one detector"


@dataclass(frozen=True)
class StudySettings:
    """How the studies run.

    Parameters
    ----------
    out : str
        Folder of the study pages (``<out>/index.html``, ``<out>/<study>/``).
    detectors : tuple of str
    max_epochs : int
        Training cap of every learned detector.
    jobs : int
        Parallel (detector, fold) jobs and simulation processes.
    seed : int
        Seeds the simulated data, the random poses and every detector.
    size : str
        ``"full"`` or ``"small"`` (a few recordings per part: a quick check of the whole path).
    realdata : str
        Folder holding the real recordings (the trials and the Gaz log); missing parts are skipped. Default:
        ``$REALDATA`` (as the Makefile and the README name it), else ``realdata`` in the working folder.
    """

    out: str = "reports/studies"
    detectors: tuple[str, ...] = STUDY_DETECTORS
    max_epochs: int = STUDY_EPOCHS
    jobs: int = 2
    seed: int = 0
    size: str = "full"
    realdata: str = field(default_factory=lambda: os.environ.get("REALDATA", "realdata"))

    _constraints: ClassVar[dict[str, Constraint]] = {
        "size": STUDY_SIZE, "max_epochs": EPOCHS, "jobs": JOBS, "seed": SEED, "detectors": _detector_names}

    def __post_init__(self) -> None:
        check_values({name: getattr(self, name) for name in self._constraints}, self._constraints,
                     label=lambda name: f"study setting {name}", error=ContactbenchError)


@dataclass
class StudyResult:
    """A study's answer, tables (title, Markdown) and the run folders it made."""

    name: str
    answer: str
    tables: list[tuple[str, str]] = field(default_factory=list)
    runs: list[str] = field(default_factory=list)
    figure: bytes | None = None
    seconds: float = 0.0


# ------------------------------------------------------------------ data
def _sizes(settings: StudySettings) -> dict[str, int]:
    small = settings.size == "small"
    return {"per_gesture": 1 if small else 5, "touches": 3 if small else 10, "random_poses": 2 if small else 10,
            "free": 0 if small else 1}


def _simulated(spec, settings: StudySettings, progress=None):
    """A simulated dataset from the cache, generated first when missing (with a progress bar per recording)."""
    from contactbench.data.sim.builtin import default_dataset

    bar = None if progress is None else (lambda items: progress(items, len(spec.jobs()), "simulating"))
    return default_dataset(spec, n_jobs=settings.jobs, progress=bar)


def _base_spec(settings: StudySettings, **changes):
    """The built-in dataset's static part (or its small version): poses 1-4, link 7 and the hand; ``changes``
    set any other `DatasetSpec` field."""
    from contactbench.data.sim.builtin import DatasetSpec

    sizes = _sizes(settings)
    return DatasetSpec(**{"seed": settings.seed, "recordings_per_gesture": sizes["per_gesture"],
                          "touches_per_recording": sizes["touches"], "free_motion_recordings": sizes["free"],
                          "moving_recordings_per_gesture": 0, **changes})


def _combined(name: str, specs, settings: StudySettings, progress=None):
    """One dataset folder of several simulated parts (each simulated once into the cache)."""
    from contactbench.data.cache import cache_root
    from contactbench.data.dataset import Dataset, combine_datasets

    key = hashlib.sha256(json.dumps([spec.key() for spec in specs]).encode()).hexdigest()[:12]
    target = cache_root() / f"study-{name}-{key}"
    if (target / "dataset.json").is_file():
        return Dataset.open(target)
    parts = [_simulated(spec, settings, progress) for spec in specs]
    return combine_datasets(target, parts, force=target.exists())


def _real_trials(settings: StudySettings):
    """The real static trials, imported once into the cache (None when the folder is missing)."""
    from contactbench.data.cache import cache_root
    from contactbench.data.dataset import Dataset, import_sources

    source = Path(settings.realdata) / REAL_TRIALS
    if not source.is_dir():
        return None
    target = cache_root() / f"real-trials-{hashlib.sha256(str(source.resolve()).encode()).hexdigest()[:12]}"
    if (target / "dataset.json").is_file():
        imported = Dataset.open(target)
        if not imported.pending:
            return imported
    return import_sources([source], target, force=True)


# ------------------------------------------------------------------ runs
def _run(settings: StudySettings, study: str, part: str, protocol: str, data, progress=None, *,
         dynamics: str | None = None):
    """One harness run under ``<out>/<study>/<part>``; its results and folder. With ``dynamics`` (an
    identified-dynamics file) only the detectors that run on a robot model take part, on that file."""
    from contactbench.compare.harness import (
        RunConfig,
        cap_epochs,
        expand_detectors,
        load_results,
        run,
        training_has_gestures,
    )
    from contactbench.compare.protocols import load_protocol

    spec = load_protocol(protocol)
    folds = spec.folds_for(data)
    names = expand_detectors(list(settings.detectors), spec,
                             gesture_labels=training_has_gestures(data, folds))
    params: dict[str, dict[str, Any]] = {}
    if dynamics is not None:
        from contactbench.compare.identify import run_dynamics_params

        params = run_dynamics_params(names, Path(dynamics))
        names = [name for name in names if name in params]
    out = Path(settings.out) / study / part
    config = RunConfig(detectors=names, protocol=protocol, data=str(data.root), out=str(out), seed=settings.seed,
                       jobs=settings.jobs, params=cap_epochs(names, params, settings.max_epochs))
    run(config, progress=None if progress is None else (lambda items, total: progress(items, total, "jobs")))
    return load_results(out)[1], out


def _rows(results) -> dict[str, dict[str, Any]]:
    return {row["detector"]: row for row in summarise(results)}


def _by_detector(results) -> dict[str, list]:
    out: dict[str, list] = {}
    for job in results:
        out.setdefault(job.detector, []).extend(job.recordings)
    return out


def _families(results) -> dict[str, str]:
    return {job.detector: job.family for job in results}


def _group_table(rows, families: dict[str, str], groups: dict[str, dict[str, dict[str, float]]],
                 columns: Sequence[tuple[str, str, str]]) -> str:
    """One row per detector of its figures per group; ``columns`` are (group, figure key, title) in order."""
    return markdown_table(["detector", "family", *(title for _, _, title in columns)],
                  [[name, families[name], *(figure_of(groups[name].get(group), key) for group, key, _ in columns)]
                   for name in rows])


def _best_of(rows: dict[str, dict[str, Any]], families: dict[str, str], school: str, score: Callable[[str], float],
             ) -> str | None:
    """The non-degenerate detector of a school with the highest finite score."""
    scored = [(score(name), name) for name in rows if families[name] == school and not rows[name].get("degenerate")]
    scored = [(value, name) for value, name in scored if not math.isnan(value)]
    return max(scored)[1] if scored else None


def _answer(sentences: Sequence[str]) -> str:
    """A study's paragraph from its computed sentences."""
    if not sentences:
        return "No detector of either school ran."
    text = "; ".join(sentences) + "."
    return text[0].upper() + text[1:]


# ------------------------------------------------------------------ studies
def study_motion(settings: StudySettings, progress=None) -> StudyResult:
    """Static against moving test recordings, on the nominal and on identified dynamics; false alarms on
    the real free-motion log."""
    sizes = _sizes(settings)
    spec = _base_spec(settings, moving_recordings_per_gesture=1 if settings.size == "small" else 2,
                      free_motion_recordings=max(1, sizes["free"]))
    data = _simulated(spec, settings, progress)
    results, folder = _run(settings, "motion", "motion", "motion", data, progress)
    folders = [str(folder)]
    dynamics = identify_training_side(settings, data, spec)
    if dynamics is not None and any(job.family == "model-based" for job in results):
        identified, identified_folder = _run(settings, "motion", "motion-identified", "motion", data, progress,
                                             dynamics=str(dynamics))
        results = [*results, *(_renamed(job, IDENTIFIED) for job in identified)]
        folders.append(str(identified_folder))
    rows, families = _rows(results), _families(results)
    groups = {name: group_figures(recordings, motion_group) for name, recordings in _by_detector(results).items()}
    keys = (
        ("dfr_pct", "DFR %"),
        ("far_pct", "FAR %"),
        ("dd_ms", "DD ms"),
        ("false_alarms_per_min", "FA/min"),
        ("gesture_event_acc_pct", "gesture per touch %"),
    )
    table = _group_table(rows, families, groups, [(g, k, f"{t} {g}") for k, t in keys for g in ("static", "moving")])
    gaz = gaz_false_alarms(settings, data, results)
    sentences = []
    nominal_rows = {name: row for name, row in rows.items() if not name.endswith(IDENTIFIED)}
    for school in SCHOOLS:
        best = _best_of(nominal_rows, families, school, lambda n: -figure_of(groups[n].get("moving"), "dfr_pct"))
        if best is None:
            continue
        g = groups[best]
        sentences.append(
            f"{school} (best on moving recordings: {best}) DFR goes from "
            f"{format_rounded(figure_of(g.get('static'), 'dfr_pct'))} static to "
            f"{format_rounded(figure_of(g.get('moving'), 'dfr_pct'))} moving, "
            f"FAR from {format_rounded(figure_of(g.get('static'), 'far_pct'))} "
            f"to {format_rounded(figure_of(g.get('moving'), 'far_pct'))}"
        )
        if school == "model-based" and best + IDENTIFIED in groups:
            sentences.append(_identified_sentence(best, groups[best], groups[best + IDENTIFIED]))
    tables = [("Static against moving test recordings (trained on static + moving poses 1-3; "
               f"'{IDENTIFIED.strip()}': on dynamics identified from exciting trajectories at the training poses)",
               table)]
    if gaz:
        tables.append(("False alarms on the real free-motion log (Gaz et al. 2019, no contact)", markdown_table(
            ["detector", "trained on", "scored on", "false alarms / min", "on % of the time"],
            [[r["detector"], r["trained_on"], r["scored_on"], r["false_alarms_per_min"], r["on_pct"]] for r in gaz])))
        whole = [r for r in gaz if r["scored_on"] == WHOLE_LOG]
        fewest = min((r for r in whole if r["trained_on"] == "static"), key=lambda r: r["false_alarms_per_min"])
        moving = next(r for r in whole if r["detector"] == fewest["detector"] and r["trained_on"] == "static + moving")
        sentences.append(
            f"on the real free-motion log the best model-based detector fitted on static recordings only "
            f"({fewest['detector']}) raises {fewest['false_alarms_per_min']:.1f} false alarms per minute, "
            f"fitted on static + moving ones {moving['false_alarms_per_min']:.1f}")
        held = {(r["detector"], r["trained_on"]): r for r in gaz if r["scored_on"] == HELD_BACK}
        pair = (held.get((fewest["detector"], "static")), held.get((fewest["detector"] + IDENTIFIED, "static")))
        if pair[0] and pair[1]:
            sentences.append(
                f"on the log's held-back 30 % it raises {pair[0]['false_alarms_per_min']:.1f} on the nominal model "
                f"and {pair[1]['false_alarms_per_min']:.1f} on the model identified from the first 70 %")
    return StudyResult("motion", _answer(sentences), tables, folders)


#: Suffix of a detector run on identified dynamics in the motion study's tables.
IDENTIFIED = " + identified"
WHOLE_LOG, HELD_BACK = "whole log", "held-back 30 %"


def _renamed(job, suffix: str):
    """A job result under another detector name (the motion study's identified rows)."""
    import dataclasses

    return dataclasses.replace(job, detector=job.detector + suffix)


def _identified_sentence(name: str, nominal: dict, identified: dict) -> str:
    def pair(key: str, unit: str = " %") -> str:
        return (f"{format_rounded(figure_of(nominal.get('moving'), key), unit)} -> "
                f"{format_rounded(figure_of(identified.get('moving'), key), unit)}")

    return (f"on dynamics identified from exciting trajectories at the training poses, {name}'s moving DFR goes "
            f"{pair('dfr_pct')}, FAR {pair('far_pct')}, false alarms per minute {pair('false_alarms_per_min', '')}"
            f" (static DFR {format_rounded(figure_of(nominal.get('static'), 'dfr_pct'))} -> "
            f"{format_rounded(figure_of(identified.get('static'), 'dfr_pct'))})")


def identify_training_side(settings: StudySettings, data, spec=None) -> Path | None:
    """Dynamics identified for the motion fold's training side, kept as ``<out>/motion/dynamics-<sha>.json``.

    With the dataset's simulation ``spec``: from one exciting trajectory (`data.excitation`) simulated on
    the same plant at each pose of the training side, contact-free and outside the dataset (identification's own
    recording, not the detectors' training data); without it, from the training side's contact-free recordings
    with motion. None when there is nothing to identify from.
    """
    import dataclasses

    from contactbench.compare.protocols import load_protocol
    from contactbench.observers.identification import IdentificationError, identify

    [fold] = load_protocol("motion").folds_for(data)
    train = [data.load(name) for name in fold.train]
    if spec is not None:
        from contactbench.data.sim.builtin import dataset_models, simulate_job

        poses = sorted({r.meta.pose for r in train if r.meta.pose in spec.poses}, key=spec.poses.index)
        exciting = dataclasses.replace(spec, exciting_recordings=len(spec.poses))
        models = dataset_models(exciting)
        free = [simulate_job(exciting, job, models) for job in exciting.jobs()
                if job["kind"] == "exciting" and job["pose"] in poses]
    else:
        free = [r for r in train if (r.contact is None or not r.contact.any()) and float(np.max(np.abs(r.dq))) > 0.05]
    if not free:
        return None
    try:
        result = identify(free, validate=0.3, seed=settings.seed)
    except IdentificationError:
        return None
    target = Path(settings.out) / "motion" / f"dynamics-{result.dynamics.sha256[:12]}.json"
    if not target.is_file():
        result.dynamics.save(target, force=True)
    return target


def gaz_false_alarms(settings: StudySettings, data, results) -> list[dict[str, Any]]:
    """False alarms per minute of each model-based detector of a motion run on the real Gaz log.

    Each is fitted with the run's tuned threshold scale, once on the fold's static training
    recordings and once on all of them (static + moving), and scored on the whole log; the
    log has no contact, so every predicted contact run is a false alarm. When the run has
    detectors on identified dynamics (the `IDENTIFIED` rows), the static fit is also scored on
    the log's held-back last 30 %: on the nominal model, and on the model identified from the
    log's first 70 % at the threshold scale of the run on identified dynamics. Empty when the
    log is missing.
    """
    from contactbench.compare import registry
    from contactbench.compare.metrics import contact_metrics
    from contactbench.compare.tuning import threshold_path
    from contactbench.data.importers import read_gaz_log
    from contactbench.observers.identification import identify

    folder = Path(settings.realdata) / GAZ_LOG
    if not folder.is_dir():
        return []
    log = read_gaz_log(folder)
    held_back = log.slice(int(round(log.n_samples * 0.7)), None)
    gaz_dynamics = None
    if any(job.detector.endswith(IDENTIFIED) for job in results):
        identified = identify([log], validate=0.3, seed=settings.seed).dynamics
        gaz_dynamics = Path(settings.out) / "motion" / f"gaz-dynamics-{identified.sha256[:12]}.json"
        if not gaz_dynamics.is_file():
            identified.save(gaz_dynamics, force=True)
    rows: list[dict[str, Any]] = []

    def score(label: str, params: dict, names: list[str], trained_on: str, recording, scored_on: str) -> bool:
        fitted = registry.make(label.removesuffix(IDENTIFIED), **params).fit([data.load(n) for n in names])
        try:
            decisions = fitted.process(recording)
        except ContactbenchError:  # needs a signal the log lacks (desired torques, the robot's tau_ext)
            return False
        counts = contact_metrics(np.zeros(recording.n_samples, np.int8), decisions.contact, recording.t)
        rows.append({"detector": label, "trained_on": trained_on, "scored_on": scored_on,
                     "false_alarms_per_min": counts.false_alarms_per_min,
                     "on_pct": 100.0 * float(np.mean(decisions.contact))})
        return True

    for job in results:
        if job.family != "model-based":
            continue
        base = job.detector.removesuffix(IDENTIFIED)
        dynamics_keys = [k for k in job.params if k == "dynamics" or k.endswith("__dynamics")]
        params = {k: v for k, v in job.params.items() if k not in dynamics_keys}
        path = threshold_path(registry.make(base, **params))
        params = {**params, **({path: job.tuned_threshold_scale} if path and job.tuned_threshold_scale else {})}
        static = [name for name in job.trained_on if motion_group(name) == "static"]
        if job.detector.endswith(IDENTIFIED):
            if gaz_dynamics is not None and dynamics_keys:
                score(job.detector, {**params, dynamics_keys[0]: str(gaz_dynamics)}, static, "static", held_back,
                      HELD_BACK)
            continue
        if not score(base, params, static, "static", log, WHOLE_LOG):
            continue
        score(base, params, list(job.trained_on), "static + moving", log, WHOLE_LOG)
        if gaz_dynamics is not None:
            score(base, params, static, "static", held_back, HELD_BACK)
    return rows


def study_poses(settings: StudySettings, progress=None) -> StudyResult:
    """Trained on the built-in poses; figures per random test pose against the distance to them."""
    from contactbench.data.robots import PANDA
    from contactbench.data.sim.builtin import workspace_poses

    count = _sizes(settings)["random_poses"]
    near = workspace_poses("panda", count, settings.seed, prefix="n", around=PANDA.poses)
    anywhere = workspace_poses("panda", count, settings.seed, prefix="r")
    extra = near + anywhere
    base = _base_spec(settings)
    random = _base_spec(settings, poses=tuple(name for name, _ in extra), extra_poses=extra, recordings_per_gesture=1,
                        free_motion_recordings=0)
    data = _combined("poses", [base, random], settings, progress)
    results, folder = _run(settings, "poses", "poses", "poses", data, progress)
    rows, families = _rows(results), _families(results)
    training = np.array(list(PANDA.poses.values()))
    distance = {name: float(np.min(np.linalg.norm(training - np.array(q), axis=1))) for name, q in extra}

    def bin_of(rec) -> str | None:
        d = distance.get(rec.pose)
        if d is None:
            return None
        k = int(np.searchsorted(POSE_BINS, d, side="right")) - 1
        return _bin_label(k)

    per_bin = {name: group_figures(recs, bin_of, by_name=False) for name, recs in _by_detector(results).items()}
    per_pose = {
        name: group_figures(recs, lambda rec: rec.pose, by_name=False) for name, recs in _by_detector(results).items()
    }
    labels = [_bin_label(k) for k in range(len(POSE_BINS) - 1)
              if any(_bin_label(k) in bins for bins in per_bin.values())]
    keys = (("dfr_pct", "DFR %"), ("far_pct", "FAR %"), ("gesture_event_acc_pct", "gesture per touch %"))
    table = _group_table(rows, families, per_bin, [(b, k, f"{t} {b}") for k, t in keys for b in labels])
    poses = markdown_table(["pose", "distance rad", *(f"{name} DFR %" for name in rows)],
                   [[pose, distance[pose], *(figure_of(per_pose[name].get(pose), "dfr_pct") for name in rows)]
                    for pose in sorted(distance, key=lambda pose: distance[pose])])
    sentences = []
    for school in SCHOOLS:
        best = _best_of(rows, families, school, lambda n: -rows[n]["figures"].get("dfr_pct", math.nan))
        if best is None or len(labels) < 1:
            continue
        first, last = per_bin[best].get(labels[0]), per_bin[best].get(labels[-1])
        text = (f"{school} (best: {best}) DFR {format_rounded(figure_of(first, 'dfr_pct'))} at {labels[0]} "
                f"from the nearest training pose and {format_rounded(figure_of(last, 'dfr_pct'))} at {labels[-1]}")
        if not math.isnan(figure_of(first, "gesture_event_acc_pct")):
            text += (f", gestures per touch {format_rounded(figure_of(first, 'gesture_event_acc_pct'))} and "
                     f"{format_rounded(figure_of(last, 'gesture_event_acc_pct'))}")
        sentences.append(text)
    return StudyResult("poses", _answer(sentences),
                       [("Figures by joint-space distance to the nearest training pose", table),
                        ("DFR per test pose", poses)],
                       [str(folder)], figure=plots.figure_poses(list(rows), families, per_pose, distance))


def _bin_label(k: int) -> str:
    low, high = POSE_BINS[k], POSE_BINS[k + 1]
    return f"{low:.1f}+ rad" if math.isinf(high) else f"{low:.1f}-{high:.1f} rad"


def study_locations(settings: StudySettings, progress=None) -> StudyResult:
    """Trained on link 7 and the hand; tested per link 2-6 (simulated) and on the real trials c-f.

    The test touches land on the collision meshes (`SimulationConfig.touch_surface`), so the point and
    direction errors are against a point on the robot's surface; the training part is the built-in
    dataset's (the table's cylinders), as a lab's earlier recordings would be."""
    from contactbench.data.sim.plant import SimulationConfig

    links = (2, 3, 4, 5, 6)
    base = _base_spec(settings)
    parts = [_base_spec(settings, links=(link,), prefix=f"link{link}-", poses=("1", "4"),
                        recordings_per_gesture=1 if settings.size == "small" else 2, free_motion_recordings=0,
                        config=SimulationConfig(touch_surface="mesh"))
             for link in links]
    data = _combined("locations", [base, *parts], settings, progress)
    results, folder = _run(settings, "locations", "simulated", "locations", data, progress)
    rows, families = _rows(results), _families(results)

    def link_of(name: str) -> str | None:
        head = name.split("-", 1)[0]
        return head if head.startswith("link") else None

    per_link = {name: group_figures(recs, link_of) for name, recs in _by_detector(results).items()}
    labels = [f"link{link}" for link in links]
    keys = (("dfr_pct", "DFR %"), ("event_recall_pct", "recall %"), ("isolation_acc_pct", "isolation %"))
    tables = [
        (
            "Simulated: trained on link 7 and the hand, per test link",
            _group_table(rows, families, per_link, [(label, k, f"{label} {t}") for label in labels for k, t in keys]),
        )
    ]
    runs = [str(folder)]
    sentences = []
    for school in SCHOOLS:
        best = _best_of(rows, families, school, lambda n: -rows[n]["figures"].get("dfr_pct", math.nan))
        if best is None:
            continue
        dfr = {label: figure_of(per_link[best].get(label), "dfr_pct") for label in labels}
        worst = max(dfr, key=lambda k: -math.inf if math.isnan(dfr[k]) else dfr[k])
        sentences.append(
            f"{school} (best: {best}) DFR on links 2-6 {format_rounded(rows[best]['figures'].get('dfr_pct', math.nan))}"
            f", worst on {worst} ({format_rounded(dfr[worst])})"
        )
    isolating = [name for name in rows if not math.isnan(rows[name]["figures"].get("isolation_acc_pct", math.nan))]
    for name in isolating:
        sentences.append(f"{name} names the touched link for "
                         f"{format_rounded(rows[name]['figures']['isolation_acc_pct'])} of the touches on links 2-6")
    real = _real_trials(settings)
    if real is not None:
        real_results, real_folder = _run(settings, "locations", "real", "real-locations", real, progress)
        runs.append(str(real_folder))
        real_rows, real_families = _rows(real_results), _families(real_results)
        link_names = {entry.name: entry.link for entry in real.entries}
        per_real = {name: group_figures(recs, lambda n: f"link{link_names.get(n)}" if link_names.get(n) else None)
                    for name, recs in _by_detector(real_results).items()}
        real_labels = [f"link{link}" for link in sorted({v for v in link_names.values() if v}, reverse=True)
                       if any(f"link{link}" in g for g in per_real.values())]
        tables.append(("Real trials: trained on a/b (links 7, 6), per test link",
                       _group_table(real_rows, real_families, per_real,
                                    [(label, k, f"{label} {t}") for label in real_labels for k, t in keys])))
        for school in SCHOOLS:
            best = _best_of(
                real_rows, real_families, school, lambda n: real_rows[n]["figures"].get("acc_pct", math.nan)
            )
            if best is not None:
                figures = real_rows[best]["figures"]
                sentences.append(f"on the real trials c-f the best {school} detector ({best}) reaches ACC "
                                 f"{format_rounded(figures.get('acc_pct', math.nan))}, "
                                 f"DFR {format_rounded(figures.get('dfr_pct', math.nan))}")
        for name in real_rows:
            value = real_rows[name]["figures"].get("isolation_acc_pct", math.nan)
            if not math.isnan(value):
                sentences.append(f"{name} names the real touched link for {format_rounded(value)}")
    return StudyResult("locations", _answer(sentences), tables, runs)


def study_robots(settings: StudySettings, progress=None) -> StudyResult:
    """The detectors on the simulated Kinova arm; Panda-trained networks tried on it as they are."""
    data = _simulated(_base_spec(settings, robot="kinova-jaco2"), settings, progress)
    results, folder = _run(settings, "robots", "kinova", "robots", data, progress)
    rows, families = _rows(results), _families(results)
    keys = (("acc_pct", "ACC %"), ("dfr_pct", "DFR %"), ("far_pct", "FAR %"), ("dd_ms", "DD ms"),
            ("gesture_event_acc_pct", "gesture per touch %"))
    tables = [("Kinova arm (6 joints): fitted on its pose 1, tested on its pose 2", markdown_table(
        ["detector", "family", *(t for _, t in keys)],
        [[name, families[name], *(rows[name]["figures"].get(k, math.nan) for k, _ in keys)] for name in rows]))]
    carried = panda_networks_on(settings, data, [name for name in rows if families[name] == "learned"])
    if carried:
        tables.append(("Learned detectors trained on the Panda, run on the Kinova arm as they are",
                       markdown_table(["detector", "outcome"], [[r["detector"], r["outcome"]] for r in carried])))
    sentences = []
    for school in SCHOOLS:
        best = _best_of(rows, families, school, lambda n: rows[n]["figures"].get("acc_pct", math.nan))
        if best is not None:
            figures = rows[best]["figures"]
            how = (
                "unchanged, thresholds tuned on its training recordings"
                if school == "model-based"
                else "retrained on it"
            )
            sentences.append(f"{school} ({how}), best {best}: ACC {format_rounded(figures.get('acc_pct', math.nan))}, "
                             f"DFR {format_rounded(figures.get('dfr_pct', math.nan))}, "
                             f"FAR {format_rounded(figures.get('far_pct', math.nan))}")
    refused = [r for r in carried if r["refused"]]
    if carried:
        sentences.append(f"{len(refused)} of {len(carried)} networks trained on the Panda refuse the Kinova recordings "
                         "as they are" + (f" ({refused[0]['outcome']})" if refused else ""))
    return StudyResult("robots", _answer(sentences), tables, [str(folder)])


def panda_networks_on(settings: StudySettings, data, names: Sequence[str]) -> list[dict[str, Any]]:
    """Each learned detector trained (one epoch, one built-in recording) on the Panda, run on a Kinova recording."""
    from contactbench.compare import registry
    from contactbench.compare.harness import cap_epochs

    panda = _simulated(_base_spec(settings, poses=("1",), gestures=("P",), recordings_per_gesture=1,
                                  touches_per_recording=3, free_motion_recordings=0), settings)
    train = panda.recordings()
    test = next(data.load(entry) for entry in data.entries if entry.labels.get("contact_events"))
    rows = []
    for name in names:
        detector = registry.make(name, **cap_epochs([name], {}, 1).get(name, {})).fit(train)
        try:
            detector.process(test)
        except ContactbenchError as error:
            rows.append({"detector": name, "refused": True, "outcome": f"refused: {error}"})
        else:
            rows.append({"detector": name, "refused": False, "outcome": "ran (scores not comparable: 1 epoch)"})
    return rows


RUNNERS: dict[str, Callable[..., StudyResult]] = {
    "motion": study_motion, "poses": study_poses, "locations": study_locations, "robots": study_robots,
}


# ------------------------------------------------------------------ pages
def run_study(name: str, settings: StudySettings, progress=None) -> StudyResult:
    """Run one study, write ``<out>/<name>/study.md``/``.html`` and ``study.json``; its result."""
    if name not in RUNNERS:
        raise ContactbenchError(f"study {name!r}: one of {', '.join(STUDIES)} or all")
    start = time.perf_counter()
    result = RUNNERS[name](settings, progress)
    result.seconds = time.perf_counter() - start
    folder = Path(settings.out) / name
    folder.mkdir(parents=True, exist_ok=True)
    _write_page(folder, result, settings)
    return result


def _write_page(folder: Path, result: StudyResult, settings: StudySettings) -> None:
    from contactbench.data.atomic import atomic_output, write_json

    links = [Path(run).relative_to(folder).as_posix() for run in result.runs]
    markdown = [f"# Study: {result.name}", "", f"**{QUESTIONS[result.name]}**", "", escape_md(result.answer), ""]
    parts = [page_head(f"Study: {result.name}"), f"<h1>Study: {html.escape(result.name)}</h1>",
             f"<p><b>{html.escape(QUESTIONS[result.name])}</b></p><p>{html.escape(result.answer)}</p>"]
    for title, table in result.tables:
        markdown += [f"## {title}", "", table, ""]
        parts.append(f"<h2>{html.escape(title)}</h2>{markdown_table_html(table)}")
    if result.figure is not None:
        with atomic_output(folder / "figure.png") as tmp:
            tmp.write_bytes(result.figure)
        markdown += ["![figure](figure.png)", ""]
        parts.append("<img src='figure.png' alt='study figure' style='max-width:100%'>")
    markdown += ["Full reports: " + ", ".join(f"[{link}]({link}/report.html)" for link in links), "",
                 _settings_line(settings, result.seconds)]
    parts.append("<p>Full reports: " + ", ".join(f"<a href='{html.escape(link)}/report.html'>{html.escape(link)}</a>"
                                                   for link in links) + "</p>")
    parts.append(f"<p>{html.escape(_settings_line(settings, result.seconds))}</p></body></html>")
    with atomic_output(folder / "study.md") as tmp:
        tmp.write_text("\n".join(markdown))
    with atomic_output(folder / "study.html") as tmp:
        tmp.write_text("\n".join(parts))
    write_json(folder / "study.json", {"name": result.name, "question": QUESTIONS[result.name], "answer": result.answer,
                                       "tables": result.tables, "runs": links, "seconds": result.seconds,
                                       "settings": asdict(settings)})


def _settings_line(settings: StudySettings, seconds: float) -> str:
    return (f"Settings: detectors {', '.join(settings.detectors)}; learned training capped at {settings.max_epochs} "
            f"epochs; seed {settings.seed}; size {settings.size}; {settings.jobs} job(s); wall time {seconds:.0f} s.")


def write_index(settings: StudySettings, results: Sequence[StudyResult]) -> Path:
    """``<out>/index.html`` (and ``index.md``): one question and its computed answer per study, linked."""
    from contactbench.data.atomic import atomic_output

    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    total = sum(r.seconds for r in results)
    parts = [page_head("contactbench studies"), "<h1>contactbench generalisation studies</h1>"]
    markdown = ["# contactbench generalisation studies", ""]
    for result in results:
        parts.append(f"<h2><a href='{result.name}/study.html'>{html.escape(QUESTIONS[result.name])}</a></h2>"
                     f"<p>{html.escape(result.answer)}</p>")
        markdown += [f"## [{QUESTIONS[result.name]}]({result.name}/study.md)", "", escape_md(result.answer), ""]
    line = _settings_line(settings, total)
    parts.append(f"<p>{html.escape(line)}</p></body></html>")
    markdown.append(line)
    with atomic_output(out / "index.md") as tmp:
        tmp.write_text("\n".join(markdown) + "\n")
    with atomic_output(out / "index.html") as tmp:
        tmp.write_text("\n".join(parts))
    return out / "index.html"


def check_studies_folder(out: Path) -> None:
    """Studies write only into a new or empty folder, or one that earlier studies wrote (never over other files)."""
    if out.exists() and not out.is_dir():
        raise ContactbenchError(f"--out {out}: exists and is not a folder")
    if not out.exists():
        return
    entries = {p.name for p in out.iterdir()}
    ours = {"index.html", "index.md", *STUDIES}
    if entries and not entries & ours:
        raise ContactbenchError(f"--out {out}: holds files that are not contactbench studies "
                                f"({', '.join(sorted(entries)[:4])}); choose a new or empty folder")
    for name in sorted(entries & set(STUDIES)):
        if not (out / name).is_dir():
            raise ContactbenchError(f"--out {out}: {name} is not a study folder")


def run_studies(names: Sequence[str], settings: StudySettings, progress=None,
                echo: Callable[[str], None] = print) -> Path:
    """Run studies in turn (``all``: every one) and write the index page; its path.

    ``progress(items, total, description)`` wraps long iterations (simulated recordings, jobs).
    """
    chosen = list(STUDIES) if "all" in names else list(dict.fromkeys(names))
    unknown = [name for name in chosen if name not in RUNNERS]
    if unknown:
        raise ContactbenchError(f"study {unknown[0]!r}: one of {', '.join(STUDIES)} or all")
    check_studies_folder(Path(settings.out))
    results = {}
    for name in chosen:
        echo(f"study {name}: {QUESTIONS[name]}")
        result = run_study(name, settings, progress)
        echo(f"  {result.answer} ({result.seconds:.0f} s)")
        results[name] = result
    for name in STUDIES:  # the index keeps the studies an earlier command wrote there
        if name not in results and (earlier := _earlier_result(Path(settings.out) / name / "study.json")):
            results[name] = earlier
    return write_index(settings, [results[name] for name in STUDIES if name in results])


def _earlier_result(path: Path) -> StudyResult | None:
    """The answer an earlier `compare study` wrote (None when the file is missing or not one of ours)."""
    try:
        content = read_json(path)
    except ContactbenchError:
        return None
    if not isinstance(content, dict) or content.get("name") not in STUDIES or path.parent.name != content["name"] \
            or not isinstance(content.get("answer"), str) or not isinstance(content.get("seconds"), (int, float)):
        return None
    return StudyResult(content["name"], content["answer"][:4000], seconds=float(content["seconds"]))
