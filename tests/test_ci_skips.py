"""tests/ci_skips.py: under ``CI=true`` a skip fails the run and is named; without it, it
passes; either way the summary prints the number skipped."""

import pytest

SKIPPING = """
import pytest

def test_runs():
    assert True

def test_skips_in_the_body():
    pytest.skip("no C compiler: gcc not found")

@pytest.fixture()
def compiler():
    pytest.skip("no compiler for the fixture")

def test_skips_in_a_fixture(compiler):
    pass

def test_imports_a_missing_module():
    pytest.importorskip("no_such_module_pavedesign")

@pytest.mark.skipif(True, reason="do-mpc not installed")
def test_marked():
    pass
"""


def _run(pytester: pytest.Pytester) -> pytest.RunResult:
    pytester.makepyfile(test_skipping=SKIPPING)
    return pytester.runpytest("-p", "ci_skips")


@pytest.mark.parametrize("value", ["true", "1"])
def test_under_ci_every_skip_is_a_named_failure(pytester, monkeypatch, value):
    monkeypatch.setenv("CI", value)
    res = _run(pytester)
    assert res.ret == pytest.ExitCode.TESTS_FAILED
    outcomes = res.parseoutcomes()
    # a skip in the test's body fails it; one in its setup (a fixture's, a skipif mark's)
    # is a setup error: either way the run fails
    assert outcomes.get("passed") == 1 and outcomes.get("failed") == 2
    assert outcomes.get("errors") == 2 and "skipped" not in outcomes
    text = res.stdout.str()
    for name, reason in [
        ("test_skips_in_the_body", "no C compiler: gcc not found"),
        ("test_skips_in_a_fixture", "no compiler for the fixture"),
        ("test_imports_a_missing_module", "could not import 'no_such_module_pavedesign'"),
        ("test_marked", "do-mpc not installed"),
    ]:
        assert f"test_skipping.py::{name} was skipped under CI=true ({reason}" in text
    assert "skipped: 4 (CI=true: each skip is a failure)" in text


@pytest.mark.parametrize("value", [None, "false", "0"])
def test_outside_ci_a_skip_passes_and_is_counted(pytester, monkeypatch, value):
    if value is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", value)
    res = _run(pytester)
    assert res.ret == pytest.ExitCode.OK
    res.assert_outcomes(passed=1, skipped=4)
    assert "skipped: 4\n" in res.stdout.str()


def test_a_module_level_skip_fails_under_ci(pytester, monkeypatch):
    monkeypatch.setenv("CI", "true")
    pytester.makepyfile(test_mod='import pytest\npytest.importorskip("no_such_module_x")\n')
    res = pytester.runpytest("-p", "ci_skips")
    assert res.ret != pytest.ExitCode.OK
    assert "test_mod.py was skipped under CI=true (could not import 'no_such_module_x'" in (
        res.stdout.str()
    )
