"""Contact isolation: the touched body named by least squares of J_c^T F against the residual."""

import json

import numpy as np
import pytest

from contactbench.compare import registry
from contactbench.compare.evaluate import evaluate, summarise
from contactbench.compare.metrics import isolation_metrics
from contactbench.data.recording import label_runs, touched_bodies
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


def test_touches_on_bodies_a_detector_cannot_name_are_counted_apart():
    from contactbench.compare.metrics import ContactCounts
    from contactbench.compare.results import RecordingScore

    y = np.r_[np.zeros(5), np.ones(10), np.zeros(5), np.ones(10), np.zeros(5), np.ones(10)].astype(int)
    truth = y * np.repeat([4, 6, 6], [15, 15, 15])  # touches on links 4, 6, 6
    named = np.where(y == 1, 6, -1)
    named[35:45] = -1  # the third touch is never named
    counts = isolation_metrics(y, truth, y, named, nameable=[5, 6, 7])
    assert counts.acc == 50.0 and counts.seen_acc == 100.0 and counts.unseen_touches == 1
    assert counts.summary()["isolation_unseen_touches"] == 1 and counts.unseen_confusion[4, 6] == 1
    every = isolation_metrics(y, truth, y, named)
    assert every.unseen_touches == 0 and every.seen_acc == every.acc
    # with labels that fold the hand into link 7, a head that names the hand can name link 7
    assert isolation_metrics(y, y * 7, y, named, hand=8, nameable=[8]).unseen_touches == 0
    score = RecordingScore("r", None, ContactCounts(), None, isolation=counts + every)
    again = RecordingScore.from_dict(json.loads(json.dumps(score.to_dict())), where="test").isolation
    assert again.unseen_touches == 1 and np.array_equal(again.unseen_confusion, counts.unseen_confusion)


def test_real_trials_are_isolated_better_than_the_naive_rule(real_trials):
    train = [real_trials[n] for n in ("a4", "b6", "c2", "d3", "f2")]
    test = [real_trials[n] for n in ("a5", "b8", "c3", "f3")]
    assert touched_bodies(test[0])[0].max() == 7 and touched_bodies(test[0])[1] == 8  # trial letter a = link 7
    summary = summarise(evaluate(registry.make("momentum-isolation"), test, train=train))
    isolation = summary["isolation"]["pooled"]
    # the highest joint above 8 sigma names the link of 46 % of the real touches (issue notes)
    assert isolation["isolation_acc_pct"] > 55, isolation
    assert summary["contact"]["pooled"]["event_recall_pct"] > 90


def test_a_network_learns_to_name_the_touched_link(real_trials):
    from contactbench.data.detector import stream
    from contactbench.testing import check_detector

    train = [real_trials[n] for n in ("a4", "b6", "c2", "d3", "f2")]
    test = [real_trials[n] for n in ("a5", "b8")]
    detector = registry.make("rt2dcnn", hop=2, max_epochs=15, isolate=True).fit(train)
    assert list(detector.link_classes_) == [2, 4, 5, 6, 7]
    decisions = detector.process(test[1])
    assert set(np.unique(decisions.link[decisions.contact])) <= {2, 4, 5, 6, 7}
    assert np.all(decisions.link[~decisions.contact] == -1)
    detector.reset(test[1].meta)
    streamed = stream(detector, test[1])
    assert np.allclose(streamed.score, decisions.score, rtol=0.0, atol=1e-5)
    # the streaming and batch passes agree to 1e-5, so a window scored within that of the 0.5 tie may
    # decide either way; every other decision (and the vote it enters) must be the same
    ties = np.flatnonzero(np.abs(decisions.score - 0.5) < 1e-5)
    reach = detector.vote * detector.hop
    differ = np.flatnonzero((streamed.contact != decisions.contact) | (streamed.link != decisions.link))
    assert all(np.any((ties <= i) & (ties > i - 2 * reach)) for i in differ), differ
    summary = summarise(evaluate(detector, test, train=train))
    assert summary["isolation"]["pooled"]["isolation_acc_pct"] >= 0  # scored (its size is for the benchmark)
    with pytest.raises(Exception, match="two bodies or more"):
        registry.make("rt2dcnn", max_epochs=1, isolate=True).fit([real_trials["a4"], real_trials["a5"]])
    check_detector(registry.make("lstm", hop=4, max_epochs=2, isolate=True))


