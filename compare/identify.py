"""``compare identify`` and ``--dynamics FILE``: identified dynamics for the model-based detectors.

`run_identify` reads contact-free recordings with motion (a Gaz et al. log folder, MCAP files,
dataset folders, bags), fits on the first ``1 - validate`` of each and validates on the rest
(`contactbench.observers.identification.identify`), and writes the identified-dynamics file
(`contactbench.data.identified`). `dynamics_params` turns ``--dynamics FILE`` into the detector
parameter (``dynamics`` of `ObserverDetector`, nested where a detector holds one), after checking
the file once.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from contactbench.data.errors import ContactbenchError

ROWS = ("nominal", "friction-only", "identified")
ROW_NAMES = {"nominal": "nominal URDF + friction table", "friction-only": "friction-only fit",
             "identified": "full identification"}


def read_motion(paths: list[Path]):
    """Recordings from Gaz log folders, dataset folders, MCAP files, bags (in the order given)."""
    from contactbench.data.dataset import load_recordings
    from contactbench.data.importers import find_sources, is_gaz_folder

    recordings = []
    for path in paths:
        path = Path(path)
        if path.is_dir() and (path / "dataset.json").is_file() or path.suffix == ".mcap" and path.is_file():
            recordings.extend(load_recordings([path]))
        elif is_gaz_folder(path) or path.exists():
            for source, reader in find_sources([path]):
                recordings.extend(reader(source))
        else:
            raise ContactbenchError(f"{path}: no such file or folder")
    return recordings


def run_identify(paths: list[Path], out: Path, *, validate: float = 0.3, max_samples: int = 6000,
                 cutoff: float | None = None, friction_basis: str = "auto", force: bool = False) -> tuple[Any, float]:
    """Identify from recordings and write the file; returns the `Identification` and the wall time (s).
    ``cutoff`` (Hz) defaults to `contactbench.observers.identification.DEFAULT_CUTOFF`; ``friction_basis`` is one of
    `contactbench.observers.identification.FRICTION_BASIS_CHOICES`."""
    from contactbench.data.errors import OutputExistsError
    from contactbench.observers.identification import DEFAULT_CUTOFF, identify

    if out.exists() and not force:
        raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
    started = time.perf_counter()
    recordings = read_motion(paths)
    moving = [r for r in recordings if r.contact is None or not r.contact.any()]
    if not moving:
        raise ContactbenchError("no contact-free recordings among the data (identify needs free motion)")
    result = identify(moving, validate=validate, max_samples=max_samples,
                      cutoff=DEFAULT_CUTOFF if cutoff is None else cutoff, friction_basis=friction_basis)
    elapsed = time.perf_counter() - started
    result.dynamics.save(out, force=force)
    return result, elapsed


def table_lines(result) -> list[str]:
    """The validation table: RMS torque error per joint (Nm) of each model on the held-back part."""
    if not result.table:
        return ["(no validation part: --validate 0)"]
    n = len(result.table["nominal"])
    width = max(len(v) for v in ROW_NAMES.values())
    lines = [f"{'RMS torque error, Nm':<{width}}  " + " ".join(f"{'j' + str(j + 1):>6}" for j in range(n))]
    for row in ROWS:
        lines.append(f"{ROW_NAMES[row]:<{width}}  " + " ".join(f"{v:6.3f}" for v in result.table[row]))
    nominal, full = result.table["nominal"], result.table["identified"]
    lines.append(f"{'nominal / identified':<{width}}  " + " ".join(f"{a / b:6.2f}" for a, b in zip(nominal, full)))
    return lines


def dynamics_params(detector: str, path: Path | None) -> dict[str, str]:
    """The parameter that puts a detector on an identified-dynamics file (checked here, once), or {}."""
    if path is None:
        return {}
    from contactbench.compare import registry
    from contactbench.data.identified import IdentifiedDynamics

    IdentifiedDynamics.load(path)
    names = [k for k in registry.make(detector).get_params(deep=True) if k == "dynamics" or k.endswith("__dynamics")]
    if not names:
        raise ContactbenchError(f"--dynamics: {detector} runs on no robot model (only model-based detectors take it)")
    return {min(names, key=len): str(path)}


def run_dynamics_params(names: list[str], path: Path | None) -> dict[str, dict[str, str]]:
    """`dynamics_params` for every model-based detector of a run (the others are left as they are)."""
    if path is None:
        return {}
    from contactbench.compare import registry

    chosen = [n for n in names if registry.entry(n).load().get_tag("needs_model")]
    if not chosen:
        raise ContactbenchError("--dynamics: no detector of this run runs on a robot model")
    out = {}
    for name in chosen:
        try:
            out[name] = dynamics_params(name, path)
        except ContactbenchError:
            if name == chosen[-1] and not out:
                raise
    return out
