"""The C mains of the tests and benchmarks: templates in ``tools/templates``."""

from __future__ import annotations

from pathlib import Path

from pavedesign.errors import CodegenError
from pavedesign.templates import fill_template

TEMPLATES = Path(__file__).resolve().parent / "templates"
"""The folder of the harness templates and of ``fuzz_main.c``."""


def render_main(name: str, **values: object) -> str:
    """The template ``name`` of :data:`TEMPLATES` filled with ``values``.

    Raises
    ------
    CodegenError
        When the template is missing or names a placeholder that is not given.
    """
    path = TEMPLATES / name
    if not path.is_file():
        raise CodegenError(f"template {name!r} is missing from {TEMPLATES}")
    return fill_template(path.read_text(encoding="utf-8"), values, name, CodegenError)


__all__ = ["TEMPLATES", "render_main"]
