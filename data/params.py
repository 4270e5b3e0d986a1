"""Hyper-parameters the scikit-learn way, for detectors and the parts they are built from.

A `Params` subclass takes keyword-only hyper-parameters in ``__init__`` and stores
them verbatim, under their own names; everything it learns or keeps per run lives
in other attributes (fitted state ends in ``_``). Parameters may themselves be
`Params` objects (an estimator and a rule inside a detector): `get_params(deep=True)`
then also lists theirs as ``outer__inner``, `set_params` accepts those names, and
`clone` copies the whole tree unfitted, as scikit-learn's ``clone`` does.
"""

from __future__ import annotations

import copy
import inspect
import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Self

import numpy as np

from contactbench.data.errors import ContactbenchError, DetectorError

# ------------------------------------------------------------------ bounds
# Ranges that make physical sense, so that a typo (1e32) is refused rather than run as a detector that never fires.
#: Largest seed (numpy's seeds are unsigned 32-bit).
SEED_MAX = 2**32 - 1
#: Largest residual threshold or floor, Nm: ten times the largest joint torque limit of the robot table (87 Nm).
MAX_THRESHOLD = 1000.0
#: Largest k of a k-sigma threshold (a 100-sigma event is never noise).
MAX_K = 100.0
#: Largest threshold scale (`compare tune` sweeps about 0.3 to 5).
MAX_THRESHOLD_SCALE = 1000.0
#: Largest payload, kg (the Panda and FR3 carry 3 kg, the Kinova Jaco2 2.6 kg).
MAX_PAYLOAD_KG = 50.0
#: Longest bias window, s.
MAX_BIAS_WINDOW = 60.0
#: Most samples of dwell (50 s at 200 Hz).
MAX_DWELL = 10_000


# ------------------------------------------------------------------ constraints
#: A constraint checks one parameter value; it returns what is wrong with it, or None.
Constraint = Callable[[Any], "str | None"]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def number(low: float | None = None, high: float | None = None, *, open_low: bool = False, open_high: bool = False,
           none: bool = False, integer: bool = False) -> Constraint:
    """A finite number (an integer with ``integer``) within [low, high] (ends open on request), or None."""
    def check(value: Any) -> str | None:
        if value is None:
            return None if none else "must be set"
        if not _is_number(value) or (integer and not isinstance(value, (int, np.integer))):
            return f"must be {'a whole number' if integer else 'a number'}"
        if isinstance(value, int) and abs(value) > 2**1000 or not math.isfinite(float(value)):  # 10**400: no float
            return "must be finite"
        if low is not None and (value < low or (open_low and value == low)):
            return f"must be {'>' if open_low else '>='} {low:g}"
        if high is not None and (value > high or (open_high and value == high)):
            return f"must be {'<' if open_high else '<='} {high:g}"
        return None
    ends = f"{'(' if open_low else '['}{'-inf' if low is None else f'{low:g}'}, " \
           f"{'inf' if high is None else f'{high:g}'}{')' if open_high else ']'}"
    check.allowed = f"{'whole number' if integer else 'number'} in {ends}{' or None' if none else ''}"  # type: ignore
    return check


def positive(*, high: float | None = None, none: bool = False, sequence: bool = False) -> Constraint:
    """A positive, finite number up to ``high`` (or, with ``sequence``, a list of them: one per joint), or None."""
    single = number(0.0, high, open_low=True, none=none)

    def check(value: Any) -> str | None:
        if sequence and isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, str):
            if len(value) == 0:
                return "must not be empty"
            problems = [single(v) for v in np.asarray(value, dtype=object).ravel()]
            return next((f"holds a value that {p}" for p in problems if p), None)
        return single(value)
    check.allowed = single.allowed + (" (or one per joint)" if sequence else "")  # type: ignore[attr-defined]
    return check


def one_of(*choices: Any) -> Constraint:
    """One of the given values."""
    def check(value: Any) -> str | None:
        return None if any(value is c or (type(value) is type(c) and value == c) for c in choices) else \
            f"must be one of {', '.join(repr(c) for c in choices)}"
    check.allowed = f"one of {', '.join(repr(c) for c in choices)}"  # type: ignore[attr-defined]
    return check


