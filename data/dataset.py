"""Datasets: a folder of MCAP recordings plus a ``dataset.json`` index.

The index holds one entry per recording (file, robot, pose, trial, source, label
summary) so that protocols can split by pose or trial without decoding files.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from contactbench.data.atomic import read_json, write_json
from contactbench.data.errors import FormatError, OutputExistsError
from contactbench.data.recording import Recording, safe_name

INDEX_NAME = "dataset.json"
INDEX_FORMAT = "contactbench-dataset"
INDEX_VERSION = 1


@dataclass(frozen=True)
class DatasetEntry:
    """One recording of a dataset index."""

    file: str
    name: str
    robot: str
    pose: str | None
    trial: str | None
    source: str
    n_samples: int
    duration_s: float
    fs: float
    labels: dict[str, Any] = field(default_factory=dict)
    link: int | None = None  # the touched link, where a whole recording touches one (real trials)

    @classmethod
    def describe(cls, recording: Recording, file: str) -> DatasetEntry:
        """The index entry of a recording stored as ``file`` (relative to the dataset root)."""
        return cls(
            file=file, name=recording.name, robot=recording.meta.robot, pose=recording.meta.pose,
            trial=recording.meta.trial, source=recording.meta.source, n_samples=recording.n_samples,
            duration_s=round(recording.duration, 6), fs=round(recording.fs, 6), labels=recording.label_summary(),
            link=recording.meta.extra.get("touched_link"),
        )


def _entry(index: Path, k: int, item: Any) -> DatasetEntry:
    """One index entry, its fields checked (an index is a file anyone can edit)."""
    kinds = {"file": str, "name": str, "robot": str, "source": str, "n_samples": int, "duration_s": (int, float),
             "fs": (int, float), "labels": dict}
    optional = {"pose": str, "trial": str, "link": int}
    if not isinstance(item, dict):
        raise FormatError(f"{index}: recordings[{k}] must be an object")
    unknown = sorted(set(item) - set(kinds) - set(optional))
    missing = sorted(set(kinds) - set(item) | {"pose", "trial"} - set(item))  # these two may be null, not absent
    if unknown or missing:
        raise FormatError(f"{index}: recordings[{k}] has {'unknown' if unknown else 'missing'} field(s) "
                          f"{', '.join(unknown or missing)}")
    for name, kind in {**kinds, **optional}.items():
        value = item.get(name)
        if (name in optional and value is None) or (isinstance(value, kind) and not isinstance(value, bool)):
            continue
        raise FormatError(f"{index}: recordings[{k}] field {name!r} has the wrong type ({type(value).__name__})")
    if not item["name"] or item["name"] != safe_name(item["name"]):
        raise FormatError(f"{index}: recordings[{k}] name {item['name'][:80]!r} is not a plain name")
    where = f"{index}: recordings[{k}] ({item['name']})"
    file = item["file"]
    if not file.endswith(".mcap") or not all(c.isprintable() for c in file) or "\\" in file:
        raise FormatError(f"{where} field 'file' must be a plain .mcap path, got {file[:80]!r}")
    if not item["robot"] or item["robot"] != safe_name(item["robot"]):
        raise FormatError(f"{where} field 'robot' is not a plain robot name, got {item['robot'][:80]!r}")
    if not 2 <= item["n_samples"] <= MAX_SAMPLES:
        raise FormatError(f"{where} field 'n_samples' must be 2 to {MAX_SAMPLES}, got {item['n_samples']}")
    for name, high in (("fs", 1e6), ("duration_s", 1e9)):
        if not (math.isfinite(item[name]) and 0 < item[name] <= high):
            raise FormatError(f"{where} field {name!r} must be a finite number in (0, {high:g}], got {item[name]!r}")
    if item.get("link") is not None and not 0 <= item["link"] <= 64:
        raise FormatError(f"{where} field 'link' must be a body number 0..64, got {item['link']}")
    _labels(where, item["labels"], item["n_samples"])
    return DatasetEntry(**item)


#: Most samples one index entry may claim (a day at 10 kHz).
MAX_SAMPLES = 10**9


def _labels(where: str, labels: dict[str, Any], n_samples: int) -> None:
    """An entry's label summary as `Recording.label_summary` writes it: known keys, each of its type and range."""
    from contactbench.data.recording import GESTURES

    def count(value: Any, high: int) -> bool:
        return type(value) is int and 0 <= value <= high

    unknown = sorted(set(labels) - {"labelled", "contact_samples", "contact_fraction", "contact_events",
                                    "gesture_events"})
    if unknown or not isinstance(labels.get("labelled"), bool):
        raise FormatError(f"{where} field 'labels' must hold 'labelled' (true/false) and the label counts only")
    if not labels["labelled"]:
        if len(labels) > 1:
            raise FormatError(f"{where} field 'labels': an unlabelled recording has no label counts")
        return
    fraction = labels.get("contact_fraction")
    if (not count(labels.get("contact_samples"), n_samples) or not count(labels.get("contact_events"), n_samples)
            or isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 <= fraction <= 1):
        raise FormatError(f"{where} field 'labels' needs contact_samples and contact_events (whole numbers 0 to "
                          "n_samples) and contact_fraction (0 to 1)")
    events = labels.get("gesture_events", {})
    if not isinstance(events, dict) or not all(
            name in GESTURES.values() and count(number, n_samples) for name, number in events.items()):
        raise FormatError(f"{where} field 'labels.gesture_events' must count events of the gestures "
                          f"{', '.join(GESTURES.values())}")


