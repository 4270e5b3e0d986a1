"""Protocols, run folders, options, configs, indexes and bags tried as a hostile user would (issue 20).

One regression test per class found: each command refuses with one line (exit 2, no traceback) and
writes nothing outside its folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil

import numpy as np
import pytest
from bag_writers import write_label_bag
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.data.errors import ContactbenchError

runner = CliRunner()


def refused(args: list[str], match: str) -> str:
    """Run a command that must refuse: exit 2, one error line holding ``match``, no traceback."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, (args, result.exit_code, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    lines = [line for line in result.output.splitlines() if line.startswith("compare: error:")]
    assert len(lines) == 1 and match in lines[0], result.output
    return lines[0]


@pytest.fixture(scope="module")
def two(tmp_path_factory, real_trials):
    """A dataset of two short real recordings (a4, b6) for protocols and runs."""
    from contactbench.data.mcap_io import write_mcap

    root = tmp_path_factory.mktemp("two")
    for name in ("a4", "b6"):
        write_mcap(real_trials[name].slice(0, 400), root / f"{name}.mcap")
    result = runner.invoke(app, ["import", str(root / "a4.mcap"), str(root / "b6.mcap"), "--out", str(root / "data")])
    assert result.exit_code == 0, result.output
    return root / "data"


PROTOCOL = '[[fold]]\nname = "f"\ntrain = {{ name = ["a4"] }}\ntest = {{ name = ["b6"] }}\n'


def test_a_protocol_name_never_becomes_a_path(two, tmp_path, monkeypatch):
    protocol = tmp_path / "p.toml"
    protocol.write_text('name = "../../../victim-protocol"\n' + PROTOCOL.format())
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    result = runner.invoke(app, ["run", "-d", "franka-threshold", "--protocol", str(protocol), "--data", str(two),
                                 "--no-tune"])
    assert result.exit_code == 0, result.output
    assert [p.name for p in (work / "reports").iterdir()] == ["_.._.._victim-protocol"]
    assert not (tmp_path / "victim-protocol").exists() and not (tmp_path / "a" / "victim-protocol").exists()


@pytest.mark.parametrize("template", ["{value}{0}", "{value}{other}", "{value.__class__.__mro__}", "{value!r}",
                                      "{value:>999999999}", "{value", "x{{value}}"])
def test_fold_templates_take_value_only(tmp_path, template):
    from contactbench.compare.protocols import load_protocol

    path = tmp_path / "p.toml"
    path.write_text(f'[leave_one_out]\nby = "pose"\nfold = {json.dumps(template)}\n')
    with pytest.raises(ContactbenchError, match="holding {value} and no other") as caught:
        load_protocol(str(path))
    assert "\n" not in str(caught.value)
    path.write_text('[leave_one_out]\nby = "pose"\nfold = "test-{value}"\n')
    assert load_protocol(str(path)).leave_one_out["fold"] == "test-{value}"


def _run(two, out, protocol, *detectors, extra=()):
    args = ["run", "--protocol", str(protocol), "--data", str(two), "--out", str(out), "--no-tune", *extra]
    for name in detectors:
        args += ["-d", name]
    return args


def test_a_run_of_another_protocol_or_detector_set_is_not_replaced(two, tmp_path):
    first, second = tmp_path / "first.toml", tmp_path / "second.toml"
    first.write_text(PROTOCOL.format())
    second.write_text(PROTOCOL.format().replace('name = "f"', 'name = "g"'))
    out = tmp_path / "run"
    assert runner.invoke(app, _run(two, out, first, "franka-threshold")).exit_code == 0
    report = (out / "report.md").read_text()
    line = refused(_run(two, out, second, "direct"), "holds a run of protocol")
    assert str(first) in line and str(second) in line
    refused(_run(two, out, first, "direct"), "detector(s) franka-threshold this run leaves out")
    assert (out / "report.md").read_text() == report
    added = runner.invoke(app, _run(two, out, first, "franka-threshold", "direct"))  # adding a detector: allowed
    assert added.exit_code == 0, added.output
    replaced = runner.invoke(app, _run(two, out, second, "direct", extra=["--force"]))
    assert replaced.exit_code == 0, replaced.output
    assert json.loads((out / "run.json").read_text())["protocol"] == str(second)


