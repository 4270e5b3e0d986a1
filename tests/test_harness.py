"""compare run: protocols, caching and resume, joblib and Dask scale-out, reports in a real browser."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.compare.harness import RunConfig, execute, expand_detectors, run
from contactbench.compare.protocols import ProtocolError, builtin_protocols, folds, load_protocol
from contactbench.compare.summary import summarise
from contactbench.data.dataset import Dataset, DatasetEntry
from contactbench.data.sim.builtin import DatasetSpec, generate_dataset

DETECTORS = ["franka-threshold", "momentum", "momentum-gestures", "knn"]
PARAMS = {"knn": {"max_k": 3, "hop": 4}}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    spec = DatasetSpec(
        moving_recordings_per_gesture=0,
        seed=2,
        recordings_per_gesture=1,
        touches_per_recording=3,
        free_motion_recordings=0,
    )
    return generate_dataset(tmp_path_factory.mktemp("tiny") / "sim", spec, n_jobs=2).root


def config(tiny, out, **changes):
    values = dict(detectors=DETECTORS, protocol="exp2", data=str(tiny), out=str(out), params=PARAMS)
    values.update(changes)
    return RunConfig(**values)


def figures(results):
    return {row["detector"]: row["figures"] for row in summarise(results)}


@pytest.fixture(scope="module")
def serial_run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "exp2"
    run(config(tiny, out))
    return out


def test_run_writes_every_report_file(serial_run):
    for name in ("report.md", "report.html", "metrics.json", "metrics.csv", "run.json"):
        assert (serial_run / name).is_file(), name
    for name in ("det", "delays", "latency", "confusion", "since_onset", "timeline"):
        assert (serial_run / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    rows = (serial_run / "metrics.csv").read_text().splitlines()
    assert rows[0] == "detector,fold,metric,value"
    assert any(r.startswith("momentum,train123-test4,acc_pct,") for r in rows)
    report = (serial_run / "report.md").read_text()
    assert "| momentum-gestures | model-based |" in report and "| knn | learned |" in report
    metrics = json.loads((serial_run / "metrics.json").read_text())
    momentum = next(d for d in metrics["detectors"] if d["detector"] == "momentum")
    low, high = momentum["interval95"]["acc_pct"]
    assert low <= momentum["figures"]["acc_pct"] <= high
    for row in metrics["detectors"]:  # every detector's test-side operating curve and its figures
        curve = row["curve"]["train123-test4"]
        assert curve[0]["threshold"] is None and len(curve) >= 2  # the never-on anchor and the sweep
        assert {"threshold", "dfr_pct", "event_recall_pct", "far_pct", "false_alarms_per_min", "dd_ms"} <= set(curve[1])
        for figures in (row["figures"], row["folds"]["train123-test4"]):
            assert {"dfr_at_far0.1_pct", "dfr_at_far0.5_pct", "dfr_at_far1_pct", "dfr_at_far2_pct", "dd_at_far0.1_ms",
                    "dd_at_far0.5_ms", "dd_at_far1_ms", "dd_at_far2_ms", "pauc_far2"} <= set(figures)
        assert row["operating"]["train123-test4"]["far_pct"] >= 0  # chosen on the training side, both schools
    assert any(r.startswith("knn,train123-test4,dfr_at_far1_pct,") for r in rows)
    knn = next(d for d in metrics["detectors"] if d["detector"] == "knn")["operating"]["train123-test4"]
    assert knn["parameter"] == "contact_threshold" and knn["chosen_on"].startswith(("cross-fit", "validation"))


def test_compute_table_shows_update_cpu_time_and_a_readable_real_time_factor(serial_run):
    """The report's cost figures: update CPU time beside wall time (a single-threaded observer's CPU time
    cannot exceed its wall time), and real-time factors with three significant digits, never '0.00'."""
    metrics = json.loads((serial_run / "metrics.json").read_text())
    momentum = next(d for d in metrics["detectors"] if d["detector"] == "momentum")["cost"]
    assert 0 < momentum["stream_cpu_median_us"] <= momentum["stream_latency_median_us"] * 1.05 + 1
    assert momentum["stream_cpu_median_us"] <= momentum["stream_cpu_p99_us"]
    report = (serial_run / "report.md").read_text()
    assert "| update CPU median us | update CPU p99 us | update wall median us |" in report
    row = next(line for line in report.splitlines() if line.startswith("| momentum | ") and line.count("|") == 8)
    factor = row.split("|")[3].strip()
    assert float(factor) == pytest.approx(momentum["real_time_factor"], rel=5e-3) and factor != "0.00"


def test_rerun_uses_the_cache_and_resumes(serial_run, tiny):
    jobs = sorted((serial_run / "jobs").glob("*.json"))
    stamps = {p.name: p.stat().st_mtime_ns for p in jobs}
    first = execute(config(tiny, serial_run))
    assert {p.name: p.stat().st_mtime_ns for p in jobs} == stamps  # nothing recomputed
    victim = jobs[0]
    victim.unlink()  # as if interrupted before this job finished
    again = execute(config(tiny, serial_run))
    assert victim.is_file() and sum(p.stat().st_mtime_ns != stamps[p.name] for p in jobs) == 1
    assert figures(first) == figures(again)


def test_adding_a_detector_computes_only_it(serial_run, tiny):
    before = set(p.name for p in (serial_run / "jobs").glob("*.json"))
    execute(config(tiny, serial_run, detectors=DETECTORS + ["direct"]))
    assert len(set(p.name for p in (serial_run / "jobs").glob("*.json")) - before) == 1


def test_parallel_jobs_give_the_serial_results(serial_run, tiny, tmp_path):
    serial = execute(config(tiny, serial_run))
    parallel = execute(config(tiny, tmp_path / "parallel", jobs=2))
    assert figures(parallel) == figures(serial)


def test_dask_cluster_gives_the_serial_results(serial_run, tiny, tmp_path):
    from dask.distributed import LocalCluster

    serial = execute(config(tiny, serial_run))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = execute(config(tiny, tmp_path / "dask", scheduler=cluster.scheduler_address))
    assert figures(on_dask) == figures(serial)


def test_report_rebuilds_from_the_run_folder(serial_run):
    html_before = (serial_run / "report.html").read_text()
    result = CliRunner().invoke(app, ["report", str(serial_run)])
    assert result.exit_code == 0, result.output
    assert (serial_run / "report.html").read_text().count("data:image/png;base64,") == html_before.count(
        "data:image/png;base64,"
    )


def test_html_renders_in_headless_chromium(serial_run, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Debian's chromium is installed by `make test` (apt-get install chromium)"
    page = tmp_path / "page.html"
    probe = ("<script>window.addEventListener('load', () => { const imgs = [...document.images];"
             " document.body.setAttribute('data-probe', imgs.length + ':' +"
             " imgs.filter(i => i.complete && i.naturalWidth > 100).length); });</script>")
    page.write_text((serial_run / "report.html").read_text().replace("</body>", probe + "</body>"))
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000"]
    dom = subprocess.run([chromium, *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120)
    probe_value = dom.stdout.split('data-probe="')[1].split('"')[0]
    total, rendered = map(int, probe_value.split(":"))
    assert total == 6 and rendered == total, probe_value
    shot = tmp_path / "shot.png"
    subprocess.run([chromium, *flags, f"--screenshot={shot}", "--window-size=1200,2000", page.as_uri()],
                   capture_output=True, timeout=120)
    assert shot.stat().st_size > 20_000  # a real page with figures, not a blank one


def _fake(names_and_poses):
    entries = [DatasetEntry(file=f"{n}.mcap", name=n, robot="panda", pose=p, trial=n, source="sim", n_samples=10,
                            duration_s=1.0, fs=200.0, labels={"labelled": True, "contact_events": 1})
               for n, p in names_and_poses]
    return Dataset(root=Path("/nowhere"), entries=entries)


def test_protocol_folds():
    names = [(f"pose{p}-{g}-0{i}", p) for p in "1234" for g in ("ST", "P") for i in range(1, 6)]
    dataset = _fake(names)
    [exp1] = folds("exp1", dataset)
    assert all(n.startswith("pose1") for n in exp1.train + exp1.test)
    assert all(n.endswith(("-04", "-05")) for n in exp1.test) and not set(exp1.train) & set(exp1.test)
    [exp2] = folds("exp2", dataset)
    assert {n[4] for n in exp2.train} == {"1", "2", "3"} and {n[4] for n in exp2.test} == {"4"}
    lopo = folds("lopo", dataset)
    assert [f.name for f in lopo] == ["test1", "test2", "test3", "test4"]
    assert all(not set(f.train) & set(f.test) for f in lopo)
    real = _fake([(n, "configuration1") for n in ("a4", "a5", "b6", "b8", "c12", "c2", "c3", "d3", "f2", "f3")])
    [fixed] = folds("real-contact", real)
    assert set(fixed.train) == {"a4", "b6", "c2", "d3", "f2"} and len(fixed.test) == 5
    assert len(folds("real-loto", real)) == 10
    assert "stft3dcnn-4+7" in expand_detectors(["all"], "exp3") and "momentum" not in expand_detectors(["all"], "exp3")
    assert expand_detectors(["momentum,lstm", "knn", "lstm"]) == ["momentum", "lstm", "knn"]  # commas or repeats


def test_builtin_protocols_are_shipped_files():
    assert set(builtin_protocols()) == {
        "exp1",
        "exp2",
        "exp3",
        "lopo",
        "motion",
        "real-contact",
        "real-locations",
        "real-loto",
        "poses",
        "locations",
        "robots",
    }
    for name in builtin_protocols():
        assert load_protocol(name).name == name


def test_user_protocol_file_selects_by_metadata(tmp_path):
    names = [(f"pose{p}-{g}-0{i}", p) for p in "1234" for g in ("ST", "P") for i in range(1, 6)]
    dataset = _fake(names)
    split = tmp_path / "my_split.toml"
    split.write_text(
        'name = "mine"\n[[fold]]\nname = "st-only"\n'
        'train = { pose = ["1", "2"], name = ["*-ST-*"] }\ntest = { pose = ["3"], not = { name = ["*-05"] } }\n'
    )
    [fold] = folds(str(split), dataset)
    assert fold.name == "st-only" and len(fold.train) == 10 and all("-ST-" in n for n in fold.train)
    assert len(fold.test) == 8 and not any(n.endswith("-05") for n in fold.test)


@pytest.mark.parametrize("text, message", [
    ('[[fold]]\ntrain = { pose = ["1"] }\ntest = { pose = ["1"] }\n', "a leak"),
    ('[[fold]]\ntrain = { posture = ["1"] }\ntest = { pose = ["2"] }\n', "unknown key"),
    ('[[fold]]\ntrain = { pose = "1" }\ntest = { pose = ["2"] }\n', "must be a list"),
    ('[[fold]]\ntrain = { pose = ["9"] }\ntest = { pose = ["2"] }\n', "no training recordings"),
    ('name = "x"\n', "needs .*fold"),
    ('[[fold]\n', "not a readable TOML"),
])
def test_bad_protocol_files_name_the_file_and_the_problem(tmp_path, text, message):
    dataset = _fake([(f"pose{p}-ST-01", p) for p in "12"])
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ProtocolError, match=message) as caught:
        folds(str(path), dataset)
    assert "\n" not in str(caught.value)
    assert str(path) in str(caught.value) or str(dataset.root) in str(caught.value)


def test_contact_only_training_side_leaves_out_gesture_learners():
    import dataclasses

    from contactbench.compare.harness import training_has_gestures

    plain = _fake([(f"pose{p}-ST-01", p) for p in "1234"])
    [fold] = folds("exp2", plain)
    assert not training_has_gestures(plain, [fold])
    labelled = Dataset(root=plain.root, entries=[
        dataclasses.replace(e, labels={**e.labels, "gesture_events": {"ST": 1}}) for e in plain.entries])
    assert training_has_gestures(labelled, [fold])
    assert "momentum-gestures" not in expand_detectors(["all"], "exp2", gesture_labels=False)
    assert "momentum-gestures" in expand_detectors(["all"], "exp2", gesture_labels=True)


def test_real_contact_protocol_trains_learned_detectors_in_binary_mode(tmp_path, monkeypatch):
    from conftest import trial_csv

    from contactbench.compare.plots import figure_timeline
    from contactbench.compare.summary import timeline_inputs
    from contactbench.data.dataset import import_sources

    data = tmp_path / "real"
    import_sources([trial_csv(n) for n in ("a4", "b6", "c2", "d3", "f2", "a5", "b8")], data)
    results = execute(RunConfig(detectors=["momentum", "knn"], protocol="real-contact", data=str(data),
                                out=str(tmp_path / "out"), params={"knn": {"max_k": 3, "hop": 4}}))
    knn = next(r for r in results if r.detector == "knn")
    assert all(rec.gesture is None for rec in knn.recordings)  # binary: no gesture table
    rows = figures(results)
    assert rows["momentum"]["acc_pct"] > 95 and rows["knn"]["acc_pct"] > 80
    # the timeline of a recording without gesture labels: the truth row and every decision read "contact"
    [drawn] = drawn_figures(monkeypatch, lambda: figure_timeline(*timeline_inputs(results, [str(data)])))
    assert drawn["yticks"][-1] == ["truth", "momentum", "knn"] and drawn["legends"][-1]["texts"] == ["contact"]
    assert not any("ST" in legend["texts"] for legend in drawn["legends"])


def drawn_figures(monkeypatch, draw) -> list[dict]:
    """Run ``draw`` (figure functions of `compare.plots`) and describe every figure it renders: per axes its data
    area and tick labels, per legend its texts and area (display pixels), as the PNG shows them."""
    from contactbench.compare import plots

    drawn, render = [], plots.png

    def describe(fig):
        fig.canvas.draw()
        axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
        legends = [legend for ax in fig.axes if (legend := ax.get_legend()) is not None]
        drawn.append({"axes": [ax.get_window_extent() for ax in axes],
                      "yticks": [[t.get_text() for t in ax.get_yticklabels()] for ax in axes],
                      "legends": [{"box": legend.get_window_extent(),
                                   "texts": [t.get_text() for t in legend.get_texts()]} for legend in legends]})
        return render(fig)

    monkeypatch.setattr(plots, "png", describe)
    draw()
    return drawn


def test_legends_never_cover_data_and_det_replaces_the_scatter(serial_run, monkeypatch):
    """Every figure with a legend keeps it outside every axes' data area (it can hide no point or trace)."""
    from matplotlib.transforms import Bbox

    from contactbench.compare import plots
    from contactbench.compare.harness import load_results
    from contactbench.compare.summary import timeline_inputs

    settings, results = load_results(serial_run)
    rows = summarise(results, target_far=settings.target_far)
    drawn = drawn_figures(monkeypatch, lambda: [
        plots.figure_det(rows, settings.target_far), plots.figure_delays(rows), plots.figure_latency(rows),
        plots.figure_since_onset(rows, [50.0] * 6), plots.figure_timeline(*timeline_inputs(results, [settings.data]))])
    assert len(drawn) == 5 and all(figure["legends"] for figure in drawn)
    for figure in drawn:
        for legend in figure["legends"]:
            for area in figure["axes"]:
                overlap = Bbox.intersection(legend["box"], area)
                assert overlap is None or overlap.width * overlap.height < 1.0, legend["texts"]
    det = drawn[0]["legends"][0]["texts"]
    assert any("(model-based)" in t for t in det) and any("(learned)" in t for t in det)
    assert "at the training-chosen threshold" in det
    assert {p.stem for p in (serial_run / "figures").glob("*.png")} >= {"det", "timeline"}
    assert not (serial_run / "figures" / "tradeoff.png").exists()


