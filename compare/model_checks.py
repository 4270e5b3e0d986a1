"""Field-by-field checks of a kept JSON model, as a recording's fields are checked.

A model file is input like any other: its SHA-256 (`compare.models`) detects damage,
it authenticates nothing, since anyone can recompute it over an edited state. So
every fitted attribute is checked before the detector is handed out: names (the
ones its class fits, all of them), types, shapes, dtypes, finiteness and ranges;
a decision tree is checked structurally (`check_tree`) before scikit-learn's
compiled code sees its arrays: child indices in range and after their parent (so
acyclic), every node reached once, node count bounded by the file's size, leaf
values finite and non-negative.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from contactbench.data.errors import FormatError

#: Largest residual threshold or noise level kept (Nm; W for the energy observer). The robots of the table
#: have torque limits of at most 87 Nm (`data.robots`): a threshold above this can never be reached.
MAX_RESIDUAL = 1e4
#: Smallest noise level a rule keeps (Nm; the fit clamps its pooled standard deviation there, `observers.thresholds`):
#: a kept 1e-300 scaled the gesture features of a residual to infinity.
MIN_NOISE_STD = 1e-9
#: Most output channels of a kept rule (joints of any robot; 1 for a scalar observer).
MAX_CHANNELS = 64
#: Smallest number of bytes one tree node takes in a JSON model (eight fields of at least one digit and a comma).
NODE_BYTES = 16


def _bad(path: Path, where: str, what: str) -> FormatError:
    return FormatError(f"{path}: fitted {where} {what}")


def _channels(path: Path, where: str, value: Any, *, low: float, open_low: bool) -> int:
    """A 1-D float array of per-channel values in [low, MAX_RESIDUAL] (low excluded with ``open_low``)."""
    if not isinstance(value, np.ndarray) or value.dtype.kind != "f" or value.ndim != 1:
        raise _bad(path, where, "must be a 1-D array of floats")
    if not 1 <= value.size <= MAX_CHANNELS:
        raise _bad(path, where, f"must hold 1 to {MAX_CHANNELS} channels, holds {value.size}")
    if not np.all(np.isfinite(value)):
        raise _bad(path, where, "holds a value that is not finite")
    if np.any(value < low) or (open_low and np.any(value == low)) or np.any(value > MAX_RESIDUAL):
        raise _bad(path, where, f"must lie in {'(' if open_low else '['}{low:g}, {MAX_RESIDUAL:g}]")
    return int(value.size)


def check_fitted(obj: Any, path: Path) -> None:
    """Refuse a decoded detector or part whose fitted attributes are not the ones its class fits."""
    from contactbench.observers.detector import ObserverDetector
    from contactbench.observers.franka_threshold import FrankaThreshold
    from contactbench.observers.gestures import FEATURES, GestureRuleDetector
    from contactbench.observers.isolation import IsolatingDetector
    from contactbench.observers.thresholds import DecisionRule, EnvelopeRule, VelocityRule

    name = type(obj).__name__
    state = {k: v for k, v in vars(obj).items() if k.endswith("_") and not k.startswith("_")}
    arrays: dict[str, tuple[float, bool]] = {}
    parts: dict[str, type] = {}
    flag = True
    if isinstance(obj, DecisionRule):
        flag = False
        arrays = {"noise_std_": (MIN_NOISE_STD, False), "thresholds_": (0.0, True)}
        if isinstance(obj, VelocityRule):
            arrays.update(rest_std_=(MIN_NOISE_STD, False), slope_=(0.0, False))
        if isinstance(obj, EnvelopeRule):
            _check_envelope(path, name, state)
            state = {k: v for k, v in state.items() if k not in ENVELOPE_FIELDS}
    elif isinstance(obj, FrankaThreshold):
        arrays = {} if obj.thresholds is not None else {"noise_std_": (0.0, False), "thresholds_": (0.0, True)}
    elif isinstance(obj, ObserverDetector):
        parts = {"rule_": type(obj._make_rule())}
    elif isinstance(obj, GestureRuleDetector):
        parts = {"contact_": type(obj._contact_detector()), "tree_": _tree_class()}
    elif isinstance(obj, IsolatingDetector):
        parts = {"contact_": ObserverDetector if obj.contact is None else type(obj.contact)}
        margin = state.pop("margin_", None)  # the surface localiser's margin fitted on the training side, or None
        if margin is not None and (isinstance(margin, bool) or not isinstance(margin, (int, float))
                                   or not np.isfinite(margin) or margin < 0):
            raise _bad(path, f"{name}.margin_", "must be a finite number >= 0 or null")
    else:  # a plugin's detector: its arrays at least are numbers
        for key, value in state.items():
            if isinstance(value, np.ndarray) and (value.dtype.kind not in "biuf" or not np.all(np.isfinite(value))):
                raise _bad(path, f"{name}.{key}", "must be an array of finite numbers")
        return
    expected = {*arrays, *parts, *(("fitted_",) if flag else ())}
    missing, unknown = sorted(expected - set(state)), sorted(set(state) - expected)
    if missing or unknown:
        raise _bad(path, name, f"state has {'missing' if missing else 'unknown'} attribute(s) "
                               f"{', '.join(missing or unknown)}")
    if flag and state["fitted_"] is not True:
        raise _bad(path, f"{name}.fitted_", "must be true")
    sizes = {_channels(path, f"{name}.{key}", state[key], low=low, open_low=open_low)
             for key, (low, open_low) in arrays.items()}
    if len(sizes) > 1:
        raise _bad(path, name, f"arrays disagree on their channel count ({', '.join(map(str, sorted(sizes)))})")
    for key, kind in parts.items():
        if type(state[key]) is not kind:
            raise _bad(path, f"{name}.{key}", f"must be a {kind.__name__}, is a {type(state[key]).__name__}")
    if isinstance(obj, ObserverDetector):
        wanted = obj.make_estimator().channels
        [size] = {state["rule_"].thresholds_.size}
        if wanted is not None and size != wanted:
            raise _bad(path, f"{name}.rule_", f"has {size} channels, its estimator gives {wanted}")
    if isinstance(obj, GestureRuleDetector) and state["tree_"].n_features_in_ != len(FEATURES):
        raise _bad(path, f"{name}.tree_", f"must take the {len(FEATURES)} gesture features")


#: `observers.thresholds.EnvelopeRule`'s fitted fields beyond a rule's arrays.
ENVELOPE_FIELDS = ("knots_", "levels_", "motion_samples_")


def _check_envelope(path: Path, name: str, state: dict[str, Any]) -> None:
    """An envelope rule's corners: increasing finite speeds (rad/s) and non-negative levels (Nm), one row each."""
    knots, levels, count = (state.get(k) for k in ENVELOPE_FIELDS)
    if not isinstance(knots, np.ndarray) or knots.dtype.kind != "f" or knots.ndim != 1 or not 2 <= knots.size <= 101:
        raise _bad(path, f"{name}.knots_", "must be a 1-D array of 2 to 101 floats")
    if not np.all(np.isfinite(knots)) or knots[0] <= 0 or knots[-1] > MAX_RESIDUAL or np.any(np.diff(knots) <= 0):
        raise _bad(path, f"{name}.knots_", f"must be increasing speeds in (0, {MAX_RESIDUAL:g}] rad/s")
    if (not isinstance(levels, np.ndarray) or levels.dtype.kind != "f" or levels.ndim != 2
            or levels.shape[0] != knots.size or not 1 <= levels.shape[1] <= MAX_CHANNELS):
        raise _bad(path, f"{name}.levels_", "must be a 2-D array of floats, one row per knot")
    if not np.all(np.isfinite(levels)) or np.any(levels < 0) or np.any(levels > MAX_RESIDUAL):
        raise _bad(path, f"{name}.levels_", f"must lie in [0, {MAX_RESIDUAL:g}]")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise _bad(path, f"{name}.motion_samples_", "must be a whole number >= 0")
    thresholds = state.get("thresholds_")
    if isinstance(thresholds, np.ndarray) and thresholds.ndim == 1 and thresholds.size != levels.shape[1]:
        raise _bad(path, f"{name}.levels_", f"has {levels.shape[1]} channels, thresholds_ {thresholds.size}")