@pytest.mark.parametrize("link", ["jobs", "figures", "report.md", "metrics.json", "jobs/entry"])
def test_run_and_report_refuse_a_folder_with_symbolic_links(two, tmp_path, link):
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.format())
    out = tmp_path / "run"
    assert runner.invoke(app, _run(two, out, protocol, "franka-threshold")).exit_code == 0
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("precious")
    target = out / link
    if link == "jobs/entry":
        [target] = list((out / "jobs").glob("*.json"))
        os.unlink(target)
        os.symlink(victim / "precious.txt", target)
    elif target.is_dir():
        shutil.rmtree(target)
        os.symlink(victim, target, target_is_directory=True)
    else:
        target.unlink()
        os.symlink(victim / "precious.txt", target)
    before = sorted(p.name for p in victim.iterdir())
    refused(["report", str(out)], "is a symbolic link")
    refused(_run(two, out, protocol, "franka-threshold"), "is a symbolic link")
    refused(_run(two, out, protocol, "franka-threshold", extra=["--force"]), "is a symbolic link")
    assert sorted(p.name for p in victim.iterdir()) == before
    assert (victim / "precious.txt").read_text() == "precious"


def test_the_report_is_unchanged_by_a_refused_run(two, tmp_path):
    """A refused run leaves the earlier run folder as it was (files and their bytes)."""
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.format())
    out = tmp_path / "run"
    assert runner.invoke(app, _run(two, out, protocol, "franka-threshold")).exit_code == 0
    snapshot = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    other = tmp_path / "other.toml"
    other.write_text(PROTOCOL.format().replace('name = "f"', 'name = "g"'))
    refused(_run(two, out, other, "franka-threshold"), "holds a run of protocol")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == snapshot


# ------------------------------------------------------------------ options and configs
@pytest.mark.parametrize("value, match", [
    ("threshold_scale=1e32", "threshold_scale (ObserverDetector) must be <= 1000"),
    ("dwell=1e40", "dwell (ObserverDetector) must be a whole number"), ("dwell=100000", "must be <= 10000"),
    ("rule__k=1e308", "k (KSigma) must be <= 100"), ("rule__thresholds=[1,2,3,4,5,6,7,8,9,10000]", "<= 1000"),
    ("threshold_scale=" + "9" * 5000, "--param threshold_scale: not a usable number"),
    ("threshold_scale=" + "[" * 60_000 + "]" * 60_000, "--param threshold_scale: "),
    ("threshold_scale=[[[[[[1]]]]]]", "nested deeper than 4 levels"), ("threshold_scale=NaN", "not a usable number"),
    ("threshold_scale=1e400", "must be finite"),
])
def test_param_values_are_bounded(two, value, match):
    refused(["score", "momentum", "--leave-one-out", "--data", str(two), "--param", value], match)


def test_param_arrays_of_another_length_than_the_robot(two):
    refused(["score", "franka-threshold", "--leave-one-out", "--data", str(two), "--param", "thresholds=[1,2]"],
            "parameter thresholds must be one number or 7 of them")


