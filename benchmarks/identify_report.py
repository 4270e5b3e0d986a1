"""Dynamics identification validated on ground truth (simulator) and on the real Gaz et al. log -> reports/identify/.

    OMP_NUM_THREADS=1 nice .venv/bin/python benchmarks/identify_report.py [--out reports/identify] [--skip-sim]
        [--skip-detection]

(a) Simulator: the built-in dataset's plant (perturbed from nominal: masses 5 %, CoMs 5 mm, inertias
    10 %, friction 30 %, `data.sim.builtin.dataset_models`); identify from one optimised exciting trajectory
    (`data.excitation`, two 10 s periods) starting at each of poses 1-3, predict pose 4's free
    motion (unseen); recovery error per parameter group against the plant; beside it the same from the
    built-in dataset's ordinary free motion of poses 1-3 (the fit before exciting trajectories).
(b) Real: identify on the first 70 % of the Gaz log, predict the last 30 %: RMS per joint for the
    nominal URDF + friction table, the friction-only fit and the full identification; one figure of
    measured against predicted torque per joint.
(c) Detection: model-based detectors fitted and threshold-tuned (FAR 1 %) on the static real trials
    a4 b6 c2 d3 f2, nominal vs identified: false alarms per minute on the held-back 30 % of the Gaz
    log and DFR on the static test trials a5 b8 c3 c12 f3; then the motion-aware rules fitted with the
    contact-free first 70 % of the log added (`MOTION_RULES`: the velocity rule tuned on both, the envelope
    rule tuned on the static trials, its threshold at rest).

(d) The whole Gaz log with detectors trained on the simulator, nominal vs identified
    (`benchmarks/free_motion_false_alarms.py`).
(e) ``--only sim_gaz``: Gaz et al.'s exciting trajectory replayed on the simulator against one from `compare excite`
    (`sim_gaz_part`).

Writes report.md, identify.json, the identified model panda-gaz2019.json and figures/.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from realdata import GAZ_LOG, STATIC_TRIALS  # noqa: E402

from contactbench.data.identified import IdentifiedDynamics  # noqa: E402
from contactbench.data.importers import read_gaz_log  # noqa: E402
from contactbench.data.regressor import base_parameters, link_parameters  # noqa: E402
from contactbench.data.robot import RobotModel  # noqa: E402
from contactbench.observers.identification import (  # noqa: E402
    FRICTION_BASES,
    base_spread,
    filtered_signals,
    identifiable,
    identify,
    predict,
    recording_parts,
)

TRAIN, TEST = ("a4", "b6", "c2", "d3", "f2"), ("a5", "b8", "c3", "c12", "f3")
DETECTORS = ("momentum", "momentum-velocity", "momentum-band", "sliding-mode", "kalman")
ROWS = ("nominal", "friction-only", "identified")
#: The simulator's part fits on every sample of poses 1-3 (pose 4 is the unseen validation), subsampled to 12,000.
SIM_VALIDATE, SIM_SAMPLES = 0.0, 12_000
#: Fit cut-offs compared on the simulator, Hz.
CUTOFFS = (20.0, 10.0, 5.0)


def _fmt(values) -> str:
    return " | ".join(f"{v:.3f}" for v in values)


def real_part(out: Path) -> dict:
    log = read_gaz_log(GAZ_LOG)
    started = time.perf_counter()
    result = identify([log], validate=0.3)
    wall = time.perf_counter() - started
    path = result.dynamics.save(out / "panda-gaz2019.json", force=True)
    basis_sweep = {basis: identify([log], validate=0.3, friction_basis=basis).table["identified"]
                   for basis in FRICTION_BASES}
    _, held_back = recording_parts(log, 0.3)
    nominal = RobotModel.for_recording(log.meta)
    identified = nominal.with_dynamics(IdentifiedDynamics.load(path))
    measured, nominal_tau, identified_tau = held_back.tau, predict(nominal, held_back), predict(identified, held_back)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(7, 1, figsize=(11, 16), sharex=True)
    t = held_back.t - held_back.t[0]
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], "k", lw=1.0, label="measured tau_J (filtered)")
        ax.plot(t, nominal_tau[:, j], "tab:orange", lw=0.8, label="nominal URDF + Gaz friction")
        ax.plot(t, identified_tau[:, j], "tab:blue", lw=0.8, label="identified")
        ax.set_ylabel(f"j{j + 1} [Nm]")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("s into the held-back 30 % of the Gaz log")
    fig.tight_layout()
    (out / "figures").mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "figures" / "gaz_heldback_torque.png", dpi=90)
    plt.close(fig)
    return {"table": result.table, "figures": result.figures, "wall_s": wall, "file": path.name,
            "payload": result.dynamics.payload, "friction_kinds": list(result.dynamics.friction.kinds),
            "basis_sweep_identified_rms_nm": basis_sweep}


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


#: The simulator's fitting motion: exciting trajectories from poses 1-3 (`data.excitation`, one each, 63 s), or
#: the built-in dataset's ordinary free motion of poses 1-3 (57 s; the baseline before exciting trajectories).
SIM_MOTIONS = ("exciting", "free")


def sim_fit_recordings(motion: str, spec=None, models=None) -> list:
    """The simulator's contact-free fitting recordings of poses 1-3 of one `SIM_MOTIONS` kind."""
    from contactbench.data.sim.builtin import DatasetSpec, simulate_job

    spec = spec or DatasetSpec(exciting_recordings=3)
    kind = {"exciting": "exciting", "free": "free"}[motion]
    return [simulate_job(spec, job, models) for job in spec.jobs() if job["kind"] == kind and job["pose"] != "4"]


