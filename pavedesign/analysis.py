"""Analysis of closed loops: loop margins and sensitivities, and the stable region of
the MRAC over its adaptation gains.

The analysis layer: it runs designs and controllers through the simulator and reads
the runs; nothing before it (designs, controllers, simulation) imports it.

:func:`loop` breaks the sampled loop of a linear controller at the plant input
(:func:`pavedesign.lti.loop_transfer` on the controller's own ``law()``) and reads its
margins (:class:`Margins`) on the Nyquist band; the plots are in
:mod:`pavedesign.plots` (:func:`~pavedesign.plots.plot_loop_bode`,
:func:`~pavedesign.plots.plot_loop_nyquist`, :func:`~pavedesign.plots.plot_sensitivities`).

:func:`stability_map` runs
:func:`pavedesign.sim.simulate` on the full plant (Eq. 6, with the lightly damped
modes the second-order model Eq. 8 ignores) for each pair ``(gamma_1, gamma_2)`` and
classifies the run.  A run counts as *stable* when, over the final ``window_s``
seconds, the plant tracks its reference model to within ``tol`` of the reference step
and the valve never saturates.
With the projection of the parameters (the default robust modification) the
parameters stay bounded even for gains outside the region; the map shows where the
adaptation also converges.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .checks import check_fraction
from .dmpc import ConstrainedDMPC, DMPCController, DMPCDesign
from .errors import SettingsError
from .estimation import ObserverDesign
from .lti import (
    Margins,
    StateSpace,
    feedback,
    frequency_grid,
    frequency_response,
    loop_transfer,
    margins,
)
from .mrac import MRAC
from .pid import PID
from .plant import Plant
from .scenarios import Scenario, step_scenario
from .sim import simulate

__all__ = [
    "LoopAnalysis",
    "Margins",
    "StabilityMap",
    "loop",
    "margins",
    "mrac_final_theta",
    "stability_map",
]


# --------------------------------------------------------------------------- loop margins
# Margins and margins() live in pavedesign.lti (the design reviews read them too) and are
# re-exported here.


@dataclass(frozen=True)
class LoopAnalysis:
    """The sampled loop of a linear controller broken at the plant input.

    Attributes
    ----------
    L
        Loop transfer :math:`L(z) = -K(z) G(z)` (:func:`pavedesign.lti.loop_transfer`),
        discrete, ``dt`` of the controller.
    margins
        :func:`margins` of ``L``.
    controller
        Name of the controller.
    frozen
        What was frozen to make the loop linear (the MRAC's ``theta``), else ``""``.
    closed_loop
        The loop of :func:`pavedesign.lti.feedback` (input ``r``, outputs ``[y; u]``).
    """

    L: StateSpace
    margins: Margins
    controller: str
    frozen: str
    closed_loop: StateSpace

    @property
    def dt(self) -> float:
        """Sampling time (s)."""
        return float(self.L.dt)  # type: ignore[arg-type]

    def frequency_grid(self) -> np.ndarray:
        """The grid the margins were bracketed on (rad/s, up to Nyquist)."""
        return frequency_grid(self.L.A, self.dt)

    def frequency_response(self, w: np.ndarray) -> np.ndarray:
        """:math:`L(e^{j\\omega\\Delta t})` at ``w`` (rad/s), complex, shape ``(len(w),)``."""
        return frequency_response(self.L, np.asarray(w, dtype=float))[:, 0, 0]

    def sensitivity(self, w: np.ndarray) -> np.ndarray:
        """:math:`S = 1/(1 + L)` at ``w`` (rad/s)."""
        return 1.0 / (1.0 + self.frequency_response(w))

    def complementary_sensitivity(self, w: np.ndarray) -> np.ndarray:
        """:math:`T = L/(1 + L)` at ``w`` (rad/s)."""
        Lw = self.frequency_response(w)
        return Lw / (1.0 + Lw)


def mrac_final_theta(plant: Plant, controller: MRAC) -> tuple[float, float]:
    """``(theta_1, theta_2)`` at the end of the paper's step (:func:`step_scenario`)
    run by a copy of ``controller`` on ``plant``: the default :func:`loop` freezes."""
    res = simulate(plant, copy.deepcopy(controller), step_scenario())
    return float(res.telemetry["theta_1"][-1]), float(res.telemetry["theta_2"][-1])


def loop(
    plant: Plant,
    controller: Any,
    *,
    theta: tuple[float, float] | None = None,
    output: str | None = None,
) -> LoopAnalysis:
    """Break the loop of a linear controller on ``plant`` at the plant input.

    Parameters
    ----------
    plant
        The plant (Eq. 6); its linearisation is discretised exactly (ZOH) at the
        controller's ``dt``, the modes the designs ignore included.
    controller
        :class:`~pavedesign.dmpc.DMPCDesign`, :class:`~pavedesign.dmpc.DMPCController`,
        :class:`~pavedesign.dmpc.ConstrainedDMPC` (its unconstrained law: the loop while
        no constraint is active), :class:`~pavedesign.pid.PID`, or
        :class:`~pavedesign.mrac.MRAC` frozen at ``theta``; a DMPC controller with an
        observer, or the observer (:class:`~pavedesign.estimation.ObserverDesign`)
        itself: the loop of :meth:`~pavedesign.estimation.ObserverDesign.law`, which
        reads the measured signals only.
    theta
        MRAC only: ``(theta_1, theta_2)`` (V/t) to freeze; default the *final*
        parameters of the paper's step run (:func:`mrac_final_theta`), the loop the
        adaptation has settled into.  Only :math:`\\theta_2` closes the loop.
    output
        Controlled output (default the DMPC design's, else ``"load_t"``).

    Returns
    -------
    LoopAnalysis

    Raises
    ------
    SettingsError
        For a controller without a linear law, or ``theta`` with one that is not an MRAC.
    """
    frozen = ""
    if theta is not None and not isinstance(controller, MRAC):
        raise SettingsError(
            f"theta = {theta!r} freezes an MRAC; {type(controller).__name__} has no "
            "parameters to freeze (leave theta out)"
        )
    observer = getattr(controller, "observer", None)
    if isinstance(controller, ObserverDesign):
        observer, controller = controller, controller.design
    if isinstance(observer, ObserverDesign):
        # the observer-based DMPC: it reads the measured signals only
        law = observer.law()
        dt = float(law.dt)  # type: ignore[arg-type]
        plant_d = plant.linearize(observer.measured).discretize(dt, warn=False)
        L = loop_transfer(plant_d, law, n_ref=observer.design.n_y)
        cl = feedback(plant_d, law, n_ref=observer.design.n_y)
        name = str(getattr(controller, "name", "dmpc_observer"))
        if name in ("dmpc", "dmpc_constrained"):
            name = f"{name}_observer"
        return LoopAnalysis(L, margins(L), name, "", cl)
    design: DMPCDesign | None
    if isinstance(controller, DMPCController | ConstrainedDMPC):
        design = controller.design
        name = getattr(controller, "name", "dmpc")
    else:
        design = controller if isinstance(controller, DMPCDesign) else None
        name = "dmpc" if design is not None else str(getattr(controller, "name", ""))
    if design is not None:
        law = design.law()
        out = design.output_name if output is None else output
        dt = float(law.dt)  # type: ignore[arg-type]
    elif isinstance(controller, PID):
        law, dt, out = controller.law(), controller.dt, output or "load_t"
    elif isinstance(controller, MRAC):
        th = mrac_final_theta(plant, controller) if theta is None else theta
        law, dt, out = controller.law(th), controller.dt, output or "load_t"
        frozen = f"theta_1 = {th[0]:.4g} V/t, theta_2 = {th[1]:.4g} V/t"
    else:
        raise SettingsError(
            f"controller = {controller!r} has no linear law to analyse; give a DMPCDesign, "
            "DMPCController, ConstrainedDMPC, PID or MRAC"
        )
    plant_d = plant.linearize(out).discretize(dt, warn=False)
    L = loop_transfer(plant_d, law)

    return LoopAnalysis(L, margins(L), name, frozen, feedback(plant_d, law))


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
    check_fraction("tol", tol, what="e.g. 0.02")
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
