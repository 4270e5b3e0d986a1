"""What every command shares: the `command` wrapper (options checked, a user's mistake as one line), progress
bars, the built-in dataset as default data, output-file checks and small formatting helpers.

Only the standard library and typer are imported here: the heavy modules are imported inside the
functions that need them, so ``compare --help`` stays instant.
"""

from __future__ import annotations

import functools
import math
import sys
import time
import types
import typing
from pathlib import Path
from typing import Any

import typer
import typer.models

from contactbench.data.errors import ContactbenchError

#: Help of the options that several commands share.
DYNAMICS_HELP = "model-based detectors: an identified-dynamics file (compare identify)"
PARAM_HELP = "detector parameter NAME=VALUE (JSON value)"
CONFIG_HELP = "TOML file with [params] for the detector"
DETECTOR_HELP = "registered detector name (see `compare list`)"
BINARY_HELP = "learned detectors: train a 2-class contact detector"
RESAMPLE_HELP = "convert recordings whose rate differs from a detector's"
DELAY_HELP = "allowable delay A of the metrics, s (the paper's 150 ms)"


def one_line(text: object) -> str:
    """A message as one printable line: whitespace runs become one space, control characters are escaped."""
    from contactbench.data.errors import printable

    return printable(" ".join(str(text).split()))


def options_of(function) -> dict[str, tuple[str, Any]]:
    """{parameter: (the option's long name, its value type)} of a command's options, read from its annotations
    (``max_epochs: Annotated[Optional[int], typer.Option(...)]`` -> ``("--max-epochs", int)``)."""
    options = {}
    for name, hint in typing.get_type_hints(function, include_extras=True).items():
        info = next((m for m in getattr(hint, "__metadata__", ()) if isinstance(m, typer.models.OptionInfo)), None)
        if info is None:
            continue
        declared = [d.split("/")[0] for d in info.param_decls or () if d.startswith("--")]  # "--hand/--no-hand"
        kind = typing.get_args(hint)[0]
        if typing.get_origin(kind) in (typing.Union, types.UnionType):  # Optional[int] -> int
            kind = next(k for k in typing.get_args(kind) if k is not type(None))
        options[name] = (max(declared, key=len) if declared else "--" + name.replace("_", "-"), kind)
    return options


def command(function):
    """A CLI command: every option checked against `compare.options.option_constraints` before it runs, and a
    user's mistake (a ContactbenchError, or a file the system refuses) turned into one line and exit status 2."""

    options = {name: option for name, (option, _) in options_of(function).items()}

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            from contactbench.compare.options import check_options

            check_options({option: kwargs[name] for name, option in options.items() if name in kwargs})
            return function(*args, **kwargs)
        except ContactbenchError as exc:
            typer.echo(f"compare: error: {one_line(exc)}", err=True)
            raise typer.Exit(2) from None
        except OSError as exc:  # permission denied, a folder where a file should be, a full disk ...
            where = f"{exc.filename}: " if exc.filename else ""
            typer.echo(f"compare: error: {one_line(where + (exc.strerror or str(exc)))}", err=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            typer.echo("compare: interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


# ------------------------------------------------------------------ progress
@functools.lru_cache(maxsize=1)
def stderr_console():
    """The rich console on stderr (progress bars, tables' width)."""
    from rich.console import Console

    return Console(stderr=True)


def progress(items, description: str):
    """Iterate with a progress bar on stderr."""
    items = list(items)
    yield from progress_n(items, len(items), description)


def progress_n(items, total: int, description: str):
    """A progress bar over an iterator of known length; one plain line per item on stderr when it is not
    a terminal (a piped or logged run keeps its progress)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if not stderr_console().is_terminal:
        start = time.perf_counter()
        for done, item in enumerate(items, 1):
            print(f"{description}: {done}/{total} ({time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)
            yield item
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, transient=True, console=stderr_console()) as bar:
        yield from bar.track(items, total=total, description=description)


# ------------------------------------------------------------------ inputs and outputs
def resolve_data(paths: list[Path] | None) -> list[Path]:
    """The given data paths, or the built-in dataset (generated once when missing)."""
    if paths:
        return paths
    from contactbench.data.sim.builtin import DatasetSpec, default_dataset

    spec = DatasetSpec()
    dataset = default_dataset(
        spec, progress=lambda items: progress_n(items, len(spec.jobs()), "simulating the built-in dataset"))
    return [dataset.root]


def check_output_file(option: str, path: Path | None, force: bool) -> None:
    """An output file: not a folder, its folder writable, not overwritten without --force."""
    import os

    from contactbench.data.errors import OutputExistsError

    if path is None:
        return
    if path.is_dir():
        raise ContactbenchError(f"{option} {path}: is a folder, give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: already exists (use --force to overwrite)")
    parent = path.parent if str(path.parent) else Path(".")
    if parent.exists() and not os.access(parent, os.W_OK):
        raise ContactbenchError(f"{option} {path}: folder {parent} is not writable")


def check_output_files(outputs: dict[str, Path | None], force: bool) -> None:
    """Files one command writes together (option -> path, None: not asked for): each as `check_output_file`, and
    no two of them the same file."""
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        check_output_file(option, path, force)
        if path is None:
            continue
        if path.resolve() in seen:
            raise ContactbenchError(f"{option} {path}: the same file as {seen[path.resolve()]}; give it another name")
        seen[path.resolve()] = option


def csv(value: str | None) -> tuple[str, ...] | None:
    """A comma-separated option as its stripped, non-empty items (None when not given)."""
    return None if value is None else tuple(v.strip() for v in value.split(",") if v.strip())


def fmt(value: Any) -> str:
    """A figure for a table cell: two decimals, ``-`` for NaN."""
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.2f}"
    return str(value)