@pytest.mark.parametrize("command", ["score", "tune", "run", "fit"])
@pytest.mark.parametrize("content, match", [
    (b'detector = "momentum"\n[params]\nthreshold_scale = "\xff"\n', "not UTF-8 text"),
    (b"[params]\nx = " + b"[" * 50_000 + b"]" * 50_000 + b"\n", "not valid TOML"),
    (b"[params]\nthreshold_scale = [[[[[[1]]]]]]\n", "nested deeper than 4 levels"),
    (b"[params]\nthreshold_scale = 1e32\n", "must be <= 1000"),
    (b"detector = 3\n", "'detector' must be a detector name"),
])
def test_configs_are_utf8_bounded_and_checked(two, tmp_path, command, content, match):
    config = tmp_path / "c.toml"
    config.write_bytes(content)
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.format())
    args = {"score": ["score", "momentum", "--leave-one-out", "--data", str(two)],
            "tune": ["tune", "momentum", "--data", str(two), "--out", str(tmp_path / "t.toml")],
            "run": ["run", "-d", "momentum", "--protocol", str(protocol), "--data", str(two),
                    "--out", str(tmp_path / "r")],
            "fit": ["fit", "momentum", "--train", str(two), "--out", str(tmp_path / "m.json")]}[command]
    if command == "run" and b"detector" not in content:  # a run's config names its detector
        config.write_bytes(b'detector = "momentum"\n' + content)
    line = refused([*args, "--config", str(config)], match)
    assert str(config) in line or "threshold_scale" in line
    assert not (tmp_path / "r").exists() and not (tmp_path / "t.toml").exists() and not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("address", ["not a url", "tcp://host", "tcp://host:abc", "foo://h:1", "tcp://h:99999"])
def test_scheduler_addresses_are_parsed_by_dask(two, tmp_path, address):
    refused(["run", "-d", "franka-threshold", "--train", str(two), "--test", str(two), "--out", str(tmp_path / "r"),
             "--scheduler", address], "--scheduler")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("rate", ["1e308", "0.5", "20000"])
def test_import_rate_within_the_rate_bounds(two, tmp_path, rate):
    refused(["import", str(two / "a4.mcap"), "--out", str(tmp_path / "d"), "--rate", rate], "--rate")
    assert not (tmp_path / "d").exists()


def test_list_params_states_the_ranges():
    result = runner.invoke(app, ["list", "--params", "momentum"])
    assert result.exit_code == 0
    assert "number in (0, 1000]" in result.output and "whole number in [1, 10000]" in result.output


# ------------------------------------------------------------------ indexes and data
def _index_with(two, tmp_path, edit):
    folder = tmp_path / "d"
    shutil.copytree(two, folder)
    index = json.loads((folder / "dataset.json").read_text())
    edit(index, index["recordings"][0])
    (folder / "dataset.json").write_text(json.dumps(index))
    return folder


@pytest.mark.parametrize("case, match", [
    ("contact_events a string", "field 'labels' needs"), ("no trial", "missing field(s) trial"),
    ("NUL in file", "field 'file' must be a plain .mcap path"), ("n_samples -5", "field 'n_samples' must be 2"),
    ("version 99", "index version 99"), ("fs 1e308", "field 'fs' must be"), ("gesture events of 'XX'", "gestures"),
    ("labels.labelled a string", "field 'labels' must hold"), ("robot path", "not a plain robot name"),
])
def test_index_entries_are_checked_whole(two, tmp_path, case, match):
    from contactbench.data.dataset import Dataset

    def edit(index, entry):
        if case == "contact_events a string":
            entry["labels"]["contact_events"] = "3"
        elif case == "no trial":
            del entry["trial"]
        elif case == "NUL in file":
            entry["file"] = "a4\x00.mcap"
        elif case == "n_samples -5":
            entry["n_samples"] = -5
        elif case == "version 99":
            index["version"] = 99
        elif case == "fs 1e308":
            entry["fs"] = 1e308
        elif case == "gesture events of 'XX'":
            entry["labels"]["gesture_events"] = {"XX": 1}
        elif case == "labels.labelled a string":
            entry["labels"]["labelled"] = "yes"
        else:
            entry["robot"] = "../panda"
    folder = _index_with(two, tmp_path, edit)
    with pytest.raises(ContactbenchError, match=re.escape(match)) as caught:
        Dataset.open(folder)
    assert "\n" not in str(caught.value) and "dataset.json" in str(caught.value)
    refused(["run", "-d", "franka-threshold", "--train", str(folder), "--test", str(folder), "--out",
             str(tmp_path / "r")], "dataset.json")


