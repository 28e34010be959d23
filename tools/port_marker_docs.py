"""Carry an edit made to a doc in the old marker format over to its source in docs/src/.

Before the docs were rendered from ``docs/src/``, a computed number was written
``<!-- value: NAME -->1.98`` in ``docs/*.md`` and README.md.  A branch that edited such a
file changes a file that is now rendered.  This script converts the file as it was before
the edit (``BASE``) and after it (``EDITED``) to placeholders (``{{ NAME:.2f }}``, the
digits shown), then merges the difference into the source with ``git merge-file``::

    git show MERGE_BASE:docs/mrac.md > /tmp/base.md
    git show BRANCH:docs/mrac.md > /tmp/edited.md
    python -m tools.port_marker_docs /tmp/base.md /tmp/edited.md docs/src/mrac.md
    python -m tools.render_docs

A conflict is left in the source with git's markers, and the exit code is the number of
conflicts (git merge-file's).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

NUMBER = r"[-−+]?\d+(?:[  ]\d{3})*(?:\.\d+)?(?:e[-+−]?\d+)?j?(?![\w]|\.\d)"
MARKER = re.compile(r"<!-- value: ([\w.\[\]-]+) -->\s*(" + NUMBER + ")")


def placeholder(name: str, quoted: str) -> str:
    """The placeholder that renders ``quoted`` (its sign, grouping and digits)."""
    sign = "+" if quoted.startswith("+") else ""
    text = quoted.removeprefix("+")
    suffix = "j" if text.endswith("j") else ""
    text = text.removesuffix("j")
    group = "_" if " " in text else ""
    mant, e, _ = text.replace(" ", "").partition("e")
    decimals = len(mant.partition(".")[2])
    return f"{{{{ {name}:{sign}{group}.{decimals}{'e' if e else 'f'} }}}}{suffix}"


def to_source(text: str) -> str:
    """A doc in the marker format written with placeholders."""
    text = re.sub(r"\A<!-- Generated from .*? -->\n", "", text)
    return MARKER.sub(lambda m: placeholder(m[1], m[2]), text)


def main(argv: list[str] | None = None) -> int:
    """Merge ``EDITED - BASE`` into ``SOURCE``; the number of conflicts."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    base, edited, source = (Path(a) for a in args)
    with tempfile.TemporaryDirectory() as tmp:
        b, e = Path(tmp, "base.md"), Path(tmp, "edited.md")
        b.write_text(to_source(base.read_text(encoding="utf-8")), encoding="utf-8")
        e.write_text(to_source(edited.read_text(encoding="utf-8")), encoding="utf-8")
        res = subprocess.run(["git", "merge-file", str(source), str(b), str(e)], check=False)
    return res.returncode


if __name__ == "__main__":
    sys.exit(main())
