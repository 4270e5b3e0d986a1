import json
import subprocess
import sys

from typer.testing import CliRunner

from compare.cli import app
from conftest import REPO, trial_csv

runner = CliRunner()


def test_help_is_light():
    """`compare --help` must not import torch, Pinocchio, matplotlib or pandas."""
    code = (
        "import sys; from compare.cli import app\n"
        "try:\n    app(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('torch', 'pinocchio', 'matplotlib', 'pandas', 'scipy') if m in sys.modules]\n"
        "assert not heavy, heavy"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_import_inspect_score(tmp_path):
    out = tmp_path / "ds"
    result = runner.invoke(app, ["import", str(trial_csv("a4")), str(trial_csv("c2")), str(trial_csv("d3")), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "dataset.json").is_file()

    result = runner.invoke(app, ["inspect", str(out / "a4.mcap")])
    assert result.exit_code == 0, result.output
    assert "contact events  15" in result.output and "/contactbench/labels  3148 messages" in result.output
    assert "200.0 Hz" in result.output

    report = tmp_path / "score.json"
    result = runner.invoke(app, ["score", "franka-threshold", "--data", str(out), "--leave-one-out", "--json", str(report)])
    assert result.exit_code == 0, result.output
    content = json.loads(report.read_text())
    assert set(content["recordings"]) == {"a4", "c2", "d3"}
    assert content["summary"]["contact"]["pooled"]["acc_pct"] > 95


def test_list_shows_the_baseline():
    result = runner.invoke(app, ["list"])
    assert result.exit_code == 0 and "franka-threshold" in result.output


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
