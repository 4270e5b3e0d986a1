"""Importers for real robot logs: the paper's labelled CSV and the Gaz et al. text logs.

- Song et al. 2025 / Rezayati's 73-column CSV (``labeled_data.csv``, gzip accepted),
  200 Hz, static pose, glove contact label (docs/paper_notes.md §1.1). The trial
  name's letter is the touched link: a = link 7 ... g = link 1.
- Gaz et al. 2019 exciting-trajectory log: four one-number-per-line text files
  (time, then q, dq, tau_J sample-major), about 1 kHz, free motion without the
  hand, no contact at any sample. It has no desired signals; they stay absent.
"""

from __future__ import annotations

import gzip
import re
import warnings
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from contactbench.data.errors import ContactbenchError, FormatError
from contactbench.data.recording import Recording, RecordingMeta
from contactbench.data.robots import DEFAULT_ROBOT, ROBOTS

#: The paper's CSV and the Gaz et al. logs come from a Panda.
N_JOINTS = ROBOTS[DEFAULT_ROBOT].n_joints
PAPER_FIELDS = ("tau_J", "tau_J_d", "tau_ext", "q", "q_d", "dq", "dq_d", "e", "de", "etau_J")
PAPER_COLUMNS = ("index", "time", *(f"{f}{j}" for f in PAPER_FIELDS for j in range(N_JOINTS)), "label")

#: Trial letter -> touched link (``dict_label`` of the paper repo's labelling notebook).
TRIAL_LINK = {"a": 7, "b": 6, "c": 5, "d": 4, "e": 3, "f": 2, "g": 1}

GAZ_FILES = {
    "time": "exciting_traj_time.txt",
    "q": "exciting_traj_positions.txt",
    "dq": "exciting_traj_velocity.txt",
    "tau_J": "exciting_traj_torques.txt",
}


def _paper_trial_name(path: Path) -> str:
    stem = path.name
    for suffix in (".gz", ".csv"):
        stem = stem.removesuffix(suffix)
    if stem == "labeled_data":
        return path.parent.name
    return stem.removesuffix("_labeled_data")


def is_paper_csv(path: Path) -> bool:
    """Whether a file name looks like the paper's labelled CSV."""
    return path.is_file() and (path.name.endswith(".csv") or path.name.endswith(".csv.gz"))


def _drop_repeated_rows(path: Path, numeric):
    """Drop rows that repeat the previous row's time stamp.

    The real trials hold a few rows (8-15 per trial) that are exact copies of the
    row before: one robot-state message logged twice, followed by a 10 ms gap.
    They carry no information and break strictly increasing time, so they go;
    a repeated stamp with different values is an error.
    """
    time = numeric["time"].to_numpy()
    repeated = np.flatnonzero(np.diff(time) <= 0) + 1
    values = numeric.drop(columns=["index"]).to_numpy()
    for k in repeated:
        if time[k] < time[k - 1] or not np.array_equal(values[k], values[k - 1]):
            raise FormatError(
                f"{path}: time goes from {time[k - 1]} s to {time[k]} s at data row {k + 1} with different values"
            )
    return numeric.drop(index=numeric.index[repeated]).reset_index(drop=True), int(repeated.size)


