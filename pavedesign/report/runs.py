"""One run of ``pavedesign reproduce`` and its metrics row.

Every run is simulated by :func:`pavedesign.sim.run` (the Python loop) and recorded every
:data:`~pavedesign.metrics.RECORD_DT` (the plant between the controller's samples by
exact ZOH), so the figures and metrics see the lightly damped modes that a 0.1 s
sampling would alias.  That is the one grid of every metric (:mod:`pavedesign.metrics`),
also that of the design review (:func:`pavedesign.review.design_checks`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..metrics import detect_events, iae, ise, record_substeps, settling_time, summarize
from ..plant import Plant
from ..scenarios import Scenario
from ..sim import SimResult, run

__all__ = [
    "event_settling",
    "named",
    "reference_model_output",
    "run_scenario",
    "scenario_metrics",
    "static_power_function",
]


def named(controller: Any, name: str) -> Any:
    """Give ``controller`` the run name ``name`` (recorded as ``SimResult.controller``)."""
    controller.name = name
    return controller


# --------------------------------------------------------------------------- yardsticks
def reference_model_output(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Output of the paper's reference model (Eq. 22-23, Table II) driven by ``r(t)``.

    The model starts at rest at ``r(0)`` and sees ``r`` held over each record step, as
    the MRAC does; it is the common yardstick of ``iae_model`` for every controller:

    .. math:: x_m(k+1) = A_d x_m(k) + B_d (r(k) - r(0)), \\quad y_m(k) = r(0) + x_{m,1}(k)
    """
    from ..mrac import reference_model

    dt = float(t[1] - t[0])
    Ad, Bd = reference_model().discretize(dt)
    xm = np.zeros(2)
    out = np.empty_like(r, dtype=float)
    for k in range(r.size):
        out[k] = r[0] + xm[0]
        xm = Ad @ xm + Bd * (r[k] - r[0])
    return out


def static_power_function(plant: Plant) -> Callable[[np.ndarray], np.ndarray]:
    """``r -> p Q_S`` (W) at the equilibrium whose static load is ``r`` (Eq. 5).

    .. math:: P(r) = p\\,(k_q y + k_{c1} p) \\text{ at } x_{ss}(v(r))

    The equilibrium is affine in the voltage, so it is interpolated between the
    equilibria at 0 V and 1 V.
    """
    k_q, k_c1 = plant.params["k_q"], plant.params["k_c1"]
    x0 = plant.steady_state(0.0)
    x1 = plant.steady_state(1.0)

    def power(r: np.ndarray) -> np.ndarray:
        v = (np.asarray(r, float) - plant.static_load(0.0)) / (
            plant.static_load(1.0) - plant.static_load(0.0)
        )
        x = x0[None, :] + v[:, None] * (x1 - x0)[None, :]
        return x[:, 4] * (k_q * x[:, 2] + k_c1 * x[:, 4])

    return power


# --------------------------------------------------------------------------- one run
def run_scenario(plant: Plant, controller: Any, scenario: Scenario, noise_std: float) -> SimResult:
    """Simulate one run, recorded every :data:`~pavedesign.metrics.RECORD_DT` (plant between
    samples by ZOH, :func:`~pavedesign.metrics.record_substeps`)."""
    substeps = record_substeps(float(controller.dt))
    return run(controller, scenario, plants=plant, substeps=substeps, noise_std=noise_std)


def scenario_metrics(plant: Plant, res: SimResult) -> dict[str, float]:
    """One metrics row (:func:`pavedesign.metrics.summarize`) of a run.

    ``iae_model`` is against the Table II reference model driven by ``r``
    (:func:`reference_model_output`); for the MRAC against its own model output
    ``y_m`` (its error of Eq. 10).
    """
    row = summarize(
        res,
        k_q=plant.params["k_q"],
        k_c1=plant.params["k_c1"],
        y_model=reference_model_output(res.t, res.r),
        static_power=static_power_function(plant),
    )
    if str(res.controller).startswith("mrac") and res.y_model is not None:
        row["iae_model"] = iae(res.t, res.y - res.y_model)
        row["ise_model"] = ise(res.t, res.y - res.y_model)
    return row


def event_settling(res: SimResult) -> list[float]:
    """2 % settling time (s) after each set-point step of a run, in order."""
    out = []
    for ev in detect_events(res.t, res.r, res.d):
        if ev.kind != "reference":
            continue
        i = (res.t >= ev.t0) & (res.t <= ev.t1)
        out.append(settling_time(res.t[i], res.y[i], y_final=ev.r_after, y_initial=ev.r_before))
    return out
