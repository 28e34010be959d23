"""A griffe extension for the API reference: the docstrings' reST markup as Markdown.

The package's docstrings are numpydoc, with reST roles and math (``:func:`x```,
``:math:`\\Omega```, ``.. math::`` blocks).  mkdocstrings renders docstrings as Markdown,
so this extension (``mkdocs.yml``: ``extensions: [tools/griffe_rst.py]``) rewrites, before
the docstring is parsed:

- a role ``:class:`~a.b.C``` (``func``, ``meth``, ``attr``, ``mod``, ``data``, ``exc``,
  ``obj``) as the code ```C``` (the name after ``~`` is its last part);
- ``:math:`e``` as inline math ``$e$``, and a ``.. math::`` block as a ``$$`` block
  (pymdownx.arithmatex; MathJax draws them in the browser).
"""

from __future__ import annotations

import re
import textwrap
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import griffe

try:
    from griffe import Extension
except ImportError:  # without the docs extra: rst_to_markdown still imports (its tests)
    Extension = object  # type: ignore[misc,assignment]

ROLE = re.compile(r":(?:class|func|meth|attr|mod|data|exc|obj|ref|py:\w+):`([^`]+)`")
MATH_ROLE = re.compile(r":math:`([^`]+)`")
MATH_BLOCK = re.compile(r"(?P<indent>[ ]*)\.\. math::[ ]*(?P<first>.*)")


def _role(m: re.Match[str]) -> str:
    target = m[1]
    named = re.fullmatch(r"(.+?)\s*<.+>", target)  # :func:`text <target>`
    if named:
        return f"`{named[1]}`"
    if target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}`"


def _math_blocks(text: str) -> str:
    """Every ``.. math::`` directive and its indented body as a ``$$`` block."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = MATH_BLOCK.fullmatch(lines[i])
        if m is None:
            out.append(lines[i])
            i += 1
            continue
        pad, depth = m["indent"], len(m["indent"])
        body = [m["first"]] if m["first"].strip() else []
        i += 1
        start = i
        while i < len(lines) and (not lines[i].strip() or _depth(lines[i]) > depth):
            i += 1
        while i > start and not lines[i - 1].strip():  # trailing blank lines stay outside
            i -= 1
        body += textwrap.dedent("\n".join(lines[start:i])).strip("\n").split("\n")
        out += [f"{pad}$$"] + [pad + line for line in body if line.strip()] + [f"{pad}$$"]
    return "\n".join(out)


def _depth(line: str) -> int:
    return len(line) - len(line.lstrip())


def rst_to_markdown(text: str) -> str:
    """A docstring's reST roles and math written as Markdown."""
    text = _math_blocks(text)
    text = MATH_ROLE.sub(lambda m: f"${m[1]}$", text)
    return ROLE.sub(_role, text)


class RstToMarkdown(Extension):
    """Rewrite each docstring with :func:`rst_to_markdown` when it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value)
