"""Paired decisions: bootstrap of per-recording differences, Wilcoxon, Holm, representatives, the answer text."""

import math

import numpy as np
import pytest
from scipy.stats import wilcoxon

from contactbench.compare.statistics import (
    comparison_sentence,
    holm,
    paired_bootstrap,
    paired_comparison,
    representatives,
    wilcoxon_p,
)

DFR = ("dfr_pct", "DFR", "lower", "points")
ACC = ("acc_pct", "ACC", "higher", "points")


def test_holm_steps_down_and_stays_monotone():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.001]) == pytest.approx([0.5, 0.002])
    adjusted = holm([0.2, float("nan"), 0.01])
    assert adjusted[0] == pytest.approx(0.2) and math.isnan(adjusted[1]) and adjusted[2] == pytest.approx(0.02)


def test_wilcoxon_and_paired_bootstrap_on_constructed_differences():
    d = np.array([1.0, 2.0, 1.5, 0.8, 1.2, 2.5, 1.1, 0.9])
    assert wilcoxon_p(d) == pytest.approx(wilcoxon(d).pvalue) and wilcoxon_p(d) < 0.05
    assert wilcoxon_p(np.zeros(5)) == 1.0 and math.isnan(wilcoxon_p([]))
    mean, (low, high) = paired_bootstrap(d, seed=3)
    assert mean == pytest.approx(d.mean()) and d.min() <= low < mean < high <= d.max()
    assert paired_bootstrap(d, seed=3) == paired_bootstrap(d, seed=3)  # seeded


def test_paired_comparison_separates_a_consistent_difference_and_not_noise():
    names = [f"r{i}" for i in range(8)]
    rng = np.random.default_rng(0)
    base = rng.uniform(5, 15, 8)
    a = {"dfr_pct": dict(zip(names, base - 2.0 - rng.uniform(0, 0.5, 8))), "acc_pct": dict(zip(names, base))}
    b = {"dfr_pct": dict(zip(names, base)), "acc_pct": dict(zip(names, base + rng.normal(0, 1, 8)))}
    dfr, acc = paired_comparison(a, b, [DFR, ACC], seed=0)
    assert dfr["n"] == 8 and dfr["difference"] < -2 and dfr["interval95"][1] < 0
    assert [dfr["p_holm"], acc["p_holm"]] == pytest.approx(holm([dfr["p"], acc["p"]]))
    assert dfr["separated"] and dfr["winner"] == "a"  # lower DFR is better: a wins
    assert not acc["separated"]
    sentence = comparison_sentence("momentum-band", "stft2dcnn", dfr, "at FAR 1 %")
    low, high = -dfr["interval95"][1], -dfr["interval95"][0]
    assert sentence.startswith(f"momentum-band's DFR is {-dfr['difference']:.2f} [{low:.2f}, {high:.2f}] points "
                               "lower than stft2dcnn's at FAR 1 %")
    assert ": separated" in sentence


def test_overlapping_marginal_intervals_can_still_be_a_paired_difference():
    """Recordings differ far more from each other than the two detectors do: paired, the difference shows."""
    names = [f"r{i}" for i in range(10)]
    level = np.linspace(0, 40, 10)  # recording difficulty spans 40 points
    a = {"dfr_pct": dict(zip(names, level + 1.0))}
    b = {"dfr_pct": dict(zip(names, level + 2.0 + np.linspace(-0.1, 0.1, 10)))}
    [entry] = paired_comparison(a, b, [DFR], seed=1)
    assert entry["separated"] and entry["interval95"][1] < 0


def _row(name, family, far, dfr, degenerate=None):
    return {"detector": name, "family": family, "figures": {}, "degenerate": degenerate,
            "operating": {"fold": {"far_pct": far, "dfr_pct": dfr, "dd_ms": 50.0}}}


def test_representatives_are_chosen_on_training_figures_only():
    rows = [_row("a", "model-based", 0.9, 5.0), _row("b", "model-based", 1.5, 1.0),  # b misses the target
            _row("c", "learned", 0.5, 3.0), _row("d", "learned", 0.8, 2.0), _row("e", "learned", 0.1, 0.0, "never on")]
    chosen = representatives(rows, target_far=1.0)
    assert chosen["model-based"]["detector"] == "a" and chosen["learned"]["detector"] == "d"
    for row in rows:  # test-side figures play no part
        row["figures"] = {"dfr_pct": 0.0 if row["detector"] in ("b", "c") else 50.0}
    assert representatives(rows, target_far=1.0) == chosen
    assert representatives([{**r, "operating": {}} for r in rows], target_far=1.0) == {}
    with pytest.raises(ValueError):
        representatives(rows, 1.0, criterion="acc")
