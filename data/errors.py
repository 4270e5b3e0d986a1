"""The one exception family of contactbench.

Every error a user can cause (bad file, bad value, wrong joint count) is a
``ContactbenchError``. The CLI prints its message as one line and exits non-zero;
the message always names the file or recording and what is wrong with it.
"""

from __future__ import annotations


class ContactbenchError(Exception):
    """Base class of every error contactbench raises on bad input.

    The message is kept on one line (library messages quoted in it may carry newlines).
    """

    def __init__(self, message: object = ""):
        super().__init__(" ".join(str(message).split()))


class RecordingError(ContactbenchError, ValueError):
    """A recording's arrays are inconsistent (shape, time, finite values, joints)."""


class UnknownRobotError(ContactbenchError, ValueError):
    """A robot name that contactbench has no model or joint count for."""


class FormatError(ContactbenchError, ValueError):
    """A file cannot be read: truncated, wrong columns, missing topic, bad index."""


class OutputExistsError(ContactbenchError, FileExistsError):
    """An output already exists and ``--force`` was not given."""


class NotFittedError(ContactbenchError, RuntimeError):
    """A detector that needs ``fit`` was used before it."""


class DetectorError(ContactbenchError, ValueError):
    """A detector name, parameter or call order that is not valid."""


def printable(text: object) -> str:
    """Text with every character that is not printable (terminal escapes, NUL, newlines) written as its escape,
    so a name read from a file cannot reach the terminal raw."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