def sim_part(out: Path | None = None, *, motion: str = "exciting", sweep: bool = True, fit: list | None = None,
             baseline: bool = True) -> dict:
    """Identify on the simulator's `SIM_MOTIONS` motion of poses 1-3, validate on pose 4's free motion; the
    ordinary free motion's figures beside it (``"baseline"``) when ``motion`` is the exciting one."""
    from contactbench.data.sim.builtin import DatasetSpec, dataset_models, simulate_job

    spec = DatasetSpec(exciting_recordings=3)
    nominal, plant = dataset_models(spec)
    fit = fit or sim_fit_recordings(motion, spec, (nominal, plant))
    unseen = [simulate_job(spec, job, (nominal, plant)) for job in spec.jobs()
              if job["kind"] == "free" and job["pose"] == "4"]
    started = time.perf_counter()
    result = identify(fit, validate=SIM_VALIDATE, max_samples=SIM_SAMPLES, nominal=nominal)
    wall = time.perf_counter() - started
    model = nominal.with_dynamics(result.dynamics)
    if out is not None:
        result.dynamics.save(out / "panda-sim.json", force=True)
    friction_only = nominal.with_dynamics(IdentifiedDynamics(
        "panda", True, link_parameters(nominal), result.friction_only))
    truth = plant
    rows = {"nominal": nominal, "friction-only": friction_only, "identified": model, "true plant": truth}
    unseen_rms = {}
    for name, m in rows.items():
        errors = []
        for recording in unseen:
            s = filtered_signals(recording.t, recording.q, recording.dq, recording.tau_J)
            errors.append(predict(m, s) - s.tau)
        unseen_rms[name] = np.sqrt(np.mean(np.square(np.concatenate(errors)), axis=0)).tolist()
    # parameter recovery against the plant
    true_p, nominal_p, id_p = link_parameters(truth), link_parameters(nominal), result.dynamics.inertias
    structure = base_parameters(nominal)
    B = structure.matrix(70)
    beta_true, beta_nominal, beta_id = (B @ p.reshape(-1) for p in (true_p, nominal_p, id_p))
    perturbation = np.abs(beta_nominal - beta_true)
    error = np.abs(beta_id - beta_true)
    relevant = perturbation > 1e-3 * np.max(perturbation)
    # identifiable, decided before looking at the truth: the fit's standard error (coloured, per-joint residual)
    # under a sixth of the perturbation the plant's spreads give that base parameter (RMS over 50 draws), so
    # that two standard errors fit within a third of it
    config = spec.config
    expected = base_spread(nominal, structure, mass=config.mass_spread, com=config.com_spread,
                           inertia=config.inertia_spread)
    standard_error = np.array(result.figures["base_standard_errors"])
    chosen_identifiable = relevant & identifiable(standard_error, expected)
    beta_ls = np.array(result.figures["base_parameters"])
    error_ls = np.abs(beta_ls - beta_true)

    def recovery(err: np.ndarray, chosen: np.ndarray) -> dict:
        ratio = err[chosen] / perturbation[chosen]
        return {"count": int(chosen.sum()), "median_error_over_perturbation": float(np.median(ratio)),
                "share_under_a_third": float(np.mean(ratio < 1.0 / 3.0)),
                "rms_error_over_rms_perturbation": float(np.sqrt(np.mean(err[chosen] ** 2)
                                                                 / np.mean(perturbation[chosen] ** 2)))}
    com = lambda p: p[:, 1:4] / p[:, :1]  # noqa: E731
    groups = {
        "mass, relative": (np.abs(id_p[:, 0] / true_p[:, 0] - 1), np.abs(nominal_p[:, 0] / true_p[:, 0] - 1)),
        "CoM, mm": (1e3 * np.linalg.norm(com(id_p) - com(true_p), axis=1),
                    1e3 * np.linalg.norm(com(nominal_p) - com(true_p), axis=1)),
        "inertia (origin), relative": (_relative(id_p[:, 4:], true_p[:, 4:]),
                                       _relative(nominal_p[:, 4:], true_p[:, 4:])),
    }
    grid = np.linspace(-1.5, 1.5, 301)[:, None] * np.ones(7)

    def law(m):
        return m.friction_torque(grid) - m.friction_torque(np.zeros((1, 7)))

    friction_error = {name: np.sqrt(np.mean((law(rows[name]) - law(truth)) ** 2, axis=0)).tolist()
                      for name in ("nominal", "identified")}
    # the filter's cut-off against the ground truth (the default's reason)
    def summary(**options) -> dict:
        other = identify(fit, validate=SIM_VALIDATE, max_samples=SIM_SAMPLES, nominal=nominal, **options)
        found = B @ other.dynamics.inertias.reshape(-1)
        chosen = relevant & identifiable(other.figures["base_standard_errors"], expected)
        unseen_error = np.concatenate([predict(nominal.with_dynamics(other.dynamics), s) - s.tau for s in (
            filtered_signals(r.t, r.q, r.dq, r.tau_J) for r in unseen)])
        return {**options, "identifiable": recovery(np.abs(found - beta_true), chosen),
                "all": recovery(np.abs(found - beta_true), relevant),
                "unseen_rms_nm": np.sqrt(np.mean(unseen_error ** 2, axis=0)).tolist(),
                "friction_basis": other.figures["friction_basis"]}

    cutoff_sweep = [{"cutoff_hz": cutoff, **summary(cutoff=cutoff)} for cutoff in (CUTOFFS if sweep else ())]
    # the joint fit's friction basis: each one for every joint against the default's choice per joint
    basis_sweep = [summary(friction_basis=basis) for basis in (FRICTION_BASES if sweep else ())]
    answer = {
        "motion": motion, "cutoff_sweep": cutoff_sweep, "basis_sweep": basis_sweep,
        "cutoff_hz": result.figures["cutoff_hz"],
        "fit": [r.name for r in fit], "unseen": [r.name for r in unseen], "wall_s": wall,
        "validation_rms_nm": result.table, "unseen_rms_nm": unseen_rms, "figures": result.figures,
        "base": {"rank": structure.rank, "perturbed_base_parameters": int(relevant.sum()),
                 "median_error_over_perturbation": float(np.median(error[relevant] / perturbation[relevant])),
                 "share_under_a_third": float(np.mean(error[relevant] < perturbation[relevant] / 3)),
                 "identifiable": {"feasible": recovery(error, chosen_identifiable),
                                  "least_squares": recovery(error_ls, chosen_identifiable)},
                 "all": {"feasible": recovery(error, relevant), "least_squares": recovery(error_ls, relevant)}},
        "groups": {name: {"identified": a.tolist(), "nominal": b.tolist()} for name, (a, b) in groups.items()},
        "friction_curve_rms_nm": friction_error,
        "fit_seconds": float(sum(r.t[-1] - r.t[0] for r in fit)),
        # per perturbed base parameter: standard error over the perturbation spread (identifiable: under 1/6)
        "standard_error_over_spread": (standard_error[relevant] / expected[relevant]).tolist(),
        "error_over_perturbation": (error[relevant] / perturbation[relevant]).tolist(),
        "perturbed_columns": structure.base[relevant].tolist(),
        "least_squares_error_over_perturbation": (error_ls[relevant] / perturbation[relevant]).tolist(),
    }
    if motion == "exciting" and baseline:
        answer["baseline"] = sim_part(None, motion="free", sweep=False)
    return answer


