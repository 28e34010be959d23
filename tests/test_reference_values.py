"""The stored reference values equal what the public API computes today.

Regenerate them with ``python tests/reference_values.py --regenerate`` (see that module).
"""

from __future__ import annotations

import pytest
import reference_values
from reference_values import Reference, references, regenerate


@pytest.fixture(scope="module")
def fresh():
    return regenerate()


def test_every_reference_is_documented_and_regenerated():
    refs = references()
    assert len(refs) >= 10
    assert set(refs) == set(reference_values.REGENERATORS)
    for name, ref in refs.items():
        assert isinstance(ref, Reference)
        assert ref.what and ref.tolerance, name
        # a stated tolerance: neither none (brittle) nor loose (a weakened check)
        assert (ref.rel > 0.0 or ref.abs > 0.0) and ref.rel <= 1e-4, name


@pytest.mark.parametrize("name", sorted(reference_values.REGENERATORS))
def test_stored_value_equals_the_regenerated_one(fresh, name):
    ref = references()[name]
    assert fresh[name] == ref.approx(), (
        f"{name}: stored {ref.value!r}, regenerated {fresh[name]!r} (rel {ref.rel:g}); "
        "if the change is deliberate run `python tests/reference_values.py --regenerate` "
        "and paste the fresh value"
    )


def test_regenerate_command_prints_every_value(fresh, capsys):
    # in-process: the designs and fits are cached from the fixture's regeneration
    assert reference_values.main(["--regenerate"]) == 0
    out = capsys.readouterr().out
    for name in reference_values.REGENERATORS:
        assert f"{name}: stored" in out and f"\n{name} = " in out
    assert "OUTSIDE" not in out


def test_a_stale_value_is_reported(monkeypatch, capsys):
    stale = Reference(1.0, rel=1e-9, abs=0.0, what="x", tolerance="y")
    monkeypatch.setattr(reference_values, "STATIC_LOAD_24V_T", stale)
    assert reference_values.main(["--regenerate"]) == 1
    assert "STATIC_LOAD_24V_T: stored 1.0" in capsys.readouterr().out