def test_cli_errors(tmp_path):
    runner = CliRunner()
    bad = runner.invoke(app, ["run", "--protocol", "exp9"])
    assert bad.exit_code == 2 and "exp9" in bad.output
    real = runner.invoke(app, ["run", "--protocol", "real-contact"])
    assert real.exit_code == 2 and "needs --data" in real.output
    unknown = runner.invoke(app, ["run", "-d", "nope", "--data", str(tmp_path)])
    assert unknown.exit_code == 2


def test_bench_reports_budgets(tiny):
    from contactbench.compare.bench import bench_one

    row = bench_one("momentum", str(tiny))
    assert 0 < row["median_us"] <= row["p99_us"] and row["batch_samples_per_s"] > 1000
    assert row["meets_200hz"] == (row["p99_us"] < 5000)


def test_report_opens_with_the_answer_and_lists_its_settings(serial_run):
    report = (serial_run / "report.md").read_text()
    assert report.index("## Answer") < report.index("## Results")
    answer_part = report[report.index("## Answer"):report.index("## Results")]
    assert "the representatives are model-based" in answer_part and "learned knn" in answer_part
    assert "contact: ACC (higher is better)" in answer_part and "Holm-corrected" in answer_part
    assert "best" not in answer_part.split("The best per metric")[0]  # the answer names representatives, no champions
    assert "## Operating points" in report and "| knn | learned | contact_threshold" in report
    settings = report[report.index("## Settings"):]
    assert "| seed | 0 |" in settings and "code version" in settings
    recorded = json.loads((serial_run / "run.json").read_text())["code_version"]
    assert f"| code version | {recorded} |" in settings  # the version that ran it, also after `compare report`
    metrics = json.loads((serial_run / "metrics.json").read_text())
    for row in metrics["detectors"]:
        if row["family"] == "learned":
            assert len(row["since_onset"]) == 6


