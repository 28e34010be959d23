"""Monte Carlo of ``pavedesign reproduce``: the step on perturbed Table I plants.

Every controller is designed on the nominal plant and run on each perturbed plant
(:func:`pavedesign.scenarios.perturbed_plants`).  The linear loops go through the
vectorised paths of :mod:`pavedesign.batch` for all plants at once; they are exact
while the voltage stays inside the valve range, and the runs that leave it (and every
MRAC run) are simulated with the controller itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..batch import BatchResult, discrete_models, simulate_batch_scenario, simulate_pid_batch
from ..metrics import settling_time
from ..plant import Plant
from ..scenarios import Scenario, step_scenario
from ..simulate import simulate

__all__ = [
    "monte_carlo_step",
    "step_distribution",
]


def _simulate_runs(
    plants: Sequence[Plant],
    which: Sequence[int],
    factory: Callable[[], Any],
    sc: Scenario,
    Ys: list[np.ndarray],
    Us: list[np.ndarray],
) -> int:
    """Replace the batch runs ``which`` by full simulations; return how many."""
    for i in which:
        res = simulate(plants[i], factory(), sc)
        Ys[i], Us[i] = res.y, res.u
    return len(which)


def step_distribution(
    t: np.ndarray, Ys: Sequence[np.ndarray], Us: Sequence[np.ndarray], *, full: int
) -> dict[str, float]:
    """Distribution of the step 0.5 t -> 4 t at 1 s over the runs (one ``monte_carlo.csv`` row).

    Per finite run: 2 % settling time after 1 s, overshoot in % of the 3.5 t step, the
    steady-state error (mean over the last 5 s), peak and minimum voltage.
    """
    ts, over, sse, umax, umin, finite = [], [], [], [], [], 0
    i = t >= 1.0
    for y, u in zip(Ys, Us, strict=True):
        if not np.all(np.isfinite(y)):
            continue
        finite += 1
        ts.append(settling_time(t[i], y[i], y_final=4.0, y_initial=0.5))
        over.append(max(0.0, (np.max(y) - 4.0) / 3.5 * 100))
        sse.append(abs(np.mean(y[t >= t[-1] - 5.0]) - 4.0))
        umax.append(float(np.max(u)))
        umin.append(float(np.min(u)))
    ts_arr = np.array(ts)
    settled = np.isfinite(ts_arr)
    return {
        "runs": float(len(Ys)),
        "full_simulations": float(full),
        "finite_runs": float(finite),
        "settled_runs": float(np.count_nonzero(settled)),
        "settling_median_s": float(np.median(ts_arr[settled])) if settled.any() else math.nan,
        "settling_p95_s": float(np.percentile(ts_arr[settled], 95)) if settled.any() else math.nan,
        "overshoot_max_pct": float(np.max(over)) if over else math.nan,
        "steady_state_error_max_t": float(np.max(sse)) if sse else math.nan,
        "u_max_V": float(np.max(umax)) if umax else math.nan,
        "u_min_V": float(np.min(umin)) if umin else math.nan,
    }


def monte_carlo_step(
    nominal: Plant, plants: Sequence[Plant], name: str, factory: Callable[[], Any]
) -> tuple[dict[str, float], BatchResult | None]:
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
    (row, batch)
        :func:`step_distribution` of the runs, and the DMPC's batch result (``None``
        for the other controllers).

    Notes
    -----
    ``dmpc``/``dmpc_constrained``: the paper's unclamped gain law
    :math:`\\Delta u(k) = -K [\\Delta x_m(k); y(k) - r]` (Eq. 39) for all plants at
    once.  Where its u stays in the valve range it is exact for both (the valve does not
    clip and the constrained DMPC's QP is inactive: it equals the gain law).  ``pid``:
    the linear PID loop, exact while it does not saturate.  Elsewhere the controller
    itself is simulated.
    """
    sc = step_scenario()
    batch = None
    ctrl = factory()
    if name in ("dmpc", "dmpc_constrained"):
        K = np.hstack([np.asarray(ctrl.design.Kx)[0], np.asarray(ctrl.design.Ky)[0]])
        b = simulate_batch_scenario(plants, K, sc, ctrl.dt, clamp=False)
        t, Ys, Us = b.t, list(b.y), list(b.u)
        lo, hi = nominal.valve_range
        outside = np.nonzero(np.any((b.u < lo) | (b.u > hi), axis=1) | b.diverged)[0]
        full = _simulate_runs(plants, outside, factory, sc, Ys, Us)
        if name == "dmpc":
            batch = b
    elif name == "pid":
        Ad, Bd, Cd, _ = discrete_models(plants, ctrl.dt)
        t = np.arange(int(round(sc.duration_s / ctrl.dt)) + 1) * ctrl.dt
        r = sc.signals(t)[0]
        u0 = np.array([p.voltage_for_load(float(r[0])) for p in plants])
        b = simulate_pid_batch(Ad, Bd, Cd, ctrl.gains, r, dt=ctrl.dt, u0=u0, y0=float(r[0]))
        Ys, Us = list(b.y), list(b.u)
        full = _simulate_runs(plants, np.nonzero(b.n_clamped)[0], factory, sc, Ys, Us)
    else:
        t = np.arange(int(round(sc.duration_s / ctrl.dt)) + 1) * ctrl.dt
        Ys, Us = [np.empty(0)] * len(plants), [np.empty(0)] * len(plants)
        full = _simulate_runs(plants, range(len(plants)), factory, sc, Ys, Us)
    return step_distribution(t, Ys, Us, full=full), batch