class ReplayedTrajectory:
    """A measured trajectory (filtered q, dq, ddq) as the simulator's desired one, held at its ends (the
    `data.excitation.FourierTrajectory` interface the simulator's exciting scenarios take)."""

    def __init__(self, recording, cutoff: float = 5.0):
        s = filtered_signals(recording.t, recording.q, recording.dq, recording.tau_J, cutoff=cutoff)
        self.t, self.q, self.dq, self.ddq = s.t - s.t[0], s.q, s.dq, s.ddq
        self.start, self.duration = self.q[0], float(self.t[-1])

    def evaluate(self, t: np.ndarray):
        inside = ((t >= 0.0) & (t <= self.duration))[:, None]
        values = [np.column_stack([np.interp(t, self.t, x[:, j]) for j in range(x.shape[1])])
                  for x in (self.q, self.dq, self.ddq)]
        return values[0], np.where(inside, values[1], 0.0), np.where(inside, values[2], 0.0)


#: Bounds of the optimised trajectory set against Gaz et al.'s (which peaks at 1.2-1.8 rad/s and 2.5-5 rad/s^2).
GAZ_LIKE = {"velocity_share": 0.8, "acceleration": 5.0}


def sim_gaz_part() -> dict:
    """What a lab gains from `compare excite` over the trajectory Gaz et al. identified the Panda from: each
    replayed three times on the simulator's plant from its own start (three noise draws, 63 s), against an
    optimised trajectory of the same length and similar bounds (`GAZ_LIKE`) from pose 2; identified as in
    `sim_part` and validated on pose 4's free motion. Also the condition number of the real log itself."""
    from contactbench.data.excitation import excitation_bounds, optimise_trajectory, trajectory_condition
    from contactbench.data.sim.builtin import DatasetSpec, dataset_models
    from contactbench.data.sim.plant import simulate
    from contactbench.data.sim.scenarios import exciting_scenario

    log = read_gaz_log(GAZ_LOG)
    real = filtered_signals(log.t, log.q, log.dq, log.tau_J, cutoff=10.0).subsample(10)
    spec = DatasetSpec()
    nominal, plant = dataset_models(spec)
    robot = spec.robot_spec
    optimised = optimise_trajectory(nominal, robot.poses["2"], excitation_bounds("panda", **GAZ_LIKE), seed=0)
    rows = {}
    for label, trajectory in (("Gaz et al. 2019", ReplayedTrajectory(log)), ("compare excite", optimised.trajectory)):
        fit = []
        for i in range(3):
            scenario = exciting_scenario(f"exciting-{i + 1:02d}", robot, "2", trajectory)
            scenario.trial, scenario.seed = scenario.name, spec.seed
            rng = np.random.default_rng([spec.seed, 97, i])
            fit.append(simulate(scenario, robot, nominal, plant, spec.config, rng))
        result = sim_part(None, motion="exciting", sweep=False, fit=fit, baseline=False)
        rows[label] = {key: result[key] for key in ("figures", "base", "unseen_rms_nm", "fit_seconds")}
        print(label, json.dumps(result["base"]["identifiable"]), flush=True)
    return {"rows": rows, "real_log_condition_number": trajectory_condition(
        RobotModel.for_recording(log.meta), real.q, real.dq, real.ddq), "bounds": GAZ_LIKE}


def _static_trials():
    from contactbench.data.importers import read_paper_csv

    return ([read_paper_csv(STATIC_TRIALS / f"{n}_labeled_data.csv.gz") for n in TRAIN],
            [read_paper_csv(STATIC_TRIALS / f"{n}_labeled_data.csv.gz") for n in TEST])


