"""Keep a fitted detector: `save_model` and `load_model`.

Learned network detectors are stored as their weights-only torch checkpoint
(`contactbench.learned.checkpoint`, ``.pt``). KNN and MiniRocket, whose fitted state
is a scikit-learn / aeon object, are stored with skops (``.skops``), which loads only
types on an allow list: scikit-learn's own and the two aeon MiniRocket classes
(`TRUSTED_TYPES`); anything else in such a file is refused. Every other detector is
stored as a small JSON document (``.json``): its registry name, its plain parameters,
and its fitted state (thresholds, noise sigmas, the fitted rule, a decision tree as
arrays), with a SHA-256 of that state. Loading rebuilds the preset by name, applies
the parameters and sets the state; nothing in the file is executed or imported, and
a class that is not the preset's is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from contactbench.compare import registry
from contactbench.data.atomic import read_json
from contactbench.data.detector import Detector
from contactbench.data.errors import DetectorError, FormatError
from contactbench.data.params import Params

FORMAT = "contactbench-model"
VERSION = 1
#: Detector classes of models kept before they moved: the name in the file -> the class's name now.
MOVED = {
    "contactbench.learned.detector:KNNDetector": "contactbench.learned.classical:KNNDetector",
    "contactbench.learned.detector:MiniRocketDetector": "contactbench.learned.classical:MiniRocketDetector",
}
#: Parameters of models kept before they were renamed: (class in the file, old name) -> the name now.
RENAMED = {("contactbench.observers.gestures:GestureRuleDetector", "random_state"): "seed"}
#: Parameters that came after some models were kept: (class, name) -> the value that keeps such a file's meaning
#: (an isolating detector's margin was fitted per sample before the body was chosen on one line of action, for
#: the nearest-body rule before the per-joint one, and on the training noise before the recording's own).
ADDED = {("contactbench.observers.isolation:IsolatingDetector", "localiser__choice"): "margin",
         ("contactbench.observers.isolation:IsolatingDetector", "localiser__rule"): "nearest",
         ("contactbench.observers.isolation:IsolatingDetector", "localiser__noise"): "training"}
#: Types a .skops model may hold beyond the ones skops trusts by default (scikit-learn, numpy).
TRUSTED_TYPES = (
    "aeon.classification.convolution_based._minirocket.MiniRocketClassifier",
    "aeon.transformations.collection.convolution_based._minirocket.MiniRocket",
)


#: Model file suffix per ``model_format`` tag (`contactbench.data.detector.Detector`).
SUFFIXES = {"torch": ".pt", "skops": ".skops", "json": ".json"}


def is_network(detector: Detector) -> bool:
    """Whether the detector is stored as a torch checkpoint (its ``model_format`` tag is ``"torch"``)."""
    return detector.get_tag("model_format") == "torch"


def model_suffix(detector: Detector) -> str:
    """The model file suffix of a detector by its ``model_format`` tag: ``.pt``, ``.skops`` or ``.json``."""
    fmt = detector.get_tag("model_format")
    if fmt not in SUFFIXES:
        raise DetectorError(f"{type(detector).__name__}: model_format tag {fmt!r} is not one of {sorted(SUFFIXES)}")
    return SUFFIXES[fmt]


def save_model(name: str, detector: Detector, path: str | os.PathLike, *, force: bool = False) -> Path:
    """Write a fitted detector of registry name ``name``: ``.pt`` for networks, ``.json`` for the others."""
    from contactbench.data.atomic import atomic_output

    path = Path(path)
    if not detector.is_fitted or not getattr(detector, "fitted_", False):
        raise DetectorError(f"{name}: only a fitted detector can be saved")
    suffix = model_suffix(detector)
    if path.suffix != suffix:
        kind = {".pt": "a torch checkpoint", ".skops": "a skops file", ".json": "JSON"}[suffix]
        raise DetectorError(f"{path}: {name} is kept as {kind}: name the file *{suffix}")
    if suffix == ".pt":
        from contactbench.learned.checkpoint import save_checkpoint

        return save_checkpoint(detector, path, force=force, name=name)
    if suffix == ".skops":
        import skops.io

        state = {k: v for k, v in vars(detector).items() if k.endswith("_") and not k.startswith("_")}
        content = {"format": FORMAT, "version": VERSION, "detector": name, "class": _class_name(detector),
                   "params": _plain(detector.leaf_params()), "state": state}
        with atomic_output(path, force=force) as tmp:
            skops.io.dump(content, tmp)
        return path
    state = _encode_state(detector, name)
    text = json.dumps(state, sort_keys=True)
    content = {
        "format": FORMAT, "version": VERSION, "detector": name, "class": _class_name(detector),
        "params": _plain(detector.leaf_params()), "state": state,
        "state_sha256": hashlib.sha256(text.encode()).hexdigest(),
    }
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(json.dumps(content, indent=1) + "\n")
    return path


def load_model(path: str | os.PathLike) -> tuple[str, Detector]:
    """(registry name, fitted detector) from a file written by `save_model`."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: model file not found")
    with open(path, "rb") as stream:
        magic = stream.read(2)
    if magic == b"PK" and path.suffix == ".skops":
        return _load_skops(path)
    if magic == b"PK":  # a torch zip archive
        from contactbench.learned.checkpoint import load_checkpoint

        detector = load_checkpoint(path)
        return detector.training_summary_.get("detector") or detector.network, detector
    content = read_json(path, "not a contactbench model")
    name, detector, state = _preset(path, content)
    digest = hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()
    if digest != content.get("state_sha256"):
        raise FormatError(f"{path}: the fitted state does not match its SHA-256 (damaged or edited)")
    _decode_state(detector, state, path)
    return name, detector


