"""Open-loop analysis of the plant (the paper's Fig. 3).

The paper reports that the open-loop step response is stable, settles in about
12 s and shows a steady-state error.  :func:`open_loop_step` computes the response of
the model exactly (ZOH recursion of the linear Eq. 6) and its 2 % settling time,
DC gain and static offset, so the claim can be compared with what the model gives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SettingsError
from .metrics import settling_time
from .plant import Plant

__all__ = [
    "OpenLoopResponse",
    "open_loop_step",
    "static_load_map",
]


@dataclass(frozen=True)
class OpenLoopResponse:
    """Open-loop step response of the plant.

    Attributes
    ----------
    t, y, u
        Time (s), output and valve voltage (V).
    output, unit
        Output name and unit.
    v0, v1
        Voltage before and after the step (V).
    settling_time_s
        2 % settling time after the step (``inf`` if not settled in the window).
    dc_gain
        Static gain dy/dv (output unit per V).
    offset
        Static output at 0 V (the pump-flow term of Eq. 6).
    final_value
        Output at the new equilibrium.
    slowest_time_constant_s
        ``1/min|Re lambda|`` of the plant.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    output: str
    unit: str
    v0: float
    v1: float
    settling_time_s: float
    dc_gain: float
    offset: float
    final_value: float
    slowest_time_constant_s: float


def open_loop_step(
    plant: Plant,
    *,
    v0: float = 0.0,
    v1: float = 12.0,
    t_end: float = 120.0,
    dt: float = 0.01,
    output: str = "load_t",
) -> OpenLoopResponse:
    """Step the valve voltage from ``v0`` to ``v1`` at t = 0, starting in equilibrium.

    Parameters
    ----------
    plant
        The plant (Eq. 6).
    v0, v1
        Voltages before and after the step (V), inside the valve range.
    t_end, dt
        Simulated horizon and sampling of the result (s).
    output
        Output to report (see :meth:`pavedesign.plant.Plant.linearize`).

    Returns
    -------
    OpenLoopResponse
    """
    lo, hi = plant.valve_range
    for name, v in (("v0", v0), ("v1", v1)):
        if not (np.isfinite(v) and lo <= v <= hi):
            raise SettingsError(f"{name} = {v!r} V lies outside the valve range [{lo}, {hi}] V")
    if not (np.isfinite(t_end) and np.isfinite(dt) and 0 < dt < t_end):
        raise SettingsError(f"need 0 < dt < t_end, got dt = {dt!r}, t_end = {t_end!r}")
    sys = plant.linearize(output)
    sd = sys.discretize(dt, warn=False)
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    x = plant.steady_state(v0)
    dnom = plant.nominal_disturbance
    drive = sd.B[:, 0] * v1 + sd.E @ dnom
    xs = np.empty((n + 1, sys.n_states))
    for k in range(n + 1):
        xs[k] = x
        x = sd.A @ x + drive
    y = xs @ sd.C[0]
    y0 = plant.static_load(v0, output)
    yf = plant.static_load(v1, output)
    ts = settling_time(t, y, y_final=yf, y_initial=y0)
    gain = plant.static_load(1.0, output) - plant.static_load(0.0, output)
    tau = 1.0 / np.min(np.abs(sys.poles.real))
    return OpenLoopResponse(
        t,
        y,
        np.full_like(t, v1),
        output,
        sys.output_units[0],
        v0,
        v1,
        ts,
        float(gain),
        float(plant.static_load(0.0, output)),
        float(yf),
        float(tau),
    )


def static_load_map(
    plant: Plant, voltages: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Static valve voltage -> total load (t) map over the valve range.

    Returns
    -------
    (voltages, loads)
        Voltages in V (default 0, 4, ..., 24) and total loads in tonne-force.
    """
    lo, hi = plant.valve_range
    v = np.linspace(lo, hi, 7) if voltages is None else np.asarray(voltages, dtype=float)
    return v, np.atleast_1d(plant.static_load(v))
