"""Atomic, non-clobbering output: write a temporary file (or folder), then rename it."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from contactbench.data.errors import OutputExistsError


@contextmanager
def atomic_output(path: str | os.PathLike, *, force: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` if the block succeeds.

    Parameters
    ----------
    path : path-like
        The final file.
    force : bool
        Replace an existing file; when False an existing file raises `OutputExistsError`.
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: already exists (use --force to overwrite)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextmanager
def atomic_folder(path: str | os.PathLike, *, force: bool = False) -> Iterator[Path]:
    """Yield an empty staging folder beside ``path``; it replaces ``path`` if the block succeeds.

    The folder is complete or absent: a failed block leaves ``path`` as it was and no staging behind.
    """
    import shutil

    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: already exists (use --force to replace it)")
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        yield staging
        if path.exists():
            shutil.rmtree(path)
        os.replace(staging, path)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def plain(value: Any, *, drop_none: bool = False) -> Any:
    """Numpy scalars and arrays, tuples and nested dicts as plain Python (for JSON and TOML).

    With ``drop_none`` dict entries whose value is None are left out (TOML has no null).
    """
    import numpy as np

    if isinstance(value, dict):
        return {k: plain(v, drop_none=drop_none) for k, v in value.items() if not (drop_none and v is None)}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v, drop_none=drop_none) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_json(path: str | os.PathLike, content: Any, *, force: bool = True) -> Path:
    """Write JSON atomically (indented, trailing newline)."""
    with atomic_output(path, force=force) as tmp:
        tmp.write_text(json.dumps(content, indent=2) + "\n")
    return Path(path)