def _preset(path: Path, content: Any) -> tuple[str, Detector, dict[str, Any]]:
    """(name, the registry preset with the file's parameters, the raw fitted state) of a model document."""
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise FormatError(f"{path}: not a contactbench model (no format {FORMAT!r})")
    if content.get("version") != VERSION or type(content.get("version")) is not int:
        raise FormatError(f"{path}: model version {content.get('version')!r}, this contactbench reads {VERSION}")
    name, params, state = content.get("detector"), content.get("params"), content.get("state")
    if not isinstance(name, str) or not isinstance(params, dict) or not isinstance(state, dict):
        raise FormatError(f"{path}: model fields 'detector', 'params' and 'state' are malformed")
    params = {RENAMED.get((content.get("class"), key), key): value for key, value in params.items()}
    for (kept, key), value in ADDED.items():
        if content.get("class") == kept and params:
            params.setdefault(key, value)
    try:
        detector = registry.make(name, **params)
    except DetectorError as exc:
        raise FormatError(f"{path}: {exc}") from None
    if _class_name(detector) != MOVED.get(content.get("class"), content.get("class")):
        raise FormatError(f"{path}: {name!r} is a {_class_name(detector)}, the file holds a {content.get('class')!r}")
    for key in state:
        if not (isinstance(key, str) and key.isidentifier() and key.endswith("_") and not key.startswith("_")):
            raise FormatError(f"{path}: fitted attribute {key!r} is not allowed")
    return name, detector, state


def _load_skops(path: Path) -> tuple[str, Detector]:
    """A KNN or MiniRocket model: only allow-listed types are loaded."""
    import skops.io

    try:
        untrusted = skops.io.get_untrusted_types(file=path)
        refused = sorted(set(untrusted) - set(TRUSTED_TYPES))
        if refused:
            raise FormatError(f"{path}: holds types contactbench does not load ({', '.join(refused[:3])})")
        content = skops.io.load(path, trusted=untrusted)
    except FormatError:
        raise
    except Exception as exc:  # skops and zipfile raise many types for damaged files
        raise FormatError(f"{path}: not a readable skops model ({type(exc).__name__})") from None
    name, detector, state = _preset(path, content)
    for key, value in state.items():
        setattr(detector, key, value)
    return name, detector


# ------------------------------------------------------------------ encoding
def _class_name(obj: Any) -> str:
    return f"{type(obj).__module__}:{type(obj).__qualname__}"


def _plain(value: Any) -> Any:
    from contactbench.data.atomic import plain

    return plain(value)


def _encode_state(obj: Any, where: str) -> dict[str, Any]:
    """Fitted attributes (``name_``) of a detector or part, as JSON values."""
    return {key: _encode(value, f"{where}.{key}") for key, value in sorted(vars(obj).items())
            if key.endswith("_") and not key.startswith("_")}


def _encode(value: Any, where: str) -> Any:
    from sklearn.tree import DecisionTreeClassifier

    if isinstance(value, np.ndarray):
        return {"array": value.tolist(), "dtype": value.dtype.str}
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_encode(v, where) for v in value]
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"mapping": {k: _encode(v, where) for k, v in value.items()}}
    if isinstance(value, Params):
        return {"part": _class_name(value), "params": _plain(value.leaf_params()), "state": _encode_state(value, where)}
    if isinstance(value, DecisionTreeClassifier):
        tree = value.tree_.__getstate__()
        nodes = tree["nodes"]
        return {"decision_tree": {
            "params": _plain(value.get_params()), "classes": value.classes_.tolist(),
            "n_features": int(value.n_features_in_), "max_depth": int(tree["max_depth"]),
            "node_count": int(tree["node_count"]), "nodes": {f: nodes[f].tolist() for f in nodes.dtype.names},
            "node_dtype": [[f, nodes.dtype[f].str] for f in nodes.dtype.names], "values": tree["values"].tolist(),
        }}
    raise DetectorError(f"{where}: a {type(value).__name__} cannot be kept in a JSON model yet; refit it instead")