def instance(kind: type, *, none: bool = True) -> Constraint:
    """An instance of ``kind`` (a part such as an estimator), or None."""
    def check(value: Any) -> str | None:
        if value is None and none:
            return None
        return None if isinstance(value, kind) else f"must be a {kind.__name__}"
    return check


def per_joint(value: Any, n: int, name: str) -> np.ndarray:
    """A positive, finite scalar or n-vector parameter as an (n,) array: one value per joint of the robot.

    Raises `DetectorError` naming the parameter when it has another length (``[1, 2]`` on a 7-joint robot).
    """
    try:
        array = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    except (TypeError, ValueError, OverflowError):
        raise DetectorError(f"parameter {name} must be one number or {n} of them (one per joint of the robot), "
                            f"got {value!r}"[:300]) from None
    if not np.all(np.isfinite(array) & (array > 0)):
        raise DetectorError(f"parameter {name} must be positive and finite, got {value!r}"[:300])
    return array


def check_values(values: Mapping[str, Any], constraints: Mapping[str, Constraint], *,
                 label: Callable[[str], str] = str, error: type[ContactbenchError] = DetectorError) -> None:
    """Raise ``error`` for the first value that breaks its constraint, as one line ``LABEL PROBLEM, got VALUE``.

    The one check of every value a user gives: detector parameters (`Params.check_params`), CLI options
    (``compare.options.check_options``, labelled by the option typed) and study settings.

    Parameters
    ----------
    values : mapping
        Name -> value; a name without a constraint is not checked, a constraint without a value is skipped.
    constraints : mapping
        Name -> `Constraint`.
    label : callable
        The name as the message shows it (``"--jobs"``, ``"parameter dwell (ObserverDetector)"``).
    error : type
        The `ContactbenchError` subclass raised.
    """
    for name, constraint in constraints.items():
        if name not in values:
            continue
        problem = constraint(values[name])
        if problem:
            shown = repr(values[name])
            raise error(f"{label(name)} {problem}, got {shown if len(shown) <= 100 else shown[:100] + '...'}")


BOOLEAN = one_of(True, False)
#: A seed (numpy's seeds are unsigned 32-bit).
SEED = number(0, SEED_MAX, integer=True)
OPTIONAL_BOOLEAN = one_of(True, False, None)


