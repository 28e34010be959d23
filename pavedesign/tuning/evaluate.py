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

The linear loops run vectorised (:func:`pavedesign.batch.simulate_batch` for the DMPC, all
plants in one call, models cached per sampling time; :func:`pavedesign.batch.simulate_pid_batch`
for the PID when that loop is exact); the MRAC, the PID otherwise and every observer loop
(noisy load, issue 15) through :func:`pavedesign.simulate.simulate`, one plant after the
other; the constrained DMPC through the compiled loop of
:func:`pavedesign.codegen.cdmpc_loop.simulate_plants` when a C compiler is present (the same
runs, to about 1e-12 V).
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
from ..metrics import SETTLING_BAND, U_CAP, finite_capped, qp_failures, reference_gap, run_metrics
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
        r0 = float(self.scenario.signals(np.zeros(1))[0][0])
        u0 = [np.clip(p.voltage_for_load(r0, config.output), lo, hi) for p in self.plants]
        self.u0 = np.array(u0, dtype=float)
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
        y_offset = float(np.ravel(self.plants[0].static_load(0.0, self.config.output))[0])
        return design_dmpc(
            m["Ad"][0], m["Bd"][0][:, None], m["Cd"][0][None, :], a=float(params["a"]),
            N=int(params["N"]), Np=int(params["Np"]), r_w=float(params["r_w"]), dt=dt,
            valve_range=self.valve_range, y_offset=y_offset, output_name=self.config.output,
        )  # fmt: skip

    def observer(self, design: DMPCDesign, params: Mapping[str, float]) -> KalmanDesign | None:
        """The load-only Kalman filter of a trial with ``config.observer`` (else ``None``):
        on the nominal plant, :func:`pavedesign.estimation.design_kalman` with the trial's
        ``process_noise`` and the default transducer noise."""
        if not self.config.observer:
            return None
        return design_kalman(self.plants[0], design, process_noise=float(params["process_noise"]))

    def _simulate_all(self, make: Any, *, noisy: bool = False) -> list[SimResult]:
        """One :func:`~pavedesign.simulate.simulate` per plant of the controller ``make()``;
        ``noisy`` (an output-feedback controller): with each plant's default transducer
        noise (:func:`pavedesign.estimation.default_sensor_noise`) seeded with
        ``config.plant_seed``, the same noise for every trial."""
        seed, out = self.config.plant_seed, self.config.output
        noise = lambda p: {"sensor_noise": default_sensor_noise(p).tolist(), "seed": seed}  # noqa: E731
        return [simulate(p, make(), self.scenario, output=out, **(noise(p) if noisy else {}))
                for p in self.plants]  # fmt: skip

    def _metrics(self, t: np.ndarray, r: Any, y: Any, u: Any, sl: slice = slice(None),
                 **more: Any) -> dict[str, np.ndarray]:  # fmt: skip
        """:func:`run_metrics` of runs on the plants ``sl`` with the study's valve range,
        window and Eq. 5 coefficients."""
        return run_metrics(t, r, y, u, valve_range=self.valve_range, k_q=self.k_q[sl],
                           window_s=self.config.window_s, k_c1=self.k_c1[sl], **more)  # fmt: skip

    def _sim_metrics(
        self,
        results: Sequence[SimResult],
        *,
        y_ref: str | None = None,
        saturated: str | None = None,
    ) -> dict[str, np.ndarray]:
        """:meth:`_metrics` of :meth:`_simulate_all`'s runs (``y_ref``, ``saturated``: the
        telemetry the output tracks and that flags a saturated valve)."""
        stack = lambda get: np.stack([get(res) for res in results])  # noqa: E731
        tel = lambda key: stack(lambda s: s.telemetry[key]) if key else None  # noqa: E731
        x = stack(lambda s: s.x) if self.needs_states else None
        return self._metrics(results[0].t, stack(lambda s: s.r), stack(lambda s: s.y),
                             stack(lambda s: s.u), y_ref=tel(y_ref), x=x,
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
        if all_plants and K.shape[0] != 1:
            raise SettingsError("all_plants=True takes one gain (n + 1,)")
        sl = slice(None) if all_plants else slice(0, 1)
        Ad, Bd, Cd, Ed = m["Ad"][sl], m["Bd"][sl], m["Cd"][sl], m["Ed"][sl]
        x0, u0, d = self.x0[sl], self.u0[sl], m["d"][sl]
        if Ad.shape[0] == 1:  # shared plant: the fast path of simulate_batch
            Ad, Bd, Cd, Ed, x0, u0, d = Ad[0], Bd[0], Cd[0], Ed[0], x0[0], u0[0], d[0]
        res = simulate_batch(Ad, Bd, Cd, K, m["r"], x0=x0, u0=u0, Ed=Ed, d=d, dt=dt,
                             record_states=self.needs_states)  # fmt: skip
        return self._metrics(m["t"], res.r, res.y, res.u, sl, x=res.x)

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
        rho = design.spectral_radius
        if (kd := self.observer(design, params)) is not None:
            make = lambda: DMPCController(design, observer=kd)  # noqa: E731
            per_run = self._sim_metrics(self._simulate_all(make, noisy=True))
            rho = max(rho, kd.spectral_radius)
        else:
            per_run = self.evaluate_gains(design.K[0], float(params["dt"]), all_plants=True)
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
        """Design on the nominal plant, one closed-loop run per plant: compiled
        (:func:`pavedesign.codegen.cdmpc_loop.simulate_plants`, one C build per problem
        shape), or :func:`~pavedesign.simulate.simulate` without a C compiler.

        Both solve each QP exactly -- the generated C step's dense active set, or DAQP
        (``backend="daqp"``, DAQP's own workspace: an exact active-set solver, whose set-up
        is also far cheaper than OSQP's) in the Python loop -- so the two paths give the same
        runs to about 1e-12 V (OSQP would differ by its tolerance, up to 1e-8 V).

        With ``config.observer``: ``ConstrainedDMPC(design, lo, hi, observer=kd, ...)`` with
        the trial's Kalman filter (:meth:`observer`), always through the Python loop (the
        compiled loop is full-state only), one noisy run per plant
        (:meth:`_simulate_all`).
        """
        design = self.design(params)
        kd = self.observer(design, params)
        lo, hi = self.valve_range
        window = int(params.get("window", 10))
        make = lambda: ConstrainedDMPC(design, lo, hi, window=window,  # noqa: E731
                                       backend="daqp", observer=kd)  # fmt: skip
        if kd is None:
            results = simulate_plants(self.plants, make, self.scenario, output=self.config.output)
        else:
            results = self._simulate_all(make, noisy=True)
        per_run = self._sim_metrics(results)
        fail_rate = max(qp_failures(res.telemetry) / res.t.size for res in results)
        active = [np.mean(res.telemetry["qp_skipped"] == 0.0) for res in results]
        u_unc = np.concatenate([res.telemetry["u_unconstrained"] for res in results])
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
        sat_late = float(np.max(per_run["saturated_late"]))
        track = self._instability(per_run)
        gap = reference_gap(np.stack([s.r for s in results]), np.stack([s.y for s in results]))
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
        res = simulate_pid_batch(m["Ad"], m["Bd"], m["Cd"], gains, m["r"], dt=dt, u0=self.u0,
                                 y0=y0, u_min=lo, u_max=hi)  # fmt: skip
        if np.any(res.n_clamped) or np.any(res.diverged):
            return None
        return self._metrics(m["t"], res.r, res.y, res.u)

    def evaluate(self, params: Mapping[str, float]) -> Evaluation:
        """Linear-loop checks, then the plant set in one vectorised call
        (:func:`pavedesign.batch.simulate_pid_batch`) when that is exact, else one
        :func:`~pavedesign.simulate.simulate` per plant."""
        p = {k: float(params[k]) for k in ("Kp", "Ki", "Kd", "Tf", "dt")}
        gains, dt = PIDGains(p["Kp"], p["Ki"], p["Kd"], Tf=p["Tf"]), p["dt"]
        PID(gains, dt)  # settings errors raise before any run
        m = self.models(dt)
        loops = list(zip(m["Ad"], m["Bd"], m["Cd"], strict=True))  # every plant of the set
        rho = max(float(np.max(np.abs(np.linalg.eigvals(pid_loop(gains, *abc, dt)))))
                  for abc in loops)  # fmt: skip
        per_run = self._batch_metrics(gains, dt, m) if rho < 1.0 else None
        info = {"spectral_radius": rho, "vectorised": float(per_run is not None)}
        if per_run is None:
            per_run = self._sim_metrics(self._simulate_all(lambda: PID(gains, dt)))
        cons = {"instability": self._instability(per_run, rho)}
        if self.config.ms_max is not None:
            ms = max(max_sensitivity(gains, *abc, dt) for abc in loops)
            info["ms"] = ms = ms if math.isfinite(ms) else 1e6
            cons["robustness"] = (ms - self.config.ms_max) / self.config.ms_max
        return self._evaluation(per_run, cons, **info)


_EVALUATORS: dict[str, type[_Base]] = {
    "dmpc": DMPCEvaluator,
    "dmpc_constrained": ConstrainedDMPCEvaluator,
    "mrac": MRACEvaluator,
    "pid": PIDEvaluator,
}


def make_evaluator(config: StudyConfig, plants: Sequence[Plant] | None = None) -> Any:
    """The evaluator of ``config.controller`` (plants built from the configuration)."""
    return _EVALUATORS[config.controller](config, plants)
