"""``reproduce()``: the study, its claims, the figures, the tables and ``report.md``."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import SettingsError
from .claims import Claim, evaluate_claims
from .figures import write_figures
from .study import ReproduceSettings, run_study
from .writer import metrics_table, write_report, write_tables

__all__ = [
    "ReproduceSummary",
    "reproduce",
]


@dataclass(frozen=True)
class ReproduceSummary:
    """What :func:`reproduce` wrote.

    Attributes
    ----------
    out
        Output directory.
    files
        Every file written.
    claims
        The claim verdicts.
    metrics
        Rows of ``metrics.csv``.
    runtime_s
        Wall-clock time of the whole run.
    """

    out: Path
    files: tuple[Path, ...]
    claims: tuple[Claim, ...]
    metrics: tuple[dict[str, float | str], ...]
    runtime_s: float


def reproduce(
    out: str | Path = "results",
    settings: ReproduceSettings | None = None,
    *,
    progress: bool = True,
) -> ReproduceSummary:
    """Re-run the paper's Section III and write figures, ``metrics.csv`` and ``report.md``.

    Parameters
    ----------
    out
        Output directory (created if missing).
    settings
        What to run (default: everything, Monte Carlo of 100 plants).
    progress
        Show a progress bar.

    Returns
    -------
    ReproduceSummary
    """
    t0 = time.perf_counter()
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SettingsError(f"cannot create output directory {str(out)!r}: {e}") from e
    study = run_study(settings, progress=progress)
    claims = evaluate_claims(study)
    files = write_figures(study, out)
    rows = metrics_table(study)
    files += write_tables(study, rows, out)
    runtime = time.perf_counter() - t0
    files.append(write_report(study, claims, out, runtime))
    return ReproduceSummary(out, tuple(files), tuple(claims), tuple(rows), runtime)
