"""One validation path for what a user types or points at: ``--param``, ``--config`` files and the options.

Every value reaches a detector through `registry.make`, whose ``check_params`` holds each
parameter's range (`data.params`, shown by ``compare list --params``); this module makes sure
what arrives there is a plain value: JSON or TOML of bounded nesting and size, no
unreadable file, no number of thousands of digits. The CLI's own options are held by the same
constraints (`option_constraints`, checked by `check_options` before a command runs), and so are
the study settings (`JOBS`, `EPOCHS`, `STUDY_SIZE`, `data.params.SEED`). Each mistake is one line naming the
option, the parameter or the file the user typed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from contactbench.data.errors import ContactbenchError
from contactbench.data.params import SEED, Constraint, check_values, number, one_of

#: Deepest nesting of a parameter value (a list of per-joint lists is 2 deep).
MAX_DEPTH = 4
#: Most items in one list or table of a parameter value, and most characters in a string.
MAX_ITEMS = 1000
#: Largest --config file, bytes (a tuned config is a few hundred bytes).
MAX_CONFIG_BYTES = 1_000_000


def check_value(where: str, value: Any, depth: int = 0) -> None:
    """Refuse a parameter value nested deeper than `MAX_DEPTH` or larger than `MAX_ITEMS`."""
    if depth > MAX_DEPTH:
        raise ContactbenchError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, (str, list, dict)) and len(value) > MAX_ITEMS:
        raise ContactbenchError(f"{where}: more than {MAX_ITEMS} items or characters")
    if isinstance(value, float) and not math.isfinite(value):
        raise ContactbenchError(f"{where}: must be finite, got {value!r}")
    if isinstance(value, list):
        for item in value:
            check_value(where, item, depth + 1)
    elif isinstance(value, dict):
        for item in value.values():
            check_value(where, item, depth + 1)


def parse_param(pair: str, option: str = "--param") -> tuple[str, Any]:
    """``NAME=VALUE`` as (NAME, VALUE): VALUE read as JSON where it is JSON, else kept as the string typed."""
    key, sep, raw = pair.partition("=")
    if not sep or not key:
        raise ContactbenchError(f"{option} {pair[:80]!r}: expected NAME=VALUE")
    where = f"{option} {key[:80]}"
    if len(raw) > 10 * MAX_ITEMS:
        raise ContactbenchError(f"{where}: a value of {len(raw)} characters is too long")
    try:
        value = json.loads(raw, parse_constant=_no_constant)
    except json.JSONDecodeError:
        value = raw
    except RecursionError:
        raise ContactbenchError(f"{where}: nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as exc:  # Python's int-digit limit, NaN/Infinity
        problem = "more digits than any number a parameter takes" if "digits" in str(exc) else str(exc)
        raise ContactbenchError(f"{where}: not a usable number ({' '.join(problem.split())[:100]})") from None
    check_value(where, value)
    return key, value


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def parse_params(pairs: list[str] | None, option: str = "--param") -> dict[str, Any]:
    """Several ``NAME=VALUE`` pairs as a dict (a name given twice: the last wins)."""
    return dict(parse_param(pair, option) for pair in pairs or [])


def read_config(path: Path) -> tuple[str | None, dict[str, Any]]:
    """(detector name, [params]) of a TOML config as `compare tune` writes it, every value checked."""
    import tomllib

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ContactbenchError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ContactbenchError(f"{path}: is a folder, not a TOML config") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise ContactbenchError(f"{path}: {len(data)} bytes, larger than any config ({MAX_CONFIG_BYTES})")
    try:
        content = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ContactbenchError(f"{path}: not UTF-8 text (byte {exc.start}); a TOML config must be UTF-8") from None
    except (tomllib.TOMLDecodeError, RecursionError, ValueError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:120]
        raise ContactbenchError(f"{path}: not valid TOML ({first})") from None
    detector, params = content.get("detector"), content.get("params", {})
    if detector is not None and not isinstance(detector, str):
        raise ContactbenchError(f"{path}: 'detector' must be a detector name")
    if not isinstance(params, dict):
        raise ContactbenchError(f"{path}: [params] must be a table")
    for key, value in params.items():
        check_value(f"{path}: parameter {key[:80]}", value)
    return detector, params


def check_scheduler(address: str | None) -> None:
    """A Dask scheduler address as Dask's own parser reads it (``tcp://host:port``); one line if not."""
    if address is None:
        return
    from distributed.comm.addressing import get_address_host_port

    try:
        _, port = get_address_host_port(address)
    except (ValueError, TypeError) as exc:
        raise ContactbenchError(f"--scheduler {address[:80]!r}: not a Dask scheduler address "
                                f"({' '.join(str(exc).split())[:120]}); e.g. tcp://host:8786") from None
    if not 0 < port < 65536:
        raise ContactbenchError(f"--scheduler {address[:80]!r}: port {port} is not in 1..65535")


def load_config(path: Path | None, detector: str) -> dict[str, Any]:
    """The [params] of a ``--config`` file for ``detector`` (empty without a file)."""
    if path is None:
        return {}
    named, params = read_config(path)
    if named is not None and named != detector:
        raise ContactbenchError(f"{path}: configures detector {named!r}, not {detector!r}")
    return params


def detector_params(detector: str, pairs: list[str] | None, config: Path | None = None,
                    dynamics: Path | None = None) -> dict[str, Any]:
    """The parameters of one detector: its ``--config`` file, then ``--param NAME=VALUE``, then ``--dynamics``."""
    from contactbench.compare.identify import dynamics_params

    return {**load_config(config, detector), **parse_params(pairs), **dynamics_params(detector, dynamics)}


