"""Output directories of the commands: checked before any work, removed again on failure.

Every command that writes files (``reproduce``, ``codegen``, ``tune``) takes its directory
from here, so that a bad ``--out`` is refused at once with one line, and a failed command
leaves no empty directory behind.  A staged directory (``reproduce``) is written in a
temporary folder beside it and moved in only when complete, so that an interrupted command
leaves either the complete output or none.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import SettingsError

__all__ = ["check_output_dir", "output_dir"]


def _missing_parents(path: Path) -> list[Path]:
    """The directories of ``path`` (itself included) that do not exist, outermost first."""
    missing = []
    p = path
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    return missing[::-1]


def check_output_dir(path: str | os.PathLike[str], *, field: str = "out") -> Path:
    """Check that ``path`` is, or can become, a writable directory; create nothing.

    Parameters
    ----------
    path
        The output directory.
    field
        How the caller names the setting in messages (``"--out"`` on the command line).

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    SettingsError
        When ``path`` is an existing file, or its nearest existing ancestor is not a
        writable directory (e.g. ``/proc/x``).
    """
    out = Path(path)
    if str(path) == "":
        raise SettingsError(f"{field} is empty; give a directory, e.g. {field} results")
    if out.exists() and not out.is_dir():
        raise SettingsError(
            f"{field} {str(out)!r} is an existing file, not a directory; give a directory path"
        )
    missing = _missing_parents(out)
    anchor = missing[0].parent if missing else out
    if not anchor.is_dir():
        raise SettingsError(
            f"{field} {str(out)!r}: {str(anchor)!r} is not a directory; give a directory path"
        )
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise SettingsError(
            f"{field} {str(out)!r}: {str(anchor)!r} is not writable; give a directory you "
            "can write to"
        )
    return out


@contextmanager
def output_dir(
    path: str | os.PathLike[str], *, field: str = "out", staged: bool = False
) -> Iterator[Path]:
    """Create the output directory for a command; remove what was created if it fails.

    The directory is checked with :func:`check_output_dir` first.  Directories that did
    not exist before are created; if the body raises (an error, or ``KeyboardInterrupt``
    for a signal), they are removed again with what was written into them (directories
    that existed before are left as they were).

    Parameters
    ----------
    path, field
        As for :func:`check_output_dir`.
    staged
        Yield a new temporary folder beside ``path`` instead (``.NAME.partial-XXXX``).
        When the body returns, the folder is renamed to ``path``, or, if ``path`` exists,
        each of its entries replaces the entry of the same name there (other files are
        kept), with SIGINT and SIGTERM held back until that is done.  When the body raises,
        the folder is removed and ``path`` is left as it was.

    Yields
    ------
    Path
        The directory to write into, existing.
    """
    out = check_output_dir(path, field=field)
    created = _missing_parents(out)
    final = out.resolve()
    try:
        if staged:  # beside the output directory: moved into place by a rename
            final.parent.mkdir(parents=True, exist_ok=True)
            work = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
        else:
            out.mkdir(parents=True, exist_ok=True)
            work = out
    except OSError as e:  # a race or a file system that refuses (read-only, full)
        if created:
            shutil.rmtree(created[0], ignore_errors=True)
        raise SettingsError(f"{field} {str(out)!r}: cannot create it ({e.strerror})") from e
    try:
        yield work
        if staged:
            _move_into(work, final)
    except BaseException:
        if staged:
            shutil.rmtree(work, ignore_errors=True)
        if created:
            shutil.rmtree(created[0], ignore_errors=True)
        raise


def _move_into(work: Path, out: Path) -> None:
    """Rename ``work`` to ``out``; into an existing ``out``, move each entry of ``work``
    (replacing the same names) and remove ``work``.  SIGINT and SIGTERM wait until it is
    done."""
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        if not out.exists():
            os.replace(work, out)
            return
        for entry in sorted(work.iterdir()):
            target = out / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
        work.rmdir()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
