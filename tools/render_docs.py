"""Render the docs from their sources: ``docs/src/*.md`` -> ``docs/*.md``, README.md.

A source is Markdown whose computed numbers are placeholders ``{{ NAME:SPEC }}``: ``NAME``
is a named result of :mod:`tools.doc_values` and ``SPEC`` a Python format spec, so
``{{ dmpc.paper.settling_s:.2f }}`` gives ``1.98`` and ``{{ model.K_l:.1e }}`` gives
``8.3e-13`` (exponents are written without ``+`` and leading zeros). ``_`` in the spec
groups thousands with a space (``{{ x:_.0f }}`` gives ``-14 528``). Without a spec the
value is written with ``g``; ``\\{{`` writes a literal ``{{``. ``docs/src/README.md``
renders to the top-level README.md, every other source to the file of the same name in
``docs/``.

Run from the repository root::

    python -m tools.render_docs          # write every rendered file
    python -m tools.render_docs --check  # write nothing; exit 1 naming the stale files

``tests/test_docs_render.py`` checks that every committed file equals its rendering.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ROOT / "docs" / "src"
#: The command that re-renders the docs (the failure message of the test names it).
COMMAND = "python -m tools.render_docs"
PLACEHOLDER = re.compile(r"(?<!\\)\{\{\s*(?P<name>[\w.\[\]-]+)\s*(?::(?P<spec>[^}]*?))?\s*\}\}")
HEADER = "<!-- Generated from {source} by `" + COMMAND + "`: edit the source, not this file. -->\n"


def target(source: Path) -> Path:
    """The rendered file of a source: README.md for ``docs/src/README.md``, else ``docs/``."""
    return ROOT / "README.md" if source.name == "README.md" else ROOT / "docs" / source.name


def sources() -> list[Path]:
    """Every source, sorted."""
    return sorted(SOURCES.glob("*.md"))


def format_value(name: str, value: float, spec: str) -> str:
    """``value`` written with the format ``spec`` (see the module docstring)."""
    if not math.isfinite(value):
        raise ValueError(f"{{{{ {name} }}}}: the value is {value!r}; a doc quotes finite numbers")
    text = format(value, (spec or "g").strip())
    mant, e, exp = text.partition("e")
    if e:
        text = f"{mant}e{int(exp)}"
    return text.replace("_", " ")


def placeholders(text: str) -> list[tuple[int, str, str]]:
    """``(line, name, spec)`` of every placeholder of a source."""
    return [
        (text.count("\n", 0, m.start()) + 1, m["name"], (m["spec"] or "").strip())
        for m in PLACEHOLDER.finditer(text)
    ]


def render(text: str, value: Callable[[str], float], source: str = "") -> str:
    """``text`` with every placeholder replaced by its value; the header when ``source``."""
    body = PLACEHOLDER.sub(
        lambda m: format_value(m["name"], value(m["name"]), (m["spec"] or "").strip()), text
    ).replace("\\{{", "{{")
    return (HEADER.format(source=source) if source else "") + body


def render_file(source: Path, value: Callable[[str], float]) -> str:
    """The rendered text of one source file."""
    return render(source.read_text(encoding="utf-8"), value, source.relative_to(ROOT).as_posix())


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) every rendered file; the exit code."""
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 if stale")
    args = parser.parse_args(argv)
    from tools.doc_values import named_value

    stale = []
    for source in sources():
        out = target(source)
        text = render_file(source, named_value)
        if out.is_file() and out.read_text(encoding="utf-8") == text:
            continue
        stale.append(out.relative_to(ROOT).as_posix())
        if not args.check:
            out.write_text(text, encoding="utf-8")
    verb = "stale (run " + COMMAND + ")" if args.check else "written"
    print(f"{len(stale)} file(s) {verb}: {', '.join(stale) or '-'}")
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