def read_paper_csv(path: str | Path) -> Recording:
    """Read one 73-column labelled CSV of Song et al. 2025 (plain or gzip).

    Returns
    -------
    Recording
        200 Hz, with ``q_d``, ``dq_d``, ``tau_J_d``, ``tau_ext`` and contact labels;
        ``meta.extra["touched_link"]`` holds the link the trial letter names and
        ``meta.extra["repeated_rows_dropped"]`` the duplicated rows removed.
    """
    import pandas as pd

    path = Path(path)
    try:
        frame = pd.read_csv(path, compression="infer")
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    except (OSError, EOFError, UnicodeDecodeError, zlib.error, ValueError, pd.errors.ParserError,
            pd.errors.EmptyDataError) as exc:
        raise FormatError(f"{path}: not a readable CSV ({exc})") from None
    missing = [c for c in PAPER_COLUMNS if c not in frame.columns]
    if missing:
        raise FormatError(
            f"{path}: not the paper's 73-column labelled CSV; missing columns {', '.join(missing[:5])}"
            + (" ..." if len(missing) > 5 else "")
        )
    numeric = frame[list(PAPER_COLUMNS)].apply(pd.to_numeric, errors="coerce")
    if numeric.isna().any().any():
        column = numeric.columns[numeric.isna().any()].tolist()[0]
        row = int(numeric[column].isna().to_numpy().argmax())
        raise FormatError(f"{path}: column {column!r} has a missing or non-numeric value at data row {row + 1}")

    numeric, dropped = _drop_repeated_rows(path, numeric)
    times = numeric["time"].to_numpy(dtype=np.float64)
    if times.size < 2 or not (np.all(np.isfinite(times)) and times.min() >= 0 and times.max() < 2.0**31):
        raise FormatError(f"{path}: column 'time' must hold at least two finite seconds in [0, 2^31)")

    def block(name: str) -> np.ndarray:
        return numeric[[f"{name}{j}" for j in range(N_JOINTS)]].to_numpy(dtype=np.float64)

    trial = _paper_trial_name(path)
    extra: dict = {"format": "song2025-labeled-csv", "repeated_rows_dropped": dropped}
    letter = re.match(r"([a-g])\d+", trial)
    if letter:
        extra["touched_link"] = TRIAL_LINK[letter.group(1)]
    pose = next((part for part in path.parts if re.fullmatch(r"(?:.*_)?configuration\d+", part)), None)
    if pose is not None:
        pose = re.search(r"configuration\d+", pose).group(0)
    meta = RecordingMeta(
        name=trial, robot=DEFAULT_ROBOT, hand=True, pose=pose, source=path.name, trial=trial, fs=200.0, extra=extra
    )
    label = numeric["label"].to_numpy()
    if not np.all(np.isin(label, (0, 1))):
        raise FormatError(f"{path}: column 'label' must hold 0/1 contact flags")
    try:
        return Recording(
            t=numeric["time"].to_numpy(dtype=np.float64),
            q=block("q"), dq=block("dq"), tau_J=block("tau_J"),
            q_d=block("q_d"), dq_d=block("dq_d"), tau_J_d=block("tau_J_d"), tau_ext=block("tau_ext"),
            contact=label.astype(np.uint8), meta=meta,
        )
    except ContactbenchError as exc:  # inconsistent values (infinite, time going back): name the file
        raise FormatError(f"{path}: {exc}") from None


def _gaz_file(folder: Path, stem: str) -> Path | None:
    for candidate in (folder / stem, folder / f"{stem}.gz"):
        if candidate.is_file():
            return candidate
    return None


def is_gaz_folder(path: Path) -> bool:
    """Whether a folder holds a Gaz et al. exciting-trajectory log."""
    return path.is_dir() and _gaz_file(path, GAZ_FILES["time"]) is not None


def _read_numbers(path: Path) -> np.ndarray:
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rt") as stream, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # an empty file is reported below, as an error
            values = np.loadtxt(stream, dtype=np.float64, ndmin=1)
    except (OSError, EOFError, ValueError, UnicodeDecodeError, zlib.error) as exc:
        raise FormatError(f"{path}: cannot read numbers ({type(exc).__name__})") from None
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise FormatError(f"{path}: holds no numbers, or non-finite ones")
    return values


