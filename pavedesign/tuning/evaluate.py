"""Evaluation of a trial: design, closed-loop runs, objectives and constraints.

This module knows nothing of Optuna.  An *evaluator* turns one parameter set of a
search space into an :class:`Evaluation`: objective values (minimised) and
constraint values in Optuna's convention (``c <= 0`` is feasible), all finite.

Objectives (:data:`~pavedesign.tuning.config.OBJECTIVES`), over the run of the
scenario, aggregated over the plant set :math:`P` as ``config.robust`` says
(:data:`~pavedesign.tuning.config.ROBUST`): the mean :math:`\\frac{1}{|P|}\\sum_{p \\in P}
f_p` or the worst plant :math:`\\max_{p \\in P} f_p`:

.. math::
    \\mathrm{IAE} = \\int |y - r|\\,dt,\\quad \\mathrm{ISE} = \\int (y - r)^2 dt,\\quad
    \\mathrm{TV} = \\sum_k |u(k+1) - u(k)|,\\quad
    E = \\int p\\,(k_q y + k_{c1} p)\\,dt \\ \\text{(Eq. 5)}

(trapezoidal rule, as :func:`pavedesign.metrics.iae`).

Constraints, dimensionless, worst plant of the set whatever ``robust`` says (a trial is
feasible only if every plant meets them): :math:`c = \\max_{p \\in P} c_p`.

``voltage``
    Unconstrained DMPC, run **unclamped** (the paper's law, Eq. 39): how far the
    command leaves the valve range, as a fraction of the range,
    :math:`\\max(u_{peak} - u_{max},\\ u_{min} - u_{low}) / (u_{max} - u_{min})`.
``instability``
    The tracking criterion of :func:`pavedesign.analysis.stability_map`:
    :math:`\\max_{t \\ge T - T_w} |y - y_{ref}| / |\\Delta r| - \\mathrm{tol}`, with
    :math:`y_{ref} = r` (DMPC, PID) or the reference-model output :math:`y_m` (MRAC);
    for the MRAC also the share of the final window with the valve saturated (as
    there, a saturated final window is unstable); for the designs with a linear closed
    loop (DMPC, PID) also :math:`\\rho(\\Phi_{cl}) - 1`.
``reach``
    MRAC: a trial whose load never comes within the settling band of its final
    reference during the run is infeasible (its tracking of the reference model can be
    good while the load never gets to the set-point):
    :math:`\\max_{runs} \\min_t |y - r(T)| / |\\Delta r| - b` with the band
    :math:`b` = :data:`~pavedesign.metrics.SETTLING_BAND`.
``qp_failures``
    Constrained DMPC: share of samples whose QP failed (status >= 3, the fallback law
    was applied) minus ``max_qp_failure_rate``.
``robustness``
    PID: :math:`(M_s - M_{s,max}) / M_{s,max}` (the MIGO constraint of
    :mod:`pavedesign.pid`).

The per-run figures are :func:`pavedesign.metrics.run_metrics`, built
on the batch metrics of :mod:`pavedesign.metrics`.  A diverging run (an unstable
design) has non-finite signals; errors are capped at ten reference steps and voltages at
:data:`~pavedesign.metrics.U_CAP` before integration, so that such a trial is a finite,
clearly infeasible point and never a NaN.

The linear loops go through the one vectorised linear simulator,
:func:`pavedesign.batch.simulate_loops`: the unconstrained DMPC through
:func:`pavedesign.batch.simulate_batch` (all plants of the set in one call, the
discrete models cached per sampling time); :meth:`DMPCEvaluator.evaluate_gains`
runs many candidate gains at once.  The PID runs the plant set through
:func:`pavedesign.batch.simulate_pid_batch` when that linear loop is exact (no
disturbance, the valve never saturated, a stable loop) and through
:func:`pavedesign.simulate.simulate` otherwise; the MRAC (an adaptive law) always
through :func:`~pavedesign.simulate.simulate`, one plant after the other; the
constrained DMPC (a QP per sample) through the compiled closed loop of
:func:`pavedesign.codegen.cdmpc_loop.simulate_plants` when a C compiler is present (the
same runs, to about 1e-12 V), else through the same Python loop.  With
``config.observer`` (load-only output feedback, issue 15) both DMPCs run one
:func:`~pavedesign.simulate.simulate` per plant with the default transducer noise: the
batch observer loop takes no sensor noise and the compiled constrained loop is full-state
only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..batch import discrete_models, simulate_batch, simulate_pid_batch
from ..checks import check_positive
from ..codegen.cdmpc_loop import simulate_plants
from ..dmpc import ConstrainedDMPC, DMPCController, DMPCDesign, design_dmpc
from ..errors import SettingsError
from ..estimation import KalmanDesign, default_sensor_noise, design_kalman
from ..metrics import (
    ERROR_CAP_STEPS,
    SETTLING_BAND,
    U_CAP,
    finite_capped,
    qp_failures,
    run_metrics,
)
from ..mrac import MRAC, reference_model
from ..pid import PID, PIDGains, max_sensitivity, pid_loop
from ..plant import Plant, load_model
from ..scenarios import perturbed_plants
from ..simulate import SimResult, simulate
from .config import ROBUST, StudyConfig

__all__ = [
    "ConstrainedDMPCEvaluator",
    "DMPCEvaluator",
    "Evaluation",
    "Evaluator",
    "MRACEvaluator",
    "PIDEvaluator",
    "make_evaluator",
    "reference_gap",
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
    """Objectives over the plants, and the worst-case figures of the trial.

    Parameters
    ----------
    per_run
        :func:`run_metrics` of the runs, one per plant.
    objectives
        Names of the objectives.
    robust
        A name of :data:`~pavedesign.tuning.config.ROBUST`: the objectives are the
        ``"mean"`` over the plants or their ``"worst"`` (largest) value.

    Returns
    -------
    (objectives, info)
        The aggregated objectives; info: peak and lowest voltage, tracking (worst plant),
        diverged runs, and ``<objective>_mean`` and ``<objective>_worst`` of every
        objective (and of ``iae`` and ``tv``), whichever aggregation is optimised.
    """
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


def reference_gap(results: Sequence[SimResult]) -> float:
    r"""How close the load ever gets to its final reference, worst over the runs.

    .. math:: \max_{runs} \min_t \frac{|y(t) - r(T)|}{|r(T) - r(0)|}

    A non-finite run counts as never reaching (``inf`` is capped at
    :data:`~pavedesign.metrics.ERROR_CAP_STEPS`).
    """
    worst = 0.0
    for res in results:
        r = np.asarray(res.r, float)
        y = np.asarray(res.y, float)
        step = abs(float(r[-1] - r[0]))
        if step == 0.0:
            continue
        gap = np.abs(y - r[-1]) / step
        g = float(np.min(gap[np.isfinite(gap)])) if np.isfinite(gap).any() else math.inf
        worst = max(worst, min(g, ERROR_CAP_STEPS))
    return worst


# --------------------------------------------------------------------------- evaluators
class _Base:
    """Plant set, scenario and cached discrete models shared by the evaluators."""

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
            extra = (
                perturbed_plants(
                    nominal,
                    config.n_plants - 1,
                    rel_spread=config.rel_spread,
                    seed=config.plant_seed,
                )
                if config.n_plants > 1
                else []
            )
            plants = [nominal, *extra]
        self.plants = list(plants)
        if not self.plants:
            raise SettingsError("plants is empty; give at least the nominal plant")
        lo_v, hi_v = self.plants[0].valve_range
        self.valve_range = (float(lo_v), float(hi_v))
        self.k_q = np.array([p.params["k_q"] for p in self.plants])
        self.k_c1 = np.array([p.params["k_c1"] for p in self.plants])
        r0 = float(self.scenario.signals(np.zeros(1))[0][0])
        lo, hi = self.valve_range
        self.u0 = np.array(
            [float(np.clip(p.voltage_for_load(r0, config.output), lo, hi)) for p in self.plants]
        )
        self.x0 = np.stack([p.steady_state(u) for p, u in zip(self.plants, self.u0, strict=True)])
        self._cache: dict[float, dict[str, np.ndarray]] = {}

    @property
    def needs_states(self) -> bool:
        """Whether an objective needs the plant states (the energy)."""
        return "energy" in self.objectives

    def models(self, dt: float) -> dict[str, np.ndarray]:
        """Stacked exact ZOH models ``Ad, Bd, Cd, Ed`` of the plant set at ``dt``, the time
        grid ``t``, the reference ``r`` and the total disturbance ``d`` ``(R, T, 2)``."""
        dt = check_positive("dt", dt, what="s")
        if dt in self._cache:
            return self._cache[dt]
        t = np.arange(int(round(self.scenario.duration_s / dt)) + 1) * dt
        r, d_dev = self.scenario.signals(t)
        nominal = np.stack([p.nominal_disturbance for p in self.plants])
        Ad, Bd, Cd, Ed = discrete_models(self.plants, dt, self.config.output)
        entry = {"Ad": Ad, "Bd": Bd, "Cd": Cd, "Ed": Ed, "t": t, "r": r,
                 "d": nominal[:, None, :] + d_dev[None]}  # fmt: skip
        if len(self._cache) > 16:
            self._cache.clear()
        self._cache[dt] = entry
        return entry

    def design(self, params: Mapping[str, float]) -> DMPCDesign:
        """Laguerre DMPC design on the nominal plant (same as
        :func:`pavedesign.dmpc.design_for_plant`, with the ZOH model cached)."""
        dt = float(params["dt"])
        m = self.models(dt)
        return design_dmpc(
            m["Ad"][0],
            m["Bd"][0][:, None],
            m["Cd"][0][None, :],
            a=float(params["a"]),
            N=int(params["N"]),
            Np=int(params["Np"]),
            r_w=float(params["r_w"]),
            dt=dt,
            valve_range=self.valve_range,
            y_offset=float(np.ravel(self.plants[0].static_load(0.0, self.config.output))[0]),
            output_name=self.config.output,
        )

    def observer(self, design: DMPCDesign, params: Mapping[str, float]) -> KalmanDesign:
        """The load-only Kalman filter of a trial (``config.observer``): on the nominal
        plant, :func:`pavedesign.estimation.design_kalman` with the trial's
        ``process_noise`` and the default transducer noise."""
        return design_kalman(self.plants[0], design, process_noise=float(params["process_noise"]))

    def _simulate_all(self, make: Any, *, noisy: bool = False) -> list[SimResult]:
        """One :func:`~pavedesign.simulate.simulate` per plant of the controller ``make()``;
        ``noisy`` (an output-feedback controller): with each plant's default transducer
        noise (:func:`pavedesign.estimation.default_sensor_noise`) seeded with
        ``config.plant_seed``, the same noise for every trial."""
        noise = lambda p: (  # noqa: E731
            {"sensor_noise": default_sensor_noise(p).tolist(), "seed": self.config.plant_seed}
            if noisy
            else {}
        )
        out = self.config.output
        return [simulate(p, make(), self.scenario, output=out, **noise(p)) for p in self.plants]

    def _sim_metrics(
        self,
        results: Sequence[SimResult],
        *,
        y_ref: str | None = None,
        saturated: str | None = None,
    ) -> dict[str, np.ndarray]:
        t = results[0].t
        stack = lambda get: np.stack([get(res) for res in results])  # noqa: E731
        return run_metrics(
            t,
            stack(lambda s: s.r),
            stack(lambda s: s.y),
            stack(lambda s: s.u),
            valve_range=self.valve_range,
            window_s=self.config.window_s,
            y_ref=None if y_ref is None else stack(lambda s: s.telemetry[y_ref]),
            x=stack(lambda s: s.x) if self.needs_states else None,
            k_q=self.k_q,
            k_c1=self.k_c1,
            saturated=None if saturated is None else stack(lambda s: s.telemetry[saturated]),
        )


class DMPCEvaluator(_Base):
    """Unconstrained Laguerre DMPC (Eq. 39), evaluated unclamped on the vectorised loop.

    Parameters
    ----------
    config
        A :class:`~pavedesign.tuning.config.StudyConfig` with ``controller = "dmpc"``.
    plants
        The plant set (default: built from the configuration).

    Notes
    -----
    Constraints ``voltage`` and ``instability`` (module docstring); info
    ``spectral_radius``, ``u_peak_V``, ``u_low_V``, ``tracking``.
    """

    controller = "dmpc"
    constraint_names = ("voltage", "instability")

    def evaluate_gains(
        self, K: np.ndarray, dt: float, *, all_plants: bool = False
    ) -> dict[str, np.ndarray]:
        """Run many gains at once on the nominal plant (or every gain on every plant).

        Parameters
        ----------
        K
            Gains ``[K_x, K_y]`` of the incremental law, ``(R, n + 1)`` or ``(n + 1,)``.
        dt
            Sampling time of the gains (s).
        all_plants
            With one gain: run it on every plant of the set (``R`` = number of plants).

        Returns
        -------
        dict
            :func:`run_metrics` of the ``R`` runs.
        """
        m = self.models(dt)
        K = np.atleast_2d(np.asarray(K, dtype=float))
        if all_plants:
            if K.shape[0] != 1:
                raise SettingsError("all_plants=True takes one gain (n + 1,)")
            sl = slice(None)
        else:
            sl = slice(0, 1)
        Ad, Bd, Cd, Ed = m["Ad"][sl], m["Bd"][sl], m["Cd"][sl], m["Ed"][sl]
        x0, u0, d = self.x0[sl], self.u0[sl], m["d"][sl]
        if Ad.shape[0] == 1:  # shared plant: the fast path of simulate_batch
            Ad, Bd, Cd, Ed, x0, u0, d = Ad[0], Bd[0], Cd[0], Ed[0], x0[0], u0[0], d[0]
        res = simulate_batch(
            Ad,
            Bd,
            Cd,
            K,
            m["r"],
            x0=x0,
            u0=u0,
            Ed=Ed,
            d=d,
            dt=dt,
            record_states=self.needs_states,
        )
        return run_metrics(
            m["t"],
            res.r,
            res.y,
            res.u,
            valve_range=self.valve_range,
            window_s=self.config.window_s,
            x=res.x,
            k_q=self.k_q[sl],
            k_c1=self.k_c1[sl],
        )

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Design on the nominal plant, run on the plant set (one vectorised call).

        With ``config.observer``: the load-only output-feedback DMPC,
        ``DMPCController(design, observer=design_kalman(...))`` (:meth:`observer`), one
        noisy :func:`~pavedesign.simulate.simulate` per plant (:meth:`_simulate_all`;
        the batch observer loop has no sensor noise).  That controller clamps (its
        observer predicts with the applied voltage), so ``voltage`` is met by
        construction and a saturated design shows in the tracking; the spectral radius
        is the larger of the controller's and the observer's (the separation principle).
        """
        design = self.design(params)
        if self.config.observer:
            kd = self.observer(design, params)
            per_run = self._sim_metrics(
                self._simulate_all(lambda: DMPCController(design, observer=kd), noisy=True)
            )
            rho = max(design.spectral_radius, kd.spectral_radius)
        else:
            per_run = self.evaluate_gains(design.K[0], float(params["dt"]), all_plants=True)
            rho = design.spectral_radius
        obj, info = _aggregate(per_run, self.objectives, self.config.robust)
        info["spectral_radius"] = rho
        cons = {
            "voltage": float(np.max(per_run["voltage"])),
            "instability": max(rho - 1.0, float(np.max(per_run["tracking"])) - self.config.tol),
        }
        return Evaluation(obj, cons, info)