@pytest.mark.parametrize("case, match", [("a4 holding b6", "has name 'a4', its file b6.mcap holds 'b6'"),
                                         ("unknown robot", "has robot 'nope'"), ("n_samples", "has n_samples 399")])
def test_an_entry_must_agree_with_its_file(two, tmp_path, case, match):
    from contactbench.data.dataset import Dataset

    def edit(index, entry):
        if case == "a4 holding b6":
            entry["file"] = "b6.mcap"
            index["recordings"] = [entry]
        elif case == "unknown robot":
            entry["robot"] = "nope"
        else:
            entry["n_samples"] -= 1
    dataset = Dataset.open(_index_with(two, tmp_path, edit))
    with pytest.raises(ContactbenchError, match=match):
        dataset.load("a4")


@pytest.mark.parametrize("signal, value", [("tau_J", 1e308), ("q", 50.0), ("dq", -1e6), ("tau_ext", 2e4)])
def test_signals_beyond_the_robot_are_refused(real_trials, signal, value):
    recording = real_trials["a4"].slice(0, 50)
    array = np.array(getattr(recording, signal) if getattr(recording, signal) is not None else recording.tau_J)
    array[10, 2] = value
    with pytest.raises(ContactbenchError, match=f"field '{signal}' is .* beyond what robot 'panda' allows"):
        recording.replace(**{signal: array})


def test_a_paper_csv_with_1e308_is_refused(tmp_path):
    import gzip

    from conftest import trial_csv

    lines = gzip.decompress(trial_csv("a4").read_bytes()).decode().splitlines()[:60]
    header = lines[0].split(",")
    column = next(k for k, name in enumerate(header) if "tau" in name.lower() or "effort" in name.lower())
    fields = lines[20].split(",")
    fields[column] = "1e308"
    lines[20] = ",".join(fields)
    (tmp_path / "a4_labeled_data.csv").write_text("\n".join(lines) + "\n")
    refused(["import", str(tmp_path / "a4_labeled_data.csv"), "--out", str(tmp_path / "d")], "beyond what robot")
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("topic, values, match", [("/contact", (0, -1, 0), "contact label -1"),
                                                  ("/gesture", (0, -3, 0), "gesture label -3"),
                                                  ("/gesture", (0, 2**40, 0), "gesture label 1099511627776"),
                                                  ("/contact", (0, 2, 0), "contact label 2")])
def test_bag_labels_outside_their_ranges_are_refused(real_trials, tmp_path, topic, values, match):
    bag = write_label_bag(tmp_path / "bag", real_trials["a4"].slice(0, 60), topic, values)
    line = refused(["import", str(bag), "--out", str(tmp_path / "d")], match)
    assert str(bag) in line
    assert not (tmp_path / "d").exists()
    fine = write_label_bag(tmp_path / "fine", real_trials["a4"].slice(0, 60), topic, (0, 1, 0))
    result = runner.invoke(app, ["import", str(fine), "--out", str(tmp_path / "d")])
    assert result.exit_code == 0, result.output


def test_a_bag_with_an_effort_of_1e308_is_refused_naming_the_bag(real_trials, tmp_path, monkeypatch):
    """The magnitude check refused it, but the line named the recording only, not the bag it came from."""
    from contactbench.data.recording import Recording

    with monkeypatch.context() as patch:  # a bag holds whatever its writer put there
        patch.setattr(Recording, "_check_magnitude", lambda self, signal, array: None)
        recording = real_trials["a4"].slice(0, 60)
        tau = np.array(recording.tau_J)
        tau[30, 2] = 1e308
        bag = write_label_bag(tmp_path / "bag", recording.replace(tau_J=tau), "/contact", (0, 1, 0))
    line = refused(["import", str(bag), "--out", str(tmp_path / "d")], "field 'tau_J' is 1e+308")
    assert str(bag) in line and "beyond what robot 'panda' allows" in line
    assert not (tmp_path / "d").exists()


