"""Evaluation protocols: which recordings train and which test, by recording, never by window.

=================  ===============================================================================
protocol           folds
=================  ===============================================================================
``exp1``           pose 1 only: recordings ending -01..-03 train, -04..-05 test (disjoint trials)
``exp2``           train poses 1-3, test pose 4 (Song et al. 2025, EXP2)
``lopo``           leave one pose out: one fold per pose
``exp3``           the exp2 split, meant for the architecture variants (28+1, 7+1, 4+7)
``real-contact``   real static trials (binary contact): a4 b6 c2 d3 f2 train, the other five test
``real-loto``      real static trials, leave one trial out
=================  ===============================================================================

A model-based detector is tuned (``fit``) on the training side only; learned ones
train there. Free-motion recordings are used wherever their pose is: they add
no-contact motion to training and false alarms to testing.
"""

from __future__ import annotations

from dataclasses import dataclass

from data.dataset import Dataset, DatasetEntry
from data.errors import ContactbenchError

#: The variants EXP3 compares (kernel depths 28+1, 7+1, 4+7).
EXP3_DETECTORS = ("stft2dcnn", "stft3dcnn", "stft3dcnn-4+7", "stt2dcnn", "stt3dcnn-7+1", "stt3dcnn")
REAL_TRAIN = ("a4", "b6", "c2", "d3", "f2")


@dataclass(frozen=True)
class Fold:
    """One train/test split, by recording name."""

    name: str
    train: tuple[str, ...]
    test: tuple[str, ...]


def _names(entries: list[DatasetEntry]) -> tuple[str, ...]:
    return tuple(e.name for e in entries)


def _check(protocol: str, folds: list[Fold], dataset: Dataset) -> list[Fold]:
    for fold in folds:
        if not fold.train or not fold.test:
            poses = sorted({str(e.pose) for e in dataset.entries})
            raise ContactbenchError(
                f"{dataset.root}: protocol {protocol!r} finds no {'training' if not fold.train else 'test'} recordings "
                f"for fold {fold.name!r} (poses here: {', '.join(poses)})"
            )
    return folds


def folds(protocol: str, dataset: Dataset) -> list[Fold]:
    """The folds of a protocol over a dataset."""
    entries = [e for e in dataset.entries if e.labels.get("labelled")]
    by_pose = lambda pose: [e for e in entries if e.pose == pose]  # noqa: E731
    if protocol == "exp1":
        pose1 = by_pose("1")
        test = [e for e in pose1 if e.name.endswith(("-04", "-05"))]
        train = [e for e in pose1 if e not in test]
        result = [Fold("pose1", _names(train), _names(test))]
    elif protocol in ("exp2", "exp3"):
        train = [e for e in entries if e.pose in ("1", "2", "3")]
        result = [Fold("train123-test4", _names(train), _names(by_pose("4")))]
    elif protocol == "lopo":
        poses = sorted({e.pose for e in entries if e.pose is not None})
        result = [Fold(f"test{p}", _names([e for e in entries if e.pose != p]), _names(by_pose(p))) for p in poses]
    elif protocol == "real-contact":
        train = [e for e in entries if e.name in REAL_TRAIN]
        test = [e for e in entries if e.name not in REAL_TRAIN and e.labels.get("contact_events", 0) > 0]
        result = [Fold("fixed", _names(train), _names(test))]
    elif protocol == "real-loto":
        trials = [e for e in entries if e.labels.get("contact_events", 0) > 0]
        result = [Fold(e.name, _names([o for o in trials if o is not e]), (e.name,)) for e in trials]
    else:
        raise ContactbenchError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
    return _check(protocol, result, dataset)


PROTOCOLS = ("exp1", "exp2", "lopo", "exp3", "real-contact", "real-loto")