#: Motion-aware rules fitted with the contact-free first 70 % of the Gaz log added to the static training trials,
#: and whether their threshold scale is tuned on those too (the velocity rule's grows with the scale; the envelope
#: rule's scale acts at rest only, so it is tuned on the static trials: its static-tuned threshold).
MOTION_RULES = (("momentum-velocity", True), ("momentum-envelope", False))


def detection_part(out: Path, *, motion_rules=MOTION_RULES) -> dict:
    """Static-tuned detectors (every model-based one), then the motion-aware rules (`MOTION_RULES`)."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import evaluate, summarise
    from contactbench.compare.metrics import contact_metrics
    from contactbench.compare.tuning import threshold_path, tune
    static_train, test = _static_trials()
    log = read_gaz_log(GAZ_LOG)
    cut = int(round(log.n_samples * 0.7))
    held_back = log.slice(cut, None)
    free = np.zeros(held_back.n_samples, np.int8)
    rows = []
    plans = [(name, "static", static_train, static_train) for name in DETECTORS]
    plans += [(name, "static + Gaz first 70 %", static_train + [log.slice(0, cut)],
               static_train + [log.slice(0, cut)] if on_motion else static_train) for name, on_motion in motion_rules]
    for name, trained_on, train, tune_on in plans:
        for label, dynamics in (("nominal", None), ("identified", str(out / "panda-gaz2019.json"))):
            detector = registry.make(name, **({"dynamics": dynamics} if dynamics else {}))
            tuned = tune(name, detector, tune_on, target_far=1.0)
            detector.set_params(**{threshold_path(detector): tuned.chosen.scale})
            summary = summarise(evaluate(detector, test, train=train))["contact"]["macro"]
            fitted = detector.clone().fit(train)
            decisions = fitted.process(held_back)
            counts = contact_metrics(free, decisions.contact, held_back.t)
            # why a static-tuned threshold fires while moving: its size against the residual's on the held-back part
            raw = fitted.estimate(held_back)
            start, stop = fitted.bias_slices(held_back.t)
            residual_rms = np.sqrt(np.mean((raw - raw[start:stop].mean(axis=0)) ** 2, axis=0))
            thresholds = getattr(fitted.rule_, "thresholds_", None)
            row = {"detector": name, "model": label, "trained_on": trained_on, "threshold_scale": tuned.chosen.scale,
                   "tuned_on": "static" if tune_on is static_train else trained_on,
                   "threshold_nm": None if thresholds is None else (tuned.chosen.scale * thresholds).tolist(),
                   "heldback_residual_rms_nm": residual_rms.tolist(),
                   "gaz_heldback_false_alarms_per_min": counts.false_alarms_per_min,
                   "gaz_heldback_on_pct": 100.0 * float(decisions.contact.mean()),
                   "static_dfr_pct": summary.get("dfr_pct"), "static_far_pct": summary.get("far_pct"),
                   "static_dd_ms": summary.get("dd_ms")}
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"rows": rows, "heldback_s": float(held_back.t[-1] - held_back.t[0])}


SIM_DETECTORS = ("momentum", "momentum-velocity", "momentum-envelope", "sliding-mode")


def sim_detection_part(out: Path) -> dict:
    """The motion protocol (train static + moving poses 1-3, test pose 4 static and moving) on the built-in
    dataset, nominal vs the model identified from the exciting trajectories of poses 1-3 (`sim_part`'s file) vs
    the plant's own parameters."""
    from contactbench.compare import registry
    from contactbench.compare.evaluate import evaluate, summarise
    from contactbench.compare.protocols import load_protocol
    from contactbench.compare.tuning import threshold_path, tune
    from contactbench.data.identified import FrictionLaw
    from contactbench.data.sim.builtin import DatasetSpec, dataset_models, default_dataset

    dataset = default_dataset()
    [fold] = load_protocol("motion").folds_for(dataset)
    train, test = [dataset.load(n) for n in fold.train], [dataset.load(n) for n in fold.test]
    # the plant's own parameters as a file: the floor any identification could reach (its unmodelled torque
    # error and sensor noise remain)
    _, plant = dataset_models(DatasetSpec())
    p1, p2, p3, offset = plant.friction_parameters
    truth = IdentifiedDynamics("panda", True, link_parameters(plant), FrictionLaw(p1, p2, p3, offset, np.zeros(7)),
                               sources=("simulator plant",))
    truth_path = truth.save(out / "panda-sim-plant.json", force=True)
    rows = []
    for name in SIM_DETECTORS:
        for label, dynamics in (("nominal", None), ("identified", str(out / "panda-sim.json")),
                                ("true plant", str(truth_path))):
            detector = registry.make(name, **({"dynamics": dynamics} if dynamics else {}))
            tuned = tune(name, detector, train, target_far=1.0)
            detector.set_params(**{threshold_path(detector): tuned.chosen.scale})
            results = evaluate(detector, test, train=train)
            row = {"detector": name, "model": label, "threshold_scale": tuned.chosen.scale}
            for kind in ("static", "moving"):
                part = [r for r in results if ("-move-" in r.name) == (kind == "moving")]
                macro = summarise(part)["contact"]["macro"]
                row[kind] = {k: macro.get(k) for k in ("dfr_pct", "far_pct", "dd_ms", "false_alarms_per_min")}
                row[kind]["recordings"] = len(part)
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"rows": rows, "train": len(train), "test": len(test)}


