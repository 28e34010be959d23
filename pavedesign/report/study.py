"""The simulations of ``pavedesign reproduce``: settings, controllers, runs, metrics.

:func:`run_study` runs the open loop (Fig. 3), the five controllers on the paper's three
scenarios, the wheel passes and the Monte Carlo (:mod:`pavedesign.report.monte_carlo`)
and returns a :class:`Study`, the input of the claims, figures and writers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from ..checks import check_fraction
from ..defaults import CONTROLLERS as DEFAULT_CONTROLLERS
from ..errors import SettingsError
from ..openloop import OpenLoopResponse, open_loop_step
from ..plant import Plant, load_model
from ..scenarios import paper_scenarios, perturbed_plants, wheel_pass_scenario
from ..sim import SimResult
from .constraints import (
    CONSTRAINT_VARIANTS,
    ConstraintStudy,
    ConstraintStudySettings,
    run_constraint_study,
)
from .monte_carlo import monte_carlo_step
from .runs import event_settling, run_scenario, scenario_metrics

__all__ = [
    "CONTROLLERS",
    "FAST_SAMPLING_DT",
    "MRAC_TABLE_II",
    "ReproduceSettings",
    "SCENARIOS",
    "Study",
    "controller_factories",
    "run_study",
    "side_run_factories",
    "table_ii_mrac",
]


#: Controller names, in the order of the tables (those of :mod:`pavedesign.defaults`).
CONTROLLERS: tuple[str, ...] = DEFAULT_CONTROLLERS
#: Scenario names of the paper, in the order of the tables.
SCENARIOS: tuple[str, ...] = ("step", "block", "disturbance")
#: The fast sampling time (s) at which the headline metrics are repeated: the paper
#: gives no sampling time, this project's default is 0.1 s.
FAST_SAMPLING_DT = 0.01
#: Run name of the MRAC with the adaptation rates of Table II (no bias term).
MRAC_TABLE_II = "mrac_table_ii"


@dataclass(frozen=True)
class ReproduceSettings:
    """What :func:`pavedesign.report.reproduce` runs.

    Attributes
    ----------
    model
        Model name or TOML path.
    monte_carlo_runs
        Number of perturbed plants (0 skips the Monte Carlo).
    monte_carlo_spread
        Relative half-width of the uniform perturbation of each Table I value.
    monte_carlo_seed
        Seed of the perturbations.
    wheel_pass
        Run the wheel-pass scenario.
    noise_std
        Load-sensor noise (t) in every run (default 0: the paper's noise-free study).
    constraint_study
        The aggressive DMPC design run unconstrained, clamped and constrained on the
        step (:mod:`pavedesign.report.constraints`); ``None`` skips it.
    side_runs
        The runs the claims need beyond the paper's table: the MRAC with Table II's
        adaptation gains on the step and block, and every controller on the step at the
        fast sampling time :data:`FAST_SAMPLING_DT` (``False`` skips them).
    validation
        The controllers designed on linear models run on the physical nonlinear plant
        (:func:`pavedesign.validation.validate`; ``False`` skips it).
    """

    model: str = "apt_load_system"
    monte_carlo_runs: int = 100
    monte_carlo_spread: float = 0.1
    monte_carlo_seed: int = 0
    wheel_pass: bool = True
    noise_std: float = 0.0
    constraint_study: ConstraintStudySettings | None = field(
        default_factory=ConstraintStudySettings
    )
    side_runs: bool = True
    validation: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.monte_carlo_runs, bool) or not isinstance(self.monte_carlo_runs, int):
            raise SettingsError(f"monte_carlo_runs = {self.monte_carlo_runs!r} must be an int")
        if self.monte_carlo_runs < 0:
            raise SettingsError(f"monte_carlo_runs = {self.monte_carlo_runs} must be >= 0")
        check_fraction("monte_carlo_spread", self.monte_carlo_spread, allow_zero=True)
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise SettingsError(f"noise_std = {self.noise_std!r} must be >= 0")
        cs = self.constraint_study
        if cs is not None and not isinstance(cs, ConstraintStudySettings):
            raise SettingsError(
                f"constraint_study = {cs!r} must be a ConstraintStudySettings or None"
            )


@dataclass
class Study:
    """Everything :func:`run_study` computed (input of the claims, figures and writers).

    Attributes
    ----------
    plant, settings
        The nominal plant and what was run.
    open_loop
        The open-loop step (Fig. 3).
    results, metrics
        ``(controller, scenario) -> SimResult`` / metrics row (:func:`scenario_metrics`)
        of the paper's scenarios.
    beyond, beyond_metrics
        The same for the wheel passes (scenario ``"wheel_pass"``).
    monte_carlo
        ``controller -> distribution row`` over the perturbed plants.
    monte_carlo_runs
        ``controller -> MonteCarloRuns``: the outputs on every perturbed plant (the
        envelopes of Fig. 14).
    controller_notes
        ``controller -> settings and gains`` (text of the report).
    event_settling
        ``(controller, scenario) -> 2 % settling time after each set-point step`` (s).
    constraints
        The constraint study (``None`` when not run).
    side, side_metrics
        ``(run, scenario) -> SimResult`` / metrics row of the side runs
        (:attr:`ReproduceSettings.side_runs`): ``(MRAC_TABLE_II, "step" | "block")`` and
        ``(controller, "step_fast")``, the step at :data:`FAST_SAMPLING_DT`.
    loops
        ``(controller, dt) -> LoopAnalysis`` of :mod:`pavedesign.report.loops`.
    validation
        The :class:`pavedesign.validation.Validation` (``None`` when not run).
    """

    plant: Plant
    settings: ReproduceSettings
    open_loop: OpenLoopResponse
    results: dict[tuple[str, str], SimResult]
    metrics: dict[tuple[str, str], dict[str, float]]
    beyond: dict[tuple[str, str], SimResult] = field(default_factory=dict)
    beyond_metrics: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)
    monte_carlo: dict[str, dict[str, float]] = field(default_factory=dict)
    monte_carlo_runs: dict[str, Any] = field(default_factory=dict)
    controller_notes: dict[str, str] = field(default_factory=dict)
    event_settling: dict[tuple[str, str], list[float]] = field(default_factory=dict)
    constraints: ConstraintStudy | None = None
    side: dict[tuple[str, str], SimResult] = field(default_factory=dict)
    side_metrics: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)
    loops: dict[tuple[str, float | None], Any] = field(default_factory=dict)
    validation: Any = None


# --------------------------------------------------------------------------- controllers
def controller_factories(plant: Plant) -> tuple[dict[str, Callable[[], Any]], dict[str, str]]:
    """Factories of the five default controllers (:func:`pavedesign.defaults.default_controller`),
    and a note on each.

    The PID of :mod:`pavedesign.pid` (MIGO tuning), the MRAC of :mod:`pavedesign.mrac`
    (Eq. 9-23, Table II reference model) and the Laguerre DMPC of Eq. 36-39 with the
    Table II settings, unconstrained and constrained to the valve range.

    Returns
    -------
    (factories, notes)
        ``name -> () -> controller`` and ``name -> description`` (settings, gains).
    """
    from ..defaults import default_controller

    pid = default_controller("pid", plant)
    probe = default_controller("mrac", plant)
    design = default_controller("dmpc", plant).design
    g = pid.gains
    notes = {
        "pid": (
            f"PID, dt = {pid.dt} s, Kp = {g.Kp:g} V/t, Ki = {g.Ki:g} V/(t s), "
            f"Kd = {g.Kd:g} V s/t, Tf = {g.Tf:g} s, back-calculation Tt = {pid.Tt:g} s "
            "(MIGO: max Ki s.t. Ms <= 1.4 on the exact ZOH plant)"
        ),
        "mrac": (
            f"MRAC (Eq. 9 with the consistent sign, adaptive bias), dt = {probe.dt} s, "
            f"reference model t_s = {probe.reference.t_s:g} s, rho = {probe.reference.rho:g}, "
            f"gamma = ({', '.join(f'{v:g}' for v in probe.Gamma)}), projection "
            f"|theta| <= {probe.theta_max:g}"
        ),
        "dmpc": (
            f"Laguerre DMPC (Eq. 36-39), dt = {design.dt} s, a = {design.a:g}, "
            f"N = {design.N}, Np = {design.Np}, r_w = {design.r_w:g}, unconstrained "
            "(the paper's law; the valve itself clips)"
        ),
        "dmpc_constrained": (
            f"the same design with the 0-24 V limit in a QP solved by OSQP each sample "
            f"(dt = {design.dt} s)"
        ),
    }
    obs = default_controller("dmpc_observer", plant).observer
    notes["dmpc_observer"] = (
        f"the same design measuring the load only: a steady-state Kalman filter on the "
        f"augmented model (process noise {obs.process_noise:g} V^2 through the input, "
        f"load noise {obs.measurement_noise[0]:.3g} t), observer spectral radius "
        f"{obs.spectral_radius:.4f}; clamped to the valve range"
    )
    factories: dict[str, Callable[[], Any]] = {
        name: functools.partial(default_controller, name, plant) for name in CONTROLLERS
    }
    return factories, notes


# --------------------------------------------------------------------------- the study
@contextmanager
def _task(bar: Any, label: str) -> Iterator[None]:
    bar.set_postfix_str(label)
    yield
    bar.update()


def run_study(settings: ReproduceSettings | None = None, *, progress: bool = True) -> Study:
    """Run every simulation of the report (with a tqdm progress bar).

    Parameters
    ----------
    settings
        What to run (default :class:`ReproduceSettings`).
    progress
        Show a progress bar on stderr.

    Returns
    -------
    Study
    """
    from tqdm.auto import tqdm

    settings = ReproduceSettings() if settings is None else settings
    plant = load_model(settings.model)
    factories, notes = controller_factories(plant)
    scenarios = paper_scenarios()
    n_tasks = 1 + len(CONTROLLERS) * (
        len(SCENARIOS) + bool(settings.wheel_pass) + bool(settings.monte_carlo_runs)
    )
    n_tasks += len(CONSTRAINT_VARIANTS) if settings.constraint_study is not None else 0
    n_tasks += (2 + len(CONTROLLERS)) if settings.side_runs else 0
    n_tasks += 1 + bool(settings.validation)  # the loop analysis, the validation
    bar = tqdm(total=n_tasks, desc="reproduce", unit="run", disable=not progress, leave=False)
    with _task(bar, "open loop"):
        open_loop = open_loop_step(plant)
    study = Study(plant, settings, open_loop, {}, {}, controller_notes=notes)
    with _task(bar, "loop margins"):
        from .loops import loop_analyses

        study.loops = loop_analyses(plant)
    for s in SCENARIOS:
        for c in CONTROLLERS:
            with _task(bar, f"{c} / {s}"):
                res = run_scenario(plant, factories[c](), scenarios[s], settings.noise_std)
                study.results[(c, s)] = res
                study.metrics[(c, s)] = scenario_metrics(plant, res)
                study.event_settling[(c, s)] = event_settling(res)
    if settings.wheel_pass:
        wheel = wheel_pass_scenario()
        for c in CONTROLLERS:
            with _task(bar, f"{c} / wheel_pass"):
                res = run_scenario(plant, factories[c](), wheel, settings.noise_std)
                study.beyond[(c, "wheel_pass")] = res
                study.beyond_metrics[(c, "wheel_pass")] = scenario_metrics(plant, res)
    if settings.monte_carlo_runs:
        plants = perturbed_plants(
            plant,
            settings.monte_carlo_runs,
            rel_spread=settings.monte_carlo_spread,
            seed=settings.monte_carlo_seed,
        )
        for c in CONTROLLERS:
            with _task(bar, f"Monte Carlo {c}"):
                row, runs = monte_carlo_step(plant, plants, c, factories[c])
                study.monte_carlo[c] = row
                if runs is not None:
                    study.monte_carlo_runs[c] = runs
    if settings.constraint_study is not None:
        study.constraints = run_constraint_study(
            plant,
            settings.constraint_study,
            noise_std=settings.noise_std,
            task=lambda label: _task(bar, label),
        )
    if settings.side_runs:
        for label, make, sc in side_run_factories(plant):
            with _task(bar, f"{label[0]} / {label[1]}"):
                res = run_scenario(plant, make(), scenarios[sc], settings.noise_std)
                study.side[label] = res
                study.side_metrics[label] = scenario_metrics(plant, res)
    if settings.validation:
        with _task(bar, "validation on the physical plant"):
            from ..validation import validate

            study.validation = validate()
    bar.close()
    return study


def table_ii_mrac(plant: Plant) -> Any:
    """The default MRAC with the adaptation rates of Table II (gamma_1/b = 5,
    gamma_2/b = 1 of Eq. 20-21, :data:`~pavedesign.mrac.TABLE_II_RATES`) and no bias
    term (the paper has none); everything else as :func:`pavedesign.defaults.default_controller`."""
    from ..defaults import default_controller
    from ..mrac import MRAC, TABLE_II_RATES

    mrac = default_controller("mrac", plant)
    lo, hi = (float(v) for v in plant.valve_range)
    return MRAC(
        mrac.reference,
        dt=mrac.dt,
        gamma_1=TABLE_II_RATES[0],
        gamma_2=TABLE_II_RATES[1],
        gamma_0=0.0,
        theta_max=mrac.theta_max,
        sigma=mrac.sigma,
        u_min=lo,
        u_max=hi,
        name=MRAC_TABLE_II,
    )


def side_run_factories(plant: Plant) -> list[tuple[tuple[str, str], Callable[[], Any], str]]:
    """The side runs of :attr:`ReproduceSettings.side_runs`: ``((run, label), factory,
    paper scenario)``."""
    from ..defaults import default_controller

    out: list[tuple[tuple[str, str], Callable[[], Any], str]] = [
        ((MRAC_TABLE_II, sc), functools.partial(table_ii_mrac, plant), sc)
        for sc in ("step", "block")
    ]
    for c in CONTROLLERS:
        make = functools.partial(default_controller, c, plant, dt=FAST_SAMPLING_DT)
        out.append(((c, "step_fast"), make, "step"))
    return out
