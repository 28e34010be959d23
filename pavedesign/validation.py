"""Validation: controllers designed on a linear model, run on the physical nonlinear plant.

:func:`validate` runs two studies on set-point steps from :data:`START_T` and returns
one :class:`ValidationRow` per run, the linear model's beside the nonlinear plant's:

``"table_i"``
    Designed on the paper's Table I model, run on the physical plant
    (``models/apt_physical.toml``): the paper's MRAC and the PID unchanged (their
    robustness claim), and the load-only DMPC with its observer, which needs a model of
    the plant it runs on, designed on the physical plant's linearisation at
    :data:`DESIGN_LOAD_T`.  The full-state DMPC cannot run: its states are Table I's,
    whose piston travels 20 m at 4 t; the physical plant's are other quantities.
``"at_4t"``
    Every controller designed on the physical plant's linearisation at
    :data:`DESIGN_LOAD_T` (:meth:`pavedesign.plant.Plant.at_load`), on steps to each of
    :data:`LOADS_T`.

The linear model runs its exact zero-order-hold model (Table I, or the linearisation
in deviations from its operating point), the nonlinear plant its own equations
(:func:`pavedesign.sim.simulate`); both on the controller's samples.  The metrics are
those of :mod:`pavedesign.metrics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import metrics
from .defaults import default_controller, default_design, default_parameters
from .dmpc import ConstrainedDMPC
from .estimation import design_kalman
from .plant import Plant, load_model
from .scenarios import step_scenario
from .sim import SimResult, simulate

__all__ = [
    "CONTROLLERS",
    "DESIGN_LOAD_T",
    "LOADS_T",
    "START_T",
    "Validation",
    "ValidationRow",
    "validate",
]

#: Load (t) of the operating point the physical plant is linearised about for the designs.
DESIGN_LOAD_T = 4.0
#: Load (t) before each step: the paper's scenarios start there.
START_T = 0.5
#: Set-points (t) of the steps of the ``"at_4t"`` study: below, at and above the design point.
LOADS_T: tuple[float, ...] = (1.0, 4.0, 7.0)
#: Time of the step (s).
T_STEP_S = 1.0
#: Length of each controller's runs (s): long enough for it to settle on Table I (the
#: DMPCs in about 1 s, the PID in 19 s, the MRAC in 30 s) and stay settled for the tail
#: :func:`pavedesign.metrics.settling_time` asks for.
DURATION_S: dict[str, float] = {"pid": 25.0, "mrac": 40.0}
#: ... and of the DMPCs' (s).
DMPC_DURATION_S = 10.0
#: Controllers of the ``"at_4t"`` study, in the order of the tables.
CONTROLLERS: tuple[str, ...] = ("dmpc_observer", "dmpc_constrained_observer", "pid", "mrac")
#: A linear design holds on the nonlinear plant at a set-point when the nonlinear run's
#: IAE is at most this factor of the linear model's ...
HOLD_IAE_RATIO = 1.25
#: ... and overshoots by at most this many percentage points more.
HOLD_OVERSHOOT_PP = 5.0


@dataclass(frozen=True)
class ValidationRow:
    """The metrics of one run of a validation study.

    Attributes
    ----------
    study
        ``"table_i"`` or ``"at_4t"`` (module docstring).
    controller
        Controller name (:data:`CONTROLLERS`).
    designed_on
        The model the controller was designed on: ``"physical at 4 t"`` for the DMPCs,
        ``"Table I"`` for the PID and the MRAC (gains chosen on it; their laws take no
        model).
    model
        ``"linear"`` (the design model: Table I, or the linearisation) or ``"nonlinear"``
        (the physical plant's own equations).
    r1_t
        Set-point after the step (t), from :data:`START_T`.
    settling_time_s, overshoot_pct, iae, steady_state_error
        :func:`pavedesign.metrics.settling_time` (2 %, from the step; ``inf`` when the run
        does not settle), :func:`~pavedesign.metrics.overshoot_pct`,
        :func:`~pavedesign.metrics.iae` (t s) and
        :func:`~pavedesign.metrics.steady_state_error` (t, last 5 s).
    u_min_V, u_max_V
        Range of the controller's command (V).
    spool_min_mm, spool_max_mm, stroke_min_m, stroke_max_m, p_min_MPa
        Range of the spool and the piston, lowest pressure.
    """

    study: str
    controller: str
    designed_on: str
    model: str
    r1_t: float
    settling_time_s: float
    overshoot_pct: float
    iae: float
    steady_state_error: float
    u_min_V: float
    u_max_V: float
    spool_min_mm: float
    spool_max_mm: float
    stroke_min_m: float
    stroke_max_m: float
    p_min_MPa: float


@dataclass(frozen=True)
class Validation:
    """The rows of :func:`validate` and the runs they were read from.

    Attributes
    ----------
    rows
        One :class:`ValidationRow` per run, linear then nonlinear for each controller
        and set-point.
    runs
        ``(study, controller, r1_t, model) -> SimResult``, for the figures.
    """

    rows: tuple[ValidationRow, ...]
    runs: dict[tuple[str, str, float, str], SimResult]

    def row(self, study: str, controller: str, r1_t: float, model: str) -> ValidationRow:
        """The row of one run (``KeyError`` when it was not run)."""
        for row in self.rows:
            if (row.study, row.controller, row.r1_t, row.model) == (study, controller, r1_t, model):
                return row
        raise KeyError((study, controller, r1_t, model))

    def holds(self, controller: str, r1_t: float, study: str = "at_4t") -> bool:
        """Whether the linear design holds on the nonlinear plant at ``r1_t``: the
        nonlinear run's IAE is at most :data:`HOLD_IAE_RATIO` times the linear model's,
        it overshoots at most :data:`HOLD_OVERSHOOT_PP` points more, and it settles
        whenever the linear model's run does (stability and settling)."""
        lin = self.row(study, controller, r1_t, "linear")
        non = self.row(study, controller, r1_t, "nonlinear")
        settles = math.isfinite(non.settling_time_s) or not math.isfinite(lin.settling_time_s)
        return bool(
            settles
            and non.iae <= HOLD_IAE_RATIO * lin.iae
            and non.overshoot_pct <= lin.overshoot_pct + HOLD_OVERSHOOT_PP
        )

    def failures(self, study: str = "at_4t") -> tuple[tuple[str, float], ...]:
        """``(controller, r1_t)`` of every set-point where the design does not hold."""
        pairs = dict.fromkeys((r.controller, r.r1_t) for r in self.rows if r.study == study)
        return tuple(p for p in pairs if not self.holds(*p, study=study))


def _controller(name: str, plant: Plant) -> Any:
    """A default controller on ``plant``; ``dmpc_constrained_observer``: the constrained
    DMPC on the default design with the ``dmpc_observer``'s Kalman filter."""
    if name != "dmpc_constrained_observer":
        return default_controller(name, plant)
    design = default_design(plant)
    p = default_parameters("dmpc_observer")
    kd = design_kalman(plant, design, process_noise=float(p["process_noise"]))
    lo, hi = plant.valve_range
    window = int(default_parameters("dmpc_constrained")["window"])
    return ConstrainedDMPC(design, lo, hi, window=window, observer=kd, limits=plant.signal_limits())


def _row(
    study: str, name: str, designed_on: str, model: str, r1: float, res: SimResult
) -> ValidationRow:
    """The metrics of one step run."""
    t, y, x, u = res.t, res.y, res.x, res.u
    return ValidationRow(
        study, name, designed_on, model, r1,
        settling_time_s=metrics.settling_time(t, y, y_final=r1, y_initial=START_T, t_step=T_STEP_S),
        overshoot_pct=metrics.overshoot_pct(y[t >= T_STEP_S], y_final=r1, y_initial=START_T),
        iae=metrics.iae(t, y - res.r),
        steady_state_error=metrics.steady_state_error(t, res.r - y),
        u_min_V=float(np.min(u)), u_max_V=float(np.max(u)),
        spool_min_mm=1e3 * float(x[:, 2].min()), spool_max_mm=1e3 * float(x[:, 2].max()),
        stroke_min_m=float(x[:, 0].min()), stroke_max_m=float(x[:, 0].max()),
        p_min_MPa=1e-6 * float(x[:, 4].min()),
    )  # fmt: skip


def validate(loads_t: tuple[float, ...] = LOADS_T) -> Validation:
    """Run both validation studies (module docstring).

    The PID's and the MRAC's laws take no model: their gains are the defaults (chosen
    on Table I), so both studies run the same two controllers, with the physical
    plant's valve range and sensor limits, and share their nonlinear runs.

    Parameters
    ----------
    loads_t
        Set-points (t) of the ``"at_4t"`` study, each a step from :data:`START_T`.

    Returns
    -------
    Validation
    """
    table, physical = load_model("apt_load_system"), load_model("apt_physical")
    at_design = physical.at_load(DESIGN_LOAD_T)
    controllers = {name: _controller(name, at_design) for name in CONTROLLERS}
    rows: list[ValidationRow] = []
    runs: dict[tuple[str, str, float, str], SimResult] = {}
    nonlinear: dict[tuple[str, float], SimResult] = {}

    def run(study: str, name: str, linear: Plant, linear_ctrl: Any, r1: float) -> None:
        duration = DURATION_S.get(name, DMPC_DURATION_S)
        scenario = step_scenario(START_T, r1, t_step=T_STEP_S, duration_s=duration)
        if (name, r1) not in nonlinear:
            nonlinear[(name, r1)] = simulate(physical, controllers[name], scenario)
        designed_on = "Table I" if name in ("pid", "mrac") else f"physical at {DESIGN_LOAD_T:g} t"
        pair = (("linear", simulate(linear, linear_ctrl, scenario, method="zoh")),
                ("nonlinear", nonlinear[(name, r1)]))  # fmt: skip
        for model, res in pair:
            runs[(study, name, r1, model)] = res
            rows.append(_row(study, name, designed_on, model, r1, res))

    for name in ("pid", "mrac"):
        run("table_i", name, table, default_controller(name, table), DESIGN_LOAD_T)
    run("table_i", "dmpc_observer", at_design, controllers["dmpc_observer"], DESIGN_LOAD_T)
    for name in CONTROLLERS:
        for r1 in loads_t:
            run("at_4t", name, at_design, controllers[name], float(r1))
    return Validation(tuple(rows), runs)
