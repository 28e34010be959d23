"""The documentation site's generated pages (tools/docs_site.py; `mkdocs build --strict`
itself runs in .ci/run, after the tests)."""

from __future__ import annotations

import importlib
import re

from tools.docs_site import GUIDES, ROOT, modules


def test_the_api_reference_has_every_public_module_and_no_private_one():
    names = modules()
    files = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in (ROOT / "pavedesign").rglob("*.py")
        if "templates" not in p.parts[:-1]
    }
    public = {n for n in files if not any(part.startswith("_") for part in n.split("."))}
    assert set(names) == public
    assert "pavedesign.mrac._common" in files and "pavedesign.mrac._common" not in names
    assert names.index("pavedesign.dmpc") < names.index("pavedesign.dmpc.design")
    for name in names:  # each page's `::: name` resolves to a module
        importlib.import_module(name)


def test_every_guide_is_a_rendered_doc():
    assert set(GUIDES) <= {p.stem for p in (ROOT / "docs" / "src").glob("*.md")}


def test_mkdocs_runs_the_generator_and_builds_strictly():
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert re.search(r"gen-files:\s*\n\s*scripts:\s*\n\s*- tools/docs_site\.py", config)
    assert "docstring_style: numpy" in config
    assert "allow_errors: false" in config  # a notebook that raises fails the build
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert re.search(r"^\S.*mkdocs build --strict$", ci, re.M)
    extra = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    docs = re.search(r"\ndocs = \[\n(.*?)\n\]", extra, re.S)[1]
    for package in ("mkdocs", "mkdocstrings[python]", "mkdocs-jupyter", "mkdocs-gen-files"):
        assert f'"{package}>=' in docs


def test_the_docstrings_rest_markup_becomes_markdown():
    from tools.griffe_rst import rst_to_markdown

    text = (
        "Zero-order hold:\n\n    .. math::\n        A_d = e^{A t}\n\n        + 0\n\n"
        "    with :math:`G` the plant, :func:`~pavedesign.lti.feedback`, :class:`StateSpace`"
        " and :meth:`the step <Controller.step>`.\n\nParameters\n----------\n"
    )
    assert rst_to_markdown(text) == (
        "Zero-order hold:\n\n    $$\n    A_d = e^{A t}\n    + 0\n    $$\n\n"
        "    with $G$ the plant, `feedback`, `StateSpace` and `the step`.\n\n"
        "Parameters\n----------\n"
    )
