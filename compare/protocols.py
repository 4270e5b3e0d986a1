"""Evaluation protocols as data: folds of recordings selected by their metadata, in TOML files.

Splits are by recording, never by window. The built-in protocols ship as files of
this format (``compare/protocol_files``); ``compare run --protocol my_split.toml``
takes a user's:

.. code-block:: toml

    name = "exp2"
    description = "Song et al. 2025 EXP2: train on poses 1-3, test on pose 4"

    [[fold]]
    name = "train123-test4"
    train = { pose = ["1", "2", "3"] }
    test = { pose = ["4"] }

A selector matches an index entry when every key matches: ``name``, ``trial``,
``pose``, ``robot``, ``source`` (lists of values or ``fnmatch`` patterns), ``link``
(touched link numbers), ``contact`` / ``gestures`` (true: the recording has contact
events / gesture labels; false: it has none) and ``not`` (a selector that must not
match). Only labelled recordings take part. Instead of fixed folds a protocol may
leave one group out:

.. code-block:: toml

    [leave_one_out]
    by = "pose"               # one fold per distinct value among the selected recordings
    select = { contact = true }
    fold = "test{value}"      # fold names

Optional keys: ``detectors`` (what ``--detectors all`` means for this protocol) and
``requires_data`` (the protocol does not fit the built-in dataset; the text says
what ``--data`` must hold). A model-based detector is tuned (``fit``) on the
training side only; learned ones train there.
"""

from __future__ import annotations

import fnmatch
import tomllib
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

from contactbench.data.dataset import Dataset, DatasetEntry
from contactbench.data.errors import ContactbenchError

SELECTOR_FIELDS = ("name", "trial", "pose", "robot", "source")
SELECTOR_KEYS = (*SELECTOR_FIELDS, "link", "contact", "gestures", "not")
PROTOCOL_KEYS = ("name", "description", "fold", "leave_one_out", "detectors", "requires_data")
LEAVE_ONE_OUT_KEYS = ("by", "select", "fold")


class ProtocolError(ContactbenchError, ValueError):
    """A protocol file that cannot be used (syntax, unknown keys, folds that select nothing)."""


@dataclass(frozen=True)
class Fold:
    """One train/test split, by recording name."""

    name: str
    train: tuple[str, ...]
    test: tuple[str, ...]


@dataclass(frozen=True)
class Protocol:
    """A protocol read from its TOML file (see the module docstring for the format)."""

    name: str
    source: str
    description: str = ""
    folds: tuple[dict[str, Any], ...] = ()
    leave_one_out: dict[str, Any] | None = None
    detectors: tuple[str, ...] | None = None
    requires_data: str | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def folds_for(self, dataset: Dataset) -> list[Fold]:
        """The folds over a dataset's labelled recordings; each side must select something."""
        entries = [e for e in dataset.entries if e.labels.get("labelled")]
        result: list[Fold] = []
        for spec in self.folds:
            train = _names(entries, spec["train"])
            test = _names(entries, spec["test"])
            result.append(Fold(spec["name"], train, test))
        if self.leave_one_out is not None:
            chosen = [e for e in entries if _matches(e, self.leave_one_out.get("select", {}))]
            by = self.leave_one_out["by"]
            values = sorted({str(_field(e, by)) for e in chosen if _field(e, by) is not None})
            template = self.leave_one_out.get("fold", "{value}")
            for value in values:
                test = tuple(e.name for e in chosen if str(_field(e, by)) == value)
                train = tuple(e.name for e in chosen if str(_field(e, by)) != value)
                result.append(Fold(template.format(value=value), train, test))
        return _check(self, result, dataset)


def _field(entry: DatasetEntry, key: str) -> Any:
    return getattr(entry, key)


def _matches(entry: DatasetEntry, selector: dict[str, Any]) -> bool:
    for key, wanted in selector.items():
        if key == "not":
            if _matches(entry, wanted):
                return False
        elif key == "contact":
            if (entry.labels.get("contact_events", 0) > 0) != wanted:
                return False
        elif key == "gestures":
            gestures = any(name != "NC" for name in entry.labels.get("gesture_events", {}))
            if gestures != wanted:
                return False
        elif key == "link":
            if entry.link not in wanted:
                return False
        else:
            value = _field(entry, key)
            if value is None or not any(fnmatch.fnmatchcase(str(value), str(pattern)) for pattern in wanted):
                return False
    return True


def _names(entries: list[DatasetEntry], selector: dict[str, Any]) -> tuple[str, ...]:
    return tuple(e.name for e in entries if _matches(e, selector))


def _check(protocol: Protocol, folds: list[Fold], dataset: Dataset) -> list[Fold]:
    if not folds:
        raise ProtocolError(f"{dataset.root}: protocol {protocol.name!r} ({protocol.source}) makes no fold here")
    for fold in folds:
        if not fold.train or not fold.test:
            poses = sorted({str(e.pose) for e in dataset.entries})
            hint = f"; it needs {protocol.requires_data}" if protocol.requires_data else ""
            raise ProtocolError(
                f"{dataset.root}: protocol {protocol.name!r} finds no {'training' if not fold.train else 'test'} "
                f"recordings for fold {fold.name!r} (poses here: {', '.join(poses)}){hint}"
            )
        shared = sorted(set(fold.train) & set(fold.test))
        if shared:
            raise ProtocolError(
                f"{protocol.source}: fold {fold.name!r} trains and tests on {', '.join(shared[:5])}: a leak"
            )
    return folds


