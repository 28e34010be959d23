"""The docs people read are plain text rendered from their sources (tools/render_docs.py)."""

from __future__ import annotations

import math

import pytest

from tools.render_docs import COMMAND, ROOT, format_value, render, render_file, sources, target


def _rel(path):
    return path.relative_to(ROOT).as_posix()


def test_every_doc_has_a_source():
    """docs/*.md and README.md are all rendered: none is edited by hand without a source."""
    rendered = {_rel(target(s)) for s in sources()}
    committed = {_rel(p) for p in (ROOT / "docs").glob("*.md")} | {"README.md"}
    assert rendered == committed


@pytest.mark.parametrize("source", sources(), ids=_rel)
def test_committed_doc_equals_its_rendered_source(source):
    from tools.doc_values import named_value

    out = target(source)
    assert out.read_text(encoding="utf-8") == render_file(source, named_value), (
        f"{_rel(out)} differs from the rendering of {_rel(source)}: edit the source (move any "
        f"edit made to {_rel(out)} itself into it) and run `{COMMAND}` from the repository root"
    )


def test_the_format_of_a_placeholder():
    values = {"a.b": 1.9849, "k": 8.3e-13, "big": 8.3e3, "neg": -14528.4, "t": 0.0037}
    text = "{{ a.b:.2f }} {{a.b:.1f}} {{ k:.1e }} {{ big:.1e }} {{ neg:_.0f }} {{ t }} {{ t:+.4f }}"
    assert render(text, values.__getitem__) == "1.98 2.0 8.3e-13 8.3e3 -14 528 0.0037 +0.0037"
    assert render("`\\{{ k:.1e }}` {{ k:.0e }}", values.__getitem__) == "`{{ k:.1e }}` 8e-13"
    assert render("x", values.__getitem__, "docs/src/x.md").startswith("<!-- Generated from")
    with pytest.raises(ValueError, match="nan"):
        format_value("x", math.nan, ".2f")
    with pytest.raises(KeyError):
        render("{{ missing:.2f }}", values.__getitem__)