def _row(name, family, acc, interval, degenerate=None):
    return {"detector": name, "family": family, "figures": {"acc_pct": acc}, "interval95": {"acc_pct": interval},
            "degenerate": degenerate}


def test_degenerate_detectors_are_marked_and_never_bold():
    from contactbench.compare.metrics import ContactCounts
    from contactbench.compare.report import table_markdown
    from contactbench.compare.summary import degenerate

    assert degenerate(ContactCounts(tn=100, fn=20, n_events=2)) == "never on"
    assert "no-contact time" in degenerate(ContactCounts(tp=20, fp=80, tn=20, events_detected=2))
    assert degenerate(ContactCounts(tp=20, fp=1, tn=99, events_detected=2)) is None
    rows = [_row("good", "model-based", 90.0, [88, 92]), _row("always", "model-based", 99.0, [98, 100], "always on")]
    table = table_markdown(rows)
    assert "**90.00**" in table and "**99.00**" not in table and "always (degenerate: always on)" in table


def test_the_paper_protocols_leave_the_moving_recordings_out_and_motion_tests_both():
    names = [(f"pose{p}-{g}-0{i}", p) for p in "1234" for g in ("ST", "P") for i in range(1, 6)]
    names += [(f"pose{p}-{g}-move-0{i}", p) for p in "1234" for g in ("ST", "P") for i in (1, 2)]
    dataset = _fake(names)
    for protocol in ("exp1", "exp2", "lopo"):
        for fold in folds(protocol, dataset):
            assert not any("-move-" in n for n in fold.train + fold.test), protocol
    [fold] = folds("motion", dataset)
    assert any("-move-" in n for n in fold.train) and {n[:5] for n in fold.test} == {"pose4"}
    assert {"pose4-ST-01", "pose4-ST-move-01"} <= set(fold.test)