# ------------------------------------------------------------------ reading
def builtin_protocols() -> dict[str, Path]:
    """The shipped protocol files by name."""
    folder = files("contactbench.compare") / "protocol_files"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


def load_protocol(name_or_path: str | Path) -> Protocol:
    """A built-in protocol by name, or a protocol file by path."""
    text = str(name_or_path)
    builtin = builtin_protocols()
    if text in builtin:
        path = builtin[text]
    elif text.endswith(".toml"):
        path = Path(text)
    else:
        raise ProtocolError(f"unknown protocol {text!r} (built-in: {', '.join(sorted(builtin))}; or a .toml file)")
    try:
        content = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProtocolError(f"{path}: protocol file not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise ProtocolError(
            f"{path}: not a readable TOML protocol ({type(exc).__name__}: {exc})".splitlines()[0]
        ) from None
    return parse_protocol(content, source=str(path))


def parse_protocol(content: dict[str, Any], *, source: str) -> Protocol:
    """Validate a protocol's TOML content; every mistake names the file and the key."""
    _only(content, PROTOCOL_KEYS, source, "the protocol")
    name = content.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise ProtocolError(f"{source}: 'name' must be a non-empty string")
    folds = content.get("fold", [])
    if not isinstance(folds, list):
        raise ProtocolError(f"{source}: 'fold' must be an array of tables ([[fold]])")
    checked = []
    for k, fold in enumerate(folds):
        where = f"fold {k + 1}"
        if not isinstance(fold, dict):
            raise ProtocolError(f"{source}: {where} must be a table")
        _only(fold, ("name", "train", "test"), source, where)
        if not isinstance(fold.get("name", ""), str):
            raise ProtocolError(f"{source}: {where}: 'name' must be a string")
        for side in ("train", "test"):
            if side not in fold:
                raise ProtocolError(f"{source}: {where} has no '{side}' selector")
            _selector(fold[side], source, f"{where} {side}")
        checked.append({"name": fold.get("name") or f"fold{k + 1}", "train": fold["train"], "test": fold["test"]})
    leave = content.get("leave_one_out")
    if leave is not None:
        if not isinstance(leave, dict):
            raise ProtocolError(f"{source}: 'leave_one_out' must be a table")
        _only(leave, LEAVE_ONE_OUT_KEYS, source, "leave_one_out")
        if leave.get("by") not in SELECTOR_FIELDS + ("link",):
            raise ProtocolError(f"{source}: leave_one_out 'by' must be one of {', '.join(SELECTOR_FIELDS + ('link',))}")
        _selector(leave.get("select", {}), source, "leave_one_out select")
        if not _fold_template(leave.get("fold", "{value}")):
            raise ProtocolError(f"{source}: leave_one_out 'fold' must be a string holding {{value}} and no other "
                                "{...} field (no index, attribute, conversion or format spec)")
    if not checked and leave is None:
        raise ProtocolError(f"{source}: a protocol needs [[fold]] tables or a [leave_one_out] table")
    detectors = content.get("detectors")
    if detectors is not None and (not isinstance(detectors, list) or not all(isinstance(d, str) for d in detectors)):
        raise ProtocolError(f"{source}: 'detectors' must be a list of detector names")
    for key in ("description", "requires_data"):
        if not isinstance(content.get(key, ""), str):
            raise ProtocolError(f"{source}: '{key}' must be a string")
    return Protocol(
        name=name, source=source, description=content.get("description", ""), folds=tuple(checked),
        leave_one_out=leave, detectors=tuple(detectors) if detectors is not None else None,
        requires_data=content.get("requires_data"), raw=content,
    )


def _fold_template(template: Any) -> bool:
    """Whether a fold-name template holds ``{value}`` and no other replacement field (``{0}``, ``{value.x}``,
    ``{value!r}``, ``{value:>9}``: a template is a name, never code that reaches into objects)."""
    import string

    if not isinstance(template, str):
        return False
    try:
        fields = [(name, spec, conversion) for _, name, spec, conversion in string.Formatter().parse(template)
                  if name is not None]
    except ValueError:  # a lone brace
        return False
    return bool(fields) and all(name == "value" and not spec and conversion is None
                                for name, spec, conversion in fields)


def _only(table: dict[str, Any], allowed: tuple[str, ...], source: str, where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ProtocolError(f"{source}: {where} has unknown key(s) {', '.join(map(repr, unknown))} "
                            f"(allowed: {', '.join(allowed)})")


def _selector(selector: Any, source: str, where: str) -> None:
    if not isinstance(selector, dict):
        raise ProtocolError(f"{source}: {where} must be a table of keys such as {{ pose = [\"1\"] }}")
    _only(selector, SELECTOR_KEYS, source, where)
    for key, value in selector.items():
        if key == "not":
            _selector(value, source, f"{where} not")
        elif key in ("contact", "gestures"):
            if not isinstance(value, bool):
                raise ProtocolError(f"{source}: {where}: '{key}' must be true or false")
        elif key == "link":
            if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
                raise ProtocolError(f"{source}: {where}: 'link' must be a list of link numbers")
        elif not isinstance(value, list) or not all(isinstance(v, (str, int)) for v in value):
            raise ProtocolError(f"{source}: {where}: '{key}' must be a list of values or patterns")


def folds(protocol: str | Path | Protocol, dataset: Dataset) -> list[Fold]:
    """The folds of a protocol (name, file or `Protocol`) over a dataset."""
    if not isinstance(protocol, Protocol):
        protocol = load_protocol(protocol)
    return protocol.folds_for(dataset)