def test_non_ascii_digits_are_refused_in_label_intervals(tmp_path):
    from contactbench.data.labels import read_intervals

    path = tmp_path / "touches.csv"
    path.write_text("start_s,end_s,gesture\n1.0,2.0,\u0663\n", encoding="utf-8")
    with pytest.raises(ContactbenchError, match="gesture '\u0663' is not one of"):
        read_intervals(path)
    path.write_text("start_s,end_s,gesture\n\u0661.0,2.0,ST\n", encoding="utf-8")
    with pytest.raises(ContactbenchError, match="must be numbers"):
        read_intervals(path)
    path.write_text("start_s,end_s,gesture\n1.0,2.0,3\n", encoding="utf-8")
    assert read_intervals(path) == [(1.0, 2.0, 3)]


def test_inspect_escapes_terminal_escapes_in_names(real_trials, tmp_path):
    import dataclasses

    from contactbench.data.mcap_io import write_mcap

    a4 = real_trials["a4"].slice(0, 100)
    evil = a4.replace(meta=dataclasses.replace(a4.meta, name="\x1b[31mred\x1b]0;title\x07", trial="\x1b[2J"))
    write_mcap(evil, tmp_path / "evil.mcap")
    result = runner.invoke(app, ["inspect", str(tmp_path / "evil.mcap")])
    assert result.exit_code == 0, result.output
    assert "\x1b" not in result.output and "\x07" not in result.output
    assert "\\x1b[31mred" in result.output


def test_imported_metadata_keeps_the_source_file_name_only(tmp_path):
    from conftest import trial_csv

    from contactbench.data.dataset import Dataset

    result = runner.invoke(app, ["import", str(trial_csv("a4")), "--out", str(tmp_path / "d")])
    assert result.exit_code == 0, result.output
    dataset = Dataset.open(tmp_path / "d")
    assert dataset.entries[0].source == trial_csv("a4").name
    assert dataset.load("a4").meta.source == trial_csv("a4").name
    data = (tmp_path / "d" / "a4.mcap").read_bytes() + (tmp_path / "d" / "dataset.json").read_bytes()
    assert str(trial_csv("a4").parent).encode() not in data


def test_an_integer_beyond_any_float_is_a_clean_error(tmp_path):
    """Found by the --config fuzzing: a 330-digit integer in TOML made the range check raise OverflowError."""
    from contactbench.compare import registry

    with pytest.raises(ContactbenchError, match="threshold_scale .* must be finite"):
        registry.make("momentum", threshold_scale=10**400)
    config = tmp_path / "c.toml"
    config.write_text("[params]\nthreshold_scale = " + "9" * 400 + "\n")
    refused(["fit", "momentum", "--train", str(tmp_path), "--out", str(tmp_path / "m.json"), "--config", str(config)],
            "must be finite")


# ------------------------------------------------------------------ options added since (seeds, jobs, identify)
@pytest.mark.parametrize("seeds", ["\u00b2", "\u0661", "0,\u0663", "9" * 5000, "1" * 11])
def test_seeds_are_ascii_whole_numbers(tmp_path, seeds):
    """'²' and a 5,000-digit seed passed str.isdigit and then crashed int(); an Arabic-Indic '١' ran as seed 1."""
    line = refused(["run", "-d", "franka-threshold", "--seeds", seeds, "--out", str(tmp_path / "r")], "--seeds")
    assert len(line) < 200
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("command", [["run", "-d", "franka-threshold"], ["simulate", "--poses", "1"],
                                     ["study", "motion"]])
def test_worker_counts_are_bounded(tmp_path, command):
    """joblib starts every worker it is asked for at once: --jobs 100000 would start 100,000 processes."""
    from contactbench.compare.options import max_jobs

    line = refused([*command, "--jobs", "100000", "--out", str(tmp_path / "o")], f"at most {max_jobs()} worker")
    assert line.startswith("compare: error: --jobs must be") and line.endswith(", got 100000")
    refused([*command, "--jobs", "0", "--out", str(tmp_path / "o")], "--jobs must be >= 1, got 0")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("option, value, match", [("--cutoff", "1e308", "must be <= 5000"),
                                                  ("--cutoff", "nan", "must be finite"),
                                                  ("--validate", "1", "must be <= 0.9"),
                                                  ("--max-samples", "10", "--max-samples must be >= 100, got 10"),
                                                  ("--friction-basis", "tanh", "must be one of 'auto'")])
