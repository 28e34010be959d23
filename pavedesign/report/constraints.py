"""Beyond the paper: why the constrained DMPC exists (an aggressive design on the 0-24 V valve).

With the paper's settings (dt = 0.1 s, r_w = 1) the unconstrained DMPC never asks for
more than 12.2 V on the 0.5 t -> 4 t step, so the QP of the constrained DMPC is never
active and ``dmpc`` and ``dmpc_constrained`` give the same runs.  A faster design
(default dt = 0.01 s, r_w = 1e-3, a = 0.5, N = 5, Np = 120) asks for 52 V and -19 V on
the linear plant (``docs/dmpc.md``).  :func:`run_constraint_study` runs it on the step
three ways:

- ``dmpc_fast``: the paper's law (Eq. 39) unclamped; the valve clips what reaches the
  plant, the law does not know it and winds up (its ``u(k-1)`` is its own command);
- ``dmpc_fast_clamped``: the same law clamped to the valve range (``u(k-1)`` is the
  applied voltage);
- ``dmpc_fast_constrained``: :class:`~pavedesign.dmpc.ConstrainedDMPC`, the 0-24 V
  limit in the QP over a window of future inputs (Wang 2009, Section 3.6).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import check_laguerre_parameters, check_Np, check_positive, check_r_w
from ..defaults import default_parameters
from ..dmpc import ConstrainedDMPC, DMPCController, DMPCDesign, QPStatus, design_for_plant
from ..errors import DesignError, SettingsError
from ..plant import Plant
from ..review import StepResponse, step_response
from ..scenarios import step_scenario
from ..sim import SimResult
from .runs import named, run_scenario, scenario_metrics

__all__ = [
    "CONSTRAINT_EXTRA_COLUMNS",
    "CONSTRAINT_VARIANTS",
    "ConstraintStudy",
    "ConstraintStudySettings",
    "constraint_factories",
    "constraint_metrics",
    "paper_design_difference",
    "qp_counts",
    "run_constraint_study",
]


#: Run names of the constraint study: (a) unconstrained law, (b) clamped law, (c) QP.
CONSTRAINT_VARIANTS: tuple[str, ...] = (
    "dmpc_fast",
    "dmpc_fast_clamped",
    "dmpc_fast_constrained",
)
#: Columns of ``metrics_constraints.csv`` beyond those of ``metrics.csv``.
CONSTRAINT_EXTRA_COLUMNS: tuple[str, ...] = (
    "u_applied_max_V",
    "u_applied_min_V",
    "samples",
    "valve_clipped_samples",
    "clamp_uses",
    "fallback_uses",
    "qp_solver_calls",
    "qp_skipped",
    "qp_iterations",
    *(f"qp_{s.name.lower()}" for s in QPStatus),
)


#: The aggressive design, ``fast=True`` of :mod:`pavedesign.defaults` (FAST_DMPC).
_FAST = default_parameters("dmpc", fast=True)


@dataclass(frozen=True)
class ConstraintStudySettings:
    """The aggressive Laguerre DMPC design of the constraint study (Eq. 26-39).

    The defaults are :func:`pavedesign.defaults.default_parameters` ``("dmpc", fast=True)``.

    Attributes
    ----------
    dt
        Sampling time (s); the paper's study uses 0.1 s.
    r_w
        Weight of the Laguerre coefficients (``R_L = r_w I_N``); the paper's study uses 1.
    a
        Laguerre pole, ``0 <= a < 1`` (Table II: 0.5).
    N
        Number of Laguerre functions (Table II: 5).
    Np
        Prediction horizon in samples (Table II: 120; at 0.01 s it spans 1.2 s).
    """

    dt: float = float(_FAST["dt"])
    r_w: float = float(_FAST["r_w"])
    a: float = float(_FAST["a"])
    N: int = int(_FAST["N"])
    Np: int = int(_FAST["Np"])

    def __post_init__(self) -> None:
        try:  # the design's own checks (pavedesign.checks)
            check_positive("dt", self.dt, error=DesignError, what="sampling time in s")
            check_r_w(self.r_w)
            check_laguerre_parameters(self.a, self.N)
            check_Np(self.Np)
        except DesignError as e:
            raise SettingsError(f"constraint study: {e}") from e

    def design(self, plant: Plant) -> DMPCDesign:
        """The Laguerre DMPC design of these settings on ``plant`` (exact ZOH at ``dt``)."""
        return design_for_plant(plant, dt=self.dt, a=self.a, N=self.N, Np=self.Np, r_w=self.r_w)

    @property
    def description(self) -> str:
        """The settings as text (report.md)."""
        return (
            f"dt = {self.dt:g} s, r_w = {self.r_w:g}, a = {self.a:g}, N = {self.N}, Np = {self.Np}"
        )


@dataclass
class ConstraintStudy:
    """Result of :func:`run_constraint_study`.

    Attributes
    ----------
    settings
        The design settings.
    design
        The design they give.
    linear
        The unconstrained law on the linear plant without a valve, step 0.5 t -> 4 t:
        what the law asks for.
    results, metrics
        ``variant -> SimResult`` / metrics row (:func:`constraint_metrics`), variants of
        :data:`CONSTRAINT_VARIANTS`.
    """

    settings: ConstraintStudySettings
    design: DMPCDesign
    linear: StepResponse
    results: dict[str, SimResult] = field(default_factory=dict)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)


def constraint_factories(design: DMPCDesign) -> dict[str, Callable[[], Any]]:
    """``variant -> () -> controller`` for the three variants of the study."""
    lo, hi = design.valve_range
    return {
        "dmpc_fast": lambda: named(DMPCController(design), "dmpc_fast"),
        "dmpc_fast_clamped": lambda: named(DMPCController(design, clamp=True), "dmpc_fast_clamped"),
        "dmpc_fast_constrained": lambda: named(
            ConstrainedDMPC(design, lo, hi), "dmpc_fast_constrained"
        ),
    }


def _per_sample(res: SimResult, key: str) -> np.ndarray:
    """Telemetry ``key`` once per controller sample (empty if the controller has none)."""
    values = res.telemetry.get(key)
    return np.empty(0) if values is None else np.asarray(values)[:: res.substeps]


def qp_counts(res: SimResult) -> dict[str, float]:
    """Valve, clamp, fallback and QP-status counts of a run, per controller sample.

    ``valve_clipped_samples``: commanded voltage outside the valve range (the valve
    clipped it).  ``clamp_uses``: samples where the controller clamped its own output
    (the clamped law's ``clamped``; the constrained DMPC's final clamp, which acts only on
    solver-tolerance excursions).  ``qp_solver_calls``: samples where the QP solver ran
    (neither skipped because the unconstrained optimum was admissible, nor a bad input);
    ``qp_<status>``: samples per :class:`~pavedesign.dmpc.QPStatus` (a skipped QP
    reports ``SOLVED``).  Zero for a controller without a QP.
    """
    lo, hi = res.valve_range
    u = np.asarray(res.u)[:: res.substeps]
    u_app = np.asarray(res.u_applied)
    status = _per_sample(res, "qp_status")
    skipped = _per_sample(res, "qp_skipped")
    clamp = _per_sample(res, "clamp_used") if status.size else _per_sample(res, "clamped")
    row = {
        "u_applied_max_V": float(u_app.max()),
        "u_applied_min_V": float(u_app.min()),
        "samples": float(u.size),
        "valve_clipped_samples": float(np.count_nonzero((u < lo) | (u > hi) | ~np.isfinite(u))),
        "clamp_uses": float(np.nansum(clamp)),
        "fallback_uses": float(np.nansum(_per_sample(res, "fallback_used"))),
        "qp_solver_calls": float(
            np.count_nonzero((skipped == 0) & (status != int(QPStatus.NON_FINITE_INPUT)))
        ),
        "qp_skipped": float(np.nansum(skipped)),
        "qp_iterations": float(np.nansum(_per_sample(res, "qp_iterations"))),
    }
    for s in QPStatus:
        row[f"qp_{s.name.lower()}"] = float(np.count_nonzero(status == int(s)))
    return row


def constraint_metrics(plant: Plant, res: SimResult) -> dict[str, float]:
    """:func:`~pavedesign.report.runs.scenario_metrics` of a run plus :func:`qp_counts`."""
    return {**scenario_metrics(plant, res), **qp_counts(res)}


def run_constraint_study(
    plant: Plant,
    settings: ConstraintStudySettings | None = None,
    *,
    noise_std: float = 0.0,
    task: Callable[[str], AbstractContextManager[Any]] | None = None,
) -> ConstraintStudy:
    """Run the step 0.5 t -> 4 t with the aggressive design, the three variants.

    Parameters
    ----------
    plant
        The nominal plant.
    settings
        The design (default :class:`ConstraintStudySettings`).
    noise_std
        Load-sensor noise (t).
    task
        ``label -> context manager`` wrapped around each run (the progress bar).

    Returns
    -------
    ConstraintStudy
    """
    settings = ConstraintStudySettings() if settings is None else settings
    task = task if task is not None else (lambda label: nullcontext())
    design = settings.design(plant)
    sc = step_scenario()
    r0, r1 = (float(v) for v in sc.signals(np.array([0.0, sc.duration_s]))[0])
    study = ConstraintStudy(settings, design, step_response(design, r0, r1))
    for name, make in constraint_factories(design).items():
        with task(f"constraints / {name}"):
            res = run_scenario(plant, make(), sc, noise_std)
            study.results[name] = res
            study.metrics[name] = constraint_metrics(plant, res)
    return study


def paper_design_difference(
    results: dict[tuple[str, str], SimResult], scenarios: tuple[str, ...]
) -> tuple[float, int, int]:
    """How far ``dmpc_constrained`` is from ``dmpc`` on the paper's design.

    Returns
    -------
    (max_du, solver_calls, samples)
        Largest ``|u_dmpc - u_dmpc_constrained|`` (V) over ``scenarios``, and the samples
        at which the constrained DMPC's QP solver ran, out of all its samples.
    """
    du, calls, samples = 0.0, 0, 0
    for s in scenarios:
        a, b = results.get(("dmpc", s)), results.get(("dmpc_constrained", s))
        if a is None or b is None:
            continue
        du = max(du, float(np.max(np.abs(np.asarray(a.u) - np.asarray(b.u)))))
        counts = qp_counts(b)
        calls += int(counts["qp_solver_calls"])
        samples += int(counts["samples"])
    return du, calls, samples
