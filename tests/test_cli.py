import json
import math
import re
import subprocess
import sys

import pytest
from conftest import REPO, trial_csv
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.compare.commands._common import options_of

runner = CliRunner()


def test_help_is_light():
    """`compare --help` must not import torch, Pinocchio, matplotlib or pandas."""
    code = (
        "import sys; from contactbench.compare.cli import app\n"
        "try:\n    app(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('torch', 'pinocchio', 'matplotlib', 'pandas', 'scipy') if m in sys.modules]\n"
        "assert not heavy, heavy"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_import_inspect_score(tmp_path):
    out = tmp_path / "ds"
    result = runner.invoke(
        app, ["import", str(trial_csv("a4")), str(trial_csv("c2")), str(trial_csv("d3")), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert (out / "dataset.json").is_file()

    result = runner.invoke(app, ["inspect", str(out / "a4.mcap")])
    assert result.exit_code == 0, result.output
    assert "contact events  15" in result.output and "/contactbench/labels  3148 messages" in result.output
    assert "200.0 Hz" in result.output

    report = tmp_path / "score.json"
    result = runner.invoke(
        app, ["score", "franka-threshold", "--data", str(out), "--leave-one-out", "--json", str(report)]
    )
    assert result.exit_code == 0, result.output
    content = json.loads(report.read_text())
    assert set(content["recordings"]) == {"a4", "c2", "d3"}
    assert content["summary"]["contact"]["pooled"]["acc_pct"] > 95


def test_list_shows_the_baseline():
    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0 and "franka-threshold" in result.output
    assert re.search(r"momentum-gestures +model-based", result.output) and re.search(
        r"stft2dcnn +learned", result.output
    )


def test_list_params_shows_nested_parameters_with_their_meaning():
    result = runner.invoke(app, ["list", "--params", "momentum-gestures"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    gain = next(line for line in lines if line.split()[0] == "contact__estimator__gain")
    assert "25.0" in gain and "K in 1/s" in gain
    assert any(line.split()[0] == "contact__threshold_scale" and "Multiplies every threshold" in line for line in lines)
    assert any(line.split()[0] == "max_depth" and "Depth of the decision tree" in line for line in lines)
    bad = runner.invoke(app, ["list", "--params", "nope"])
    assert bad.exit_code == 2 and "unknown detector" in bad.output


def test_nested_parameters_reach_the_parts():
    from contactbench.compare import registry

    detector = registry.make("momentum-gestures", contact__estimator__gain=40.0, contact__threshold_scale=1.5)
    assert detector.contact.estimator.gain == 40.0 and detector.contact.threshold_scale == 1.5
    assert registry.make("momentum-gestures").contact.estimator.gain == 25.0  # presets are not shared objects
    clone = detector.clone()
    assert clone.contact is not detector.contact and clone.get_params()["contact__estimator__gain"] == 40.0


def test_user_errors_are_one_line_with_exit_2(tmp_path):
    missing = tmp_path / "missing.mcap"
    result = runner.invoke(app, ["inspect", str(missing)])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "missing.mcap" in result.output
    assert "Traceback" not in result.output

    result = runner.invoke(app, ["score", "no-such-detector", "--data", str(tmp_path)])
    assert result.exit_code == 2 and "unknown detector 'no-such-detector'" in result.output

    result = runner.invoke(app, ["score", "franka-threshold", "--data", str(tmp_path)])
    assert result.exit_code == 2 and "not a dataset folder" in result.output

    result = runner.invoke(app, ["score", "franka-threshold", "--data", str(tmp_path), "-p", "oops"])
    assert result.exit_code == 2 and "expected NAME=VALUE" in result.output


def test_console_script_runs():
    result = subprocess.run([str(REPO / ".venv" / "bin" / "compare"), "list"], capture_output=True, text=True)
    assert result.returncode == 0 and "franka-threshold" in result.stdout


def test_run_params_reach_every_learned_detector():
    import pytest

    from contactbench.compare.cli import run_params
    from contactbench.data.errors import ContactbenchError

    names = ["momentum", "stft2dcnn", "lstm", "knn"]
    params = run_params(names, ['learned.static_level="start"', "lstm.max_epochs=5"])
    assert params == {"stft2dcnn": {"static_level": "start"}, "lstm": {"static_level": "start", "max_epochs": 5},
                      "knn": {"static_level": "start"}}
    assert run_params(names, ["learned.validation=\"stratified\""]).keys() == {"stft2dcnn", "lstm"}
    with pytest.raises(ContactbenchError, match="no learned detector of this run has a parameter 'nope'"):
        run_params(names, ["learned.nope=1"])
    with pytest.raises(ContactbenchError, match="DETECTOR.NAME=VALUE"):
        run_params(names, ["kalman.gain=1"])


def test_progress_is_one_line_per_item_when_stderr_is_not_a_terminal(tmp_path):
    """A piped or logged run keeps its progress: plain lines instead of a transient bar."""
    result = runner.invoke(app, ["import", str(trial_csv("a4")), str(trial_csv("c2")), "--out", str(tmp_path / "ds")])
    assert result.exit_code == 0, result.output
    lines = [line for line in result.stderr.splitlines() if re.search(r": \d+/2 \(\d+ s\)$", line)]
    assert [line.split(": ")[-1].split(" ")[0] for line in lines] == ["1/2", "2/2"], result.stderr


def _commands():
    """(name, callback) of every subcommand."""
    return [(c.name or c.callback.__name__, c.callback) for c in app.registered_commands]


def _required_inputs(callback, missing: str) -> list[str]:
    """The command line a command needs beyond its options with defaults: a missing path for each."""
    import inspect

    options = options_of(callback)
    needed = [name for name, p in inspect.signature(callback).parameters.items() if p.default in (p.empty, ...)]
    return [f"{options[name][0]}={missing}" if name in options else missing for name in needed]


NUMERIC_OPTIONS = [(name, option, kind is int) for name, callback in _commands()
                   for option, kind in options_of(callback).values() if kind in (int, float)]


def test_every_numeric_option_has_a_constraint():
    from contactbench.compare.options import option_constraints

    assert len(NUMERIC_OPTIONS) >= 20  # the walk finds the options (simulate alone has seven)
    unchecked = [(command, option) for command, option, _ in NUMERIC_OPTIONS if option not in option_constraints()]
    assert not unchecked, unchecked


@pytest.mark.parametrize("command, option, integer", NUMERIC_OPTIONS, ids=[f"{c} {o}" for c, o, _ in NUMERIC_OPTIONS])
def test_numeric_options_refuse_a_bad_value_in_one_line_naming_the_option(tmp_path, command, option, integer):
    """Below every option's range (all start at 0 or above) or not finite: one line ``--OPTION must ..., got V``,
    before the command reads or writes anything (its required inputs are missing paths)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from contactbench.compare.options import option_constraints

    required = _required_inputs(dict(_commands())[command], str(tmp_path / "missing"))
    bad = st.integers(max_value=-1) if integer else st.one_of(
        st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(max_value=-1e-9, allow_infinity=False))

    @settings(max_examples=4, deadline=None, derandomize=True)
    @given(value=bad)
    def check(value):
        assert option_constraints()[option](value)  # the table refuses it
        result = runner.invoke(app, [command, *required, f"{option}={value}"])
        lines = [line for line in result.output.splitlines() if line.strip()]
        assert result.exit_code == 2 and len(lines) == 1, (value, result.output)
        assert lines[0].startswith(f"compare: error: {option} must ") and f", got {value!r}" in lines[0], lines[0]

    check()
    assert list(tmp_path.iterdir()) == []


def test_bench_keeps_an_existing_json_file_before_any_work(tmp_path):
    kept = tmp_path / "bench.json"
    kept.write_text("[]")
    result = runner.invoke(app, ["bench", "-d", "momentum", "--json", str(kept)])
    assert result.exit_code == 2
    assert "bench.json: already exists (use --force to overwrite)" in result.output
    assert len(result.output.strip().splitlines()) == 1 and kept.read_text() == "[]"
