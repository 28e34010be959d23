"""Peer formulations for ``benchmarks/run.py`` (issue 9).

Each module builds, with a peer library, the same problem that pavedesign solves, so
that a timing ratio compares equal answers.  A peer that is not installed raises
:class:`PeerMissingError` from :func:`require`; the runner turns it into a table row that
says so.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["PeerMissingError", "require", "version_of"]


class PeerMissingError(ImportError):
    """A peer library of the ``bench`` extra is not installed."""

    def __init__(self, module: str, pip_name: str) -> None:
        super().__init__(
            f"peer {pip_name!r} is not installed (import {module!r} failed); "
            f"install the bench extra: pip install 'pavedesign[bench]'"
        )
        self.module = module
        self.pip_name = pip_name


def require(module: str, pip_name: str | None = None) -> ModuleType:
    """Import a peer module or raise :class:`PeerMissingError` naming the pip package."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise PeerMissingError(module, pip_name or module) from e


def version_of(dist: str) -> str:
    """Installed version of a distribution, or ``"missing"``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "missing"
