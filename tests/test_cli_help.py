"""The CLI reads as written: help text survives the formatter, flags show no value, mistakes get a hint."""

import re

import pytest
from typer.testing import CliRunner

from contactbench.compare.cli import app

runner = CliRunner()
COMMANDS = [command.name or command.callback.__name__ for command in app.registered_commands]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_flags_without_a_value(command):
    result = runner.invoke(app, [command, "--help"], terminal_width=120)
    assert result.exit_code == 0, result.output
    assert "<bool>" not in result.output, result.output
    assert re.search(r"^\s+--help\s+Show this message and exit\.$", result.output, flags=re.M)


def test_help_keeps_bracketed_words():
    """`--config`'s help names the TOML table it reads, `[params]`, which a markup formatter would eat."""
    for command in ("score", "tune", "fit"):
        result = runner.invoke(app, [command, "--help"], terminal_width=120)
        assert re.search(r"--config <path>\s+TOML file with \[params\]", result.output), result.output


def test_an_unknown_detector_gets_a_suggestion():
    result = runner.invoke(app, ["list", "--params", "momentun"])
    assert result.exit_code == 2
    assert "unknown detector 'momentun'; did you mean 'momentum'" in result.output
    result = runner.invoke(app, ["list", "--params", "xyzzy"])
    assert result.exit_code == 2 and "did you mean" not in result.output and "known: franka-threshold" in result.output


def test_a_learned_detector_names_every_problem_of_its_recordings_at_once(real_trials, tmp_path):
    """Unlabelled training recordings at 1 kHz: the rate and the missing labels in one line, before any work."""
    import dataclasses

    from contactbench.data.mcap_io import write_mcap

    for name in ("a4", "b6"):
        trial = real_trials[name].slice(0, 400)
        fast = trial.replace(t=trial.t / 5, contact=None, gesture=None, meta=dataclasses.replace(trial.meta, fs=1000.0))
        write_mcap(fast, tmp_path / f"{name}.mcap")
    write_mcap(real_trials["c2"].slice(0, 400), tmp_path / "c2.mcap")
    result = runner.invoke(app, ["score", "stft2dcnn", "--train", str(tmp_path / "a4.mcap"), "--train",
                                 str(tmp_path / "b6.mcap"), "--data", str(tmp_path / "c2.mcap")])
    assert result.exit_code == 2, result.output
    [line] = [x for x in result.output.splitlines() if x.startswith("compare: error:")]
    assert "--train: a4, b6 at 1000.0 Hz, NetworkDetector expects 200 Hz" in line
    assert "--train: a4, b6 without labels" in line
    assert "--data" not in line  # c2 is labelled and at 200 Hz
