"""The learned school: the paper's networks, training, checkpoints, binary mode, voting."""

import copy
import dataclasses

import numpy as np
import pytest
import torch
from conftest import static_sim

from contactbench.compare import registry
from contactbench.compare.evaluate import evaluate, summarise
from contactbench.data.errors import DetectorError, OutputExistsError
from contactbench.learned.checkpoint import load_checkpoint, save_checkpoint
from contactbench.learned.models import ARCHITECTURES, PAPER_PARAMETERS, build_network, count_parameters
from contactbench.learned.training import split_by_recording, split_random_windows
from contactbench.learned.windowed import vote
from contactbench.representations.spectral import REPRESENTATIONS, shapes
from contactbench.representations.windows import windows


@pytest.fixture(scope="module")
def small_sim():
    """Pose 1, seed 3: 3 recordings of 6 touches per gesture; the -03 ones are the test side."""
    return static_sim(3)


@pytest.mark.parametrize("name", list(ARCHITECTURES))
def test_parameter_counts_and_output_shapes(name):
    net = build_network(name, 4, 7)
    if name in PAPER_PARAMETERS:
        assert count_parameters(net) == PAPER_PARAMETERS[name]
    x = torch.zeros((5, *shapes(7)[ARCHITECTURES[name].representation]))
    assert tuple(net(x).shape) == (5, 4)
    assert tuple(build_network(name, 2, 7)(x[:1]).shape) == (1, 2)


@pytest.mark.parametrize("name", [n for n in ARCHITECTURES if n != "lstm"])
def test_fast_paths_equal_the_plain_conv3d(name):
    torch.manual_seed(0)
    net = build_network(name, 4, 7).eval()
    windows = np.random.default_rng(1).normal(size=(16, 28, 28))
    x = torch.from_numpy(REPRESENTATIONS[ARCHITECTURES[name].representation](windows).astype(np.float32))
    with torch.no_grad():
        plain = net.plain_forward(x)
        assert torch.allclose(net(x), plain, atol=1e-5)  # batch path (Hankel for STT)
        assert torch.allclose(torch.cat([net(x[i:i + 1]) for i in range(16)]), plain, atol=1e-5)  # batch-1 path


@pytest.mark.parametrize("name", [n for n in ARCHITECTURES if n != "lstm"])
def test_training_gradients_equal_the_plain_conv3d(name):
    """The fast paths train as the textbook network: the same gradients."""
    torch.manual_seed(0)
    net = build_network(name, 4, 7)
    windows = np.random.default_rng(3).normal(size=(64, 28, 28))
    x = torch.from_numpy(REPRESENTATIONS[ARCHITECTURES[name].representation](windows).astype(np.float32))
    target = torch.arange(64) % 4
    grads = []
    for forward in (net, net.plain_forward):
        net.zero_grad()
        torch.nn.functional.cross_entropy(forward(x), target).backward()
        grads.append([p.grad.clone() for p in net.parameters()])
    for fast, plain in zip(*grads):
        assert torch.allclose(fast, plain, atol=1e-6, rtol=1e-4)


def _conv_layer_shapes():
    """(network, layer, input shape at batch 64, weight shape) of every Conv3d of the STFT and RT networks."""
    cases = []
    for name, arch in ARCHITECTURES.items():
        if arch.is_lstm or arch.representation not in ("stft", "rt"):
            continue
        net = build_network(name, 4, 7)
        h = torch.zeros((64, 1, *shapes(7)[arch.representation]))
        for k, conv in enumerate(net.convs):
            cases.append((name, k, tuple(h.shape), tuple(conv.weight.shape)))
            h = conv(h)
    return cases