def test_identify_options_are_bounded(tmp_path, option, value, match):
    """A cut-off of 1e308 Hz was accepted (and silently clamped to the recording's Nyquist rate)."""
    line = refused(["identify", str(tmp_path / "missing"), "--out", str(tmp_path / "i.json"), option, value], match)
    assert option in line
    assert not (tmp_path / "i.json").exists()


def test_a_run_without_any_headline_figure_writes_its_report(real_trials, tmp_path):
    """Found by ``make fuzz`` (run properties on 120-sample recordings): with no touch in the test recordings no
    detector has a headline figure, and writing the paired answer raised IndexError (exit 1, a traceback)."""
    from contactbench.data.mcap_io import write_mcap

    for name in ("a4", "b6"):
        write_mcap(real_trials[name].slice(0, 120), tmp_path / f"{name}.mcap")
        result = runner.invoke(app, ["import", str(tmp_path / f"{name}.mcap"), "--out", str(tmp_path / name)])
        assert result.exit_code == 0, result.output
    assert real_trials["b6"].slice(0, 120).contact.max() == 0  # the test side holds no touch
    result = runner.invoke(app, ["run", "-d", "franka-threshold", "--train", str(tmp_path / "a4"), "--test",
                                 str(tmp_path / "b6"), "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    assert "no detector has a headline figure on this test side" in (tmp_path / "run" / "report.md").read_text()


@pytest.mark.parametrize("option, value, match", [
    ("--touches-per-recording", "1000000000", "--touches-per-recording must be <= 200, got 1000000000"),
    ("--recordings-per-gesture", "1000000000", "--recordings-per-gesture must be <= 1000, got 1000000000"),
    ("--free-motion", "1000000000", "--free-motion must be <= 1000, got 1000000000"),
    ("--links", "\u0663", "--links '\u0663': expected comma-separated link numbers"),
    ("--links", "3_0", "expected comma-separated link numbers"), ("--links", ",", "expected comma-separated"),
])
def test_simulate_counts_are_bounded(tmp_path, option, value, match):
    """A billion touches in one recording ran until the machine ran out of memory; '٣' was read as link 3."""
    refused(["simulate", "--out", str(tmp_path / "s"), "--poses", "1", option, value], match)
    assert not (tmp_path / "s").exists()


# ------------------------------------------------------------------ the one JSON reader
@pytest.mark.parametrize("content, why", [
    (None, "No such file or directory"), ("folder", "Is a directory"), (b"\xff{}", "not UTF-8 text, byte 0"),
    (b'{"a": 1,', "invalid JSON at line 1 column 9"), (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    (b"1" * 5000, "digits"),
])
def test_read_json_names_the_file_and_what_is_wrong(tmp_path, content, why):
    """Every reader of a JSON file a user or a run wrote (dataset index, run.json, job results, kept models,
    dynamics files, study answers) refuses through `read_json`: one line, the file first, the reason last."""
    from contactbench.data.atomic import read_json
    from contactbench.data.errors import FormatError
    from contactbench.data.identified import DynamicsFileError

    path = tmp_path / "x.json"
    if content == "folder":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(FormatError) as caught:
        read_json(path, "not a contactbench model")
    message = str(caught.value)
    assert message.startswith(f"{path}: not a contactbench model (") and why in message and "\n" not in message
    with pytest.raises(DynamicsFileError, match="not a readable dynamics file"):
        read_json(path, "not a readable dynamics file", DynamicsFileError)
    if content is None:
        (tmp_path / "x.json").write_text('{"ok": [1, 2.5, null]}')
        assert read_json(path) == {"ok": [1, 2.5, None]}
