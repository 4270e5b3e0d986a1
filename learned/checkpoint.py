"""Checkpoints of trained networks: weights plus everything needed to rebuild the detector.

A checkpoint is a plain dict of tensors, strings, numbers and lists, so it loads
with ``torch.load(weights_only=True)`` (no pickled code runs). It holds the
detector's parameters, the class map, the representation and channel layout, a
summary of the training data and report, and the versions that produced it. A
parameter that is itself a part (``tau_ext_source=MomentumObserver(gain=25.0)``) is
kept as ``{"part": class name, "params": its plain parameters}`` and rebuilt from the
residual estimators of `contactbench.observers` only.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from contactbench.data.errors import DetectorError

FORMAT = "contactbench-network"
VERSION = 1


def weights_digest(state_dict) -> str:
    """SHA-256 over every tensor's name, shape, dtype and bytes, in name order.

    torch does not check the CRC of its zip archive, so flipped bits load as silently
    changed weights; this digest, stored beside them, catches it.
    """
    import hashlib

    digest = hashlib.sha256()
    for name in sorted(state_dict):
        tensor = state_dict[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tuple(tensor.shape)}:{tensor.dtype}".encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()


def _versions() -> dict[str, str]:
    import platform
    from importlib.metadata import PackageNotFoundError, version

    import numpy
    import torch

    try:
        ours = version("contactbench")
    except PackageNotFoundError:
        ours = "unknown"
    return {"contactbench": ours, "torch": str(torch.__version__), "numpy": str(numpy.__version__),
            "python": platform.python_version()}


def save_checkpoint(detector, path: str | os.PathLike, *, force: bool = False, name: str | None = None) -> Path:
    """Write a fitted `NetworkDetector` to ``path`` (atomically); ``name`` is its registry name, if any."""
    import torch

    from contactbench.data.atomic import atomic_output
    from contactbench.representations.windows import FEATURES, WINDOW

    if not getattr(detector, "fitted_", False) or not hasattr(detector, "network_"):
        raise DetectorError("only a fitted network detector has a checkpoint")
    report = detector.training_report_
    content: dict[str, Any] = {
        "format": FORMAT, "version": VERSION,
        "params": _stored_params(detector),
        "state_dict": detector.network_.state_dict(),
        "weights_sha256": weights_digest(detector.network_.state_dict()),
        "classes": [int(c) for c in detector.classes_],
        "binary": bool(detector.binary_),
        "representation": detector.representation,
        "window": WINDOW, "features": list(FEATURES), "n_channels": len(FEATURES) * detector.n_joints_,
        "normalisation": ({"mean": [float(v) for v in detector.channel_mean_],
                           "scale": [float(v) for v in detector.channel_scale_]}
                          if detector.standardize else "none (as the paper)"),
        "training": {
            **{k: v for k, v in detector.training_summary_.items() if k != "class_counts"},
            **({"detector": name} if name else {}),
            "class_counts": {str(k): v for k, v in detector.training_summary_["class_counts"].items()},
            "epochs": report.epochs, "best_epoch": report.best_epoch, "seconds": report.seconds,
            "validation_loss": [float(v) for v in report.validation_loss],
        },
        "versions": _versions(),
    }
    if hasattr(detector, "link_classes_"):  # the twin network that names the touched body
        content["link_state_dict"] = detector.link_network_.state_dict()
        content["link_weights_sha256"] = weights_digest(detector.link_network_.state_dict())
        content["link_classes"] = [int(c) for c in detector.link_classes_]
    path = Path(path)
    with atomic_output(path, force=force) as tmp:
        torch.save(content, tmp)
    return path


def load_checkpoint(path: str | os.PathLike, *, representation: str | None = None, n_channels: int | None = None):
    """Rebuild a `NetworkDetector` from a checkpoint.

    Raises
    ------
    DetectorError
        Not a contactbench checkpoint, or it does not match the expected
        representation or channel count, or its weights do not fit the network.
    """
    import numpy as np
    import torch

    from contactbench.learned.network_detector import NetworkDetector

    path = Path(path)
    try:
        content = torch.load(path, weights_only=True)
    except FileNotFoundError:
        raise DetectorError(f"{path}: checkpoint not found") from None
    except Exception as exc:  # torch raises several types for foreign or damaged files
        first = (str(exc).strip().splitlines() or [""])[0][:160]
        raise DetectorError(f"{path}: not a loadable checkpoint ({type(exc).__name__}: {first})") from None
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise DetectorError(f"{path}: not a contactbench network checkpoint")
    state = content.get("state_dict")
    if not _tensors(state):
        raise DetectorError(f"{path}: checkpoint field 'state_dict' must map names to tensors")
    if content.get("weights_sha256") != weights_digest(state):
        raise DetectorError(f"{path}: the weights do not match their SHA-256 (damaged or edited checkpoint)")
    required = {"params": dict, "classes": list, "binary": bool, "representation": str, "n_channels": int,
                "training": dict}
    for key, kind in required.items():
        if not isinstance(content.get(key), kind):
            raise DetectorError(f"{path}: checkpoint field {key!r} is missing or malformed")
    if content.get("version") != VERSION or type(content.get("version")) is not int:
        raise DetectorError(f"{path}: checkpoint version {content.get('version')}, this contactbench reads {VERSION}")
    if representation is not None and content["representation"] != representation:
        raise DetectorError(f"{path}: a {content['representation']!r} model, expected {representation!r}")
    _check_fields(path, content)
    if n_channels is not None and content["n_channels"] != n_channels:
        raise DetectorError(
            f"{path}: trained on {content['n_channels']} channels ({content['n_channels'] // 4} joints), "
            f"the data has {n_channels} ({n_channels // 4} joints)"
        )
    try:
        detector = NetworkDetector(**_restored_params(content["params"]))
        detector.check_params()
    except (TypeError, DetectorError) as exc:
        raise DetectorError(f"{path}: checkpoint parameters are not valid ({' '.join(str(exc).split())[:200]})") \
            from None
    if detector.representation != content["representation"]:
        raise DetectorError(f"{path}: network {detector.network!r} does not use representation "
                            f"{content['representation']!r}")
    n_joints = int(content["n_channels"]) // 4
    detector.network_ = _restored(path, detector.network, len(content["classes"]), n_joints, content["state_dict"])
    detector.classes_ = np.asarray(content["classes"])
    detector.binary_ = content["binary"]
    detector.n_joints_ = n_joints
    detector.training_summary_ = content["training"]
    if detector.isolate:
        link_state: Any = content.get("link_state_dict")
        link_classes: Any = content.get("link_classes")
        if (not _tensors(link_state) or not isinstance(link_classes, list)
                or content.get("link_weights_sha256") != weights_digest(link_state)):
            raise DetectorError(f"{path}: an isolating model without intact link-network weights")
        if (not link_classes or not all(type(c) is int and 1 <= c <= MAX_JOINTS for c in link_classes)
                or link_classes != sorted(set(link_classes))):
            raise DetectorError(f"{path}: checkpoint field 'link_classes' must be distinct bodies 1..{MAX_JOINTS}")
        detector.link_network_ = _restored(path, detector.network, len(link_classes), n_joints, link_state,
                                           "link-network ")
        detector.link_classes_ = np.asarray(link_classes, dtype=np.int64)
    if detector.standardize:
        scaling: Any = content.get("normalisation")
        try:
            mean = np.asarray(scaling["mean"], dtype=np.float64)
            scale = np.asarray(scaling["scale"], dtype=np.float64)
        except (TypeError, KeyError, ValueError):
            raise DetectorError(f"{path}: a standardising model without its channel means and scales") from None
        if mean.shape != (content["n_channels"],) or scale.shape != mean.shape or not (
                np.isfinite(mean).all() and np.isfinite(scale).all() and (scale > 0).all()):
            raise DetectorError(f"{path}: channel means and scales must be {content['n_channels']} finite numbers "
                                "(scales > 0)")
        detector.channel_mean_, detector.channel_scale_ = mean, scale
    detector.fitted_ = True
    return detector


#: Most joints a checkpoint's channel layout may describe (any robot of the table has 6 or 7).
MAX_JOINTS = 64


def _stored_params(detector) -> dict[str, Any]:
    """The detector's parameters as plain values (None left out), a part as its class name and parameters."""
    from contactbench.data.atomic import plain
    from contactbench.data.params import Params

    stored: dict[str, Any] = {}
    for name, value in detector.get_params(deep=False).items():
        if isinstance(value, Params):
            stored[name] = {"part": type(value).__name__, "params": plain(value.leaf_params())}
        elif value is not None:
            stored[name] = value
    return stored


