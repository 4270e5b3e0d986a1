"""One validation path for what a user types or points at: ``--param``, ``--config`` files and number options.

Every value reaches a detector through `registry.make`, whose ``check_params`` holds each
parameter's range (`data.params`, shown by ``compare list --params``); this module makes sure
what arrives there is a plain value: JSON or TOML of bounded nesting and size, no
unreadable file, no number of thousands of digits. Each mistake is one line naming the
option, the parameter or the file the user typed.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from contactbench.data.errors import ContactbenchError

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


def max_jobs() -> int:
    """Most worker processes a command may start: four per CPU core of this machine, and at least 8.

    joblib starts every worker it is asked for at once, so ``--jobs 100000`` would start 100,000
    processes; beyond the machine's cores more workers only add memory (a worker with torch loaded
    takes about 300 MB).
    """
    return max(8, 4 * (os.cpu_count() or 1))


def check_jobs(jobs: int, option: str = "--jobs") -> None:
    """Refuse a worker count below 1 or above `max_jobs`, in one line naming the option."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ContactbenchError(f"{option} {jobs}: must be at least 1")
    if jobs > max_jobs():
        raise ContactbenchError(f"{option} {jobs}: at most {max_jobs()} worker processes on this machine "
                                f"({os.cpu_count()} CPU cores; more only add memory)")
