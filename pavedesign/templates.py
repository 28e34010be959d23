"""Text templates shipped with the package: read and filled the one way.

A template is a file under ``<package>/templates`` (``pavedesign/codegen/templates``
for the C sources, ``pavedesign/report/templates`` for ``report.md``), read with
:mod:`importlib.resources` and filled with :class:`string.Template` (``${name}``
placeholders).  A missing file or a placeholder without a value raises the caller's
error class, so nothing is written half-filled.

This module imports nothing of pavedesign but :mod:`pavedesign.errors`.
"""

from __future__ import annotations

import importlib.resources
import string
from collections.abc import Mapping

from .errors import PavedesignError

__all__ = ["fill_template", "read_package_template"]


def read_package_template(
    package: str, name: str, error: type[PavedesignError], *, kind: str = "template"
) -> str:
    """The text of the template ``name`` shipped in ``<package>/templates``.

    Raises
    ------
    PavedesignError
        Of class ``error`` when the file is missing (``kind`` names it in the message).
    """
    res = importlib.resources.files(package).joinpath("templates", name)
    try:
        return res.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        where = package.replace(".", "/") + "/templates"
        raise error(f"{kind} {name!r} is missing from {where}; reinstall pavedesign") from e


def fill_template(
    text: str,
    values: Mapping[str, object],
    where: str,
    error: type[PavedesignError],
    *,
    kind: str = "template",
    fix: str = "",
) -> str:
    """``text`` with every ``${name}`` replaced by ``str(values[name])``.

    Raises
    ------
    PavedesignError
        Of class ``error``, naming the template ``where`` (a ``kind``) and the
        placeholder without a value (then ``fix``), or saying the template is malformed.
    """
    try:
        return string.Template(text).substitute({k: str(v) for k, v in values.items()})
    except KeyError as e:
        tail = f"; {fix}" if fix else ""
        raise error(f"{kind} {where!r} needs a value for {e.args[0]!r}{tail}") from e
    except ValueError as e:
        raise error(f"{kind} {where!r} is malformed: {e}") from e