def _decode_state(obj: Any, state: dict[str, Any], path: Path) -> None:
    if not isinstance(state, dict):
        raise FormatError(f"{path}: a fitted state of the model is malformed")
    for key, value in state.items():
        if not (isinstance(key, str) and key.isidentifier() and key.endswith("_") and not key.startswith("_")):
            raise FormatError(f"{path}: fitted attribute {key!r} is not allowed")
        setattr(obj, key, _decode(value, path, obj))
    from contactbench.compare.model_checks import check_fitted

    check_fitted(obj, path)


#: dtypes a kept array may have: booleans and numbers, never objects or strings.
ARRAY_KINDS = "biuf"


def _decode(value: Any, path: Path, owner: Any) -> Any:
    if isinstance(value, list):
        return [_decode(v, path, owner) for v in value]
    if not isinstance(value, dict):
        return value
    if "array" in value:
        try:
            dtype = np.dtype(str(value.get("dtype")))
            if dtype.kind not in ARRAY_KINDS or dtype.itemsize > 8 or set(value) != {"array", "dtype"}:
                raise TypeError
            array = np.asarray(value["array"], dtype=dtype)
        except (TypeError, ValueError, OverflowError, RecursionError):
            raise FormatError(f"{path}: an array of the model is malformed (numbers of one dtype only)") from None
        if array.size > path.stat().st_size:  # every value takes at least a byte of the file
            raise FormatError(f"{path}: an array of the model is larger than its file")
        return array
    if "mapping" in value:
        if not isinstance(value["mapping"], dict):
            raise FormatError(f"{path}: a mapping of the model is malformed")
        return {k: _decode(v, path, owner) for k, v in value["mapping"].items()}
    if "part" in value:
        return _decode_part(value, path, owner)
    if "decision_tree" in value:
        return _decode_tree(value["decision_tree"], path)
    raise FormatError(f"{path}: unknown value in the fitted state")


def _decode_part(value: dict[str, Any], path: Path, owner: Any) -> Params:
    """A fitted part (a rule, a nested detector): the owner's own part of that class, refitted from the state."""
    if not isinstance(value["part"], str):
        raise FormatError(f"{path}: a part of the model names no class ('part' is {str(value['part'])[:40]!r})")
    candidates = [v for v in vars(owner).values() if isinstance(v, Params)] if isinstance(owner, Params) else []
    for candidate in candidates:
        if _class_name(candidate) == value["part"]:
            part = candidate.clone()
            break
    else:
        part = _allowed_part(value["part"], path)
    params = value.get("params", {})
    if not isinstance(params, dict) or not isinstance(value.get("state", {}), dict):
        raise FormatError(f"{path}: part {str(value['part'])[:80]!r} of the model is malformed")
    try:
        part.set_params(**params)
        part.check_params()
    except DetectorError as exc:
        raise FormatError(f"{path}: {exc}") from None
    _decode_state(part, value.get("state", {}), path)
    if hasattr(part, "fitted_") or isinstance(part, Detector):
        part.fitted_ = True
    return part


def _allowed_part(name: str, path: Path) -> Params:
    """A fresh part of one of contactbench's own part classes, by its ``module:Class`` name."""
    from contactbench.observers import detector, residuals, thresholds

    module, _, qualname = name.partition(":")
    for source in (residuals, thresholds, detector):
        if source.__name__ == module and isinstance(getattr(source, qualname, None), type):
            cls = getattr(source, qualname)
            if issubclass(cls, Params):
                return cls()
    raise FormatError(f"{path}: part class {name!r} is not one contactbench builds")


def _decode_tree(value: dict[str, Any], path: Path):
    """A kept decision tree, its arrays checked as a tree (`model_checks.check_tree`) before scikit-learn sees them."""
    from sklearn.tree._tree import Tree

    from contactbench.compare.model_checks import check_tree, check_tree_params

    arrays = check_tree(value, path, path.stat().st_size)
    tree = check_tree_params(value["params"], path)
    classes = np.asarray(value["classes"], dtype=np.int64)
    tree.classes_ = classes
    tree.n_classes_ = int(classes.size)
    tree.n_features_in_ = int(value["n_features"])
    tree.n_outputs_ = 1
    inner = Tree(tree.n_features_in_, np.array([classes.size], dtype=np.intp), 1)
    try:
        inner.__setstate__(arrays)
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{path}: the decision tree of the model is malformed ({exc})") from None
    tree.tree_ = inner
    return tree
