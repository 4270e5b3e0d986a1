"""The ``compare`` command line: the typer app, its commands registered from `compare.commands`.

One module per command group, each readable top to bottom:

- `compare.commands.recordings`: ``import``, ``inspect``, ``simulate``, ``label``, ``excite``, ``identify``;
- `compare.commands.detectors`: ``list``, ``score``, ``tune``, ``fit``, ``detect``, ``foxglove-layout``;
- `compare.commands.experiments`: ``run``, ``report``, ``study``, ``bench``;
- `compare.commands._common`: the `command` wrapper every command has (options checked against
  `compare.options.option_constraints`, a user's mistake as one line on stderr and exit status 2), progress
  bars and the built-in dataset as default data.

Heavy modules (torch, Pinocchio, matplotlib, pandas) are imported inside the commands that need them, so
``compare --help`` stays instant.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from contactbench.compare.commands import detectors, experiments, recordings

app = typer.Typer(
    name="compare",
    help="Compare model-based and learned touch detectors on identical robot recordings.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: flags take no value, and [params] is text, not markup
    context_settings={"max_content_width": 120},
)

#: (name, command) in the order ``compare --help`` lists them.
COMMANDS = (
    ("import", recordings.import_), ("inspect", recordings.inspect), ("simulate", recordings.simulate),
    ("list", detectors.list_), ("score", detectors.score), ("tune", detectors.tune),
    ("run", experiments.run), ("report", experiments.report), ("study", experiments.study),
    ("bench", experiments.bench), ("fit", detectors.fit), ("detect", detectors.detect),
    ("label", recordings.label), ("foxglove-layout", detectors.foxglove_layout), ("excite", recordings.excite),
    ("identify", recordings.identify),
)
for _name, _command in COMMANDS:
    app.command(_name)(_command)


def __getattr__(name: str) -> Any:
    """`run_params` (the per-detector --param and --config of a run) from `compare.options`, imported when asked
    for: its module imports numpy, which ``compare --help`` does without."""
    if name == "run_params":
        from contactbench.compare.options import run_params

        return run_params
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main() -> None:
    """Console-script entry point (``compare``, or ``contactbench`` where ImageMagick owns ``compare``)."""
    name = Path(sys.argv[0]).name
    app(prog_name=name if name in ("compare", "contactbench") else "compare")


if __name__ == "__main__":
    main()