@dataclass
class Dataset:
    """A dataset folder and its index.

    Use `Dataset.open` on an existing folder; `load` decodes one recording.
    """

    root: Path
    entries: list[DatasetEntry]
    pending: list[str] = field(default_factory=list)  # files an import was writing when it stopped

    @classmethod
    def open(cls, root: str | os.PathLike) -> Dataset:
        """Read ``root/dataset.json``; raise `FormatError` naming the file if it is bad."""
        root = Path(root)
        index = root / INDEX_NAME
        if not index.is_file():
            raise FormatError(f"{root}: not a dataset folder (no {INDEX_NAME})")
        content = read_json(index)
        if not isinstance(content, dict) or content.get("format") != INDEX_FORMAT:
            raise FormatError(f"{index}: not a contactbench dataset index (field 'format' is not {INDEX_FORMAT!r})")
        version = content.get("version")
        if version != INDEX_VERSION or isinstance(version, bool):
            raise FormatError(f"{index}: index version {repr(version)[:20]}, this contactbench reads {INDEX_VERSION}")
        recordings = content.get("recordings")
        if not isinstance(recordings, list):
            raise FormatError(f"{index}: field 'recordings' must be a list")
        entries = [_entry(index, k, item) for k, item in enumerate(recordings)]
        pending = content.get("pending", [])
        if not isinstance(pending, list) or not all(
                isinstance(file, str) and file.endswith(".mcap") and file == safe_name(file) for file in pending):
            raise FormatError(f"{index}: field 'pending' must be a list of plain .mcap file names")
        seen: set[str] = set()
        inside = root.resolve()
        for entry in entries:
            if entry.name in seen:  # one name twice would let a fold train on its own test recording
                raise FormatError(f"{index}: recording name {entry.name!r} appears twice")
            seen.add(entry.name)
            target = (root / entry.file).resolve()
            if Path(entry.file).is_absolute() or not target.is_relative_to(inside):
                raise FormatError(
                    f"{index}: recording {entry.name!r} names file {entry.file!r} outside the dataset folder"
                )
            if not target.is_file():
                raise FormatError(f"{index}: recording {entry.name!r} names missing file {entry.file}")
        return cls(root=root, entries=entries, pending=pending)

    def __len__(self) -> int:
        return len(self.entries)

    def path(self, entry: DatasetEntry) -> Path:
        """Absolute path of an entry's MCAP file."""
        return self.root / entry.file

    def load(self, entry: DatasetEntry | str) -> Recording:
        """Decode one recording (by entry or name)."""
        from contactbench.data.mcap_io import read_mcap

        if isinstance(entry, str):
            entry = self.entry(entry)
        recording = read_mcap(self.path(entry))
        found = {"name": recording.name, "robot": recording.meta.robot, "pose": recording.meta.pose,
                 "trial": recording.meta.trial, "n_samples": recording.n_samples}
        for key, value in found.items():  # the file's own metadata must be the entry's
            if getattr(entry, key) != value:
                raise FormatError(f"{self.root / INDEX_NAME}: recording {entry.name!r} has {key} "
                                  f"{repr(getattr(entry, key))[:60]}, its file {entry.file} holds {repr(value)[:60]}")
        return recording

    def entry(self, name: str) -> DatasetEntry:
        """The entry of a recording name."""
        for entry in self.entries:
            if entry.name == name:
                return entry
        raise FormatError(f"{self.root / INDEX_NAME}: no recording named {name!r}")

    def select(self, predicate: Callable[[DatasetEntry], bool]) -> list[DatasetEntry]:
        """Entries for which ``predicate(entry)`` is true."""
        return [entry for entry in self.entries if predicate(entry)]

    def recordings(self, entries: Iterable[DatasetEntry] | None = None) -> list[Recording]:
        """Decode the given entries (all by default), in index order."""
        return [self.load(entry) for entry in (self.entries if entries is None else entries)]

    def save_index(self) -> Path:
        """Write ``dataset.json`` atomically."""
        index = self.root / INDEX_NAME
        write_json(index, {
            "format": INDEX_FORMAT, "version": INDEX_VERSION,
            "recordings": [asdict(entry) for entry in self.entries],
            **({"pending": self.pending} if self.pending else {}),
        })
        return index