@pytest.mark.parametrize(("name", "layer", "x_shape", "w_shape"), _conv_layer_shapes())
def test_depth_slices_as_channels_equal_conv3d_and_its_gradients(name, layer, x_shape, w_shape):
    """The Conv2d lowering of each network's Conv3d layers: output, input and weight gradients equal
    torch's conv3d at the layer's exact training shape (float32 rounding: 1e-5 of the largest value)."""
    from contactbench.learned.networks import _conv3d_as_2d

    generator = torch.Generator().manual_seed(layer)
    x = torch.randn(x_shape, generator=generator, requires_grad=True)
    conv = torch.nn.Conv3d(w_shape[1], w_shape[0], kernel_size=w_shape[2:])
    upstream = torch.randn(torch.nn.functional.conv3d(x, conv.weight, conv.bias).shape, generator=generator)
    results = []
    for forward in (lambda: _conv3d_as_2d(x, conv), lambda: conv(x)):
        y = forward()
        results.append((y.detach(), *torch.autograd.grad(y, (x, conv.weight, conv.bias), upstream)))
    for lowered, textbook in zip(*results):
        assert lowered.shape == textbook.shape
        assert (lowered - textbook).abs().max() <= 1e-5 * textbook.abs().max()


@pytest.mark.parametrize("name", [n for n, a in ARCHITECTURES.items() if a.representation in ("stft", "rt")])
def test_training_with_the_lowering_follows_the_textbook_network(name):
    """Two epochs of `train_network` (random windows, six recordings, one held out) through the network's
    own layers and through the textbook Conv3d ones: the same loss curves to 1e-4 relative, the same weights."""
    from contactbench.learned.training import TrainingConfig, train_network

    rng = np.random.default_rng(5)
    X = rng.normal(size=(128, *shapes(7)[ARCHITECTURES[name].representation])).astype(np.float32)
    y, groups = rng.integers(0, 4, size=128), (np.arange(128) % 6).astype(str)
    runs = []
    for textbook in (False, True):
        torch.manual_seed(0)
        net = build_network(name, 4, 7)
        if textbook:
            net.forward = net.plain_forward
        report = train_network(net, X, y, groups, TrainingConfig(max_epochs=2, patience=5))
        runs.append((np.array(report.train_loss + report.validation_loss), net.state_dict()))
    (fast, fast_state), (plain, plain_state) = runs
    np.testing.assert_allclose(fast, plain, rtol=1e-4)
    for key in plain_state:
        assert torch.allclose(fast_state[key], plain_state[key], rtol=1e-3, atol=1e-5)


@pytest.mark.parametrize("name", [n for n in ARCHITECTURES if n != "lstm"])
def test_hop_one_streaming_equals_the_whole_window(name):
    """Each new slice through StreamingConv, and one sliding pass over the whole signal, give the
    logits of every window."""
    from contactbench.learned.networks import StreamingConv
    from contactbench.learned.streaming import STREAMING_TIME_AXIS
    from contactbench.representations.spectral import NPERSEG, newest_slice

    torch.manual_seed(0)
    net = build_network(name, 4, 7).eval()
    representation = ARCHITECTURES[name].representation
    signal = np.random.default_rng(2).normal(size=(28, 90))
    streamer = StreamingConv(net, STREAMING_TIME_AXIS[representation])
    whole = [REPRESENTATIONS[representation](signal[None, :, end - 28:end]).astype(np.float32) for end in range(28, 91)]
    streamed = [streamer.start(torch.from_numpy(whole[0]))]
    for end in range(29, 91):
        column = newest_slice(representation, signal[:, end - NPERSEG:end]).astype(np.float32)[None]
        streamed.append(streamer.push(torch.from_numpy(column)))
    with torch.no_grad():
        reference = torch.cat([net(torch.from_numpy(window)) for window in whole])
    assert torch.allclose(torch.cat(streamed), reference, atol=1e-5)
    # the batch counterpart: one pass over the whole time axis, a sliding max per window
    axis = STREAMING_TIME_AXIS[representation]
    if net.hankel:
        sequence, frames = signal[None].astype(np.float32), 28
    else:
        sequence = REPRESENTATIONS[representation](signal[None]).astype(np.float32)
        frames = sequence.shape[axis - 1] - len(whole) + 1
    sliding = net.sliding_logits(torch.from_numpy(np.ascontiguousarray(sequence)), axis, frames)
    assert sliding.shape == reference.shape and torch.allclose(sliding, reference, atol=1e-5)