#: Parameters that came after some checkpoints were kept -> the value that keeps such a file's meaning (a link
#: twin trained as the classifier, before it trained on levelled windows for the body).
ADDED = {"link_training": "twin"}


def _restored_params(params: dict[str, Any]) -> dict[str, Any]:
    """`_stored_params` read back: each part rebuilt as the residual estimator of `contactbench.observers` it
    names. Checkpoints written before the estimator was a part say ``tau_ext_source="momentum"``: the
    hybrid's ``MomentumObserver(gain=25.0)``; a parameter they lack takes its `ADDED` value."""
    from contactbench import observers
    from contactbench.observers.residuals import MomentumObserver, ResidualEstimator

    restored = {**ADDED, **params}
    for name, value in params.items():
        if name == "tau_ext_source" and value == "momentum":
            restored[name] = MomentumObserver(gain=25.0)
        elif isinstance(value, dict):
            kind, values = value.get("part"), value.get("params")
            part = getattr(observers, kind) if isinstance(kind, str) and kind in observers.__all__ else None
            if not (isinstance(part, type) and issubclass(part, ResidualEstimator)) or not isinstance(values, dict) \
                    or set(value) != {"part", "params"}:
                raise DetectorError(f"parameter {name} names no residual estimator of contactbench.observers")
            restored[name] = part().set_params(**values)
    return restored


