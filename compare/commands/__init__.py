"""The commands of the ``compare`` CLI, one module per group; `compare.cli` registers them on its typer app."""