def test_compiled_lstm_equals_the_torch_module():
    from contactbench.learned.kernels import lstm_logits

    torch.manual_seed(4)
    net = build_network("lstm", 4, 7).eval()
    x = np.random.default_rng(5).normal(size=(3, 7, 112)).astype(np.float32)
    state = {k: v.double().numpy() for k, v in net.lstm.state_dict().items()}
    weights = (state["weight_ih_l0"], state["weight_hh_l0"], state["bias_ih_l0"] + state["bias_hh_l0"],
               net.fc.weight.detach().double().numpy(), net.fc.bias.detach().double().numpy())
    with torch.no_grad():
        expected = net(torch.from_numpy(x)).numpy()
    for window, want in zip(x, expected):
        out = np.empty(4)
        lstm_logits(window.astype(np.float64), *weights, out)
        np.testing.assert_allclose(out, want, atol=1e-5)


def test_hop_one_detectors_stream_as_they_batch(small_sim):
    from contactbench.data.detector import stream

    train, test = small_sim
    for name in ("stft3dcnn", "stt3dcnn", "rt3dcnn", "lstm"):
        detector = registry.make(name, hop=1, max_epochs=2, static_level="start").fit(train)
        detector.reset(test[0].meta)
        assert stream(detector, test[0]).equals(detector.process(test[0]), atol=1e-5)


def test_fast_paths_follow_the_capabilities_a_network_declares(small_sim):
    from contactbench.data.detector import stream
    from contactbench.learned.networks import ConvClassifier
    from contactbench.learned.streaming import FAST_PATHS, CompiledLSTMWindow, SlidingStream, window_stream

    for name in ARCHITECTURES:
        assert type(build_network(name, 4, 7)).fast_paths <= FAST_PATHS, name  # no capability the paths do not know
    conv, lstm = build_network("stft2dcnn", 4, 7), build_network("lstm", 4, 7)
    assert isinstance(window_stream(conv, "stft", 1, 1), SlidingStream) and window_stream(conv, "stft", 2, 1) is None
    assert isinstance(window_stream(lstm, "lstm", 5, 1), CompiledLSTMWindow)

    class PlainConv(ConvClassifier):  # the same network, declaring no fast path
        fast_paths = frozenset()

    train, test = small_sim
    fast = registry.make("stft2dcnn", max_epochs=1).fit(train)
    plain = copy.deepcopy(fast)
    plain.network_.__class__ = PlainConv
    assert window_stream(plain.network_, "stft", 1, 1) is None
    recording = test[0].slice(0, 400)
    assert plain.process(recording).equals(fast.process(recording), atol=1e-5)
    plain.reset(recording.meta)
    assert stream(plain, recording).equals(fast.process(recording), atol=1e-5)


def test_knn_grid_search_from_one_neighbour_query_equals_gridsearchcv():
    from sklearn.model_selection import GridSearchCV, GroupKFold
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    from contactbench.learned.classical import KNNDetector

    rng = np.random.default_rng(0)
    grid = {
        "kneighborsclassifier__n_neighbors": list(range(1, 13)),
        "kneighborsclassifier__weights": ["uniform", "distance"],
    }
    for trial in range(4):
        X = rng.normal(size=(600, 30)).astype(np.float32)
        y = (X[:, 0] + rng.normal(scale=0.8, size=600) > 0).astype(int) + 2 * (X[:, 1] > 1.2)
        groups = np.repeat(np.arange(6), 100).astype(str)
        detector = KNNDetector(max_k=12)
        detector._train(X, y, groups)
        search = GridSearchCV(make_pipeline(StandardScaler(), KNeighborsClassifier()), grid,
                              cv=GroupKFold(n_splits=5)).fit(X, y, groups=groups)
        assert detector.best_params_ == {k.split("__")[1]: v for k, v in search.best_params_.items()}
        np.testing.assert_array_equal(detector.model_.predict(X), search.best_estimator_.predict(X))


