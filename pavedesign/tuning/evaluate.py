"""Evaluation of a trial: design, closed-loop runs, objectives and constraints.

This module knows nothing of Optuna.  An *evaluator* turns one parameter set of a search
space into an :class:`Evaluation`: objective values (minimised; IAE, ISE, TV, the
relief-valve energy of Eq. 5, all :func:`pavedesign.metrics.run_metrics`), aggregated over
the plant set as ``config.robust`` says (the mean or the worst plant), and constraint
values in Optuna's convention (``c <= 0`` feasible), always the worst plant of the set:
``voltage`` (dmpc, run unclamped: Eq. 39), ``instability`` (the tracking criterion of
:func:`pavedesign.analysis.stability_map`, with :math:`\\rho(\\Phi_{cl}) - 1` for the linear
loops and the saturated share of the final window for the MRAC), ``reach`` (mrac,
:func:`pavedesign.metrics.reference_gap`), ``qp_failures`` (dmpc_constrained) and
``robustness`` (pid, :math:`M_s` against ``ms_max``).  Their formulas: the constraint table
of ``docs/tuning.md``.  Every figure is finite: diverging runs are capped
(:data:`~pavedesign.metrics.ERROR_CAP_STEPS`, :data:`~pavedesign.metrics.U_CAP`).

Every run goes through :func:`pavedesign.sim.run`: the unconstrained DMPC and the PID
(where it is exact) on the vectorised linear batch, the constrained DMPC on the compiled
loop, the MRAC and every observer loop (noisy load) on the Python loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..dmpc import ConstrainedDMPC, DMPCController, DMPCDesign, design_for_plant
from ..errors import SettingsError
from ..estimation import KalmanDesign, default_sensor_noise, design_kalman
from ..metrics import SETTLING_BAND, U_CAP, finite_capped, qp_failures, reference_gap, run_metrics
from ..mrac import MRAC, reference_model
from ..pid import PID, PIDGains, max_sensitivity, pid_loop
from ..plant import Plant, load_model
from ..scenarios import perturbed_plants
from ..sim import BatchResult, discrete_models, run, simulate_batch_scenario
from ..sim.result import stack_runs
from .config import ROBUST, StudyConfig

__all__ = [
    "ConstrainedDMPCEvaluator",
    "DMPCEvaluator",
    "Evaluation",
    "Evaluator",
    "MRACEvaluator",
    "PIDEvaluator",
    "make_evaluator",
]


@dataclass(frozen=True)
class Evaluation:
    """Result of one trial.

    Attributes
    ----------
    objectives
        Objective name -> value (minimised), finite.
    constraints
        Constraint name -> value; ``<= 0`` is feasible (Optuna's convention), finite.
    info
        Further figures of the trial (peak voltage, spectral radius ...), finite.
    """

    objectives: Mapping[str, float]
    constraints: Mapping[str, float]
    info: Mapping[str, float] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        """Every constraint ``<= 0``."""
        return all(v <= 0.0 for v in self.constraints.values())


@runtime_checkable
class Evaluator(Protocol):
    """What a study needs of an evaluator (the four below, or a user's own)."""

    controller: str
    objectives: tuple[str, ...]
    constraint_names: tuple[str, ...]

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Evaluate one parameter set of the search space."""


# --------------------------------------------------------------------------- metrics
def _aggregate(
    per_run: Mapping[str, np.ndarray], objectives: Sequence[str], robust: str = "mean"
) -> tuple[dict[str, float], dict[str, float]]:
    """The objectives over the plants (:func:`run_metrics` rows) as ``robust`` says
    (:data:`~pavedesign.tuning.config.ROBUST`), and the trial's figures: peak and lowest
    voltage, tracking (worst plant), diverged runs, and ``<objective>_mean`` and
    ``<objective>_worst`` of every objective and of ``iae`` and ``tv``."""
    reduce = ROBUST[robust]
    obj = {name: float(reduce(per_run[name])) for name in objectives}
    info = {
        "u_peak_V": float(np.max(per_run["u_peak"])),
        "u_low_V": float(np.min(per_run["u_low"])),
        "tracking": float(np.max(per_run["tracking"])),
        "diverged_runs": float(np.sum(per_run["diverged"])),
    }
    for name in dict.fromkeys(("iae", "tv", *objectives)):
        info[f"{name}_mean"] = float(np.mean(per_run[name]))
        info[f"{name}_worst"] = float(np.max(per_run[name]))
    return obj, info


# --------------------------------------------------------------------------- evaluators
class _Base:
    """Plant set and scenario shared by the evaluators."""

    controller = ""
    constraint_names: tuple[str, ...] = ()

    def __init__(self, config: StudyConfig, plants: Sequence[Plant] | None = None) -> None:
        if config.controller != self.controller:
            raise SettingsError(
                f"config.controller = {config.controller!r}, but this evaluator is for "
                f"{self.controller!r}; use make_evaluator(config)"
            )
        self.config = config
        self.objectives = tuple(config.objectives)
        self.scenario = config.make_scenario()
        if plants is None:
            nominal = load_model(config.model)
            n, spread, seed = config.n_plants - 1, config.rel_spread, config.plant_seed
            extra = perturbed_plants(nominal, n, rel_spread=spread, seed=seed) if n else []
            plants = [nominal, *extra]
        self.plants = list(plants)
        if not self.plants:
            raise SettingsError("plants is empty; give at least the nominal plant")
        lo, hi = (float(v) for v in self.plants[0].valve_range)
        self.valve_range = (lo, hi)
        self.k_q = np.array([p.params["k_q"] for p in self.plants])
        self.k_c1 = np.array([p.params["k_c1"] for p in self.plants])

    @property
    def needs_states(self) -> bool:
        """Whether an objective needs the plant states (the energy)."""
        return "energy" in self.objectives

    def design(self, params: Mapping[str, float]) -> DMPCDesign:
        """Laguerre DMPC design on the nominal plant (:func:`pavedesign.dmpc.design_for_plant`)."""
        return design_for_plant(
            self.plants[0], dt=float(params["dt"]), a=float(params["a"]), N=int(params["N"]),
            Np=int(params["Np"]), r_w=float(params["r_w"]), output=self.config.output,
        )  # fmt: skip

    def observer(self, design: DMPCDesign, params: Mapping[str, float]) -> KalmanDesign | None:
        """The load-only Kalman filter of a trial with ``config.observer`` (else ``None``):
        on the nominal plant, :func:`pavedesign.estimation.design_kalman` with the trial's
        ``process_noise`` and the default transducer noise."""
        if not self.config.observer:
            return None
        return design_kalman(self.plants[0], design, process_noise=float(params["process_noise"]))

    def _runs(self, make: Any, *, noisy: bool = False, engine: str = "auto") -> BatchResult:
        """The controller ``make()`` on every plant (:func:`pavedesign.sim.run`); ``noisy``
        (an output-feedback controller): with each plant's default transducer noise
        (:func:`pavedesign.estimation.default_sensor_noise`) seeded with
        ``config.plant_seed``, the same noise for every trial."""
        sc, out, seed = self.scenario, self.config.output, self.config.plant_seed
        if not noisy:
            return run(make, sc, plants=self.plants, output=out, engine=engine)
        return stack_runs([run(make, sc, plants=p, output=out, seed=seed,
                               sensor_noise=default_sensor_noise(p).tolist())
                           for p in self.plants])  # fmt: skip

    def _metrics(
        self, res: BatchResult, sl: slice = slice(None), *, y_ref: str | None = None,
        saturated: str | None = None,
    ) -> dict[str, np.ndarray]:  # fmt: skip
        """:func:`run_metrics` of runs on the plants ``sl`` with the study's valve range,
        window and Eq. 5 coefficients (``y_ref``, ``saturated``: the telemetry the output
        tracks and that flags a saturated valve)."""
        tel = lambda key: res.telemetry[key] if key else None  # noqa: E731
        return run_metrics(res.t, res.r, res.y, res.u, valve_range=self.valve_range,
                           window_s=self.config.window_s, k_q=self.k_q[sl], k_c1=self.k_c1[sl],
                           x=res.x if self.needs_states else None, y_ref=tel(y_ref),
                           saturated=tel(saturated))  # fmt: skip

    def _evaluation(
        self, per_run: Mapping[str, np.ndarray], cons: dict[str, float], **info: float
    ) -> Evaluation:
        """The :class:`Evaluation` of the runs: objectives and figures of :func:`_aggregate`
        with ``info``, and the constraints ``cons``."""
        obj, figures = _aggregate(per_run, self.objectives, self.config.robust)
        return Evaluation(obj, cons, {**figures, **info})

    def _instability(self, per_run: Mapping[str, np.ndarray], rho: float | None = None) -> float:
        """The worst plant's tracking over the final window minus ``tol``; with the
        closed-loop spectral radius ``rho`` of a linear loop, at least ``rho - 1``."""
        track = float(np.max(per_run["tracking"])) - self.config.tol
        return track if rho is None else max(rho - 1.0, track)


class DMPCEvaluator(_Base):
    """Unconstrained Laguerre DMPC (Eq. 39), evaluated unclamped on the linear batch.

    Constraints ``voltage`` and ``instability`` (module docstring); info
    ``spectral_radius``, ``u_peak_V``, ``u_low_V``, ``tracking``.
    """

    controller = "dmpc"
    constraint_names = ("voltage", "instability")

    def evaluate_gains(
        self, K: np.ndarray, dt: float, *, all_plants: bool = False
    ) -> dict[str, np.ndarray]:
        """:func:`run_metrics` of many gains ``[K_x, K_y]`` (``(R, n + 1)`` or ``(n + 1,)``,
        at ``dt`` s) at once, unclamped, on the nominal plant (``all_plants``: one gain on
        every plant of the set)."""
        K = np.atleast_2d(np.asarray(K, dtype=float))
        if all_plants and K.shape[0] != 1:
            raise SettingsError("all_plants=True takes one gain (n + 1,)")
        sl = slice(None) if all_plants else slice(0, 1)
        res = simulate_batch_scenario(self.plants[sl], K, self.scenario, dt, clamp=False,
                                      output=self.config.output,
                                      record_states=self.needs_states)  # fmt: skip
        return self._metrics(res, sl)

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Design on the nominal plant, run on the plant set (one vectorised call).

        With ``config.observer``: ``DMPCController(design, observer=...)`` (:meth:`observer`),
        one noisy Python loop per plant (:meth:`_runs`).  That controller clamps, so
        ``voltage`` is met by construction and a saturated design shows in the tracking;
        the spectral radius is the larger of the controller's and the observer's (the
        separation principle).
        """
        design = self.design(params)
        rho = design.spectral_radius
        if (kd := self.observer(design, params)) is not None:
            make = lambda: DMPCController(design, observer=kd)  # noqa: E731
            per_run = self._metrics(self._runs(make, noisy=True))
            rho = max(rho, kd.spectral_radius)
        else:  # the unclamped law of Eq. 39 on the linear batch
            per_run = self._metrics(self._runs(lambda: DMPCController(design), engine="batch"))
        cons = {"voltage": float(np.max(per_run["voltage"])),
                "instability": self._instability(per_run, rho)}  # fmt: skip
        return self._evaluation(per_run, cons, spectral_radius=rho)


class ConstrainedDMPCEvaluator(_Base):
    """Constrained Laguerre DMPC (:class:`~pavedesign.dmpc.ConstrainedDMPC`, exact QP).

    Constraints ``qp_failures`` and ``instability``; info ``qp_active_share`` (share of
    samples at which a constraint was active and the QP was solved),
    ``u_unconstrained_peak_V`` (the peak of the unconstrained law it replaced).
    """

    controller = "dmpc_constrained"
    constraint_names = ("qp_failures", "instability")

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Design on the nominal plant, one closed-loop run per plant on the compiled loop
        (the Python loop with DAQP without a C compiler; both solve each QP exactly).

        With ``config.observer``: ``ConstrainedDMPC(design, lo, hi, observer=kd, ...)`` with
        the trial's Kalman filter (:meth:`observer`), one noisy Python loop per plant
        (:meth:`_runs`).
        """
        design = self.design(params)
        kd = self.observer(design, params)
        lo, hi = self.valve_range
        window = int(params.get("window", 10))
        make = lambda: ConstrainedDMPC(design, lo, hi, window=window,  # noqa: E731
                                       backend="daqp", observer=kd)  # fmt: skip
        res = self._runs(make, noisy=kd is not None, engine="compiled" if kd is None else "auto")
        per_run = self._metrics(res)
        status = res.telemetry["qp_status"]
        fail_rate = max(qp_failures({"qp_status": s}) for s in status) / res.t.size
        active = np.mean(res.telemetry["qp_skipped"] == 0.0, axis=1)
        u_unc = res.telemetry["u_unconstrained"].ravel()
        cons = {"qp_failures": float(fail_rate) - self.config.max_qp_failure_rate,
                "instability": self._instability(per_run)}  # fmt: skip
        return self._evaluation(
            per_run, cons, qp_failure_rate=float(fail_rate), qp_active_share=float(np.max(active)),
            spectral_radius=max(design.spectral_radius, kd.spectral_radius if kd else 0.0),
            u_unconstrained_peak_V=float(np.max(finite_capped(u_unc, U_CAP))),
        )  # fmt: skip


class MRACEvaluator(_Base):
    """Lyapunov MRAC (:class:`~pavedesign.mrac.MRAC`) with the reference model of Eq. 22-23.

    Constraints ``instability`` (the classification of
    :func:`pavedesign.analysis.stability_map`: tracking of ``y_m`` within ``tol`` over the
    final window and no saturation there) and ``reach``
    (:func:`pavedesign.metrics.reference_gap` against the settling band).
    """

    controller = "mrac"
    constraint_names = ("instability", "reach")

    def make_controller(self, params: Mapping[str, float]) -> MRAC:
        """The MRAC of a parameter set."""
        p = {k: float(params[k]) for k in ("t_s", "rho", "dt", "gamma_1", "gamma_2", "gamma_0")}
        return MRAC(reference_model(p["t_s"], p["rho"]), dt=p["dt"], gamma_1=p["gamma_1"],
                    gamma_2=p["gamma_2"], gamma_0=p["gamma_0"])  # fmt: skip

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """One Python loop per plant."""
        self.make_controller(params)  # settings errors raise before any run
        res = self._runs(lambda: self.make_controller(params), engine="python")
        per_run = self._metrics(res, y_ref="y_m", saturated="saturated")
        sat_late = float(np.max(per_run["saturated_late"]))
        track = self._instability(per_run)
        gap = reference_gap(res.r, res.y)
        cons = {"instability": max(track, sat_late) if sat_late > 0 else track,
                "reach": gap - SETTLING_BAND}  # fmt: skip
        return self._evaluation(per_run, cons, saturated_late=sat_late, reference_gap=gap)


class PIDEvaluator(_Base):
    """PID baseline (:class:`~pavedesign.pid.PID`).

    Constraints ``instability`` (closed-loop spectral radius of the linear loop on every
    plant, :func:`pavedesign.pid.pid_loop`, and tracking) and ``robustness``
    (:func:`pavedesign.pid.max_sensitivity` against ``ms_max``, largest over the plants).
    """

    controller = "pid"

    @property
    def constraint_names(self) -> tuple[str, ...]:  # type: ignore[override]
        """``("instability", "robustness")``, or without robustness when ``ms_max`` is None."""
        return ("instability",) if self.config.ms_max is None else ("instability", "robustness")

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Linear-loop checks, then the plant set on the linear batch where that is exactly
        :class:`~pavedesign.pid.PID` (no saturation, no disturbance, ``BatchResult.exact``)
        and no objective needs the plant states, else one Python loop per plant."""
        p = {k: float(params[k]) for k in ("Kp", "Ki", "Kd", "Tf", "dt")}
        gains, dt = PIDGains(p["Kp"], p["Ki"], p["Kd"], Tf=p["Tf"]), p["dt"]
        PID(gains, dt)  # settings errors raise before any run
        Ad, Bd, Cd, _ = discrete_models(self.plants, dt, self.config.output)
        loops = list(zip(Ad, Bd, Cd, strict=True))  # every plant of the set
        rho = max(float(np.max(np.abs(np.linalg.eigvals(pid_loop(gains, *abc, dt)))))
                  for abc in loops)  # fmt: skip
        res = None
        if rho < 1.0 and not self.needs_states:
            res = self._runs(lambda: PID(gains, dt), engine="batch")
            res = res if bool(np.all(res.exact)) else None
        info = {"spectral_radius": rho, "vectorised": float(res is not None)}
        if res is None:
            res = self._runs(lambda: PID(gains, dt), engine="python")
        per_run = self._metrics(res)
        cons = {"instability": self._instability(per_run, rho)}
        if self.config.ms_max is not None:
            ms = max(max_sensitivity(gains, *abc, dt) for abc in loops)
            info["ms"] = ms = ms if math.isfinite(ms) else 1e6
            cons["robustness"] = (ms - self.config.ms_max) / self.config.ms_max
        return self._evaluation(per_run, cons, **info)


_EVALUATORS: dict[str, type[_Base]] = {
    c.controller: c for c in (DMPCEvaluator, ConstrainedDMPCEvaluator, MRACEvaluator, PIDEvaluator)
}


def make_evaluator(config: StudyConfig, plants: Sequence[Plant] | None = None) -> Any:
    """The evaluator of ``config.controller`` (plants built from the configuration)."""
    return _EVALUATORS[config.controller](config, plants)
