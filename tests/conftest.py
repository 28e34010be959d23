"""Shared test systems, as named factories."""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable
from pathlib import Path

import pytest

import pavedesign
from pavedesign.lti import DiscretizationWarning
from pavedesign.modelfile import resolve_model_path

DEFAULT_MODEL_TEXT = resolve_model_path("apt_load_system").read_text(encoding="utf-8")


@pytest.fixture(scope="session")
def plant() -> pavedesign.Plant:
    """The corrected plant of the paper (Table I with the model file's corrections)."""
    return pavedesign.load_model()


@pytest.fixture(scope="session")
def plant_printed() -> pavedesign.Plant:
    """The plant with the values and units exactly as printed."""
    return pavedesign.load_model(as_printed=True)


@pytest.fixture(scope="session")
def plant_load_t(plant):
    """Continuous linear model with the total load in tonne-force as output."""
    return plant.linearize("load_t")


@pytest.fixture(scope="session")
def plant_d01(plant_load_t):
    """ZOH model at the paper's default sampling time dt = 0.1 s."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        return plant_load_t.discretize(0.1)


@pytest.fixture()
def model_file(tmp_path: Path) -> Callable[..., Path]:
    """Write a copy of the default model file with textual edits; return its path.

    ``model_file(("old", "new"), ...)`` replaces the first match of each regex ``old``.
    """

    def make(*edits: tuple[str, str]) -> Path:
        text = DEFAULT_MODEL_TEXT
        for old, new in edits:
            text, n = re.subn(old, new, text, count=1, flags=re.S)
            assert n == 1, f"test edit {old!r} matched nothing"
        path = tmp_path / "model.toml"
        path.write_text(text, encoding="utf-8")
        return path

    return make