def test_vote():
    assert vote([1]) == 1 and vote([2, 2, 3]) == 2 and vote([1, 2, 2]) == 2
    assert vote([1, 2, 3]) == 3  # three-way tie: the newest window
    assert vote([0, 2, 0]) == 0


def test_split_by_recording_holds_out_whole_recordings():
    groups = np.repeat(np.array(["a", "b", "c", "d", "e", "f"], dtype=object), 10)
    train, validation = split_by_recording(groups, 0.2, seed=0)
    held = set(groups[validation])
    assert len(held) == 1 and not held & set(groups[train])
    assert not split_by_recording(groups[:30], 0.2, seed=0)[1].any()  # 3 recordings: nothing held out


def test_leaky_random_window_split_mixes_recordings_and_the_default_does_not():
    groups = np.repeat(np.array(["a", "b", "c", "d", "e", "f"], dtype=object), 50)
    train, validation, test = split_random_windows(groups.size, 0.2)
    assert (train.astype(int) + validation + test == 1).all()  # a partition of the windows
    assert test.sum() == 60 and validation.sum() == 48  # 20 % test, 20 % of the rest validates (64 / 16 / 20)
    for part in (validation, test):  # every recording on every side: the paper code's leak
        assert set(groups[part]) == set(groups[train]) == set(groups)
    neighbours = np.flatnonzero(test[:-1] & train[1:] & (groups[:-1] == groups[1:]))
    assert neighbours.size > 0  # overlapping neighbours of one recording split between test and train
    assert all((a == b).all() for a, b in zip((train, validation, test), split_random_windows(groups.size, 0.2)))
    default_train, default_validation = split_by_recording(groups, 0.2, seed=0)
    assert not set(groups[default_train]) & set(groups[default_validation])


def test_leaky_split_is_an_option_of_the_network_detector(small_sim):
    train, _ = small_sim
    with pytest.raises(DetectorError, match="split"):
        registry.make("rt3dcnn", split="random-windows")
    leaky = registry.make("rt3dcnn", max_epochs=1, split="leaky-random-windows").fit(train)
    plain = registry.make("rt3dcnn", max_epochs=1).fit(train)
    assert plain.training_report_.held_out_test is None and not hasattr(plain, "leaky_test_windows_")
    assert plain.training_summary_["split"] == "recording"
    assert leaky.training_summary_["split"] == "leaky-random-windows"
    held = leaky.leaky_test_windows_
    windows = leaky.training_summary_["windows"]
    assert len(held["labels"]) == len(held["predicted"]) == leaky.training_report_.held_out_test.size
    assert abs(len(held["labels"]) - 0.2 * windows) <= 1
    assert set(held["recordings"]) == {r.name for r in train}  # test windows come from every training recording
    assert set(held["predicted"]) <= set(leaky.classes_)


def test_networks_learn_gestures(small_sim):
    train, test = small_sim
    for name in ("lstm", "stft2dcnn"):
        detector = registry.make(name, hop=2, max_epochs=40)
        summary = summarise(evaluate(detector, test, train=train))
        contact, gesture = summary["contact"]["pooled"], summary["gesture"]["pooled"]
        # 18 test touches: 70 % recall leaves room for 5 misses of a 40-epoch network (chance finds none)
        assert contact["event_recall_pct"] > 70 and contact["far_pct"] < 20, (name, contact)
        assert gesture["gesture_acc_pct"] > 50, (name, gesture)


def test_knn_and_minirocket_learn(small_sim):
    train, test = small_sim
    for name, params in (("knn", {"max_k": 7}), ("minirocket", {"n_kernels": 500})):
        summary = summarise(evaluate(registry.make(name, hop=2, **params), test, train=train))
        assert summary["contact"]["pooled"]["event_recall_pct"] > 80, name
        assert summary["gesture"]["pooled"]["gesture_acc_pct"] > 45, name


