"""Training of the paper's networks: Adam, cross-entropy, early stopping on validation loss.

Settings of Song et al.'s code (docs/paper_notes.md §3): Adam lr 1e-3, batch 64,
shuffled, cross-entropy, early stopping on the validation loss with patience 10
and min_delta 1e-4, best weights restored, at most 150 epochs. Unlike their code,
the validation set is whole recordings: overlapping windows of one recording never
sit on both sides. Seeded and deterministic on the CPU.

``split="leaky-random-windows"`` reproduces the paper's offline split instead, for
comparison only and never by default: the windows of all training recordings are
shuffled together and split at random (`split_random_windows`), so windows that
overlap by half a window, cut from the same recordings, sit in train, validation and
test alike. That split is LEAKY: its validation loss and its test figures measure
recall of neighbouring windows, not generalisation to a new recording.

``precision="bfloat16"`` trains in mixed precision: the forward and backward passes
run under bfloat16 autocast (convolutions and linear layers in bfloat16, on the
CPU's AMX / AVX512-BF16 units), while the weights, the optimiser, the loss and the
validation loss that stops training stay float32, and inference is always float32.
It changes the trained weights (bfloat16 keeps 8 significant bits), so figures
differ from float32 training by what a second seed would change; `compare run`
records the option with every result.
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from contactbench.data.errors import DetectorError

MIN_RECORDINGS_FOR_VALIDATION = 5
#: How the training windows are split (`TrainingConfig.split`): whole recordings, or the paper's leaky shuffle.
SPLITS = ("recording", "leaky-random-windows")
#: The paper code's random window split (paper_code_notes.md §1.4, ``ProcessData/6_csvTrainTestSplit.py``):
#: ``train_test_split(test_size=0.2, random_state=42)`` over windows, then 20 % of the rest validates.
PAPER_SPLIT_SEED = 42
PAPER_TEST_FRACTION = 0.2


@dataclass(frozen=True)
class TrainingConfig:
    """Optimiser and stopping settings (defaults: the paper's)."""

    learning_rate: float = 1e-3
    batch_size: int = 64
    max_epochs: int = 150
    patience: int = 10
    min_delta: float = 1e-4
    validation_fraction: float = 0.2
    seed: int = 0
    precision: str = "float32"  # or "bfloat16": mixed-precision training (module docstring)
    split: str = "recording"  # or "leaky-random-windows": the paper's leaky window shuffle (module docstring)


@dataclass
class TrainingReport:
    """What happened during training."""

    epochs: int
    best_epoch: int
    train_loss: list[float] = field(default_factory=list)
    validation_loss: list[float] = field(default_factory=list)
    seconds: float = 0.0
    validation_recordings: list[str] = field(default_factory=list)  # the held-out recordings (names)
    #: indices of the windows held out as a test set (only with the leaky split), else None
    held_out_test: np.ndarray | None = None


def split_by_recording(groups: np.ndarray, fraction: float, seed: int,
                       strata: dict[str, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (train, validation) over windows, holding out whole recordings.

    With fewer than `MIN_RECORDINGS_FOR_VALIDATION` recordings nothing is held out
    (one held-out recording of one gesture would stop training on noise); training
    then runs its full epoch budget and keeps the last weights. With ``strata``
    (recording name -> class), each class with two recordings or more gives the
    rounded share of its recordings, at least one, and keeps one for training.
    """
    names = np.unique(groups)
    if names.size < MIN_RECORDINGS_FOR_VALIDATION:
        return np.ones(groups.size, bool), np.zeros(groups.size, bool)
    rng = np.random.default_rng(seed)
    if strata is None:
        count = min(names.size - 1, max(1, int(round(fraction * names.size))))
        held = list(rng.choice(names, size=count, replace=False))
    else:
        held = []
        for stratum in sorted({strata.get(str(n), 0) for n in names}):
            members = np.array([n for n in names if strata.get(str(n), 0) == stratum])
            if members.size >= 2:
                count = min(members.size - 1, max(1, int(round(fraction * members.size))))
                held += list(rng.choice(members, size=count, replace=False))
    validation = np.isin(groups, held)
    return ~validation, validation


def split_random_windows(n_windows: int, validation_fraction: float, seed: int = PAPER_SPLIT_SEED,
                         test_fraction: float = PAPER_TEST_FRACTION) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boolean masks (train, validation, test) over windows shuffled across recordings: LEAKY.

    The paper code's offline split (paper_code_notes.md §1.4): scikit-learn's
    ``train_test_split`` with ``random_state=seed`` (42 in ``6_csvTrainTestSplit.py``) holds out
    ``test_fraction`` of the windows (0.2), then ``validation_fraction`` of the rest validates
    (0.2 of the remainder, as its ``random_split``; here drawn with ``seed + 1``): 64 / 16 / 20 %.
    Neighbouring windows overlap and come from the same recordings, so every part holds windows
    of every recording; figures on this test set are not figures on unseen recordings.
    """
    from sklearn.model_selection import train_test_split

    index = np.arange(n_windows)
    masks = [np.zeros(n_windows, bool) for _ in range(3)]
    rest, test = train_test_split(index, test_size=test_fraction, random_state=seed)
    train, validation = train_test_split(rest, test_size=validation_fraction, random_state=seed + 1)
    for mask, part in zip(masks, (train, validation, test)):
        mask[part] = True
    return masks[0], masks[1], masks[2]


def train_network(
    network, X: np.ndarray, y: np.ndarray, groups: np.ndarray, config: TrainingConfig = TrainingConfig(),
    class_weights: np.ndarray | None = None, strata: dict[str, int] | None = None, validate: bool = True,
) -> TrainingReport:
    """Train ``network`` in place on windows ``X`` (float32) with labels ``y``; best weights restored.

    ``validate=False`` holds nothing out: all ``config.max_epochs`` run and the last weights stay.
    ``strata`` (recording name -> gesture) stratifies the validation recordings (`split_by_recording`).
    With ``config.split == "leaky-random-windows"`` the windows are split as the paper's code splits
    them (`split_random_windows`, LEAKY): training and validation use 80 % of them, and the indices of
    the other 20 % are the report's ``held_out_test``.
    """
    import time

    import torch
    from torch import nn

    if len(X) == 0:
        raise DetectorError("no training windows")
    keep_freed_memory()
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    test_index = None
    if not validate:
        train_mask, val_mask = np.ones(len(X), bool), np.zeros(len(X), bool)
    elif config.split == "leaky-random-windows":
        train_mask, val_mask, test_mask = split_random_windows(len(X), config.validation_fraction)
        test_index = np.flatnonzero(test_mask)
    elif config.split == "recording":
        train_mask, val_mask = split_by_recording(groups, config.validation_fraction, config.seed, strata)
    else:
        raise DetectorError(f"split must be one of {', '.join(SPLITS)}, not {config.split!r}")
    X_train = torch.as_tensor(X[train_mask], dtype=torch.float32)
    y_train = torch.as_tensor(y[train_mask], dtype=torch.long)
    X_val = torch.as_tensor(X[val_mask], dtype=torch.float32)
    y_val = torch.as_tensor(y[val_mask], dtype=torch.long)
    weight = None if class_weights is None else torch.as_tensor(class_weights, dtype=torch.float32)
    loss_fn = nn.CrossEntropyLoss(weight=weight)
    optimiser = torch.optim.Adam(network.parameters(), lr=config.learning_rate)
    report = TrainingReport(epochs=0, best_epoch=0, held_out_test=test_index,
                            validation_recordings=sorted(str(g) for g in np.unique(groups[val_mask])))
    forward = _forward_in(config.precision, network)
    best_loss, best_state, waited = np.inf, copy.deepcopy(network.state_dict()), 0
    start = time.perf_counter()
    for epoch in range(config.max_epochs):
        network.train()
        order = torch.randperm(len(X_train), generator=generator)
        total = 0.0
        for begin in range(0, len(order), config.batch_size):
            batch = order[begin:begin + config.batch_size]
            optimiser.zero_grad()
            loss = loss_fn(forward(X_train[batch]), y_train[batch])
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
        report.train_loss.append(total / len(X_train))
        if len(X_val) == 0:  # nothing held out: run the full budget, keep the last weights
            report.validation_loss.append(float("nan"))
            report.epochs = report.best_epoch = epoch + 1
            best_state = copy.deepcopy(network.state_dict())
            continue
        else:
            network.eval()
            monitored = _validation_loss(network, X_val, y_val, loss_fn, config.batch_size)
        report.validation_loss.append(monitored)
        report.epochs = epoch + 1
        if monitored < best_loss - config.min_delta:
            best_loss, best_state, waited, report.best_epoch = (
                monitored,
                copy.deepcopy(network.state_dict()),
                0,
                epoch + 1,
            )
        else:
            waited += 1
            if waited >= config.patience:
                break
    network.load_state_dict(best_state)
    network.eval()
    report.seconds = time.perf_counter() - start
    return report


#: glibc `mallopt` settings for training (bytes): blocks up to 32 MiB (glibc's largest mmap threshold) come from
#: the heap, and up to 256 MiB of freed heap stays mapped instead of going back to the kernel.
MMAP_THRESHOLD, TRIM_THRESHOLD = 32 << 20, 256 << 20


def keep_freed_memory() -> bool:
    """Let the C allocator reuse freed memory across training steps instead of returning it (glibc only).

    A training step allocates and frees the same activation and gradient buffers (megabytes each) every
    time. By default glibc serves blocks above its dynamic mmap threshold with fresh mappings and trims the
    heap's freed top, so each step page-faults its buffers in again: 10-25 ms of system time of a
    100-250 ms STFT3DCNN step on a 2-core AVX2 machine (`benchmarks/train_step_profile.py`). Fixed thresholds
    (`MMAP_THRESHOLD`, `TRIM_THRESHOLD`) keep them mapped; the process then holds up to 256 MiB it freed.
    Arithmetic is unchanged. Returns whether the settings took (False off glibc).
    """
    import ctypes
    import ctypes.util

    global _memory_kept
    if _memory_kept is None:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            mallopt = libc.mallopt
        except (OSError, AttributeError):
            _memory_kept = False
        else:
            m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
            _memory_kept = bool(mallopt(m_mmap_threshold, MMAP_THRESHOLD)) and bool(
                mallopt(m_trim_threshold, TRIM_THRESHOLD))
    return _memory_kept


_memory_kept: bool | None = None


def _validation_loss(network, X, y, loss_fn, batch_size: int) -> float:
    """The loss over the validation windows, their logits computed in training-size batches (on a
    CPU a 64-window batch runs the convolutions 1.4-2.5x faster per window than one batch of
    thousands); one loss over all logits, as a single pass reduces them."""
    import torch

    with torch.no_grad():
        logits = torch.cat([network(X[begin:begin + batch_size]) for begin in range(0, len(X), batch_size)])
        return float(loss_fn(logits, y))


PRECISIONS = ("float32", "bfloat16")


def resolve_precision(precision: str) -> str:
    """``"auto"``: bfloat16 where the CPU runs it natively (`bfloat16_supported`), else float32."""
    if precision == "auto":
        return "bfloat16" if bfloat16_supported() else "float32"
    if precision not in PRECISIONS:
        raise DetectorError(f"precision must be one of {', '.join(PRECISIONS)} or 'auto', not {precision!r}")
    return precision


def bfloat16_supported() -> bool:
    """Whether this CPU runs bfloat16 convolutions natively (oneDNN: AVX512-BF16 or AMX)."""
    import torch

    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def _forward_in(precision: str, network):
    """The training forward pass: plain float32, or under bfloat16 autocast with float32 logits."""
    import torch

    if resolve_precision(precision) == "float32":
        return network
    if not bfloat16_supported():
        raise DetectorError("precision 'bfloat16' needs a CPU with AVX512-BF16 or AMX (this one has neither); "
                            "use precision 'float32'")

    def mixed(x):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            logits = network(x)
        return logits.float()

    return mixed


def balanced_weights(y: np.ndarray, n_classes: int) -> np.ndarray:
    """Inverse-frequency class weights (mean 1), for imbalanced window sets."""
    counts = np.bincount(y, minlength=n_classes).astype(np.float64)
    weights = np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / n_classes, 0.0)
    return weights / weights[counts > 0].mean()


#: Bytes of training tensors one process keeps for detectors that ask again (`windows_and_labels`).
TENSOR_MEMO_BYTES = 1 << 30
_tensor_memo: OrderedDict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()


def windows_and_labels(recordings: Sequence, representation, *, hop: int, label_mode: str, binary: bool,
                       channels, name: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training tensors from recordings: representation of every window, its label, its recording.

    With ``name`` (the representation's name: the same name must mean the same function), the
    tensors are computed once per process for the same conditioned channels and labels and handed
    to every later caller (read-only arrays): the detectors of a run that share a representation
    and a fold train on one computation. The key is a digest of the channel matrices, labels and
    settings themselves, so a changed recording or option never reuses stale tensors; the least
    recently used entries leave beyond `TENSOR_MEMO_BYTES`.
    """
    from contactbench.representations.windows import window_ends, window_labels, windows

    matrices, label_sets = [], []
    for recording in recordings:
        labels = recording.gesture if recording.gesture is not None and not binary else recording.contact
        if labels is None and window_ends(recording.n_samples, hop).size:
            raise DetectorError(f"recording {recording.name!r}: no labels to train on")
        matrices.append(np.ascontiguousarray(channels(recording)))
        label_sets.append(None if labels is None else labels.astype(np.int64))
    key = None if name is None else _tensor_key(recordings, matrices, label_sets, name, hop, label_mode)
    if key in _tensor_memo:
        _tensor_memo.move_to_end(key)
        return _tensor_memo[key]
    X, y, groups = [], [], []
    for recording, matrix, labels in zip(recordings, matrices, label_sets):
        ends = window_ends(recording.n_samples, hop)
        if ends.size == 0:
            continue
        X.append(representation(windows(matrix, ends)).astype(np.float32))
        y.append(window_labels(labels, ends, mode=label_mode))
        groups.append(np.full(ends.size, recording.name, dtype=object))
    if not X:
        raise DetectorError("recordings too short for a single window")
    tensors = (np.concatenate(X), np.concatenate(y), np.concatenate(groups))
    if key is not None:
        for array in tensors:
            array.flags.writeable = False
        _tensor_memo[key] = tensors
        while len(_tensor_memo) > 1 and sum(t[0].nbytes for t in _tensor_memo.values()) > TENSOR_MEMO_BYTES:
            _tensor_memo.popitem(last=False)
    return tensors


def clear_tensor_memo() -> None:
    """Drop every training tensor `windows_and_labels` keeps."""
    _tensor_memo.clear()


def _tensor_key(recordings, matrices, label_sets, name: str, hop: int, label_mode: str) -> str:
    import hashlib

    digest = hashlib.blake2b(repr((name, hop, label_mode)).encode(), digest_size=20)
    for recording, matrix, labels in zip(recordings, matrices, label_sets):
        digest.update(repr((recording.name, matrix.shape, str(matrix.dtype))).encode())
        digest.update(matrix.data)
        digest.update(b"-" if labels is None else labels.data)
    return digest.hexdigest()
