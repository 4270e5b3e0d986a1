"""Contact isolation: the touched body named by least squares of J_c^T F against the residual."""

import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.compare.evaluate import evaluate, summarize, true_links
from contactbench.compare.metrics import isolation_metrics
from contactbench.data.robot import RobotModel
from contactbench.data.robots import PANDA
from contactbench.data.sim import SimulationConfig, gesture_scenario, simulate, touch_sites
from contactbench.observers.isolation import ContactIsolator


@pytest.mark.parametrize("link", [2, 4, 6, 8])
def test_the_true_torque_of_a_push_names_its_link(link):
    nominal = RobotModel.for_robot("panda")
    site = touch_sites(PANDA, (link,))[0]
    own = min(link, 7) - 1
    best = None
    for side in ("front", "left", "up"):  # the side whose push turns the touched body's own joint most
        rng = np.random.default_rng(link)
        scenario = gesture_scenario("push", PANDA, "1", rng, [("P", site, side)])
        rec = simulate(scenario, PANDA, nominal, nominal, SimulationConfig.ideal(), rng)
        if best is None or np.abs(rec.truth.tau_ext[:, own]).max() > np.abs(best.truth.tau_ext[:, own]).max():
            best = rec
    rec = best
    k = int(np.argmax(np.abs(rec.truth.tau_ext).sum(axis=1)))
    isolator = ContactIsolator().reset(nominal, PANDA)
    named = isolator.isolate(rec.q[k], rec.truth.tau_ext[k], np.full(7, 0.005))  # noise-free truth
    # the hand and link 7 are one rigid body: either name is right for a hand touch
    assert named == link or (link == 8 and named == 7), (link, named, isolator.errors_.round(1))
    assert np.linalg.norm(isolator.force_) > 1.0  # it also recovers a force of the touch's size (N)


def test_naming_the_hand_counts_as_link_7_when_labels_do_not_tell_them_apart():
    y = np.r_[np.zeros(5), np.ones(10), np.zeros(5), np.ones(10)].astype(int)
    truth = y * 7
    named = np.where(y == 1, 8, -1)
    named[20:30] = -1  # the second touch: detected but never named
    p = y.copy()
    assert isolation_metrics(y, truth, p, named).acc == 0.0
    merged = isolation_metrics(y, truth, p, named, hand=8)
    assert merged.acc == 100.0 and merged.confusion[7, 7] == 1 and merged.events_missed[7] == 1


def test_real_trials_are_isolated_better_than_the_naive_rule(real_trials):
    train = [real_trials[n] for n in ("a4", "b6", "c2", "d3", "f2")]
    test = [real_trials[n] for n in ("a5", "b8", "c3", "f3")]
    assert true_links(test[0])[0].max() == 7 and true_links(test[0])[1] == 8  # trial letter a = link 7
    summary = summarize(evaluate(registry.make("momentum-isolation"), test, train=train))
    isolation = summary["isolation"]["pooled"]
    # the highest joint above 8 sigma names the link of 46 % of the real touches (issue notes)
    assert isolation["isolation_acc_pct"] > 55, isolation
    assert summary["contact"]["pooled"]["event_recall_pct"] > 90