def run_params(names: list[str], pairs: list[str] | None,
               config: list[Path] | None = None) -> dict[str, dict[str, Any]]:
    """Per-detector parameters of several detectors from ``--config`` files and ``--param DETECTOR.NAME=VALUE``.

    ``learned.NAME=VALUE`` sets NAME on every learned detector among ``names`` that has it.
    """
    from contactbench.compare import registry

    params: dict[str, dict[str, Any]] = {}
    for path in config or []:
        named, tuned = read_config(path)
        if named is None:
            raise ContactbenchError(f"{path}: no top-level `detector = \"NAME\"` line; a run's --config must "
                                    "name the detector it configures")
        if named not in names:
            raise ContactbenchError(f"{path}: configures {named!r}, which this run does not include")
        params.setdefault(named, {}).update(tuned)
    for key, value in parse_params(pairs).items():
        name, dot, field = key.partition(".")
        if dot and name == "learned":  # every learned detector of the run that has this parameter
            classes = {n: registry.entry(n).load() for n in names}
            chosen = [n for n, cls in classes.items()
                      if cls.get_tag("family") == "learned" and field in cls._param_names()]
            if not chosen:
                raise ContactbenchError(f"--param {key}: no learned detector of this run has a parameter {field!r}")
            for n in chosen:
                params.setdefault(n, {})[field] = value
            continue
        if not dot or name not in names:
            raise ContactbenchError(f"--param {key}: expected DETECTOR.NAME=VALUE (or learned.NAME=VALUE) "
                                    "for a detector of this run")
        params.setdefault(name, {})[field] = value
    return params


# ------------------------------------------------------------------ options
def max_jobs() -> int:
    """Most worker processes a command may start: four per CPU core of this machine, and at least 8.

    joblib starts every worker it is asked for at once, so ``--jobs 100000`` would start 100,000
    processes; beyond the machine's cores more workers only add memory (a worker with torch loaded
    takes about 300 MB).
    """
    return max(8, 4 * (os.cpu_count() or 1))


_AT_LEAST_ONE = number(1, None, integer=True)


def _worker_count(value: Any) -> str | None:
    """A worker count: a whole number from 1 to `max_jobs` (the machine's own bound)."""
    problem = _AT_LEAST_ONE(value)
    if problem is None and value > max_jobs():
        return (f"must be at most {max_jobs()} worker processes on this machine ({os.cpu_count()} CPU cores; "
                "more only add memory)")
    return problem


_worker_count.allowed = "whole number from 1 to four per CPU core"  # type: ignore[attr-defined]

#: Worker processes of a run, a study or a simulation.
JOBS: Constraint = _worker_count
#: A cap on the training epochs of every learned detector.
EPOCHS = number(1, None, integer=True)
#: How large a study runs.
STUDY_SIZE = one_of("full", "small")
#: Longest allowable delay A, s: the paper's A is 0.15 s; a delay beyond 10 s is no detection.
MAX_ALLOWABLE_DELAY = 10.0


@lru_cache(maxsize=1)
def option_constraints() -> dict[str, Constraint]:
    """The constraint of every numeric or choice option of the CLI, by the option's name (the same in every
    command that has it)."""
    from contactbench.compare.statistics import CRITERIA
    from contactbench.data.excitation import setting_constraints
    from contactbench.data.params import MAX_PAYLOAD_KG
    from contactbench.data.resample import RATE_BOUNDS
    from contactbench.data.sim.builtin import MAX_RECORDINGS_PER_GESTURE, MAX_TOUCHES_PER_RECORDING
    from contactbench.data.sim.plant import TOUCH_SURFACES
    from contactbench.observers.identification import FRICTION_BASIS_CHOICES

    return {
        "--jobs": JOBS, "--seed": SEED, "--max-epochs": EPOCHS, "--size": STUDY_SIZE,
        "--allowable-delay": number(0.0, MAX_ALLOWABLE_DELAY), "--target-far": number(0.0, 100.0),
        "--criterion": one_of(*CRITERIA),
        # import
        "--payload": number(0.0, MAX_PAYLOAD_KG), "--max-gap": number(0.0, 3600.0, open_low=True),
        "--rate": number(*RATE_BOUNDS),
        # simulate
        "--fs": one_of(200.0, 1000.0),
        "--recordings-per-gesture": number(1, MAX_RECORDINGS_PER_GESTURE, integer=True),
        "--touches-per-recording": number(1, MAX_TOUCHES_PER_RECORDING, integer=True),
        "--free-motion": number(0, MAX_RECORDINGS_PER_GESTURE, integer=True),
        "--exciting": number(0, MAX_RECORDINGS_PER_GESTURE, integer=True), "--touch-surface": one_of(*TOUCH_SURFACES),
        # excite: the ranges `data.excitation` checks its settings against
        **{f"--{name.replace('_', '-')}": check for name, check in setting_constraints().items() if name != "seed"},
        # identify (a cut-off at most the Nyquist frequency of any rate read)
        "--validate": number(0.0, 0.9), "--cutoff": number(0.0, RATE_BOUNDS[1] / 2, open_low=True),
        "--max-samples": number(100, None, integer=True), "--friction-basis": one_of(*FRICTION_BASIS_CHOICES),
    }


def check_options(values: Mapping[str, Any]) -> None:
    """Refuse the first option (``"--jobs"`` -> value) that breaks its `option_constraints`, in one line naming
    the option: ``--jobs must be >= 1, got 0``. Options without a constraint pass, and so does None (an
    optional option not given)."""
    check_values({option: value for option, value in values.items() if value is not None}, option_constraints(),
                 error=ContactbenchError)