def test_report_splits_static_and_moving_test_recordings():
    from contactbench.compare.report import motion_markdown
    from contactbench.compare.summary import motion_group

    assert motion_group("pose4-P-move-02") == "moving" and motion_group("pose4-P-02") == "static"
    row = {
        "detector": "momentum",
        "family": "model-based",
        "motion_groups": {
            "static": {
                "dfr_pct": 1.0,
                "event_recall_pct": 100.0,
                "far_pct": 0.5,
                "dd_ms": 40.0,
                "false_alarms_per_min": 0.0,
            },
            "moving": {
                "dfr_pct": 9.0,
                "event_recall_pct": 90.0,
                "far_pct": 4.0,
                "dd_ms": 60.0,
                "false_alarms_per_min": 3.0,
            },
        },
    }
    table = motion_markdown([row])
    assert (
        "| momentum | model-based | 1.00 | 9.00 | 100.00 | 90.00 | 0.50 | 4.00 | 40.00 | 60.00 | 0.00 | 3.00 |" in table
    )
    assert motion_markdown([{**row, "motion_groups": None}]) == ""


def test_seeds_run_seeded_detectors_once_per_seed_and_report_the_spread(tiny, tmp_path):
    out = tmp_path / "seeds"
    settings = config(tiny, out, detectors=["momentum", "knn"], seeds=[0, 1])
    results = execute(settings)
    assert sorted((r.detector, r.params.get("seed")) for r in results) == [("knn", 0), ("knn", 1), ("momentum", None)]
    again = execute(settings)  # cached per seed: a rerun computes nothing (the same fit times)
    assert [(r.key, r.fit_seconds) for r in again] == [(r.key, r.fit_seconds) for r in results]
    run(settings)
    metrics = json.loads((out / "metrics.json").read_text())
    knn = next(d for d in metrics["detectors"] if d["detector"] == "knn")
    per_seed = [knn["seeds"][s]["acc_pct"] for s in ("0", "1")]
    mean = knn["figures"]["acc_pct_mean"]
    assert knn["figures"]["acc_pct"] == pytest.approx(sum(per_seed) / 2) == pytest.approx(mean)
    assert knn["figures"]["acc_pct_min"] == min(per_seed) and knn["figures"]["acc_pct_max"] == max(per_seed)
    assert "dfr_at_far1_pct_sd" in knn["figures"]
    assert set(knn["curve"]) == {"train123-test4/seed0", "train123-test4/seed1"}
    low, high = knn["interval95"]["acc_pct"]
    assert low <= knn["figures"]["acc_pct"] <= high
    rows = (out / "metrics.csv").read_text().splitlines()
    assert any(r.startswith("knn,all,acc_pct_sd,") for r in rows)
    momentum = next(d for d in metrics["detectors"] if d["detector"] == "momentum")
    assert "seeds" not in momentum  # no random part: run once
    report = (out / "report.md").read_text()
    spread = report[report.index("## Over training seeds"):]
    acc = knn["figures"]
    assert (f"| knn | learned | 0, 1 | {acc['acc_pct_mean']:.2f} +- {acc['acc_pct_sd']:.2f} "
            f"[{acc['acc_pct_min']:.2f}, {acc['acc_pct_max']:.2f}] |") in spread
    assert "| momentum |" not in spread.split("\n\n")[1]  # the seeds table holds seeded detectors only
    assert "knn (train123-test4, seed 1)" in report[report.index("## Settings"):]


def test_jobs_start_dearest_first_in_plan_order_among_equals(tiny, tmp_path):
    """Two workers finish soonest when the longest job starts first: the 4+7 network at any epoch budget,
    then the others by their expected cost; equally dear jobs keep the plan's order."""
    from contactbench.compare import registry
    from contactbench.compare.harness import cap_epochs, plan, start_order

    names = expand_detectors(["all"], "exp2")
    for epochs in (10, 150):
        jobs = plan(config(tiny, tmp_path / "out", detectors=names, params=cap_epochs(names, {}, epochs)))
        ordered = start_order(jobs)
        assert sorted(ordered, key=jobs.index) == jobs  # the same jobs
        costs = [registry.make(job.detector, **job.params).expected_cost() for job in ordered]
        assert costs == sorted(costs, reverse=True) and ordered[0].detector == "stft3dcnn-4+7"
        assert costs[0] == pytest.approx(34.8 * epochs)
        for cost in set(costs):  # ties in plan order
            tied = [job for job, c in zip(ordered, costs) if c == cost]
            assert tied == [job for job in jobs if job in tied]
    assert registry.make("momentum").expected_cost() < registry.make("knn").expected_cost()