def import_sources(
    sources: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    *,
    force: bool = False,
    progress: Callable[[Iterable], Iterable] | None = None,
    bag_options=None,
    rate: float | None = None,
) -> Dataset:
    """Convert real logs (paper CSV, Gaz log folders, MCAP, ROS 1/2 bags) into a dataset folder.

    New recordings are added to an existing index; a name already in it, or an
    existing MCAP file, is only replaced with ``force=True``. Recording names become
    file names only as one safe path component (`data.recording.safe_name`).
    ``bag_options`` (`data.bags.BagOptions`) say how to read bags; ``rate`` resamples
    every recording to that many Hz (`data.resample.resample`).

    Returns
    -------
    Dataset
        The dataset with its updated index.
    """
    from contactbench.data.importers import find_sources
    from contactbench.data.mcap_io import write_mcap
    from contactbench.data.resample import resample

    root = Path(out)
    found = find_sources(sources, bag_options)
    dataset = Dataset.open(root) if (root / INDEX_NAME).exists() else Dataset(root=root, entries=[])
    by_name = {entry.name: entry for entry in dataset.entries}
    items = progress(found) if progress else found
    # Read and check everything first, so a bad source leaves the dataset untouched.
    recordings: list[Recording] = []
    seen: dict[str, Path] = {}
    read = ((source, recording) for source, reader in items for recording in reader(source))
    for source, recording in read:
        name = safe_name(recording.name)
        if name != recording.name:
            recording = recording.replace(meta=dataclasses.replace(recording.meta, name=name))
        if rate is not None:
            recording = resample(recording, rate)
        if recording.name in seen:
            raise FormatError(f"{source}: recording name {recording.name!r} also comes from {seen[recording.name]}")
        if recording.name in by_name and not force:
            raise OutputExistsError(
                f"{root / INDEX_NAME}: already holds a recording named {recording.name!r} (use --force to replace it)"
            )
        if (root / f"{recording.name}.mcap").exists() and not force and f"{recording.name}.mcap" not in dataset.pending:
            raise OutputExistsError(f"{root / recording.name}.mcap: already exists (use --force to overwrite)")
        seen[recording.name] = source
        recordings.append(recording)
    root.mkdir(parents=True, exist_ok=True)
    for recording in recordings:
        # The index names a file as pending before it is written and as a recording once it is
        # complete, so a killed import leaves no file the index does not know; a rerun may
        # overwrite a pending file without --force.
        file = f"{recording.name}.mcap"
        overwrite = force or file in dataset.pending
        dataset.pending = sorted({*dataset.pending, file})
        dataset.save_index()
        write_mcap(recording, root / file, force=overwrite)
        by_name[recording.name] = DatasetEntry.describe(recording, file)
        dataset.entries = list(by_name.values())
        dataset.pending = [name for name in dataset.pending if name != file]
        dataset.save_index()
    return dataset


def load_recordings(paths: Sequence[str | os.PathLike]) -> list[Recording]:
    """Recordings from dataset folders and/or single MCAP files, in the order given."""
    from contactbench.data.mcap_io import read_mcap

    recordings: list[Recording] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            recordings.extend(Dataset.open(path).recordings())
        elif path.suffix == ".mcap":
            recordings.append(read_mcap(path))
        elif not path.exists():
            raise FormatError(f"{path}: no such file or folder")
        else:
            raise FormatError(f"{path}: neither a dataset folder nor an .mcap file")
    return recordings


def combine_datasets(out: str | os.PathLike, parts: Sequence[Dataset], *, force: bool = False) -> Dataset:
    """One dataset folder holding the recordings of several (hard links where the file system allows).

    A name in two parts is refused (give the parts distinct name prefixes). The folder is
    built beside ``out`` and renamed into place, so it is complete or absent.
    """
    import shutil

    from contactbench.data.atomic import atomic_folder

    entries: dict[str, DatasetEntry] = {}
    for part in parts:
        for entry in part.entries:
            if entry.name in entries:
                raise FormatError(f"{part.root / INDEX_NAME}: recording {entry.name!r} is also in another part")
            entries[entry.name] = entry
    with atomic_folder(out, force=force) as staging:
        combined = []
        for part in parts:
            for entry in part.entries:
                file = f"{entry.name}.mcap"
                try:
                    os.link(part.path(entry), staging / file)
                except OSError:  # another file system: copy
                    shutil.copyfile(part.path(entry), staging / file)
                combined.append(dataclasses.replace(entry, file=file))
        Dataset(root=staging, entries=combined).save_index()
    return Dataset.open(out)
