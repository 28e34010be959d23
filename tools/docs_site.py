"""Pages of the documentation site that mkdocs generates at build time (mkdocs-gen-files).

``mkdocs build`` runs this script (``mkdocs.yml``, plugin ``gen-files``). It adds, without
writing into the repository:

- ``index.md``, the README with its ``docs/`` links made relative to the site;
- ``notebooks/*.ipynb``, the notebooks of ``notebooks/`` (mkdocs-jupyter executes them);
- ``api/<module>.md``, one page of API reference per module of the package, found by
  walking ``pavedesign/`` (so a module that is added, moved or removed needs no edit here;
  :data:`SKIP` is the one list of modules left out);
- ``SUMMARY.md``, the site's navigation (mkdocs-literate-nav).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pavedesign"
#: The guides, in the order of the navigation (the other pages of docs/ follow).
GUIDES = ("dmpc", "mrac", "estimation", "simulation", "codegen", "tuning")
#: Modules left out of the API reference (private modules, ``_x.py``, are always left out).
SKIP: frozenset[str] = frozenset()


def modules() -> list[str]:
    """Dotted names of the package's public modules, packages first within a folder."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if "templates" in parts[:-1]:  # files of a template folder, not modules
            continue
        if parts[-1] == "__init__":
            parts.pop()
        if any(p.startswith("_") for p in parts):
            continue
        name = ".".join(parts)
        if name not in SKIP:
            out.append(name)
    return sorted(out, key=lambda n: n.split("."))


def _readme() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.sub(r"\]\(docs/", "](", text)


def main() -> None:
    """Write the generated pages and the navigation (run by mkdocs-gen-files)."""
    import mkdocs_gen_files

    with mkdocs_gen_files.open("index.md", "w") as f:
        f.write(_readme())
    mkdocs_gen_files.set_edit_path("index.md", "src/README.md")

    books = sorted((ROOT / "notebooks").glob("*.ipynb"))
    for book in books:
        with mkdocs_gen_files.open(f"notebooks/{book.name}", "w") as f:
            f.write(book.read_text(encoding="utf-8"))

    api = []
    for name in modules():
        page = f"api/{name}.md"
        with mkdocs_gen_files.open(page, "w") as f:
            f.write(f"# `{name}`\n\n::: {name}\n")
        api.append((name, page))

    docs = ROOT / "docs"
    guides = list(GUIDES) + sorted(
        p.stem for p in docs.glob("*.md") if p.stem not in GUIDES and p.name != "index.md"
    )
    nav = ["* [Home](index.md)", "* Guides"]
    nav += [f"    * [{_title(docs / f'{g}.md')}]({g}.md)" for g in guides]
    nav += ["* Notebooks"]
    nav += [f"    * [{b.stem.replace('_', ' ')}](notebooks/{b.name})" for b in books]
    nav += ["* API reference"]
    nav += [f"    * [{name}]({page})" for name, page in api]
    with mkdocs_gen_files.open("SUMMARY.md", "w") as f:
        f.write("\n".join(nav) + "\n")


def _title(path: Path) -> str:
    """The first heading of a page."""
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("# "):
            return line[2:].strip()
    return path.stem


if __name__ == "<run_path>":  # mkdocs-gen-files runs the script with runpy.run_path
    main()
