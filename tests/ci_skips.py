"""Under ``CI=true`` a skipped test is a failure: CI installs every tool and extra
(``.ci/run``), so a skip there hides a missing piece.  Loaded by ``tests/conftest.py``;
the summary always ends with the number of tests skipped."""

from __future__ import annotations

import os
from collections.abc import Generator

import pytest

#: ``CI`` values that mean "not in CI" (GitHub, GitLab and ``.ci/run`` set ``CI=true``).
_NOT_CI = ("", "0", "false", "no")


def in_ci() -> bool:
    """``True`` when the environment variable ``CI`` is set to a true value."""
    return os.environ.get("CI", "").strip().lower() not in _NOT_CI


def _reason(report: pytest.TestReport | pytest.CollectReport) -> str:
    """The skip's reason (``longrepr`` of a skip is ``(path, line, "Skipped: why")``)."""
    if isinstance(report.longrepr, tuple):
        return str(report.longrepr[2]).removeprefix("Skipped: ")
    return str(report.longrepr)


def _fail_a_skip(report: pytest.TestReport | pytest.CollectReport) -> None:
    """Turn a skip report into a failure that names the test and the skip's reason."""
    if report.skipped and not hasattr(report, "wasxfail") and in_ci():
        reason = _reason(report)
        report.outcome = "failed"
        report.longrepr = (
            f"{report.nodeid} was skipped under CI=true ({reason}); CI must run "
            "every test: install what it needs (.ci/run)"
        )


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Generator:
    report = yield
    _fail_a_skip(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Generator:
    report = yield
    _fail_a_skip(report)
    return report


def pytest_terminal_summary(terminalreporter) -> None:
    """The number of tests skipped (under CI=true: the number of skips made failures)."""
    skipped = len(terminalreporter.stats.get("skipped", []))
    made_failures = [
        r for key in ("failed", "error") for r in terminalreporter.stats.get(key, [])
        if "was skipped under CI=true" in str(getattr(r, "longrepr", ""))
    ]  # fmt: skip
    if in_ci():
        terminalreporter.write_line(
            f"skipped: {skipped + len(made_failures)} (CI=true: each skip is a failure)"
        )
        for r in made_failures:
            terminalreporter.write_line(f"  skipped under CI: {r.nodeid}")
    else:
        terminalreporter.write_line(f"skipped: {skipped}")
