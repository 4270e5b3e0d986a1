"""Kept models are input like any other: a file edited and its SHA-256 recomputed is checked field by field.

One regression test per class of hostile model file found by fuzzing (issue 20): each is refused with
one line naming the file, before any compiled code (scikit-learn's tree, torch) sees its arrays.
"""

from __future__ import annotations

import copy
import hashlib
import json

import pytest
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.data.errors import ContactbenchError

runner = CliRunner()


def resealed(content: dict, path) -> None:
    """Write a JSON model with its SHA-256 recomputed over the (edited) state, as anyone can."""
    digest = hashlib.sha256(json.dumps(content["state"], sort_keys=True).encode()).hexdigest()
    content = {**content, "state_sha256": digest}
    path.write_text(json.dumps(content))


@pytest.fixture(scope="module")
def gesture_model(tmp_path_factory, gesture_contract_data):
    from contactbench.compare import registry
    from contactbench.compare.models import save_model

    train, test = gesture_contract_data
    path = save_model("momentum-gestures", registry.make("momentum-gestures").fit(train),
                      tmp_path_factory.mktemp("kept") / "gestures.json")
    return json.loads(path.read_text()), test


def _tree(content):
    return content["state"]["tree_"]["decision_tree"]


def _rule(content):
    return content["state"]["contact_"]["state"]["rule_"]["state"]


def _edit(case, content):
    if case == "child index out of range":
        _tree(content)["nodes"]["left_child"][0] = 10**6
    elif case == "a node its own child":
        _tree(content)["nodes"]["right_child"][0] = 0
    elif case == "a child before its parent":
        tree = _tree(content)
        inner = [k for k, c in enumerate(tree["nodes"]["left_child"]) if c != -1]
        tree["nodes"]["left_child"][inner[-1]] = inner[0]
    elif case == "10^12 nodes":
        _tree(content)["node_count"] = 10**12
    elif case == "leaf values NaN":
        _tree(content)["values"][-1][0][0] = float("nan")
    elif case == "feature out of range":
        _tree(content)["nodes"]["feature"][0] = 99
    elif case == "thresholds of the wrong length":
        _rule(content)["thresholds_"]["array"] = [1.0, 2.0]
    elif case == "string dtype":
        _rule(content)["thresholds_"]["dtype"] = "<U8"
    elif case == "object dtype":
        _rule(content)["thresholds_"]["dtype"] = "O"
    elif case == "a deleted fitted attribute":
        del _rule(content)["noise_std_"]
    elif case == "an unknown fitted attribute":
        _rule(content)["extra_"] = 1
    elif case.startswith("threshold "):
        _rule(content)["thresholds_"]["array"][0] = float(case.split()[1])
    elif case == "a part parameter out of range":
        content["state"]["contact_"]["state"]["rule_"]["params"]["k"] = 1e308
    elif case == "a noise level of 1e-300":  # found by make fuzz at 10,000 examples: gesture features overflowed
        _rule(content)["noise_std_"]["array"][0] = 1e-300
    elif case.startswith("a part class of "):  # found by make fuzz at 2,000 examples: None raised AttributeError
        content["state"]["contact_"]["state"]["rule_"]["part"] = json.loads(case.removeprefix("a part class of "))
    return content


CASES = ["child index out of range", "a node its own child", "a child before its parent", "10^12 nodes",
         "leaf values NaN", "feature out of range", "thresholds of the wrong length", "string dtype", "object dtype",
         "a deleted fitted attribute", "an unknown fitted attribute", "threshold nan", "threshold -1",
         "threshold 1e308", "a part parameter out of range", "a part class of null", "a part class of 7",
         'a part class of ["x"]', 'a part class of "os:system"', "a noise level of 1e-300"]