def test_minirocket_decides_alike_in_batches_of_any_size(real_trials):
    """`process` scores MiniRocket 1,024 windows per call: the decisions are those of 256 (and of 97) per call."""
    detector = registry.make("minirocket", n_kernels=500).fit([real_trials[n] for n in ("a4", "b6", "c2")])
    assert type(detector)._batch == 1024
    for name in ("a5", "f3"):
        big = detector.process(real_trials[name])
        for batch in (256, 97):
            detector._batch = batch
            small = detector.process(real_trials[name])
            del detector._batch
            for field in ("contact", "gesture", "score", "link"):
                assert getattr(big, field).tobytes() == getattr(small, field).tobytes(), (name, batch, field)


def test_knn_scores_as_with_float32_held_windows(real_trials):
    """The fitted KNN holds its float32 standardised windows as float64 (scikit-learn's chunked float64 kernel
    for the float64 queries): neighbours, distances and probabilities agree with the float32-held model, which
    converted every training window per call, within 1e-12 relative; every contact decision is the same."""
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.pipeline import Pipeline

    from contactbench.learned.windowed import windows_kept

    detector = registry.make("knn", max_k=6).fit([real_trials[n] for n in ("a4", "b6", "c2")])
    scaler, knn = detector.model_[0], detector.model_[-1]
    assert knn._fit_X.dtype == np.float64
    held32 = KNeighborsClassifier(**detector.best_params_).fit(knn._fit_X.astype(np.float32), knn._y)
    np.testing.assert_array_equal(held32._fit_X.astype(np.float64), knn._fit_X)  # the same windows, widened
    old = copy.deepcopy(detector)
    old._batch = 256  # the former windows per call
    old.model_ = Pipeline([("standardscaler", scaler), ("kneighborsclassifier", held32)])
    for name in ("a5", "f3"):
        recording = real_trials[name]
        ends, proba = detector.window_probabilities(recording)
        queries = scaler.transform(detector._represent(
            windows(detector._channels(recording), ends)).astype(np.float64))
        distances, neighbours = knn.kneighbors(queries, n_neighbors=6)
        old_distances, old_neighbours = held32.kneighbors(queries, n_neighbors=6)
        np.testing.assert_allclose(distances, old_distances, rtol=1e-12, atol=0)
        assert (neighbours == old_neighbours).mean() > 0.999  # only exact ties may swap
        np.testing.assert_allclose(proba, old.window_probabilities(recording)[1], rtol=1e-12, atol=1e-15)
        with windows_kept(detector):
            new_decisions = detector.process(recording)
        assert new_decisions.contact.tobytes() == old.process(recording).contact.tobytes(), name


def test_windows_kept_classifies_each_recording_once(real_trials):
    """Inside `windows_kept`, `process` and `window_probabilities` share one classification of a recording's
    windows (the same array), equal to a fresh one bit for bit; outside it nothing is kept."""
    from contactbench.learned.windowed import windows_kept

    detector = registry.make("minirocket", n_kernels=200).fit([real_trials[n] for n in ("a4", "b6")])
    recording = real_trials["a5"]
    fresh_ends, fresh = detector.window_probabilities(recording)
    assert detector.window_probabilities(recording)[1] is not fresh
    with windows_kept(detector):
        decisions = detector.process(recording)
        ends, kept = detector.window_probabilities(recording)
        assert detector.window_probabilities(recording)[1] is kept and not kept.flags.writeable
        assert detector.window_probabilities(real_trials["f3"])[1] is not kept
    assert detector._window_memo is None
    assert kept.tobytes() == fresh.tobytes() and ends.tobytes() == fresh_ends.tobytes()
    assert decisions.score.tobytes() == detector.process(recording).score.tobytes()
    with windows_kept(registry.make("momentum")) as passed:
        assert not hasattr(passed, "_window_memo")


def test_binary_mode_is_automatic_on_real_trials(real_trials):
    train = [real_trials[n] for n in ("a4", "b6", "c2")]
    detector = registry.make("lstm", hop=2, max_epochs=30).fit(train)
    assert detector.binary_ and list(detector.classes_) == [0, 1]
    out = detector.process(real_trials["a5"])
    assert set(np.unique(out.gesture)) == {-1}  # binary: no gesture
    pooled = summarise(evaluate(detector, [real_trials["a5"]], train=train))["contact"]["pooled"]
    assert pooled["acc_pct"] > 85, pooled


