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
from typing import Any

import numpy as np

from contactbench.data.errors import DetectorError


class Params:
    """Base class: keyword-only hyper-parameters, nested ``a__b`` access, `clone`, a readable repr."""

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

    def set_params(self, **params: Any) -> Params:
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

    def clone(self) -> Params:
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
    """(name, current value, first line of its docstring entry) for every parameter, nested ones included."""
    rows: list[tuple[str, Any, str]] = []
    docs = _parameter_docs(type(obj))
    for name in obj._param_names():
        value = getattr(obj, name)
        if isinstance(value, Params):
            rows.append((name, type(value).__name__, docs.get(name, "")))
            rows += [(f"{name}__{inner}", v, doc) for inner, v, doc in describe_params(value)]
        else:
            rows.append((name, value, docs.get(name, "")))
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