def test_an_isolating_checkpoint_keeps_its_link_network(real_trials, tmp_path):
    from contactbench.learned.checkpoint import load_checkpoint, save_checkpoint

    train = [real_trials[n] for n in ("a4", "b6", "c2")]
    detector = registry.make("rt3dcnn", hop=4, max_epochs=2, isolate=True).fit(train)
    restored = load_checkpoint(save_checkpoint(detector, tmp_path / "iso.pt"))
    assert list(restored.link_classes_) == [5, 6, 7]
    assert restored.process(real_trials["b8"]).equals(detector.process(real_trials["b8"]))
    # a touch on link 4 (trial d3) is one it cannot name: scored apart from those on links 5-7
    from contactbench.compare.evaluate import score_recording, summarise
    from contactbench.compare.localisation import nameable_bodies

    assert nameable_bodies(restored) == (5, 6, 7) and nameable_bodies(registry.make("momentum-isolation")) is None
    summary = summarise([score_recording(real_trials[n], restored.process(real_trials[n]),
                                         nameable=nameable_bodies(restored)) for n in ("b8", "d3")])
    isolation = summary["isolation"]["pooled"]
    d3_touches = len(label_runs(real_trials["d3"].contact.astype(np.int8), value=1))
    assert isolation["isolation_unseen_touches"] == d3_touches > 0
    # a head that names nothing in a recording is scored there too: its touches count as not named
    from contactbench.data.detector import Decisions

    n = real_trials["b8"].n_samples
    silent = Decisions(contact=np.zeros(n, bool), gesture=np.full(n, -1), score=np.zeros(n), link=np.full(n, -1))
    missed = score_recording(real_trials["b8"], silent, nameable=(5, 6, 7)).isolation
    assert missed.events_missed.sum() == len(label_runs(real_trials["b8"].contact.astype(np.int8), value=1))
    assert score_recording(real_trials["b8"], silent).isolation is None  # no head: nothing to score
    b8 = real_trials["b8"]
    decisions = restored.process(b8)
    alone = isolation_metrics(b8.contact, touched_bodies(b8)[0], decisions.contact, decisions.link, hand=8)
    assert isolation["isolation_seen_acc_pct"] == pytest.approx(alone.acc, nan_ok=True)  # NaN: none detected


def test_an_isolating_checkpoint_kept_before_link_training_keeps_its_twin(real_trials, tmp_path):
    import torch

    from contactbench.learned.checkpoint import load_checkpoint, save_checkpoint

    train = [real_trials[n] for n in ("a4", "b6", "c2")]
    detector = registry.make("rt2dcnn", hop=4, max_epochs=2, isolate=True, link_training="twin").fit(train)
    path = save_checkpoint(detector, tmp_path / "kept.pt")
    content = torch.load(path, weights_only=True)
    del content["params"]["link_training"]  # as written before the option
    torch.save(content, path)
    restored = load_checkpoint(path)
    assert restored.link_training == "twin"
    assert restored.with_contact_threshold(1e-9).process(real_trials["b8"]).equals(
        detector.with_contact_threshold(1e-9).process(real_trials["b8"]))


def test_balanced_class_weights_reach_the_link_head(real_trials):
    # same seed and windows: the link head's first-epoch loss differs only if its classes are weighted
    train = [real_trials[n] for n in ("a4", "b6", "c2")]
    plain, balanced = (registry.make("rt2dcnn", hop=2, max_epochs=1, isolate=True, class_weight=weights,
                                     link_training="twin").fit(train) for weights in (None, "balanced"))
    assert len(plain.link_classes_) >= 2
    first = [d.link_training_report_.train_loss[0] for d in (plain, balanced)]
    assert first[0] != first[1]
    again = registry.make("rt2dcnn", hop=2, max_epochs=1, isolate=True, link_training="twin").fit(train)
    assert again.link_training_report_.train_loss[0] == first[0]  # unweighted: the same loss again
    # trained for the body, the head weighs its classes whatever the classifier's class_weight
    body = [registry.make("rt2dcnn", hop=2, max_epochs=1, isolate=True, class_weight=weights).fit(train)
            for weights in (None, "balanced")]
    assert body[0].link_training_report_.train_loss[0] == body[1].link_training_report_.train_loss[0]