@pytest.mark.parametrize("case", CASES)
def test_a_resealed_hostile_json_model_is_refused(gesture_model, tmp_path, case):
    from contactbench.compare.models import load_model

    content, _ = gesture_model
    path = tmp_path / "evil.json"
    resealed(_edit(case, copy.deepcopy(content)), path)
    with pytest.raises(ContactbenchError) as caught:
        load_model(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message and "SHA-256" not in message, message


def test_detect_refuses_a_tree_that_would_crash_or_hang(gesture_model, tmp_path):
    """The reproducers: `compare detect --model` died with exit 139 (child out of range) or hung (own child)."""
    content, test = gesture_model
    from contactbench.data.mcap_io import write_mcap

    write_mcap(test, tmp_path / "t.mcap")
    for case in ("child index out of range", "a node its own child"):
        resealed(_edit(case, copy.deepcopy(content)), tmp_path / "evil.json")
        result = runner.invoke(app, ["detect", "--model", str(tmp_path / "evil.json"), "--data",
                                     str(tmp_path / "t.mcap"), "--out", str(tmp_path / "out"), "--no-tables"])
        assert result.exit_code == 2, result.output
        assert "decision tree of the model has a child index" in result.output
    resealed(copy.deepcopy(content), tmp_path / "fine.json")  # the untouched state, resealed, still loads and runs
    result = runner.invoke(app, ["detect", "--model", str(tmp_path / "fine.json"), "--data", str(tmp_path / "t.mcap"),
                                 "--out", str(tmp_path / "out"), "--no-tables"])
    assert result.exit_code == 0, result.output


def test_rule_arrays_of_another_robot_are_refused_when_run(gesture_model, tmp_path):
    """Consistent arrays of 2 channels load (the file names no robot), but a 7-joint recording refuses them."""
    from contactbench.compare.models import load_model

    content, test = gesture_model
    edited = copy.deepcopy(content)
    for key in ("noise_std_", "thresholds_"):
        _rule(edited)[key]["array"] = _rule(edited)[key]["array"][:2]
    resealed(edited, tmp_path / "two.json")
    _, detector = load_model(tmp_path / "two.json")
    with pytest.raises(ContactbenchError, match="fitted for 2 residual channels"):
        detector.process(test)
    with pytest.raises(ContactbenchError, match="fitted for 2 residual channels"):
        detector.reset(test.meta)


def test_franka_threshold_thresholds_of_the_wrong_length(real_contract_data):
    from contactbench.compare import registry

    train, test = real_contract_data
    detector = registry.make("franka-threshold", thresholds=[1, 2]).fit(train)
    with pytest.raises(ContactbenchError, match="parameter thresholds must be one number or 7 of them"):
        detector.process(test)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, gesture_contract_data):
    import torch

    from contactbench.compare import registry
    from contactbench.learned.checkpoint import save_checkpoint

    train, _ = gesture_contract_data
    path = save_checkpoint(registry.make("rt2dcnn", max_epochs=1, hop=4).fit(train),
                           tmp_path_factory.mktemp("ckpt") / "m.pt", name="rt2dcnn")
    return torch.load(path, weights_only=True)


@pytest.mark.parametrize("case, match", [
    ("a non-tensor", "must map names to tensors"), ("n_channels 3", "'n_channels'"), ("n_channels -4", "'n_channels'"),
    ("classes 99", "'classes'"), ("classes unsorted", "'classes'"), ("binary with 4 classes", "'classes'"),
    ("NaN weights", "not finite"), ("float64 weights", "takes torch.float32"), ("an extra tensor", "other tensor"),
    ("detector name not a string", "training.detector"),
])
def test_a_resealed_hostile_checkpoint_is_refused(checkpoint, tmp_path, case, match):
    import torch

    from contactbench.learned.checkpoint import load_checkpoint, weights_digest

    content = copy.deepcopy(checkpoint)
    first = next(iter(content["state_dict"]))
    if case == "a non-tensor":
        content["state_dict"][first] = [1.0, 2.0]
    elif case.startswith("n_channels"):
        content["n_channels"] = int(case.split()[1])
    elif case == "classes 99":
        content["classes"] = [0, 1, 2, 99]
    elif case == "classes unsorted":
        content["classes"] = [3, 2, 1, 0]
    elif case == "binary with 4 classes":
        content["binary"] = True
    elif case == "NaN weights":
        content["state_dict"][first] = content["state_dict"][first].clone().fill_(float("nan"))
    elif case == "float64 weights":
        content["state_dict"][first] = content["state_dict"][first].double()
    elif case == "an extra tensor":
        content["state_dict"]["extra"] = torch.zeros(3)
    else:
        content["training"]["detector"] = ["rt2dcnn"]
    if case != "a non-tensor":
        content["weights_sha256"] = weights_digest(content["state_dict"])
    torch.save(content, tmp_path / "evil.pt")
    with pytest.raises(ContactbenchError, match=match) as caught:
        load_checkpoint(tmp_path / "evil.pt")
    assert "\n" not in str(caught.value) and "evil.pt" in str(caught.value)