def test_training_is_deterministic(small_sim):
    train, _ = small_sim
    a = registry.make("rt3dcnn", max_epochs=3).fit(train)
    b = registry.make("rt3dcnn", max_epochs=3).fit(train)
    for (key, x), y in zip(a.network_.state_dict().items(), b.network_.state_dict().values()):
        assert torch.equal(x, y), key


def test_detectors_sharing_a_representation_share_its_training_tensors(small_sim):
    from contactbench.learned import training

    train, _ = small_sim
    training._tensor_memo.clear()
    first = registry.make("stft2dcnn", max_epochs=1).fit(train)
    assert len(training._tensor_memo) == 1
    registry.make("stft3dcnn", max_epochs=1).fit(train)  # same STFT windows: no second entry
    registry.make("stft2dcnn-momentum", max_epochs=1).fit(train)  # other channels: own entry
    registry.make("rt2dcnn", max_epochs=1).fit(train)
    assert len(training._tensor_memo) == 3
    (X, y, groups), = [t for t in training._tensor_memo.values() if t[0].ndim == 4 and t[0].shape[2] == 9][:1]
    assert not X.flags.writeable and len(y) == first.training_summary_["windows"]
    # a changed recording is never served stale tensors
    changed = [dataclasses.replace(train[0], tau_J=train[0].tau_J + 1.0), *train[1:]]
    again = registry.make("stft2dcnn", max_epochs=1).fit(changed)
    assert len(training._tensor_memo) == 4 and again.training_summary_["windows"] == len(y)
    # a memo hit trains exactly as a fresh computation
    hit = registry.make("stft2dcnn", max_epochs=1).fit(train)
    training._tensor_memo.clear()
    fresh = registry.make("stft2dcnn", max_epochs=1).fit(train)
    for a, b in zip(hit.network_.state_dict().values(), fresh.network_.state_dict().values()):
        assert torch.equal(a, b)


@pytest.mark.skipif(not __import__("contactbench.learned.training", fromlist=["x"]).bfloat16_supported(),
                    reason="this CPU has no bfloat16 convolutions")
def test_mixed_precision_training_keeps_float32_weights_and_inference(small_sim):
    train, test = small_sim
    mixed = registry.make("stt3dcnn", max_epochs=3, precision="bfloat16").fit(train)
    plain = registry.make("stt3dcnn", max_epochs=3).fit(train)
    weights = list(mixed.network_.state_dict().values())
    assert all(w.dtype == torch.float32 for w in weights)
    assert any(not torch.equal(a, b) for a, b in zip(weights, plain.network_.state_dict().values()))
    out = mixed.process(test[0])
    assert out.score.dtype == np.float64 and np.isfinite(out.score).all()
    assert mixed.training_summary_["precision"] == "bfloat16" and plain.training_summary_["precision"] == "float32"
    auto = registry.make("stt3dcnn", max_epochs=3, precision="auto").fit(train)  # this CPU: bfloat16
    for a, b in zip(auto.network_.state_dict().values(), weights):
        assert torch.equal(a, b)
    with pytest.raises(DetectorError, match="precision"):
        registry.make("stt3dcnn", precision="float16").fit(train)


def test_early_stopping_restores_the_best_epoch(small_sim):
    train, _ = small_sim
    detector = registry.make("lstm", max_epochs=60, patience=3).fit(train)
    report = detector.training_report_
    assert report.epochs < 60 and report.best_epoch == report.epochs - 3
    assert report.validation_loss[report.best_epoch - 1] == min(report.validation_loss)