class ConstrainedDMPCEvaluator(_Base):
    """Constrained Laguerre DMPC (:class:`~pavedesign.dmpc.ConstrainedDMPC`, exact QP).

    Constraints ``qp_failures`` and ``instability``; info ``qp_active_share`` (share of
    samples at which a constraint was active and the QP was solved),
    ``u_unconstrained_peak_V`` (the peak of the unconstrained law it replaced).
    """

    controller = "dmpc_constrained"
    constraint_names = ("qp_failures", "instability")

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Design on the nominal plant, one closed-loop run per plant: compiled
        (:func:`pavedesign.codegen.cdmpc_loop.simulate_plants`, one C build per problem
        shape), or :func:`~pavedesign.simulate.simulate` without a C compiler.

        Both solve each QP exactly -- the generated C step's dense active set, or DAQP
        (``backend="qpsolvers:daqp"``, an exact active-set solver, whose set-up is also far
        cheaper than OSQP's workspace) in the Python loop -- so the two paths give the same
        runs to about 1e-12 V (OSQP would differ by its tolerance, up to 1e-8 V).

        With ``config.observer``: ``ConstrainedDMPC(design, lo, hi, observer=kd, ...)`` with
        the trial's Kalman filter (:meth:`observer`), always through the Python loop (the
        compiled loop is full-state only), one noisy run per plant
        (:meth:`_simulate_all`).
        """
        design = self.design(params)
        lo, hi = self.valve_range
        window = int(params.get("window", 10))
        if self.config.observer:
            kd = self.observer(design, params)
            results = self._simulate_all(
                lambda: ConstrainedDMPC(
                    design, lo, hi, window=window, backend="qpsolvers:daqp", observer=kd
                ),
                noisy=True,
            )
        else:
            results = simulate_plants(
                self.plants,
                lambda: ConstrainedDMPC(design, lo, hi, window=window, backend="qpsolvers:daqp"),
                self.scenario,
                output=self.config.output,
            )
        per_run = self._sim_metrics(results)
        obj, info = _aggregate(per_run, self.objectives, self.config.robust)
        fail_rate = max(qp_failures(res.telemetry) / res.t.size for res in results)
        active = [np.mean(res.telemetry["qp_skipped"] == 0.0) for res in results]
        u_unc = np.concatenate([res.telemetry["u_unconstrained"] for res in results])
        rho = design.spectral_radius
        if self.config.observer:
            rho = max(rho, kd.spectral_radius)
        info.update(
            spectral_radius=rho,
            qp_failure_rate=float(fail_rate),
            qp_active_share=float(np.max(active)),
            u_unconstrained_peak_V=float(np.max(finite_capped(u_unc, U_CAP))),
        )
        cons = {
            "qp_failures": float(fail_rate) - self.config.max_qp_failure_rate,
            "instability": float(np.max(per_run["tracking"])) - self.config.tol,
        }
        return Evaluation(obj, cons, info)


class MRACEvaluator(_Base):
    """Lyapunov MRAC (:class:`~pavedesign.mrac.MRAC`) with the reference model of Eq. 22-23.

    Constraint ``instability``: the classification of
    :func:`pavedesign.analysis.stability_map` (tracking of ``y_m`` within ``tol``
    over the final window and no saturation there).
    """

    controller = "mrac"
    constraint_names = ("instability", "reach")

    def make_controller(self, params: Mapping[str, float]) -> MRAC:
        """The MRAC of a parameter set."""
        return MRAC(
            reference_model(float(params["t_s"]), float(params["rho"])),
            dt=float(params["dt"]),
            gamma_1=float(params["gamma_1"]),
            gamma_2=float(params["gamma_2"]),
            gamma_0=float(params["gamma_0"]),
        )

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """One :func:`~pavedesign.simulate.simulate` per plant."""
        self.make_controller(params)  # settings errors raise before any run
        results = self._simulate_all(lambda: self.make_controller(params))
        per_run = self._sim_metrics(results, y_ref="y_m", saturated="saturated")
        obj, info = _aggregate(per_run, self.objectives, self.config.robust)
        sat_late = float(np.max(per_run["saturated_late"]))
        info["saturated_late"] = sat_late
        track = float(np.max(per_run["tracking"])) - self.config.tol
        cons = {"instability": max(track, sat_late) if sat_late > 0 else track}
        gap = reference_gap(results)
        info["reference_gap"] = gap
        cons["reach"] = gap - SETTLING_BAND
        return Evaluation(obj, cons, info)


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

    def _batch_metrics(
        self, gains: PIDGains, dt: float, m: Mapping[str, np.ndarray]
    ) -> dict[str, np.ndarray] | None:
        """The plant set in one call of :func:`pavedesign.batch.simulate_pid_batch`.

        That linear loop is exactly :class:`~pavedesign.pid.PID` while the valve is not
        saturated and without disturbances; ``None`` (simulate instead) otherwise, or
        when an objective needs the plant states.
        """
        nominal = np.stack([p.nominal_disturbance for p in self.plants])[:, None, :]
        if self.needs_states or np.any(m["d"] != nominal):
            return None
        lo, hi = self.valve_range
        y0 = np.einsum("rn,rn->r", m["Cd"], self.x0)
        res = simulate_pid_batch(
            m["Ad"], m["Bd"], m["Cd"], gains, m["r"], dt=dt, u0=self.u0, y0=y0,
            u_min=lo, u_max=hi,
        )  # fmt: skip
        if np.any(res.n_clamped) or np.any(res.diverged):
            return None
        return run_metrics(
            m["t"], res.r, res.y, res.u, valve_range=self.valve_range,
            window_s=self.config.window_s,
        )  # fmt: skip

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Linear-loop checks, then the plant set in one vectorised call
        (:func:`pavedesign.batch.simulate_pid_batch`) when that is exact, else one
        :func:`~pavedesign.simulate.simulate` per plant."""
        gains = PIDGains(
            float(params["Kp"]), float(params["Ki"]), float(params["Kd"]), Tf=float(params["Tf"])
        )
        dt = float(params["dt"])
        PID(gains, dt)  # settings errors raise before any run
        m = self.models(dt)
        rho = max(
            float(np.max(np.abs(np.linalg.eigvals(pid_loop(gains, Ad, Bd, Cd, dt)))))
            for Ad, Bd, Cd in zip(m["Ad"], m["Bd"], m["Cd"], strict=True)
        )
        per_run = self._batch_metrics(gains, dt, m) if rho < 1.0 else None
        vectorised = per_run is not None
        if per_run is None:
            per_run = self._sim_metrics(self._simulate_all(lambda: PID(gains, dt)))
        obj, info = _aggregate(per_run, self.objectives, self.config.robust)
        info["spectral_radius"] = rho
        info["vectorised"] = float(vectorised)
        cons = {"instability": max(rho - 1.0, float(np.max(per_run["tracking"])) - self.config.tol)}
        if self.config.ms_max is not None:
            ms = max(  # every plant of the set, as the other constraints
                max_sensitivity(gains, Ad, Bd, Cd, dt)
                for Ad, Bd, Cd in zip(m["Ad"], m["Bd"], m["Cd"], strict=True)
            )
            ms = ms if math.isfinite(ms) else 1e6
            info["ms"] = ms
            cons["robustness"] = (ms - self.config.ms_max) / self.config.ms_max
        return Evaluation(obj, cons, info)


_EVALUATORS: dict[str, type[_Base]] = {
    "dmpc": DMPCEvaluator,
    "dmpc_constrained": ConstrainedDMPCEvaluator,
    "mrac": MRACEvaluator,
    "pid": PIDEvaluator,
}


def make_evaluator(config: StudyConfig, plants: Sequence[Plant] | None = None) -> Any:
    """The evaluator of ``config.controller`` (plants built from the configuration)."""
    return _EVALUATORS[config.controller](config, plants)