def read_gaz_log(folder: str | Path) -> Recording:
    """Read the Gaz et al. 2019 free-motion log (no hand, no contact, no desired signals).

    Every sample is labelled no-contact; ``q_d``/``dq_d``/``tau_J_d``/``tau_ext`` stay absent.
    """
    folder = Path(folder)
    arrays = {}
    for key, stem in GAZ_FILES.items():
        path = _gaz_file(folder, stem)
        if path is None:
            raise FormatError(f"{folder}: missing {stem}[.gz] of the Gaz et al. log")
        arrays[key] = _read_numbers(path)
    n = arrays["time"].size
    for key in ("q", "dq", "tau_J"):
        values = arrays[key]
        if values.size != n * N_JOINTS:
            raise FormatError(
                f"{_gaz_file(folder, GAZ_FILES[key])}: holds {values.size} numbers, "
                f"expected {n} samples x {N_JOINTS} joints"
            )
        arrays[key] = values.reshape(n, N_JOINTS)
    meta = RecordingMeta(
        name=folder.name, robot=DEFAULT_ROBOT, hand=False, pose="free-motion", source=folder.name, trial=folder.name,
        fs=1000.0, extra={"format": "gaz2019-text-log", "motion": "free"},
    )
    try:
        return Recording(
            t=arrays["time"] - arrays["time"][0], q=arrays["q"], dq=arrays["dq"], tau_J=arrays["tau_J"],
            contact=np.zeros(n, np.uint8), meta=meta,
        )
    except ContactbenchError as exc:
        raise FormatError(f"{folder}: {exc}") from None


def find_sources(paths: Iterable[str | Path], bag_options=None) -> list[tuple[Path, Callable[[Path], list[Recording]]]]:
    """Expand files and folders into (source, reader) pairs, in a stable order; a reader returns recordings.

    A folder is a Gaz log or a ROS 2 bag (``metadata.yaml``) if it holds one; otherwise its
    labelled CSVs (``labeled_data.csv`` or ``<trial>_labeled_data.csv``, gzip or not), MCAP
    files, ROS 1 ``.bag`` and ``.db3`` files are taken, recursively. A file named explicitly
    is taken by its type. An MCAP file is a contactbench recording when it carries
    contactbench metadata, a ROS 2 bag otherwise. ``bag_options`` (`data.bags.BagOptions`)
    say how to read bags.
    """
    from contactbench.data.bags import BagOptions, is_bag

    options = bag_options or BagOptions()
    found: list[tuple[Path, Callable[[Path], list[Recording]]]] = []

    def add(path: Path) -> bool:
        reader = _reader(path, options)
        if reader is not None:
            found.append((path, reader))
        return reader is not None

    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise FormatError(f"{path}: no such file or folder")
        if is_gaz_folder(path) or is_bag(path):
            add(path)
        elif path.is_dir():
            children = sorted(p for p in path.rglob("*") if p.is_file() or is_gaz_folder(p) or is_bag(p))
            whole = [p for p in children if p.is_dir()]  # Gaz logs and bag folders are read whole
            for child in children:
                if child.is_dir() or not any(w in child.parents for w in whole):
                    if not (is_paper_csv(child) and _paper_trial_name(child) == child.name.split(".")[0]):
                        add(child)
        elif not add(path):
            raise FormatError(f"{path}: not a recognised log (paper CSV, Gaz log folder, MCAP, ROS 1 or ROS 2 bag)")
    if not found:
        raise FormatError(f"no importable logs in {', '.join(str(p) for p in paths)}")
    return found


def _reader(path: Path, options) -> Callable[[Path], list[Recording]] | None:
    """The reader of one source, or None for a file that is not a log."""
    from contactbench.data.bags import is_bag, read_bag
    from contactbench.data.mcap_io import read_mcap, read_metadata

    if is_gaz_folder(path):
        return lambda p: [read_gaz_log(p)]
    if is_bag(path):
        return lambda p: read_bag(p, options)
    if path.is_file() and is_paper_csv(path):
        return lambda p: [read_paper_csv(p)]
    if path.is_file() and path.suffix == ".mcap":
        return lambda p: [read_mcap(p)] if read_metadata(p) else read_bag(p, options)
    return None