class Params:
    """Base class: keyword-only hyper-parameters, nested ``a__b`` access, `clone`, a readable repr.

    Subclasses may declare ``_constraints`` (parameter name -> `Constraint`); `check_params`
    enforces them, nested parts included, with one error naming the parameter.
    """

    _constraints: ClassVar[dict[str, Constraint]] = {}

    @classmethod
    def constraints(cls) -> dict[str, Constraint]:
        """Every parameter's constraint along the MRO (a subclass's replaces its parent's)."""
        constraints: dict[str, Constraint] = {}
        for klass in reversed(cls.__mro__):
            constraints.update(klass.__dict__.get("_constraints", {}))
        return constraints

    def check_params(self, _prefix: str = "") -> None:
        """Raise `DetectorError` for the first parameter (nested ones too, as ``part__name``) that breaks its
        constraint."""
        constraints = self.constraints()
        check_values({name: getattr(self, name) for name in constraints}, constraints,
                     label=lambda name: f"parameter {_prefix}{name} ({type(self).__name__})")
        for name in self._param_names():
            value = getattr(self, name)
            if isinstance(value, Params):
                value.check_params(f"{_prefix}{name}__")

    @classmethod
    def _param_names(cls) -> list[str]:
        names = []
        for name, parameter in inspect.signature(cls.__init__).parameters.items():
            if name == "self" or parameter.kind is inspect.Parameter.VAR_KEYWORD:
                continue
            if parameter.kind is not inspect.Parameter.KEYWORD_ONLY:
                raise TypeError(f"{cls.__name__}.__init__ must take keyword-only parameters, {name!r} is not")
            names.append(name)
        return sorted(names)

    @classmethod
    def _param_defaults(cls) -> dict[str, Any]:
        signature = inspect.signature(cls.__init__)
        return {name: signature.parameters[name].default for name in cls._param_names()}

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as given to ``__init__``; with ``deep`` also those of nested parts (``part__name``)."""
        out: dict[str, Any] = {}
        for name in self._param_names():
            value = getattr(self, name)
            out[name] = value
            if deep and isinstance(value, Params):
                out.update({f"{name}__{key}": inner for key, inner in value.get_params(deep=True).items()})
        return out

    def leaf_params(self) -> dict[str, Any]:
        """`get_params(deep=True)` without the nested objects themselves: plain values only (for TOML and JSON)."""
        return {k: v for k, v in self.get_params(deep=True).items() if not isinstance(v, Params)}

    def set_params(self, **params: Any) -> Self:
        """Change hyper-parameters, nested ones as ``part__name``; returns self."""
        valid = set(self._param_names())
        nested: dict[str, dict[str, Any]] = {}
        for key, value in params.items():
            name, sep, rest = key.partition("__")
            if name not in valid:
                raise DetectorError(
                    f"{type(self).__name__}: unknown parameter {key!r} (valid: {', '.join(sorted(self.get_params()))})"
                )
            if sep:
                nested.setdefault(name, {})[rest] = value
            else:
                setattr(self, name, value)
        for name, values in nested.items():
            part = getattr(self, name)
            if not isinstance(part, Params):
                raise DetectorError(f"{type(self).__name__}: parameter {name!r} has no parameters of its own")
            part.set_params(**values)
        self._forget()
        return self

    def _forget(self) -> None:
        """Drop fitted state (attributes ending in ``_``); called when parameters change."""
        for name in [n for n in vars(self) if n.endswith("_") and not n.startswith("_")]:
            delattr(self, name)

    def clone(self) -> Self:
        """An unfitted copy with the same hyper-parameters; nested parts are cloned too."""
        return type(self)(**{
            name: value.clone() if isinstance(value, Params) else copy.deepcopy(value)
            for name, value in self.get_params(deep=False).items()
        })

    def __repr__(self) -> str:
        defaults = self._param_defaults()
        shown = [f"{k}={v!r}" for k, v in self.get_params(deep=False).items() if not _same(v, defaults.get(k))]
        return f"{type(self).__name__}({', '.join(shown)})"


def clone(part: Params) -> Params:
    """`Params.clone` as a function (scikit-learn's spelling)."""
    return part.clone()


def describe_params(obj: Params) -> list[tuple[str, Any, str]]:
    """(name, current value, first line of its docstring entry and the values its constraint allows) for every
    parameter, nested ones included."""
    rows: list[tuple[str, Any, str]] = []
    docs = _parameter_docs(type(obj))
    constraints = obj.constraints()
    for name in obj._param_names():
        value = getattr(obj, name)
        allowed = getattr(constraints.get(name), "allowed", None)
        doc = docs.get(name, "") + (f" [{allowed}]" if allowed else "")
        if isinstance(value, Params):
            rows.append((name, type(value).__name__, doc))
            rows += [(f"{name}__{inner}", v, doc) for inner, v, doc in describe_params(value)]
        else:
            rows.append((name, value, doc))
    return rows


def _parameter_docs(cls: type) -> dict[str, str]:
    """First description line of each entry of the numpydoc "Parameters" sections along the MRO."""
    found: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        lines = inspect.cleandoc(klass.__doc__ or "").splitlines()
        inside = False
        for k, line in enumerate(lines):
            if line.strip() == "Parameters" and k + 1 < len(lines) and lines[k + 1].startswith("---"):
                inside = True
                continue
            if inside and k + 1 < len(lines) and lines[k + 1].startswith("---"):
                inside = False  # the next section's heading
            if not inside or not line or line.startswith((" ", "-")):
                continue
            names = [n.strip() for n in line.split(":")[0].split(",")]
            description = lines[k + 1].strip() if k + 1 < len(lines) and lines[k + 1].startswith(" ") else ""
            found.update({n: description for n in names})
    return found


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, Params) or isinstance(b, Params):
        return False
    try:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return np.array_equal(a, b)
        return bool(np.all(a == b))
    except Exception:
        return False
