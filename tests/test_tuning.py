import tomllib

import pytest
from conftest import trial_csv
from typer.testing import CliRunner

from contactbench.compare import registry
from contactbench.compare.cli import app
from contactbench.compare.evaluate import evaluate, summarise
from contactbench.compare.tuning import SweepPoint, choose, sweep, tune, write_config

TRAIN = ("a4", "b6", "c2", "d3", "f2")
TEST = ("a5", "b8", "c3", "c12", "f3")


def test_sweep_trades_false_alarms_for_failures(real_trials):
    points = sweep(registry.make("momentum"), [real_trials[n] for n in TRAIN], scales=(0.4, 1.0, 3.0))
    far = [p.far for p in points]
    delay = [p.dd for p in points]
    missed = [p.missed_onsets for p in points]
    # DFR need not be monotone (a late onset is forgiven within A), delays and misses are
    assert far[0] > far[1] >= far[2] and delay[0] < delay[1] < delay[2] and missed[0] <= missed[2]


def test_choose_by_target_and_by_accuracy():
    points = [
        SweepPoint(s, acc, dfr, far, dd, 0, 0.0)
        for s, acc, dfr, far, dd in (
            (0.5, 90.0, 0.0, 8.0, 20.0),
            (1.0, 97.0, 1.0, 0.8, 40.0),
            (2.0, 98.0, 1.0, 0.1, 60.0),
            (4.0, 95.0, 9.0, 0.0, 90.0),
        )
    ]
    chosen, why = choose(points, target_far=1.0)
    assert chosen.scale == 1.0 and "FAR <= 1.0" in why  # lowest DFR, then the shorter delay
    assert choose(points, target_far=0.05)[0].scale == 4.0
    assert choose(points, maximize="acc")[0].scale == 2.0
    assert "no scale" in choose(points, target_far=-1.0)[1]


def test_tuned_momentum_on_held_out_real_trials(real_trials, tmp_path):
    """Tuned on five real trials, scored on the five others: ACC >= 98 %, DFR <= 5 % (A = 150 ms)."""
    train = [real_trials[n] for n in TRAIN]
    result = tune("momentum", registry.make("momentum"), train, target_far=1.0)
    assert result.chosen.far <= 1.0 and result.trained_on == TRAIN
    path = tmp_path / "tuned.toml"
    write_config(result, path)
    content = tomllib.loads(path.read_text())
    assert content["detector"] == "momentum" and content["params"]["threshold_scale"] == result.chosen.scale
    detector = registry.make("momentum", **content["params"])
    pooled = summarise(evaluate(detector, [real_trials[n] for n in TEST], train=train))["contact"]["pooled"]
    assert pooled["acc_pct"] >= 98.0 and pooled["dfr_pct"] <= 5.0, pooled


def test_tune_and_score_from_the_command_line(tmp_path):
    runner = CliRunner()
    data = tmp_path / "train"
    assert runner.invoke(app, ["import", *(str(trial_csv(n)) for n in ("a4", "c2")), "--out", str(data)]).exit_code == 0
    out = tmp_path / "direct.toml"
    result = runner.invoke(app, ["tune", "direct", "--data", str(data), "--out", str(out), "--target-far", "2"])
    assert result.exit_code == 0, result.output
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = runner.invoke(app, ["tune", "direct", "--data", str(data), "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output
    held_out = tmp_path / "test"
    runner.invoke(app, ["import", str(trial_csv("b8")), "--out", str(held_out)])
    scored = runner.invoke(
        app, ["score", "direct", "--train", str(data), "--data", str(held_out), "--config", str(out)]
    )
    assert scored.exit_code == 0 and "b8" in scored.output
    wrong = runner.invoke(
        app, ["score", "momentum", "--train", str(data), "--data", str(held_out), "--config", str(out)]
    )
    assert wrong.exit_code == 2 and "configures detector 'direct'" in wrong.output
    same = runner.invoke(app, ["tune", "direct", "--data", str(data), "--out", str(out), "--plot", str(out),
                               "--force"])
    assert same.exit_code == 2 and "the same file as --out" in same.output
    unnamed = tmp_path / "unnamed.toml"
    unnamed.write_text("[params]\nthreshold_scale = 2.0\n")
    run = runner.invoke(app, ["run", "--detectors", "direct", "--train", str(data), "--test", str(held_out),
                              "--config", str(unnamed),
                              "--out", str(tmp_path / "run")])
    assert run.exit_code == 2 and "no top-level `detector" in run.output and "None" not in run.output


def test_files_written_together_are_replaced_together(tmp_path):
    """`atomic_outputs`: a failure while writing the second file leaves the first one's old content."""
    from contactbench.data.atomic import atomic_outputs

    first, second = tmp_path / "a.toml", tmp_path / "a.png"
    first.write_text("old config")
    second.write_text("old figure")
    with pytest.raises(RuntimeError), atomic_outputs([first, second], force=True) as (tmp_a, tmp_b):
        tmp_a.write_text("new config")
        raise RuntimeError("the figure could not be written")
    assert first.read_text() == "old config" and second.read_text() == "old figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "a.toml"]  # no temporary left
    with atomic_outputs([first, second], force=True) as (tmp_a, tmp_b):
        tmp_a.write_text("new config")
        tmp_b.write_text("new figure")
    assert first.read_text() == "new config" and second.read_text() == "new figure"


def test_detectors_without_a_scale_cannot_be_tuned(real_trials):
    from contactbench.data.errors import DetectorError

    class Fixed:
        def get_params(self, deep=True):
            return {}

    with pytest.raises(DetectorError, match="no threshold_scale"):
        sweep(Fixed(), [real_trials["a4"]])


def test_the_reused_estimate_is_chosen_by_tag_and_equals_refitting_per_scale(real_trials):
    """Detectors tagged ``reusable_estimate`` decide every scale from one estimate; that equals a refit."""
    import numpy as np

    from contactbench.compare.tuning import scale_decider

    fit_on, recordings = [real_trials["a4"].slice(0, 1500)], [real_trials["c2"].slice(0, 1500)]
    tagged = {name for name in registry.names() if registry.entry(name).load().get_tag("reusable_estimate")}
    assert {"momentum", "kalman", "energy", "momentum-cusum"} <= tagged
    assert not tagged & {"momentum-gestures", "franka-threshold", "stft2dcnn", "knn"}
    model = registry.make("momentum").fit(fit_on)
    reused = scale_decider(model, recordings, fit_on=fit_on)

    class Untagged(type(model)):
        _tags = {"reusable_estimate": False}

    refitted = scale_decider(Untagged(**model.get_params(deep=False)).fit(fit_on), recordings, fit_on=fit_on)
    for scale in (0.5, 1.0, 2.0):
        for a, b in zip(reused(scale), refitted(scale)):
            np.testing.assert_array_equal(a, b)
