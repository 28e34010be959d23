"""The simulations of ``pavedesign reproduce``: settings, controllers, runs, metrics.

:func:`run_study` runs the open loop (Fig. 3), the four controllers on the paper's three
scenarios, the wheel passes and the Monte Carlo (:mod:`pavedesign.report.monte_carlo`)
and returns a :class:`Study`, the input of the claims, figures and writers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SettingsError
from ..metrics import detect_events, iae, ise, settling_time, summarize
from ..openloop import OpenLoopResponse, open_loop_step
from ..plant import Plant, load_model
from ..scenarios import Scenario, paper_scenarios, perturbed_plants, wheel_pass_scenario
from ..simulate import SimResult, simulate
from .monte_carlo import monte_carlo_step

#: Controller names, in the order of the tables.
CONTROLLERS: tuple[str, ...] = ("pid", "mrac", "dmpc", "dmpc_constrained")
#: Scenario names of the paper, in the order of the tables.
SCENARIOS: tuple[str, ...] = ("step", "block", "disturbance")
#: Recording step of every run (s).
RECORD_DT = 0.01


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
    """

    model: str = "apt_load_system"
    monte_carlo_runs: int = 100
    monte_carlo_spread: float = 0.1
    monte_carlo_seed: int = 0
    wheel_pass: bool = True
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.monte_carlo_runs, bool) or not isinstance(self.monte_carlo_runs, int):
            raise SettingsError(f"monte_carlo_runs = {self.monte_carlo_runs!r} must be an int")
        if self.monte_carlo_runs < 0:
            raise SettingsError(f"monte_carlo_runs = {self.monte_carlo_runs} must be >= 0")
        if not 0 <= self.monte_carlo_spread < 1:
            raise SettingsError(
                f"monte_carlo_spread = {self.monte_carlo_spread!r} must lie in [0, 1)"
            )
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise SettingsError(f"noise_std = {self.noise_std!r} must be >= 0")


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
    monte_carlo_batch
        The DMPC's batch result of the Monte Carlo (for its envelope figure).
    controller_notes
        ``controller -> settings and gains`` (text of the report).
    event_settling
        ``(controller, scenario) -> 2 % settling time after each set-point step`` (s).
    """

    plant: Plant
    settings: ReproduceSettings
    open_loop: OpenLoopResponse
    results: dict[tuple[str, str], SimResult]
    metrics: dict[tuple[str, str], dict[str, float]]
    beyond: dict[tuple[str, str], SimResult] = field(default_factory=dict)
    beyond_metrics: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)
    monte_carlo: dict[str, dict[str, float]] = field(default_factory=dict)
    monte_carlo_batch: Any = None
    controller_notes: dict[str, str] = field(default_factory=dict)
    event_settling: dict[tuple[str, str], list[float]] = field(default_factory=dict)


# --------------------------------------------------------------------------- controllers
def controller_factories(plant: Plant) -> tuple[dict[str, Callable[[], Any]], dict[str, str]]:
    """Factories of the four controllers with the packages' defaults, and a note on each.

    The PID of :mod:`pavedesign.pid` (MIGO tuning), the MRAC of :mod:`pavedesign.mrac`
    (Eq. 9-23, Table II reference model) and the Laguerre DMPC of Eq. 36-39 with the
    Table II settings, unconstrained and constrained to the valve range.

    Returns
    -------
    (factories, notes)
        ``name -> () -> controller`` and ``name -> description`` (settings, gains).
    """
    from ..dmpc import DMPCController, design_for_plant
    from ..dmpc.constrained import ConstrainedDMPC
    from ..mrac import MRAC
    from ..pid import DEFAULT_DT, DEFAULT_GAINS, PID

    design = design_for_plant(plant)
    g = DEFAULT_GAINS
    probe = MRAC()
    notes = {
        "pid": (
            f"PID, dt = {DEFAULT_DT} s, Kp = {g.Kp:g} V/t, Ki = {g.Ki:g} V/(t s), "
            f"Kd = {g.Kd:g} V s/t, Tf = {g.Tf:g} s, back-calculation Tt = 0.5 s "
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
    factories: dict[str, Callable[[], Any]] = {
        "pid": lambda: PID(),
        "mrac": lambda: MRAC(),
        "dmpc": lambda: DMPCController(design),
        "dmpc_constrained": lambda: named(ConstrainedDMPC(design, 0.0, 24.0), "dmpc_constrained"),
    }
    return factories, notes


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
    """Simulate one run, recorded every :data:`RECORD_DT` (plant between samples by ZOH)."""
    substeps = max(1, int(round(controller.dt / RECORD_DT)))
    return simulate(plant, controller, scenario, substeps=substeps, noise_std=noise_std)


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
    if res.controller == "mrac" and res.y_model is not None:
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
    bar = tqdm(total=n_tasks, desc="reproduce", unit="run", disable=not progress, leave=False)
    with _task(bar, "open loop"):
        open_loop = open_loop_step(plant)
    study = Study(plant, settings, open_loop, {}, {}, controller_notes=notes)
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
                row, batch = monte_carlo_step(plant, plants, c, factories[c])
                study.monte_carlo[c] = row
                if batch is not None:
                    study.monte_carlo_batch = batch
    bar.close()
    return study
