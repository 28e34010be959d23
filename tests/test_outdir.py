"""pavedesign/outdir.py: a staged output directory is complete or absent."""

import pytest

from pavedesign.outdir import output_dir


def _tree(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_a_staged_directory_appears_only_when_complete(tmp_path):
    out = tmp_path / "new" / "r"
    with output_dir(out, staged=True) as work:
        assert work.parent == out.parent and work.name.startswith(".r.partial-")
        assert not out.exists()  # nothing at --out while the command runs
        (work / "report.md").write_text("done", encoding="utf-8")
        (work / "sub").mkdir()
        (work / "sub" / "f.csv").write_text("1", encoding="utf-8")
    assert _tree(out) == ["report.md", "sub", "sub/f.csv"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["r"]  # the staging folder is gone


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_a_failed_staged_command_leaves_nothing(tmp_path, error):
    with pytest.raises(error), output_dir(tmp_path / "a" / "r", staged=True) as work:
        (work / "fig.png").write_bytes(b"x")
        raise error()
    assert list(tmp_path.iterdir()) == []  # neither r, its new parent a, nor the staging


def test_an_existing_directory_is_replaced_only_when_the_new_output_is_complete(tmp_path):
    out = tmp_path / "r"
    (out / "sub").mkdir(parents=True)
    (out / "report.md").write_text("old", encoding="utf-8")
    (out / "sub" / "stale.csv").write_text("old", encoding="utf-8")
    (out / "notes.txt").write_text("the user's", encoding="utf-8")
    with pytest.raises(KeyboardInterrupt), output_dir(out, staged=True) as work:
        (work / "report.md").write_text("new", encoding="utf-8")
        raise KeyboardInterrupt
    assert (out / "report.md").read_text(encoding="utf-8") == "old"  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    with output_dir(out, staged=True) as work:
        (work / "report.md").write_text("new", encoding="utf-8")
        (work / "sub").mkdir()
        (work / "sub" / "f.csv").write_text("new", encoding="utf-8")
    assert (out / "report.md").read_text(encoding="utf-8") == "new"
    # an entry of the new output replaces the old one of its name; other files stay
    assert _tree(out) == ["notes.txt", "report.md", "sub", "sub/f.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
