"""The words of ``report.md``: templates shipped in ``pavedesign/report/templates``.

Every sentence of the report lives in a template read with :mod:`importlib.resources`
(as the C templates of :mod:`pavedesign.codegen.source`) and filled with
:class:`string.Template` (``${name}`` placeholders).  The templates hold no measured
number: every number is a placeholder filled from the run or the model, and a missing
value raises, so no report is written half-filled.

- ``report.md``: the frame of the report;
- ``claims.toml``: one table per claim of the paper: its words, its section, what is
  measured, the test, and the ``measured``/``test``/``why`` texts;
- ``constraints.md``: the constraint study's section.
"""

from __future__ import annotations

import re
import tomllib
from functools import lru_cache
from typing import Any

from ..errors import SettingsError
from ..templates import fill_template, read_package_template

__all__ = [
    "ALLOWED_LITERALS",
    "claim_texts",
    "literal_numbers",
    "read_template",
    "render",
    "render_text",
]


def read_template(name: str) -> str:
    """The text of the template ``name`` shipped in ``pavedesign/report/templates``."""
    return read_package_template("pavedesign.report", name, SettingsError, kind="report template")


def render_text(text: str, values: dict[str, Any], where: str) -> str:
    """Fill the template ``text`` (named ``where`` in errors) with ``values``.

    Raises
    ------
    SettingsError
        When the template names a placeholder that ``values`` does not give.
    """
    fix = "add it to the values the writer fills in"
    return fill_template(text, values, where, SettingsError, kind="report template", fix=fix)


def render(name: str, **values: Any) -> str:
    """Fill the template file ``name`` with ``values`` (:func:`render_text`)."""
    return render_text(read_template(name), values, name)


@lru_cache(maxsize=1)
def claim_texts() -> dict[str, dict[str, str]]:
    """The claims of ``claims.toml``: ``id -> {section, paper, measures, test, measured,
    why}`` in the file's order (the order of the report's table)."""
    data = tomllib.loads(read_template("claims.toml"))
    needed = ("section", "paper", "measures", "test", "measured", "why")
    for cid, c in data.items():
        missing = [k for k in needed if k not in c]
        if missing:
            raise SettingsError(f"claim {cid!r} of claims.toml lacks {missing}")
    return data


#: What a template may write as digits: equation, figure, table and section references,
#: file names, subscripted symbols (``k_c1``, ``a_0m``, ``theta_1``), 2-D "2-D" etc.
ALLOWED_LITERALS: tuple[str, ...] = (
    r"\$\{[A-Za-z_][A-Za-z0-9_]*\}",  # placeholders
    r"\b(?:Eqs?|Figs?|Sections?)\.? ?\d+(?:\s*[-,]\s*\d+)*",  # Eq. 4-5, Figs 5-9
    r"\bfig\d+_[a-z_]+\.png",  # figure files
    r"\b[A-Za-z][A-Za-z0-9]*_[A-Za-z0-9_]+",  # identifiers: k_c1, a_0m, theta_1, y_0
    r"\b[A-Za-z]+\d+\b",  # names with digits: x1, L2
    r"\b1/s\b",  # the unit 1/s
    r"\^-?\d+",  # exponents of units: m^3, t^2
    r"\b[a-z]\((?:k\s*[-+]\s*\d|\d)\)",  # samples and instants: u(k-1), r(0)
)


def literal_numbers(text: str) -> list[str]:
    """The digits a template writes outside placeholders and allowed references.

    The check of "no number written into prose": an empty list means every number of
    the text comes from a placeholder.
    """
    stripped = text
    for pat in ALLOWED_LITERALS:
        stripped = re.sub(pat, " ", stripped)
    return re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", stripped)