def test_the_link_head_keeps_every_body_it_names_in_training(real_trials):
    # nine trials, link 4 touched in d3 alone: holding d3 out to validate (as the classifier's split does) left
    # link 4 without a training touch and stopped the head at its first epoch, naming one or two bodies for all
    train = [real_trials[n] for n in ("a5", "b6", "b8", "c12", "c2", "c3", "d3", "f2", "f3")]  # a4's fold
    detector = registry.make("rt2dcnn", hop=4, max_epochs=3, isolate=True).fit(train)
    assert list(detector.link_classes_) == [2, 4, 5, 6, 7]
    report = detector.link_training_report_
    assert report.validation_recordings == [] and report.epochs == report.best_epoch == 3
    assert detector.validation_recordings  # the classifier still validates as the paper
    twin = registry.make("rt2dcnn", hop=4, max_epochs=3, isolate=True, link_training="twin").fit(train)
    assert "d3" in twin.link_training_report_.validation_recordings


def test_a_static_offset_does_not_change_the_named_body(real_trials):
    # a recording's static level (gravity in tau_J, sensor offsets in tau_ext) says which recording, not where
    # it was touched: the head trained for the body reads each recording with its level removed
    train = [real_trials[n] for n in ("a4", "b6", "c2", "d3", "f2")]
    test = real_trials["b8"]
    shift = np.linspace(-3.0, 3.0, test.n_joints)  # N m, per joint
    shifted = test.replace(tau_J=test.tau_J + shift, tau_ext=test.tau_ext + shift)
    for training, same in (("body", True), ("twin", False)):
        detector = registry.make("rt2dcnn", hop=2, max_epochs=5, isolate=True, link_training=training).fit(train)
        detector.with_contact_threshold(1e-9)  # every window a touch: the head names a body at every decision
        named = [detector.process(r) for r in (test, shifted)]
        both = named[0].contact & named[1].contact
        assert both.sum() > test.n_samples / 2
        assert np.array_equal(named[0].link[both], named[1].link[both]) == same, training


@pytest.mark.parametrize("choice, resolution, noise", [("refined", "uniform", "running"),
                                                       ("margin", "uniform", "running"), ("line", "noise", "running"),
                                                       ("line", "uniform", "training")])
def test_the_surface_localiser_names_the_same_bodies_streaming_and_in_batch(real_trials, choice, resolution, noise):
    from contactbench.data.detector import stream

    detector = registry.make("momentum-isolation", localiser__choice=choice, localiser__resolution=resolution,
                             localiser__noise=noise)
    detector.fit([real_trials[n] for n in ("a4", "c2", "d3")])
    assert detector.margin_ is not None
    test = real_trials["c3"]
    decisions = detector.process(test)
    detector.reset(test.meta)
    streamed = stream(detector, test)
    assert np.array_equal(streamed.contact, decisions.contact)
    assert np.array_equal(streamed.link, decisions.link) and (decisions.link > 0).any()


