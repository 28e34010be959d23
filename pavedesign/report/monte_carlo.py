"""Monte Carlo of ``pavedesign reproduce``: the step on perturbed Table I plants.

Every controller is designed on the nominal plant and run on each perturbed plant
(:func:`pavedesign.sim.run`): the linear loops on the vectorised batch for all plants
at once, exact while the voltage stays inside the valve range; the runs that leave it
(and every MRAC run) are simulated with the controller itself.  Every run is recorded
every :data:`~pavedesign.metrics.RECORD_DT` (the plant between the controller's samples
by exact ZOH, :mod:`pavedesign.sim.record`), the grid of ``metrics.csv``: on the nominal
plant a run gives the step row of ``metrics.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SettingsError
from ..metrics import (
    detect_events,
    overshoot_pct_batch,
    record_substeps,
    settling_time_batch,
    steady_state_error_batch,
)
from ..plant import Plant
from ..scenarios import step_scenario
from ..sim import run

__all__ = [
    "monte_carlo_step",
    "step_distribution",
]


def step_distribution(
    t: np.ndarray,
    Ys: Sequence[np.ndarray],
    Us: Sequence[np.ndarray],
    *,
    full: int,
    r: np.ndarray | None = None,
) -> dict[str, float]:
    """Distribution of the scenario's set-point step over the runs (one ``monte_carlo.csv`` row).

    Per finite run, from :mod:`pavedesign.metrics` on the batch ``(runs, samples)``: the
    2 % settling time after the step (:func:`~pavedesign.metrics.settling_time_batch`,
    ``inf`` for a run that did not settle), the overshoot in % of the step
    (:func:`~pavedesign.metrics.overshoot_pct_batch`), the steady-state error (mean of
    ``r - y`` over the last 5 s, :func:`~pavedesign.metrics.steady_state_error_batch`,
    its absolute value), peak and minimum voltage.

    Parameters
    ----------
    t
        Time grid of the runs (s).
    Ys, Us
        Output and command of each run, on ``t``.
    full
        How many runs were simulated with the controller itself (reported).
    r
        Reference on ``t`` (default that of :func:`pavedesign.scenarios.step_scenario`);
        it must hold exactly one set-point step.
    """
    t = np.asarray(t, dtype=float)
    r = step_scenario().signals(t)[0] if r is None else np.asarray(r, dtype=float)
    steps = [ev for ev in detect_events(t, r) if ev.kind == "reference"]
    if len(steps) != 1:
        raise SettingsError(
            f"the Monte Carlo reference holds {len(steps)} set-point steps; it needs exactly one"
        )
    ev = steps[0]
    Y = np.array([np.asarray(y, float) for y in Ys]).reshape(len(Ys), t.size)
    U = np.array([np.asarray(u, float) for u in Us]).reshape(len(Us), t.size)
    ok = np.all(np.isfinite(Y), axis=1)
    Y, U = Y[ok], U[ok]
    i = t >= ev.t0
    ts = settling_time_batch(t[i], Y[:, i], y_final=ev.r_after, y_initial=ev.r_before)
    over = overshoot_pct_batch(Y[:, i], y_final=ev.r_after, y_initial=ev.r_before)
    sse = np.abs(steady_state_error_batch(t, r[None, :] - Y))
    settled = np.isfinite(ts)
    any_run = bool(Y.shape[0])
    return {
        "runs": float(len(Ys)),
        "full_simulations": float(full),
        "finite_runs": float(np.count_nonzero(ok)),
        "settled_runs": float(np.count_nonzero(settled)),
        "settling_median_s": float(np.median(ts[settled])) if settled.any() else math.nan,
        "settling_p95_s": float(np.percentile(ts[settled], 95)) if settled.any() else math.nan,
        "overshoot_max_pct": float(np.max(over)) if any_run else math.nan,
        "steady_state_error_max_t": float(np.max(sse)) if any_run else math.nan,
        "u_max_V": float(np.max(U)) if any_run else math.nan,
        "u_min_V": float(np.min(U)) if any_run else math.nan,
    }


@dataclass(frozen=True)
class MonteCarloRuns:
    """The outputs of one controller on every perturbed plant (the envelope of Fig. 14).

    Attributes
    ----------
    t
        Time (s), ``(T,)``.
    y
        Outputs, ``(runs, T)`` (non-finite where a run diverged).
    r
        Set-point, ``(T,)``.
    """

    t: np.ndarray
    y: np.ndarray
    r: np.ndarray


def _runs(t: np.ndarray, Ys: list[np.ndarray], sc: Any) -> MonteCarloRuns | None:
    if not Ys or any(np.shape(y) != np.shape(t) for y in Ys):
        return None
    return MonteCarloRuns(np.asarray(t, float), np.stack(Ys).astype(float), sc.signals(t)[0])


def monte_carlo_step(
    nominal: Plant, plants: Sequence[Plant], name: str, factory: Callable[[], Any]
) -> tuple[dict[str, float], MonteCarloRuns | None]:
    """The step scenario on every perturbed plant, controller ``name`` designed on ``nominal``.

    Parameters
    ----------
    nominal
        The plant the controller was designed on (its valve range is used).
    plants
        The perturbed plants.
    name
        Controller name (``pid``, ``mrac``, ``dmpc``, ``dmpc_constrained``).
    factory
        ``() -> controller``.

    Returns
    -------
    (row, runs)
        :func:`step_distribution` of the runs, and the outputs of every run
        (:class:`MonteCarloRuns`; ``None`` if the runs have different grids).

    Notes
    -----
    ``dmpc``/``dmpc_constrained``: the paper's unclamped gain law
    :math:`\\Delta u(k) = -K [\\Delta x_m(k); y(k) - r]` (Eq. 39) for all plants at
    once.  Where its u stays in the valve range it is exact for both (the valve does not
    clip and the constrained DMPC's QP is inactive: it equals the gain law).  ``pid``:
    the linear PID loop, exact while it does not saturate.  ``dmpc_observer``: the law
    of :meth:`pavedesign.estimation.ObserverDesign.law` with its own clamp, exact.
    Elsewhere the controller itself is simulated.
    """
    sc = step_scenario()
    substeps = record_substeps(float(factory().dt))  # the record grid of every metric
    res = run(factory, sc, plants=plants, substeps=substeps)
    full = sum(e != "batch" for e in res.engines)
    Ys, Us = list(res.y), list(res.u)
    return step_distribution(res.t, Ys, Us, full=full), _runs(res.t, Ys, sc)
