"""``pavedesign reproduce``: re-run the paper's study and compare it with its claims.

:func:`reproduce` runs the five controllers (``pid``, ``mrac``, ``dmpc``,
``dmpc_constrained``, ``dmpc_observer``) on the three scenarios of Section III (``step``, ``block``,
``disturbance``), plus two studies beyond the paper (haversine wheel passes and a
Monte Carlo over perturbed Table I parameters), and a constraint study (a fast DMPC
design whose unconstrained law leaves 0-24 V, run unclamped, clamped and constrained),
and writes into one directory:

- the figures ``fig03_open_loop.png``, ``fig05_step.png``, ``fig06_block.png``,
  ``fig07_step_control.png``, ``fig08_block_control.png``, ``fig09_disturbance.png``,
  ``fig10_mrac_error.png``, ``fig11_mpc_error.png``, ``fig12_mrac_tracking.png``
  (and ``fig13_wheel_pass.png``, ``fig14_monte_carlo.png``,
  ``fig15_constraints.png``; the loop margins, ``fig16_loops.png``, :mod:`.loops`);
- ``metrics.csv``: one row per controller x scenario (finite numbers);
- ``metrics_beyond.csv`` (wheel passes) and ``monte_carlo.csv`` (one row per
  controller: the distribution over the perturbed plants), ``metrics_constraints.csv``
  (the constraint study: the columns of ``metrics.csv`` plus valve, clamp and QP-status
  counts);
- ``report.md``: a table "paper's claim | measured here | holds?" for the claims of
  Section III, the metrics, every figure, and why the model disagrees where it does.

The controllers are the packages' defaults (see ``docs/simulation.md``): the PID of
:mod:`pavedesign.pid` (MIGO tuning, 0.01 s), the MRAC of :mod:`pavedesign.mrac`
(Table II reference model, 0.1 s), the Laguerre DMPC with Table II settings (a = 0.5,
N = 5, Np = 120, 0.1 s) unconstrained and constrained to 0-24 V with OSQP.  Every run
is recorded every 0.01 s (the plant between samples by exact ZOH), the Monte Carlo's
too, so the figures and metrics see the lightly damped modes that a 0.1 s sampling
would alias.

Modules: :mod:`~pavedesign.report.study` (settings, controllers, the study),
:mod:`~pavedesign.report.runs` (one run and its metrics),
:mod:`~pavedesign.report.monte_carlo` (perturbed plants),
:mod:`~pavedesign.report.constraints` (the constraint study),
:mod:`~pavedesign.report.claims` (Section III measured),
:mod:`~pavedesign.report.figures` (through :mod:`pavedesign.plots`),
:mod:`~pavedesign.report.writer` (CSV files, ``report.md``),
:mod:`~pavedesign.report.pipeline` (:func:`reproduce`).
"""

from ..metrics import RECORD_DT
from .claims import PAPER_CLOSED_LOOP_SETTLING_S, PAPER_OPEN_LOOP_SETTLING_S, Claim, evaluate_claims
from .constraints import (
    CONSTRAINT_VARIANTS,
    ConstraintStudy,
    ConstraintStudySettings,
    qp_counts,
    run_constraint_study,
)
from .figures import BEYOND_FIGURES, CONSTRAINT_FIGURE, FIGURES, write_figures
from .monte_carlo import monte_carlo_step
from .pipeline import ReproduceSummary, reproduce
from .runs import reference_model_output, static_power_function
from .study import (
    CONTROLLERS,
    SCENARIOS,
    ReproduceSettings,
    Study,
    controller_factories,
    run_study,
)
from .writer import (
    BEYOND_COLUMNS,
    CONSTRAINT_COLUMNS,
    METRIC_COLUMNS,
    metrics_table,
    write_report,
)

__all__ = [
    "BEYOND_COLUMNS",
    "BEYOND_FIGURES",
    "CONSTRAINT_COLUMNS",
    "CONSTRAINT_FIGURE",
    "CONSTRAINT_VARIANTS",
    "CONTROLLERS",
    "FIGURES",
    "METRIC_COLUMNS",
    "PAPER_CLOSED_LOOP_SETTLING_S",
    "PAPER_OPEN_LOOP_SETTLING_S",
    "RECORD_DT",
    "SCENARIOS",
    "Claim",
    "ConstraintStudy",
    "ConstraintStudySettings",
    "ReproduceSettings",
    "ReproduceSummary",
    "Study",
    "controller_factories",
    "evaluate_claims",
    "metrics_table",
    "monte_carlo_step",
    "qp_counts",
    "reference_model_output",
    "reproduce",
    "run_constraint_study",
    "run_study",
    "static_power_function",
    "write_figures",
    "write_report",
]