#: Envelope margins compared on a slice of the training side's own motion.
MARGINS = (1.0, 1.25, 1.5, 2.0)


def margin_part(out: Path) -> dict:
    """The envelope rule's margin chosen on the training side: identified on the Gaz log's first 50 %, the
    envelope fitted on it (plus the static trials), false alarms on 50-70 %; the smallest margin quiet there is
    then used as the rule fitted on the first 70 % is scored on the held-back 30 % (every margin shown)."""
    from contactbench.compare import registry
    from contactbench.compare.metrics import contact_metrics
    from contactbench.compare.tuning import threshold_path, tune

    static_train, _ = _static_trials()
    log = read_gaz_log(GAZ_LOG)
    half, cut = int(round(log.n_samples * 0.5)), int(round(log.n_samples * 0.7))
    inner_path = identify([log.slice(0, cut)], validate=2 / 7).dynamics.save(out / "panda-gaz2019-first50.json",
                                                                              force=True)

    def false_alarms(dynamics: Path | None, margin: float, fit_on, scored) -> float:
        detector = registry.make("momentum-envelope", rule__margin=margin,
                                 **({"dynamics": str(dynamics)} if dynamics else {}))
        tuned = tune("momentum-envelope", detector, static_train, target_far=1.0)
        detector.set_params(**{threshold_path(detector): tuned.chosen.scale})
        decisions = detector.fit(static_train + [fit_on]).process(scored)
        return contact_metrics(np.zeros(scored.n_samples, np.int8), decisions.contact, scored.t).false_alarms_per_min

    rows = []
    for label, inner, full in (("nominal", None, None), ("identified", inner_path, out / "panda-gaz2019.json")):
        for margin in MARGINS:
            rows.append({"model": label, "margin": margin,
                         "validation_false_alarms_per_min": false_alarms(inner, margin, log.slice(0, half),
                                                                         log.slice(half, cut)),
                         "heldback_false_alarms_per_min": false_alarms(full, margin, log.slice(0, cut),
                                                                       log.slice(cut, None))})
            print(json.dumps(rows[-1]), flush=True)
    return {"rows": rows}


def free_motion_part(out: Path) -> dict:
    """`benchmarks/free_motion_false_alarms.py` twice: on dynamics identified from the simulator's training free
    motion (its default) and on the model identified from the Gaz log's first 70 % (`real_part`'s file)."""
    import subprocess

    script = Path(__file__).resolve().parent / "free_motion_false_alarms.py"
    runs = {}
    for label, extra in (("simulator free motion", []), ("Gaz log first 70 %", ["--dynamics",
                                                                              str(out / "panda-gaz2019.json")])):
        target = out / f"free_motion_{'gaz' if extra else 'sim'}.json"
        subprocess.run([sys.executable, str(script), *extra, "--json", str(target)], check=True,
                       stdout=subprocess.DEVNULL)
        runs[label] = json.loads(target.read_text())["rows"]
    return runs


def _recovery_cells(row: dict) -> str:
    i, a = row["identifiable"], row["all"]
    return (f"{i['count']} | {i['median_error_over_perturbation']:.2f} | {100 * i['share_under_a_third']:.0f} % | "
            f"{a['median_error_over_perturbation']:.2f} | {', '.join(f'{v:.3f}' for v in row['unseen_rms_nm'])}")


def _basis_lines(figures: dict, held_back: dict) -> list[str]:
    """The joint fit's friction basis per joint, the selection RMS that chose it and (``held_back``: basis -> RMS
    per joint) the held-back RMS of each basis."""
    if "friction_basis" not in figures:
        return []
    lines = ["Friction basis of the base-parameter fit per joint (chosen on the fitting part's last fifth): "
             f"{', '.join(figures['friction_basis'])}.", ""]
    selection = figures.get("friction_basis_selection_rms_nm") or {}
    if not selection and not held_back:
        return lines
    lines += ["| basis | RMS on | j1 | j2 | j3 | j4 | j5 | j6 | j7 |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {basis} | fitting part's last fifth (selection) | {_fmt(v)} |" for basis, v in selection.items()]
    lines += [f"| {basis} | held-back part (full identification) | {_fmt(v)} |" for basis, v in held_back.items()]
    return lines + [""]