def test_a_model_kept_before_the_line_choice_keeps_its_per_sample_margin(real_trials, tmp_path):
    from contactbench.compare.models import load_model, save_model

    detector = registry.make("momentum-isolation").fit([real_trials["a4"], real_trials["d3"]])
    path = save_model("momentum-isolation", detector, tmp_path / "now.json")
    assert load_model(path)[1].leaf_params()["localiser__choice"] == "refined"
    content = json.loads(path.read_text())
    for name in ("choice", "rule", "seeds", "noise"):  # as written before the parameters existed
        del content["params"][f"localiser__{name}"]
    (tmp_path / "before.json").write_text(json.dumps(content))
    _, before = load_model(tmp_path / "before.json")
    assert before.leaf_params()["localiser__choice"] == "margin" and before.margin_ == detector.margin_
    assert before.leaf_params()["localiser__noise"] == "training"
    assert before.leaf_params()["localiser__rule"] == "nearest"
    # a resealed file whose margin is not a number >= 0 is refused in one line naming it
    import hashlib

    from contactbench.data.errors import FormatError

    content["state"]["margin_"] = -1.0
    content["state_sha256"] = hashlib.sha256(json.dumps(content["state"], sort_keys=True).encode()).hexdigest()
    (tmp_path / "bad.json").write_text(json.dumps(content))
    with pytest.raises(FormatError, match="margin_ must be a finite number"):
        load_model(tmp_path / "bad.json")


def test_the_fits_weigh_the_joints_by_the_recordings_own_rest_noise(real_trials):
    # joint 5's rest noise is 0.25 Nm pooled over these training trials but 0.006 Nm on c12: the running noise
    # follows the recording, and an event keeps the level it started at
    detector = registry.make("momentum-isolation").fit([real_trials[n] for n in ("a4", "b6", "c2", "d3")])
    test = real_trials["c12"]
    contact = detector.contact_.process(test)
    tracker = detector._tracker(test.meta)
    pooled = detector.contact_.rule_.noise_std_
    levels = []
    for k, link in detector._walk(tracker, test, contact):
        if link >= 0:
            assert np.array_equal(tracker.localiser._sigma, tracker.sigma)  # weighed at rest, not mid-event
            if not levels or k - levels[-1][0] > 1:
                levels.append((k, tracker.sigma.copy()))
            else:
                assert np.array_equal(levels[-1][1], tracker.sigma)
                levels[-1] = (k, tracker.sigma.copy())
    free = ~np.asarray(contact.contact, bool)
    free[:detector.contact_.bias_slices(test.t)[1]] = False
    own = contact.diagnostics["residual"][free].std(axis=0)
    last = levels[-1][1]
    assert pooled[4] > 10 * own[4] and last[4] < 2 * own[4] and last[4] > own[4] / 2
    assert np.all(np.abs(np.log(last / own)) < np.log(2.0))
    assert levels[0][1][4] < pooled[4] / 5  # the first touch comes after about a second of rest: enough


def test_the_running_noise_learns_a_block_as_sample_by_sample():
    from contactbench.observers.localisation import RunningNoise

    rng = np.random.default_rng(3)
    prior = np.array([0.2, 0.02])
    rests = rng.normal(0.0, [0.01, 0.05], size=(4000, 2))
    blocks, samples = RunningNoise(prior, 200.0), RunningNoise(prior, 200.0)
    assert np.array_equal(blocks.sigma_, prior) and blocks.rests_ == 0.0
    blocks.update(rests[:1500]).update(rests[1500:])
    for row in rests:
        samples.update(row)
    assert np.array_equal(blocks.sigma_, samples.sigma_)
    assert blocks.rests_ == pytest.approx(2000.0 * (1.0 - np.exp(-2.0)), rel=1e-3)  # 10 s at 200 Hz remembered
    assert np.allclose(blocks.sigma_, [0.01, 0.05], rtol=0.1)  # the rests' own noise, both below and above prior
    early = RunningNoise(prior, 200.0).update(rests[:5]).sigma_  # a few samples: still near the prior on log scale
    assert np.all(np.abs(np.log(early / prior)) < np.abs(np.log(blocks.sigma_ / prior)))


def test_the_margin_is_fitted_on_recordings_with_and_without_the_hand(real_trials):
    import dataclasses

    bare = real_trials["f2"]
    bare = dataclasses.replace(bare, meta=dataclasses.replace(bare.meta, hand=False, name="f2-nohand"))
    train = [real_trials["c2"], real_trials["d3"], bare]
    margins = [registry.make("momentum-isolation").fit(order).margin_ for order in (train, train[::-1])]
    assert np.isfinite(margins[0]) and margins[0] >= 0 and margins[0] == margins[1]  # the body columns aligned