def test_checkpoint_round_trip_and_mismatches(small_sim, tmp_path):
    train, test = small_sim
    detector = registry.make("stt2dcnn", hop=4, max_epochs=2).fit(train)
    path = save_checkpoint(detector, tmp_path / "stt.pt")
    content = torch.load(path, weights_only=True)  # plain data: loads without running pickled code
    assert content["representation"] == "stt" and content["classes"] == [0, 1, 2, 3]
    restored = load_checkpoint(path, representation="stt")
    assert restored.process(test[0]).equals(detector.process(test[0]))
    with pytest.raises(DetectorError, match="a 'stt' model, expected 'stft'"):
        load_checkpoint(path, representation="stft")
    with pytest.raises(DetectorError, match="6 joints"):
        load_checkpoint(path, n_channels=24)
    broken = tmp_path / "broken.pt"
    broken.write_bytes(path.read_bytes()[:100])
    with pytest.raises(DetectorError, match="broken.pt"):
        load_checkpoint(broken)
    with pytest.raises(OutputExistsError, match="already exists"):
        save_checkpoint(detector, path)


def test_hybrid_channel_is_the_momentum_residual(small_sim):
    train, test = small_sim
    plain = registry.make("stft2dcnn")
    hybrid = registry.make("stft2dcnn-momentum")
    robot, model = plain._channels(test[0]), hybrid._channels(test[0])
    np.testing.assert_array_equal(robot[:, :3], model[:, :3])  # e, de, tau_J of joint 1 unchanged
    assert not np.allclose(robot[:, 3], model[:, 3])  # the tau_ext channel differs
    # and it tracks the robot's estimate (same sign, same touches)
    assert np.corrcoef(robot[:, 3], model[:, 3])[0, 1] > 0.8


