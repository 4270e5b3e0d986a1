"""Where contactbench caches things, and the decoded-recording cache.

Decoding an MCAP file with rosbags costs about 50 us per sample (four messages);
the decoded arrays are kept as ``.npz`` under the cache root, keyed by the
SHA-256 of the file's bytes, so a changed file is decoded again. The MCAP file
stays the source of truth: the cache can be deleted at any time.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from contactbench.data.atomic import atomic_output
from contactbench.data.recording import JOINT_SIGNALS, Recording, RecordingMeta, Truth

CACHE_ENV = "CONTACTBENCH_CACHE"
DECODED_VERSION = "1"
_ARRAYS = ("t", *JOINT_SIGNALS, "contact", "gesture")
_TRUTH = ("truth_tau_ext", "truth_link", "truth_force")


def cache_root() -> Path:
    """``$CONTACTBENCH_CACHE``, else ``~/.cache/contactbench``."""
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "contactbench")


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_arrays(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The named arrays of a cache file, or None when it is missing or unreadable (a damaged file is dropped)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as stored:
            return {name: stored[name] for name in names if name in stored.files}
    except Exception:  # a truncated or damaged cache entry is dropped and rebuilt from its source
        path.unlink(missing_ok=True)
        return None


def store_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays to a cache file atomically; failures are ignored (a cache only saves work)."""
    try:
        with atomic_output(path) as tmp, open(tmp, "wb") as stream:
            np.savez(stream, **arrays)
    except OSError:
        pass


def decoded_path(path: Path) -> Path:
    """The cache file of an MCAP file's decoded arrays."""
    return cache_root() / "decoded" / f"{file_digest(path)}-v{DECODED_VERSION}.npz"


def load_decoded(cache: Path) -> Recording | None:
    """A recording from its cache file, or None when there is none (or it is unreadable)."""
    stored = load_arrays(cache, (*_ARRAYS, *_TRUTH, "meta"))
    if stored is None:
        return None
    try:
        truth = None
        if "truth_tau_ext" in stored:
            truth = Truth(tau_ext=stored["truth_tau_ext"], link=stored["truth_link"], force=stored["truth_force"])
        meta = RecordingMeta.from_dict(json.loads(str(stored["meta"])))
        return Recording(**{name: stored[name] for name in _ARRAYS if name in stored}, truth=truth, meta=meta)
    except Exception:  # a damaged cache entry is dropped and rebuilt from the MCAP file
        cache.unlink(missing_ok=True)
        return None


def store_decoded(recording: Recording, cache: Path) -> None:
    """Write a recording's arrays to its cache file (atomically; failures are ignored)."""
    arrays = {name: getattr(recording, name) for name in _ARRAYS if getattr(recording, name) is not None}
    if recording.truth is not None:
        arrays.update(truth_tau_ext=recording.truth.tau_ext, truth_link=recording.truth.link,
                      truth_force=recording.truth.force)
    store_arrays(cache, {"meta": np.array(recording.meta.to_json()), **arrays})