def _tensors(state: Any) -> bool:
    """Whether a stored state dict is what torch writes: tensor values under string names."""
    import torch

    return isinstance(state, dict) and bool(state) and all(
        isinstance(k, str) and type(v) is torch.Tensor for k, v in state.items())


def _check_fields(path: Path, content: dict[str, Any]) -> None:
    """The channel count, classes and training summary of a checkpoint: values the network can have."""
    from contactbench.data.recording import GESTURES
    from contactbench.representations.windows import FEATURES

    channels, classes = content["n_channels"], content["classes"]
    if isinstance(channels, bool) or channels % len(FEATURES) or not 1 <= channels // len(FEATURES) <= MAX_JOINTS:
        raise DetectorError(f"{path}: checkpoint field 'n_channels' ({channels}) must be {len(FEATURES)} per joint, "
                            f"1 to {MAX_JOINTS} joints")
    wanted = [0, 1] if content["binary"] else sorted(GESTURES)
    if (len(classes) < 2 or not all(type(c) is int for c in classes) or classes != sorted(set(classes))
            or not set(classes) <= set(wanted)):
        raise DetectorError(f"{path}: checkpoint field 'classes' must be distinct, sorted classes among {wanted}")
    name = content["training"].get("detector")
    if name is not None and not isinstance(name, str):
        raise DetectorError(f"{path}: checkpoint field 'training.detector' must be a detector name")


def _restored(path: Path, name: str, n_classes: int, n_joints: int, state: dict, what: str = ""):
    """A network of architecture ``name`` with the stored weights, in eval mode."""
    from contactbench.learned.models import build_network

    network = build_network(name, n_classes, n_joints)
    expected = network.state_dict()
    if set(state) != set(expected):
        raise DetectorError(f"{path}: {what}weights do not fit network {name!r} (other tensor names)")
    for key, tensor in expected.items():
        given = state[key]
        if given.shape != tensor.shape or given.dtype != tensor.dtype:
            raise DetectorError(f"{path}: {what}tensor {key!r} is {given.dtype} {tuple(given.shape)}, network {name!r} "
                                f"built from the checkpoint's parameters takes {tensor.dtype} {tuple(tensor.shape)}")
        if given.is_floating_point() and not bool(given.isfinite().all()):
            raise DetectorError(f"{path}: {what}tensor {key!r} holds values that are not finite")
    try:
        network.load_state_dict(state)
    except RuntimeError as exc:
        raise DetectorError(f"{path}: {what}weights do not fit network {name!r} ({exc})") from None
    network.eval()
    return network