def test_hybrid_estimator_is_a_nested_part(small_sim, tmp_path):
    from contactbench.observers import EnergyObserver, MomentumObserver

    train, test = small_sim
    hybrid = registry.make("stft2dcnn-momentum")
    assert isinstance(hybrid.tau_ext_source, MomentumObserver) and hybrid.get_params()["tau_ext_source__gain"] == 25.0
    stiffer = registry.make("stft2dcnn-momentum", tau_ext_source__gain=60.0)
    assert stiffer.tau_ext_source.gain == 60.0 and registry.make("stft2dcnn-momentum").tau_ext_source.gain == 25.0
    np.testing.assert_array_equal(stiffer._channels(test[0])[:, :3], hybrid._channels(test[0])[:, :3])
    assert not np.allclose(stiffer._channels(test[0])[:, 3], hybrid._channels(test[0])[:, 3])  # the gain reaches it
    twin = stiffer.clone()
    assert twin.tau_ext_source is not stiffer.tau_ext_source and twin.tau_ext_source.gain == 60.0
    for value, message in (("momentum", "must be 'robot' or a residual estimator"),
                           (EnergyObserver(), "one residual per joint, EnergyObserver gives 1")):
        with pytest.raises(DetectorError, match=f"parameter tau_ext_source .*{message}"):
            registry.make("stft2dcnn", max_epochs=1, tau_ext_source=value).fit(train)
    with pytest.raises(DetectorError, match="tau_ext_source__gain"):
        registry.make("stft2dcnn-momentum", tau_ext_source__gain=-1.0).fit(train)
    # a checkpoint keeps the part as its class and parameters, and streams as it batches after loading
    fitted = registry.make("stft2dcnn-momentum", hop=4, max_epochs=1, tau_ext_source__gain=60.0).fit(train)
    path = save_checkpoint(fitted, tmp_path / "hybrid.pt")
    stored = torch.load(path, weights_only=True)
    assert stored["params"]["tau_ext_source"] == {"part": "MomentumObserver",
                                                  "params": {"discretization": "euler", "friction": True, "gain": 60.0}}
    restored = load_checkpoint(path)
    assert repr(restored.get_params()) == repr(fitted.get_params())
    assert restored.process(test[0]).equals(fitted.process(test[0]))
    # a checkpoint written when the hybrid was tau_ext_source="momentum" loads as its MomentumObserver(gain=25.0)
    stored["params"]["tau_ext_source"] = "momentum"
    torch.save(stored, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt").tau_ext_source.gain == 25.0
    stored["params"]["tau_ext_source"] = {"part": "KSigma", "params": {}}  # a part that is no residual estimator
    torch.save(stored, tmp_path / "bad.pt")
    with pytest.raises(DetectorError, match="bad.pt: checkpoint parameters are not valid.*no residual estimator"):
        load_checkpoint(tmp_path / "bad.pt")


def test_compare_list_shows_the_hybrid_estimator_parameters():
    from typer.testing import CliRunner

    from contactbench.compare.cli import app

    result = CliRunner().invoke(app, ["list", "--params", "stft2dcnn-momentum"])
    assert result.exit_code == 0, result.output
    rows = {line.split()[0]: line for line in result.output.splitlines() if line.split()}
    assert "MomentumObserver" in rows["tau_ext_source"] and "25.0" in rows["tau_ext_source__gain"]


def test_a_stream_of_another_robot_is_refused_at_its_first_sample(real_trials):
    from contactbench.data.recording import Sample

    detector = registry.make("knn", max_k=2, hop=5).fit([real_trials[n].slice(0, 600) for n in ("a4", "b6")])
    detector.reset(None)
    six = np.zeros(6)
    with pytest.raises(DetectorError, match="sample has 6 joints, KNNDetector was trained on 7"):
        detector.update(Sample(t=0.0, q=six, dq=six, tau_J=six, q_d=six, dq_d=six, tau_ext=six))


def test_needs_desired_signals(free_motion):
    with pytest.raises(DetectorError, match="q_d"):
        registry.make("knn").fit([free_motion])


def test_static_level_streams_as_it_batches_and_ignores_a_pose_offset(small_sim):
    from dataclasses import replace

    from contactbench.data.detector import stream
    from contactbench.representations.windows import StaticLevel
    from contactbench.testing import check_detector

    train, test = small_sim
    for mode in ("start", "tracker"):
        detector = registry.make("lstm", hop=3, max_epochs=3, static_level=mode, standardize=True).fit(train)
        detector.reset(test[0].meta)
        assert stream(detector, test[0]).equals(detector.process(test[0]), atol=1e-5)
        # a static offset of the torque channels (another pose's gravity torque) changes nothing after levelling
        shifted = replace(test[0], tau_J=test[0].tau_J + 7.5)
        matrix, moved = detector._channels(test[0]), detector._channels(shifted)
        np.testing.assert_allclose(matrix, moved, atol=1e-9)
        level = StaticLevel(mode, 8, 0.005)
        rows = np.random.default_rng(1).normal(size=(300, 8)) + 3.0
        np.testing.assert_array_equal(StaticLevel(mode, 8, 0.005).run(rows), np.array([level.update(r) for r in rows]))
    check_detector(registry.make("stft2dcnn", hop=4, max_epochs=2, static_level="tracker", standardize=True))


def test_stratified_validation_holds_out_every_gesture():
    groups = np.repeat(np.array([f"{g}-{i}" for g in ("ST", "P", "G") for i in range(3)], dtype=object), 5)
    strata = {f"{g}-{i}": k for k, g in enumerate(("ST", "P", "G"), start=1) for i in range(3)}
    for seed in range(5):
        train, validation = split_by_recording(groups, 0.2, seed, strata)
        held = set(groups[validation])
        assert {strata[n] for n in held} == {1, 2, 3} and len(held) == 3
        assert {strata[n] for n in set(groups[train])} == {1, 2, 3}


def test_standardising_checkpoint_keeps_its_scaling(small_sim, tmp_path):
    train, test = small_sim
    detector = registry.make("rt2dcnn", hop=4, max_epochs=2, static_level="start", standardize=True).fit(train)
    assert detector.channel_scale_.shape == (28,) and (detector.channel_scale_ > 0).all()
    restored = load_checkpoint(save_checkpoint(detector, tmp_path / "rt.pt"))
    np.testing.assert_array_equal(restored.channel_mean_, detector.channel_mean_)
    assert restored.process(test[0]).equals(detector.process(test[0]))