def write_report(out: Path, results: dict) -> None:
    lines = ["# Dynamics identification", "",
             f"Written by `benchmarks/identify_report.py` ({time.strftime('%Y-%m-%d')}).", ""]
    if "real" in results:
        real = results["real"]
        f = real["figures"]
        lines += ["## Real: the Gaz et al. 2019 log, fit on the first 70 %, predict the last 30 %", "",
                  f"Base parameters {f['rank']} of {f['n_parameters']}, regressor condition number "
                  f"{f['condition_number']:.1f} (columns scaled), {f['fit_samples']} fit samples, "
                  f"filter {f['cutoff_hz']} Hz "
                  f"zero-phase; friction laws chosen {', '.join(real['friction_kinds'])}; payload over the bare link 7 "
                  f"{real['payload']['kg']:+.3f} kg; identification {real['wall_s']:.1f} s wall "
                  f"({f['cpu_s']:.1f} s CPU).", "",
                  "RMS torque error on the held-back 30 % (Nm, against tau_J filtered at "
                  f"{f.get('validation_cutoff_hz', 20):g} Hz):",
                  "",
                  "| model | j1 | j2 | j3 | j4 | j5 | j6 | j7 |", "|---|---|---|---|---|---|---|---|"]
        for row in ROWS:
            lines.append(f"| {row} | {_fmt(real['table'][row])} |")
        ratio = np.array(real["table"]["nominal"]) / np.array(real["table"]["identified"])
        lines += [f"| nominal / identified | {' | '.join(f'{r:.2f}' for r in ratio)} |", ""]
        lines += _basis_lines(f, real.get("basis_sweep_identified_rms_nm", {}))
        lines += ["![measured vs predicted](figures/gaz_heldback_torque.png)", ""]
    if "sim" in results:
        sim = results["sim"]
        motion = {"exciting": "exciting trajectories (data/excitation.py, one per pose)",
                  "free": "the built-in dataset's free motion"}[sim.get("motion", "free")]
        lines += [f"## Simulator: identify on {motion} of poses 1-3, predict pose 4's free motion (ground truth "
                  "known)", "",
                  f"Fit on {', '.join(sim['fit'])} ({sim.get('fit_seconds', float('nan')):.0f} s); unseen "
                  f"{', '.join(sim['unseen'])}; {sim['wall_s']:.1f} s wall; regressor condition number "
                  f"{sim['figures']['condition_number']:.1f} (columns scaled).", "",
                  "RMS torque error on the unseen recording (Nm):", "",
                  "| model | j1 | j2 | j3 | j4 | j5 | j6 | j7 |", "|---|---|---|---|---|---|---|---|"]
        for row, values in sim["unseen_rms_nm"].items():
            lines.append(f"| {row} | {_fmt(values)} |")
        if "baseline" in sim:
            lines += ["", "Exciting trajectories against the built-in dataset's free motion of the same poses (the "
                      "fit before exciting trajectories):", "",
                      "| fitting motion | seconds | condition number | identifiable | under a third (feasible) "
                      "| under a third (least squares) | unseen RMS j1..j7 Nm (identified) |",
                      "|---|---|---|---|---|---|---|"]
            for label, part in (("exciting", sim), ("free motion", sim["baseline"])):
                i = part["base"]["identifiable"]
                lines.append(f"| {label} | {part.get('fit_seconds', float('nan')):.0f} | "
                             f"{part['figures']['condition_number']:.1f} | {i['feasible']['count']} | "
                             f"{round(i['feasible']['share_under_a_third'] * i['feasible']['count'])} | "
                             f"{round(i['least_squares']['share_under_a_third'] * i['least_squares']['count'])} | "
                             f"{', '.join(f'{v:.3f}' for v in part['unseen_rms_nm']['identified'])} |")
        b = sim["base"]
        lines += ["", f"Base parameters ({b['rank']}): recovery error |beta - beta_plant| over the plant's "
                  "perturbation |beta_nominal - beta_plant|. Identifiable: the fit's standard error (per-joint, "
                  "coloured residual) under a sixth of the perturbation the plant's spreads give that parameter "
                  "(decided without the truth).", "",
                  "| base parameters | count | estimate | median error / perturbation | share under a third "
                  "| RMS error / RMS perturbation |", "|---|---|---|---|---|---|"]
        for subset, title in (("identifiable", "identifiable"), ("all", "all perturbed")):
            for estimate, name in (("feasible", "feasible links (the file)"), ("least_squares", "least squares")):
                r = b[subset][estimate]
                lines.append(f"| {title} | {r['count']} | {name} | {r['median_error_over_perturbation']:.2f} | "
                             f"{100 * r['share_under_a_third']:.0f} % | {r['rms_error_over_rms_perturbation']:.2f} |")
        lines += ["", f"Fit filter cut-off against the ground truth (the file above: {sim['cutoff_hz']:g} Hz; "
                  "unseen RMS against 20 Hz filtered signals):", "",
                  "| cut-off Hz | identifiable | median error / perturbation | share under a third "
                  "| all perturbed: median | unseen RMS j1..j7 Nm |", "|---|---|---|---|---|---|"]
        for row in sim.get("cutoff_sweep", []):
            lines.append(f"| {row['cutoff_hz']:g} | {_recovery_cells(row)} |")
        lines += [""] + _basis_lines(sim["figures"], {})
        if sim.get("basis_sweep"):
            lines += ["Friction basis of the joint fit against the ground truth (every joint the same basis; "
                      "the file above: the choice per joint):", "",
                      "| basis | identifiable | median error / perturbation | share under a third "
                      "| all perturbed: median | unseen RMS j1..j7 Nm |", "|---|---|---|---|---|---|"]
            for row in sim["basis_sweep"]:
                lines.append(f"| {row['friction_basis'][0]} | {_recovery_cells(row)} |")
        lines += ["",
                  "Per link (identified / nominal, against the plant):", "",
                  "| group | " + " | ".join(f"link {j}" for j in range(1, 8)) + " |", "|---|" + "---|" * 7]
        for name, pair in sim["groups"].items():
            cells = (f"{a:.3f} / {c:.3f}" for a, c in zip(pair["identified"], pair["nominal"]))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        fe = sim["friction_curve_rms_nm"]
        lines += ["", f"Friction curve error over |dq| <= 1.5 rad/s (RMS, Nm): identified {_fmt(fe['identified'])}; "
                  f"nominal {_fmt(fe['nominal'])}.", ""]
    if "sim_gaz" in results:
        g = results["sim_gaz"]
        lines += ["## Gaz et al.'s trajectory against an optimised one, on the simulator", "",
                  "Each run three times on the simulator's plant (63 s), identified as above, validated on pose 4's "
                  f"free motion; the optimised one from pose 2 within {g['bounds']['velocity_share']:g} of the "
                  f"velocity limits and {g['bounds']['acceleration']:g} rad/s^2. The real log's own regressor "
                  f"condition number (no hand): {g['real_log_condition_number']:.1f}.", "",
                  "| trajectory | condition number | identifiable | under a third (feasible) "
                  "| unseen RMS j1..j7 Nm (identified) |", "|---|---|---|---|---|"]
        for label, row in g["rows"].items():
            i = row["base"]["identifiable"]["feasible"]
            lines.append(f"| {label} | {row['figures']['condition_number']:.1f} | {i['count']} | "
                         f"{round(i['share_under_a_third'] * i['count'])} | "
                         f"{', '.join(f'{v:.3f}' for v in row['unseen_rms_nm']['identified'])} |")
        lines.append("")
    if "detection" in results:
        seconds = results["detection"].get("heldback_s")
        length = (f" The held-back part lasts {seconds:.1f} s: one false alarm there is {60 / seconds:.1f} per "
                  "minute." if seconds else "")
        lines += ["## Detection: fitted and tuned (FAR 1 %) on the real trials a4 b6 c2 d3 f2", "",
                  "Scored on the held-back 30 % of the Gaz log (false alarms) and the static test trials "
                  f"a5 b8 c3 c12 f3 (DFR, FAR, DD).{length}",
                  "", "| detector | trained on | scale tuned on | model | scale | Gaz held-back FA/min | on % "
                  "| static DFR % | static FAR % "
                  "| DD ms |", "|---|---|---|---|---|---|---|---|---|---|"]
        for row in results["detection"]["rows"]:
            lines.append(f"| {row['detector']} | {row['trained_on']} | {row.get('tuned_on', row['trained_on'])} | "
                         f"{row['model']} | {row['threshold_scale']:g} | "
                         f"{row['gaz_heldback_false_alarms_per_min']:.1f} | {row['gaz_heldback_on_pct']:.1f} | "
                         f"{row['static_dfr_pct']:.2f} | {row['static_far_pct']:.2f} | {row['static_dd_ms']:.0f} |")
        lines.append("")
    if "sim_detection" in results:
        d = results["sim_detection"]
        lines += ["## Detection on the simulator: the motion protocol (train static + moving poses 1-3, "
                  f"{d['train']} recordings; test pose 4, {d['test']})", "",
                  "Threshold scale tuned to FAR 1 % on the training side; macro averages over test recordings.", "",
                  "| detector | model | scale | static DFR % | static FAR % | static FA/min | moving DFR % "
                  "| moving FAR % "
                  "| moving FA/min |", "|---|---|---|---|---|---|---|---|---|"]
        for row in d["rows"]:
            st, mv = row["static"], row["moving"]
            lines.append(f"| {row['detector']} | {row['model']} | {row['threshold_scale']:g} | {st['dfr_pct']:.2f} | "
                         f"{st['far_pct']:.2f} | {st['false_alarms_per_min']:.1f} | {mv['dfr_pct']:.2f} | "
                         f"{mv['far_pct']:.2f} | {mv['false_alarms_per_min']:.1f} |")
        lines.append("")
    if "margin" in results:
        lines += ["## The envelope rule's margin, chosen on the training side", "",
                  "Identified on the Gaz log's first 50 %, the envelope fitted on it and the static trials, false "
                  "alarms on 50-70 % (the training side's validation); then fitted on the first 70 % and scored on "
                  "the held-back 30 %. The rest thresholds (and so static DFR) do not depend on the margin.", "",
                  "| model | margin | validation FA/min (50-70 %) | held-back FA/min | chosen |",
                  "|---|---|---|---|---|"]
        for model in ("nominal", "identified"):
            rows = [r for r in results["margin"]["rows"] if r["model"] == model]
            quiet = [r["margin"] for r in rows if r["validation_false_alarms_per_min"] == 0]
            chosen = min(quiet) if quiet else max(r["margin"] for r in rows)
            for r in rows:
                lines.append(f"| {model} | {r['margin']:g} | {r['validation_false_alarms_per_min']:.1f} | "
                             f"{r['heldback_false_alarms_per_min']:.1f} | {'yes' if r['margin'] == chosen else ''} |")
        lines.append("")
    if "free_motion" in results:
        lines += ["## The whole Gaz log, detectors trained on the simulator (benchmarks/free_motion_false_alarms.py)",
                  "", "Fitted on the built-in dataset's exp2 or motion training side; the log has no contact. "
                  "Identified on the simulator's training free motion, or on the log's first 70 % (the whole "
                  "log is then 70 % in-sample).", "",
                  "| identified on | detector | trained on | FA/min nominal | FA/min identified | FAR % nominal "
                  "| FAR % identified |", "|---|---|---|---|---|---|---|"]
        for source, rows in results["free_motion"].items():
            for row in rows:
                n, i = row["nominal"], row["identified"]
                lines.append(f"| {source} | {row['detector']} | {row['trained_on']} | {n['false_alarms_per_min']:.1f} "
                             f"| {i['false_alarms_per_min']:.1f} | {n['far_pct']:.2f} | {i['far_pct']:.2f} |")
        lines.append("")
    lines += targets(results)
    (out / "report.md").write_text("\n".join(lines) + "\n")