def _tree_class() -> type:
    from sklearn.tree import DecisionTreeClassifier

    return DecisionTreeClassifier


def check_tree(value: Any, path: Path, file_size: int) -> dict[str, Any]:
    """The arrays of a kept decision tree, checked as a tree; returns the fields `Tree.__setstate__` takes.

    Raises
    ------
    FormatError
        A field of the wrong type, shape or dtype, a child index out of range or not after
        its parent, a node reached twice or never, a depth that is not the tree's, more nodes
        than the file can hold, or leaf values that are not finite and non-negative.
    """
    from sklearn.tree._tree import NODE_DTYPE

    from contactbench.data.recording import GESTURES

    def bad(what: str) -> FormatError:
        return FormatError(f"{path}: the decision tree of the model {what}")

    if not isinstance(value, dict):
        raise bad("is not an object")
    fields = {"params", "classes", "n_features", "max_depth", "node_count", "nodes", "node_dtype", "values"}
    if set(value) != fields:
        raise bad(f"must have exactly the fields {', '.join(sorted(fields))}")
    count, depth, n_features = value["node_count"], value["max_depth"], value["n_features"]
    for key, number in (("node_count", count), ("max_depth", depth), ("n_features", n_features)):
        if isinstance(number, bool) or not isinstance(number, int) or number < (1 if key != "max_depth" else 0):
            raise bad(f"field {key!r} must be a positive whole number")
    if count > max(1, file_size // NODE_BYTES):
        raise bad(f"claims {count} nodes, more than its {file_size}-byte file can hold")
    if value["node_dtype"] != [[f, NODE_DTYPE[f].str] for f in NODE_DTYPE.names]:
        raise bad("has node fields other than scikit-learn's")
    classes = value["classes"]
    known = sorted(set(GESTURES) - {0})
    if (not isinstance(classes, list) or not classes or not all(type(c) is int for c in classes)
            or classes != sorted(set(classes)) or not set(classes) <= set(known)):
        raise bad(f"must name sorted, distinct gesture classes among {known}")
    nodes = value["nodes"]
    if not isinstance(nodes, dict) or set(nodes) != set(NODE_DTYPE.names):
        raise bad("must hold every node field")
    arrays = {}
    for name in NODE_DTYPE.names:
        column = nodes[name]
        if not isinstance(column, list) or len(column) != count:
            raise bad(f"node field {name!r} must list {count} values")
        if not all(type(v) in ((int,) if NODE_DTYPE[name].kind in "iu" else (int, float)) for v in column):
            raise bad(f"node field {name!r} must hold {'whole ' if NODE_DTYPE[name].kind in 'iu' else ''}numbers")
        try:
            arrays[name] = np.asarray(column, dtype=NODE_DTYPE[name])
        except OverflowError:
            raise bad(f"node field {name!r} holds a number out of range") from None
    left, right, feature, threshold = (arrays[k] for k in ("left_child", "right_child", "feature", "threshold"))
    leaf = left == -1
    if np.any(leaf != (right == -1)):
        raise bad("has a node with one child")
    index = np.arange(count)
    inner = ~leaf
    # children come after their parent (as scikit-learn builds them): no cycle, no node its own child
    if np.any(inner & ((left <= index) | (right <= index) | (left >= count) | (right >= count))):
        raise bad("has a child index out of range or not after its parent")
    if np.any(inner & ((feature < 0) | (feature >= n_features))) or np.any(leaf & (feature != -2)):
        raise bad("splits on a feature it does not have")
    if not np.all(np.isfinite(threshold)):
        raise bad("has a threshold that is not finite")
    parents = np.zeros(count, dtype=np.int64)
    np.add.at(parents, left[inner], 1)
    np.add.at(parents, right[inner], 1)
    if parents[0] != 0 or np.any(parents[1:] != 1):
        raise bad("has a node reached twice or never")
    depths = np.zeros(count, dtype=np.int64)
    for k in np.flatnonzero(inner):  # parents before children: one pass
        depths[left[k]] = depths[right[k]] = depths[k] + 1
    if int(depths.max()) != depth:
        raise bad(f"says max_depth {depth}, its nodes reach {int(depths.max())}")
    for name in ("impurity", "weighted_n_node_samples"):
        if not np.all(np.isfinite(arrays[name]) & (arrays[name] >= 0)):
            raise bad(f"node field {name!r} must be finite and >= 0")
    if np.any(arrays["n_node_samples"] < 1) or np.any(arrays["missing_go_to_left"] > 1):
        raise bad("has node sample counts < 1 or a missing-value flag other than 0 or 1")
    values = value["values"]
    try:
        leaves = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise bad("has class values that are not an array of numbers") from None
    if leaves.shape != (count, 1, len(classes)):
        raise bad(f"class values must have shape ({count}, 1, {len(classes)}), got {leaves.shape}")
    if not np.all(np.isfinite(leaves) & (leaves >= 0)) or np.any(leaves.sum(axis=2) <= 0):
        raise bad("class values must be finite, >= 0 and not all 0 at a node")
    structured = np.zeros(count, dtype=NODE_DTYPE)
    for name, column in arrays.items():
        structured[name] = column
    return {"max_depth": depth, "node_count": count, "nodes": structured, "values": leaves}


def check_tree_params(params: Any, path: Path):
    """A `DecisionTreeClassifier` from kept parameters: known names, values scikit-learn's own checks accept."""
    tree_class = _tree_class()
    allowed = set(tree_class().get_params())
    if not isinstance(params, dict) or not set(params) <= allowed:
        raise FormatError(f"{path}: the decision tree of the model has unknown parameters")
    tree = tree_class(**params)
    try:
        tree._validate_params()
    except (TypeError, ValueError) as exc:
        raise FormatError(f"{path}: the decision tree of the model has a bad parameter "
                          f"({' '.join(str(exc).split())[:160]})") from None
    return tree
