"""Where a run's results come from: the version of the code and the index of the recordings.

Both the harness (job keys, ``run.json``) and the report (its settings, the oracle and the
timeline, which reload recordings) need them, so they live below both.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from contactbench.data.dataset import Dataset
from contactbench.data.errors import ContactbenchError

#: Folders of the installed package whose files define the results (code and shipped protocols).
SOURCE_FOLDERS = (".", "data", "data/sim", "observers", "representations", "learned", "compare",
                  "compare/protocol_files")


def code_version() -> str:
    """Hash of the toolkit's source (and protocol) files: results are recomputed whenever the code changes."""
    import contactbench

    root = Path(contactbench.__path__[0])
    digest = hashlib.sha256()
    for folder in SOURCE_FOLDERS:
        for path in sorted([*(root / folder).glob("*.py"), *(root / folder).glob("*.toml")]):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def recording_index(roots: Sequence[str]) -> dict[str, tuple[Dataset, Any]]:
    """{recording name: (its dataset, its index entry)} over several dataset folders; a name twice is refused."""
    index: dict[str, tuple[Dataset, Any]] = {}
    for root in roots:
        dataset = Dataset.open(root)
        for entry in dataset.entries:
            if entry.name in index:
                raise ContactbenchError(f"recording {entry.name!r} is in both {index[entry.name][0].root} and {root}")
            index[entry.name] = (dataset, entry)
    return index
