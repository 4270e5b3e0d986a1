"""Files the project writes and reads back: atomic, non-clobbering output (a temporary file or folder, then a
rename) and `read_json`, the one reader of a JSON file a user or a run wrote."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from contactbench.data.errors import ContactbenchError, FormatError, OutputExistsError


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
    with atomic_outputs([path], force=force) as (tmp,):
        yield tmp


@contextmanager
def atomic_outputs(paths: list[str | os.PathLike], *, force: bool = True) -> Iterator[list[Path]]:
    """Yield one temporary path beside each of ``paths``; rename them all only if the block succeeds.

    Files written together (a configuration and its figure) are then replaced together: a failure while
    writing either leaves every existing file as it was.
    """
    finals = [Path(path) for path in paths]
    for path in finals:
        if path.exists() and not force:
            raise OutputExistsError(f"{path}: already exists (use --force to overwrite)")
    umask = os.umask(0)
    os.umask(umask)
    temps: list[Path] = []
    try:
        for path in finals:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            os.close(fd)
            temps.append(Path(name))
            os.chmod(name, 0o666 & ~umask)
        yield list(temps)
        for tmp, path in zip(temps, finals):
            os.replace(tmp, path)
    finally:
        for tmp in temps:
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


def parse_json(text: str | bytes, where: str | os.PathLike, what: str,
               error: type[ContactbenchError] = FormatError) -> Any:
    """The JSON value of ``text`` (UTF-8 when bytes), or ``error`` as one line ``WHERE: WHAT (why)``.

    Parameters
    ----------
    text : str or bytes
        The document.
    where : str or path-like
        The file (or record of a file) it was read from, named first in the message.
    what : str
        What the reader expected, as the message words it: ``"not valid JSON"``, ``"not a contactbench model"``.
    error : type
        The `ContactbenchError` subclass raised.
    """
    try:
        return json.loads(text.decode("utf-8") if isinstance(text, bytes) else text)
    except UnicodeDecodeError as exc:
        why = f"not UTF-8 text, byte {exc.start}"
    except json.JSONDecodeError as exc:
        why = f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
    except RecursionError:
        why = "nested too deeply"
    except ValueError as exc:  # Python's limit on the digits of an integer
        why = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
    raise error(f"{where}: {what} ({why})")


def read_json(path: str | os.PathLike, what: str = "not valid JSON",
              error: type[ContactbenchError] = FormatError) -> Any:
    """The JSON value of the file ``path``; ``error`` as one line naming the file and what is wrong.

    A file that cannot be read (missing, a folder, no permission) is refused the same way, with the system's
    reason: ``PATH: WHAT (No such file or directory)``. See `parse_json` for the parameters.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{path}: {what} ({exc.strerror or type(exc).__name__})") from None
    return parse_json(raw, path, what, error)