def targets(results: dict) -> list[str]:
    """The issue's targets against the figures, each stated met or missed with the numbers."""
    lines = ["## Targets", ""]

    def verdict(ok: bool) -> str:
        return "**met**" if ok else "**missed**"

    def nm(values) -> str:
        return ", ".join(f"{v:.2f}" for v in values)

    if "real" in results:
        table, f = results["real"]["table"], results["real"]["figures"]
        ratio = np.array(table["nominal"]) / np.array(table["identified"])
        lines.append(f"- Gaz held-back torque RMS at least 2x lower than nominal on every joint: "
                     f"{verdict(bool(np.all(ratio >= 2)))} (ratios {nm(ratio)}). The least-squares fit of the base "
                     f"parameters and friction on the fitting part itself leaves {nm(f['base_fit_rms_nm'])} Nm "
                     f"(against its own {f['cutoff_hz']:g} Hz filtered torque); half the nominal held-back error is "
                     f"{nm(np.array(table['nominal']) / 2)} Nm.")
    if "detection" in results:
        rows = {(r["detector"], r["model"], r["trained_on"]): r for r in results["detection"]["rows"]}
        nominal = rows.get(("momentum", "nominal", "static"))
        identified = rows.get(("momentum", "identified", "static"))
        if nominal and identified:
            before, after = (r["gaz_heldback_false_alarms_per_min"] for r in (nominal, identified))
            fewer = before / max(after, 1e-9)
            lines.append(f"- Momentum false alarms per minute on the Gaz held-back part at its static-tuned threshold "
                         f"at least 10x lower: {verdict(fewer >= 10)} ({before:.0f} -> {after:.0f}, {fewer:.1f}x). "
                         f"Its static-tuned thresholds on identified dynamics {nm(identified['threshold_nm'] or [])} "
                         "Nm; "
                         f"the residual's RMS on the held-back part {nm(identified['heldback_residual_rms_nm'])} Nm.")
            delta = identified["static_dfr_pct"] - nominal["static_dfr_pct"]
            direction = "" if abs(delta) <= 0.2 else ("fewer" if delta < 0 else "more") + " missed touches, "
            lines.append(f"- Momentum static-touch DFR unchanged within 0.2 points: {verdict(abs(delta) <= 0.2)} "
                         f"({nominal['static_dfr_pct']:.2f} % -> {identified['static_dfr_pct']:.2f} %, {direction}"
                         "static FAR "
                         f"{nominal['static_far_pct']:.2f} % -> {identified['static_far_pct']:.2f} %).")
            for (name, model, trained_on), row in rows.items():
                if trained_on == "static":
                    continue
                same = rows[("momentum", model, "static")]
                after, reference = row["gaz_heldback_false_alarms_per_min"], same["gaz_heldback_false_alarms_per_min"]
                delta = row["static_dfr_pct"] - same["static_dfr_pct"]
                tuned_on = row.get("tuned_on", trained_on)
                lines.append(f"- Motion-aware rule {name} on {model} dynamics, fitted on {trained_on}, scale tuned on "
                             f"{tuned_on}: {after:.1f} false alarms per minute against {reference:.0f} for "
                             f"static-tuned momentum on the same model ({reference / max(after, 1e-9):.1f}x fewer; "
                             f"10x {'reached' if reference >= 10 * after else 'not reached'}); static DFR "
                             f"{row['static_dfr_pct']:.2f} % against {same['static_dfr_pct']:.2f} % "
                             f"({'within' if abs(delta) <= 0.2 else 'not within'} 0.2 points).")
    if "sim" in results:
        b = results["sim"]["base"]["identifiable"]["feasible"]
        under = round(b["share_under_a_third"] * b["count"])
        lines.append(f"- Simulator: recovery error under a third of the perturbation for the identifiable base "
                     f"parameters: {verdict(b['share_under_a_third'] == 1.0)} ({under} of {b['count']}; median "
                     f"{b['median_error_over_perturbation']:.2f}, {100 * b['share_under_a_third']:.0f} % under a "
                     f"third; RMS error {b['rms_error_over_rms_perturbation']:.2f} of the RMS perturbation).")
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "identify")
    parser.add_argument("--skip-sim", action="store_true")
    parser.add_argument("--skip-detection", action="store_true")
    parser.add_argument("--only", choices=("real", "detection", "margin", "sim", "sim_gaz", "sim_detection",
                                           "free_motion"),
                        help="rerun one part, keep the others' figures")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    kept = args.out / "identify.json"
    if args.only:
        results = json.loads(kept.read_text()) if kept.is_file() else {}
        results[args.only] = {"real": lambda: real_part(args.out), "detection": lambda: detection_part(args.out),
                              "sim": lambda: sim_part(args.out), "sim_gaz": sim_gaz_part,
                              "sim_detection": lambda: sim_detection_part(args.out),
                              "free_motion": lambda: free_motion_part(args.out),
                              "margin": lambda: margin_part(args.out)}[args.only]()
        kept.write_text(json.dumps(results, indent=1, default=float))
        write_report(args.out, results)
        print(f"wrote {args.out / 'report.md'}")
        return
    results = {"real": real_part(args.out)}
    print(json.dumps(results["real"]["table"]), flush=True)
    if not args.skip_detection:
        results["detection"] = detection_part(args.out)
        results["margin"] = margin_part(args.out)
    if not args.skip_sim:
        results["sim"] = sim_part(args.out)
        results["sim_gaz"] = sim_gaz_part()
        if not args.skip_detection:
            results["sim_detection"] = sim_detection_part(args.out)
            results["free_motion"] = free_motion_part(args.out)
    (args.out / "identify.json").write_text(json.dumps(results, indent=1, default=float))
    write_report(args.out, results)
    print(f"wrote {args.out / 'report.md'}")


if __name__ == "__main__":
    main()
