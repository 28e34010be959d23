"""One exception hierarchy for pavedesign.

Every error a user can trigger derives from :class:`PavedesignError` and from the
built-in class that best describes it (``ValueError``, ``TypeError`` ...), so
``except ValueError`` keeps working for callers who do not know this package.
Messages name the field, the value and the fix.
"""

from __future__ import annotations

__all__ = [
    "CodegenError",
    "DesignError",
    "ModelFileError",
    "PavedesignError",
    "SettingsError",
    "UnitDimensionError",
]


class PavedesignError(Exception):
    """Base class of every error raised by pavedesign."""


class ModelFileError(PavedesignError, ValueError):
    """A model file is missing, unreadable or holds an invalid entry.

    Parameters
    ----------
    path
        The file that was read.
    field
        Dotted name of the offending entry (``"parameters.M.value"``), or ``None``.
    message
        What is wrong and how to fix it.
    """

    def __init__(self, path: object, field: str | None, message: str) -> None:
        self.path = str(path)
        self.field = field
        where = f"{self.path}: field '{field}'" if field else self.path
        super().__init__(f"{where}: {message}")


class UnitDimensionError(ModelFileError):
    """A unit in a model file has the wrong physical dimension."""


class DesignError(PavedesignError, ValueError):
    """A design setting or matrix is invalid (wrong shape, sign, range)."""


class SettingsError(PavedesignError, ValueError):
    """A run-time setting (controller limits, simulation options) is invalid."""


class CodegenError(PavedesignError, RuntimeError):
    """Generating or compiling C code failed."""


class TuningError(PavedesignError, RuntimeError):
    """A tuning worker process ended abnormally (killed, crashed, out of memory).

    Its running trial is failed by Optuna's heartbeat and retried by the next worker,
    so the fix is to run the same command again.
    """
