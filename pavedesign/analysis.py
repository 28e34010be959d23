"""Analysis of closed loops: the stable region of the MRAC over its adaptation gains.

The analysis layer: it runs designs and controllers through the simulator and reads
the runs; nothing before it (designs, controllers, simulation) imports it.

:func:`stability_map` (formerly ``pavedesign.mrac.stability``) runs
:func:`pavedesign.simulate.simulate` on the full plant (Eq. 6, with the lightly damped
modes the second-order model Eq. 8 ignores) for each pair ``(gamma_1, gamma_2)`` and
classifies the run.  A run counts as *stable* when, over the final ``window_s``
seconds, the plant tracks its reference model to within ``tol`` of the reference step
and the valve never saturates.
With the projection of the parameters (the default robust modification) the
parameters stay bounded even for gains outside the region; the map shows where the
adaptation also converges.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import SettingsError
from .mrac import MRAC
from .plant import Plant
from .scenarios import Scenario, step_scenario
from .simulate import simulate

__all__ = [
    "StabilityMap",
    "stability_map",
]


@dataclass(frozen=True)
class StabilityMap:
    """Result of :func:`stability_map`; arrays are indexed ``[i, j]`` for
    ``(gamma_1[i], gamma_2[j])``.

    Attributes
    ----------
    gamma_1, gamma_2
        The grid of adaptation rates.
    stable
        Tracking within ``tol`` over the final window and no saturation there.
    tracking_error
        ``max |y - y_m|`` over the final window, as a fraction of the reference step.
    theta_peak
        Largest ``|theta_1|`` or ``|theta_2|`` over the run (V/t).
    saturated_fraction
        Fraction of samples with the valve command clipped.
    tol, window_s
        Classification settings.
    controller, scenario
        Names of the controller and scenario.
    """

    gamma_1: np.ndarray
    gamma_2: np.ndarray
    stable: np.ndarray
    tracking_error: np.ndarray
    theta_peak: np.ndarray
    saturated_fraction: np.ndarray
    tol: float
    window_s: float
    controller: str
    scenario: str

    def is_stable(self, gamma_1: float, gamma_2: float) -> bool:
        """Classification of the grid point nearest to ``(gamma_1, gamma_2)`` (log scale)."""
        i = int(np.argmin(np.abs(np.log(self.gamma_1) - math.log(gamma_1))))
        j = int(np.argmin(np.abs(np.log(self.gamma_2) - math.log(gamma_2))))
        return bool(self.stable[i, j])


def _grid(name: str, values: Sequence[float]) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SettingsError(f"{name} = {values!r} must be a non-empty list of positive rates")
    return arr


def stability_map(
    plant: Plant,
    gamma_1: Sequence[float],
    gamma_2: Sequence[float],
    *,
    make_controller: Callable[[float, float], Any] | None = None,
    scenario: Scenario | None = None,
    tol: float = 0.02,
    window_s: float = 10.0,
    **controller_options: Any,
) -> StabilityMap:
    """Simulate the MRAC for every ``(gamma_1, gamma_2)`` and classify each run.

    Parameters
    ----------
    plant
        The plant (Eq. 6).
    gamma_1, gamma_2
        Positive adaptation rates of Eq. 18-19 (``gamma_i/b`` of Eq. 20-21).
    make_controller
        ``(gamma_1, gamma_2) -> controller`` whose telemetry has ``y_m``,
        ``theta_1``, ``theta_2`` and ``saturated``; default
        ``MRAC(gamma_1=..., gamma_2=..., **controller_options)``.
    scenario
        Default: the paper's step 0.5 t -> 4 t at 1 s, 60 s long.
    tol
        Tracking tolerance as a fraction of the reference step (default 2 %).
    window_s
        Final window over which tracking and saturation are judged (s).
    **controller_options
        Passed to :class:`~pavedesign.mrac.MRAC` when ``make_controller`` is not given.

    Returns
    -------
    StabilityMap

    Notes
    -----
    .. math::
        \\text{stable} \\iff \\max_{t \\ge T - T_w} |y - y_m| \\le \\mathrm{tol}\\,
        |r_{max} - r_{min}| \\;\\wedge\\; u \\text{ unclipped on } [T - T_w, T]
    """
    g1 = _grid("gamma_1", gamma_1)
    g2 = _grid("gamma_2", gamma_2)
    if not (isinstance(tol, int | float) and 0 < tol < 1):
        raise SettingsError(f"tol = {tol!r} must be a fraction in (0, 1)")
    scenario = step_scenario() if scenario is None else scenario
    if not (isinstance(window_s, int | float) and 0 < window_s < scenario.duration_s):
        raise SettingsError(
            f"window_s = {window_s!r} must be positive and shorter than the scenario "
            f"({scenario.duration_s} s)"
        )
    if make_controller is None:

        def make_controller(a: float, b: float) -> Any:
            return MRAC(gamma_1=a, gamma_2=b, **controller_options)

    shape = (g1.size, g2.size)
    stable = np.zeros(shape, dtype=bool)
    err = np.zeros(shape)
    peak = np.zeros(shape)
    satf = np.zeros(shape)
    name = ""
    for i, a in enumerate(g1):
        for j, b in enumerate(g2):
            res = simulate(plant, make_controller(float(a), float(b)), scenario)
            name = res.controller
            tele = res.telemetry
            step = float(np.ptp(res.r)) or 1.0
            late = res.t >= res.t[-1] - window_s
            e = np.abs(res.y - tele["y_m"])[late]
            err[i, j] = float(np.max(e)) / step if np.all(np.isfinite(e)) else math.inf
            peak[i, j] = float(np.max(np.abs(np.concatenate([tele["theta_1"], tele["theta_2"]]))))
            sat = tele["saturated"] > 0.5
            satf[i, j] = float(np.mean(sat))
            stable[i, j] = err[i, j] <= tol and not np.any(sat[late])
    for arr in (g1, g2, stable, err, peak, satf):
        arr.setflags(write=False)
    return StabilityMap(
        g1, g2, stable, err, peak, satf, float(tol), float(window_s), name, scenario.name
    )
