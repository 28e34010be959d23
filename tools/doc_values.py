"""The named results the docs quote (placeholders ``{{ NAME:SPEC }}`` of ``docs/src/*.md``).

Each group is a function of no arguments returning ``{key: value}``; the named result is
``group.key``.  Everything goes through the public API (one exception: the MRAC's bias
radius, which has no public name), computed once per process (:func:`named_value` caches
the groups), and costs about 15 s in all: the DMPC designs and their reviews, the plant's
poles, the paper's and the code's constants, a few tuning evaluations and the MRAC's
second-order fit (about 3 s).
``tools/render_docs.py`` fills the placeholders from here; ``tests/test_docs_numbers.py``
checks that every placeholder names a value here and that every group is quoted
somewhere (no dead groups).

To quote a new number: add it to a group (or a new group), write ``{{ group.key:.2f }}``
(any Python format spec) in the source under ``docs/src/``, and run
``python -m tools.render_docs`` from the repository root.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np

GROUPS: dict[str, Callable[[], dict[str, float]]] = {}


def group(name: str) -> Callable[[Callable[[], dict[str, float]]], Callable[[], dict[str, float]]]:
    """Register a group of named results under ``name``."""

    def register(func: Callable[[], dict[str, float]]) -> Callable[[], dict[str, float]]:
        GROUPS[name] = cache(func)
        return GROUPS[name]

    return register


@cache
def _plant():
    import pavedesign

    return pavedesign.load_model()


def _review_row(prefix: str, design) -> dict[str, float]:
    """Review figures of a design, on the record grid and on the controller's samples."""
    from pavedesign.metrics import overshoot_pct, settling_time
    from pavedesign.review import design_checks, step_response

    rv = design_checks(design)
    resp = step_response(design)
    return {
        f"{prefix}spectral_radius": rv.spectral_radius,
        f"{prefix}u_peak": rv.u_peak,
        f"{prefix}u_low": rv.u_low,
        f"{prefix}overshoot_pct": rv.overshoot_pct,
        f"{prefix}settling_s": rv.settling_time,
        f"{prefix}samples_overshoot_pct": overshoot_pct(resp.y, y_final=4.0, y_initial=0.5),
        f"{prefix}samples_settling_s": settling_time(resp.t, resp.y, y_final=4.0, y_initial=0.5),
    }


# --------------------------------------------------------------------------- the plant
@group("plant")
def _plant_values() -> dict[str, float]:
    plant = _plant()
    poles = np.asarray(plant.linearize().poles)
    real = poles[np.abs(poles.imag) < 1e-9].real
    upper = poles[poles.imag > 0]
    upper = upper[np.argsort(np.abs(upper))]
    pairs = np.abs(upper)  # natural frequencies (rad/s)
    damping = -upper.real / pairs
    return {
        "damping_low": float(damping[0]),
        "damping_high": float(damping[1]),
        "fast_pole": float(real.min()),
        "mode_low_rad_s": float(pairs[0]),
        "mode_high_rad_s": float(pairs[1]),
        "static_load_24V_t": float(plant.static_load(24.0)),
    }


# --------------------------------------------------------------------------- codegen.md
@group("codegen")
def _codegen() -> dict[str, float]:
    """Constants of the generated C (pavedesign.codegen, the constrained DMPC's limits)."""
    from pavedesign.checks import DEFAULT_FAULT_AFTER
    from pavedesign.codegen.cdmpc import (
        DENSE_MAX_ITER,
        DENSE_TOL,
        FLOAT_DENSE_TOL,
        FLOAT_INPUT_LIMIT,
        FLOAT_QP_DATA_LIMIT,
        QP_DATA_LIMIT,
        RECOVERY_SWEEPS,
        qp_data_bound,
    )
    from pavedesign.defaults import default_controller
    from pavedesign.dmpc import ConstrainedDMPC
    from pavedesign.dmpc.constrained import INPUT_LIMIT
    from pavedesign.dmpc.qp_problem import OSQP_INFTY, QPStatus

    plant = _plant()
    ctrl = default_controller("dmpc_constrained", plant)
    out = {
        "fault_after": DEFAULT_FAULT_AFTER,
        "dense_max_iter": DENSE_MAX_ITER,
        "dense_tol": DENSE_TOL,
        "float_dense_tol": FLOAT_DENSE_TOL,
        "float_input_limit": FLOAT_INPUT_LIMIT,
        "float_qp_data_limit": FLOAT_QP_DATA_LIMIT,
        "qp_data_limit": QP_DATA_LIMIT,
        "recovery_sweeps": RECOVERY_SWEEPS,
        "input_limit": INPUT_LIMIT,
        "osqp_infty": OSQP_INFTY,
        "qp_data_bound": qp_data_bound(ctrl),
        # the constraint rows of the QP with rate limits (the tests' du in [-3, 2] V/sample)
        "rate_rows": float(
            ConstrainedDMPC(ctrl.design, 0.0, 24.0, du_min=-3.0, du_max=2.0).A.shape[0]
        ),
        "float_eps": float(np.finfo(np.float32).eps),
        "pressure_24V_MPa": float(plant.steady_state(24.0)[-1]) / 1e6,
    }
    for name in ("SOLVED", "NON_FINITE_INPUT", "SOLVER_ERROR"):
        out[f"status.{name}"] = float(QPStatus[name].value)
    return out


# --------------------------------------------------------------------------- estimation.md
@group("estimation")
def _estimation() -> dict[str, float]:
    """The Kalman filter's default noise settings (pavedesign.estimation)."""
    from pavedesign.estimation import (
        DEFAULT_PROCESS_NOISE,
        PRESSURE_FULL_SCALE,
        SENSOR_ACCURACY,
        default_sensor_noise,
    )

    return {
        "process_noise": DEFAULT_PROCESS_NOISE,
        "accuracy_pct": 100 * SENSOR_ACCURACY,
        "full_scale_MPa": PRESSURE_FULL_SCALE / 1e6,
        "sigma_p_kPa": SENSOR_ACCURACY * PRESSURE_FULL_SCALE / 1e3,
        "sigma_load_t": float(default_sensor_noise(_plant())[0]),
    }


# --------------------------------------------------------------------------- Laguerre DMPC
@group("dmpc.paper")
def _dmpc_paper() -> dict[str, float]:
    """The paper's design (Table II with dt = 0.1 s, r_w = 1), docs/dmpc.md and README."""
    from pavedesign.defaults import default_design, default_parameters
    from pavedesign.review import design_checks

    p = default_parameters("dmpc")
    design = default_design(_plant())
    rv = design_checks(design)
    eig = np.asarray(design.eigenvalues)
    upper = eig[eig.imag > 1e-9]
    upper = upper[np.argsort(upper.real)]
    real = np.sort(eig[np.abs(eig.imag) <= 1e-9].real)
    out = {
        "N": float(p["N"]),
        "Np": float(p["Np"]),
        "dt": float(p["dt"]),
        "horizon_s": p["Np"] * p["dt"],
        "nyquist_rad_s": math.pi / p["dt"],
        "omega_min_eigenvalue": rv.omega_min_eigenvalue,
        "omega_condition": rv.omega_condition,
        "u0": rv.u0,
        "eig1_re": float(upper[0].real),
        "eig1_im": float(upper[0].imag),
        "eig2_re": float(upper[1].real),
        "eig2_im": float(upper[1].imag),
        "eig_real": float(real[-1]),
        "dc_gain": rv.dc_gain,
    }
    out.update(_review_row("", design))
    return out


@group("dmpc.rw_table")
def _dmpc_rw_table() -> dict[str, float]:
    """The r_w table of docs/dmpc.md: Table II with dt = 0.1 s, one row per weight."""
    from pavedesign.dmpc import design_for_plant

    out: dict[str, float] = {}
    for key, r_w in (("1e-3", 1e-3), ("0.1", 0.1), ("1", 1.0), ("10", 10.0)):
        design = design_for_plant(_plant(), dt=0.1, a=0.5, N=5, Np=120, r_w=r_w)
        out[f"r_w[{key}]"] = r_w
        out.update(_review_row(f"{key}.", design))
    return out


@group("dmpc.fast")
def _dmpc_fast() -> dict[str, float]:
    """The fast design (defaults.FAST_DMPC: dt = 0.01 s, r_w = 1e-3) on the linear plant."""
    from pavedesign.defaults import default_design
    from pavedesign.review import design_checks

    rv = design_checks(default_design(_plant(), fast=True))
    return {
        "u_peak": rv.u_peak,
        "u_low": rv.u_low,
        "spectral_radius": rv.spectral_radius,
        "omega_condition": rv.omega_condition,
    }


@group("dmpc.laguerre")
def _dmpc_laguerre() -> dict[str, float]:
    """How fast the Laguerre functions of Table II (a = 0.5, N = 5) decay."""
    from pavedesign.laguerre import laguerre_sequences

    L = np.abs(laguerre_sequences(0.5, 5, 400))
    small = L < 0.01 * L.max(axis=0)
    # first sample from which function i stays below 1 % of its peak
    stays = np.flip(np.cumprod(np.flip(small, axis=0), axis=0), axis=0).astype(bool)
    first = stays.argmax(axis=0)
    return {"first_below_1pct": float(first[0]), "last_below_1pct": float(first.max())}


@group("dmpc.constrained")
def _dmpc_constrained() -> dict[str, float]:
    """Defaults of ConstrainedDMPC."""
    import inspect

    from pavedesign.dmpc import ConstrainedDMPC

    window = inspect.signature(ConstrainedDMPC).parameters["window"].default
    import daqp

    from pavedesign.dmpc.backends.daqp import DaqpBackend

    return {
        "window": float(window),
        "window_s_at_0.1": 0.1 * window,
        "daqp_primal_tol": float(DaqpBackend().settings["primal_tol"]),
        "daqp_own_primal_tol": float(daqp.Model().settings["primal_tol"]),
    }


@group("metrics")
def _metrics() -> dict[str, float]:
    """The grid of every metric."""
    from pavedesign.metrics import RECORD_DT

    return {"record_dt": RECORD_DT}


# --------------------------------------------------------------------------- README
@group("model")
def _model() -> dict[str, float]:
    """The corrected model against the printed one (README's table, pavedesign audit)."""
    import re

    import pavedesign
    from pavedesign.audit import LEAKAGE_VALUES, leakage_sensitivity, literal_eq45_pressure_term

    plant = _plant()
    printed = pavedesign.load_model(as_printed=True)
    spec_kl = plant.spec.params["K_l"]
    poles = np.asarray(plant.linearize().poles)
    low = poles[(poles.imag > 0)][np.argmin(np.abs(poles[poles.imag > 0]))]
    leak = {row.K_l: row.load_max_t for row in leakage_sensitivity(plant)}
    detail = literal_eq45_pressure_term(plant).detail
    literal = float(re.search(r"largest eigenvalue is ([-+][\d.]+) 1/s", detail)[1])
    ev = np.linalg.eigvals(np.asarray(printed.linearize().A, float))
    g = 9.80665  # N per kilogram-force: the load in t times 1000 g is in N
    import tomllib
    from pathlib import Path

    toml = tomllib.loads(
        (Path(__file__).resolve().parents[1] / "models" / "apt_load_system.toml").read_text()
    )
    return {
        "K_l": float(spec_kl),
        "K_l_printed": float(toml["parameters"]["K_l"]["printed_value"]),
        "printed_fast_pole": float(ev[np.abs(ev.imag) < 1e-9].real.min()),
        "printed_load_24V_N": float(printed.static_load(24.0)) * 1000.0 * g,
        "no_leakage_load_24V_t": leak[0.0],
        "leakage_K_l": LEAKAGE_VALUES[2],
        "leakage_8.3e-11_load_24V_t": leak[LEAKAGE_VALUES[2]],
        "literal_eq45_eigenvalue": literal,
        "damping_low_mode": float(-low.real / abs(low)),
    }


@group("study")
def _study() -> dict[str, float]:
    """The scenarios and the step settling times of `pavedesign reproduce` (README)."""
    import inspect

    from pavedesign.defaults import default_controller, default_parameters
    from pavedesign.metrics import summarize
    from pavedesign.mrac import DEFAULT_GAMMA, TABLE_II_RATES
    from pavedesign.openloop import open_loop_step
    from pavedesign.report import ReproduceSettings
    from pavedesign.scenarios import block_scenario, disturbance_scenario, step_scenario

    plant = _plant()
    block = inspect.signature(block_scenario).parameters
    dist = inspect.signature(disturbance_scenario).parameters
    settings = ReproduceSettings()
    out = {
        "block_r0": block["r0"].default,
        "block_r1": block["r1"].default,
        "disturbance_force_N": dist["F_d"].default,
        "monte_carlo_runs": settings.monte_carlo_runs,
        "monte_carlo_spread_pct": 100 * settings.monte_carlo_spread,
        "mrac_t_s": default_parameters("mrac")["t_s"],
        "mrac_gamma_1": DEFAULT_GAMMA[0],
        "mrac_gamma_2": DEFAULT_GAMMA[1],
        "table_ii_rate_1": TABLE_II_RATES[0],
        "table_ii_rate_2": TABLE_II_RATES[1],
        "open_loop_settling_s": open_loop_step(plant).settling_time_s,
    }
    for name in ("pid", "mrac"):
        ctrl = default_controller(name, plant)
        res = simulate_recorded(plant, ctrl, step_scenario())
        row = summarize(res, k_q=plant.params["k_q"], k_c1=plant.params["k_c1"])
        out[f"{name}_settling_s"] = row["settling_time_s"]
    return out


def simulate_recorded(plant, controller, scenario):
    """A run as ``pavedesign reproduce`` records it (every RECORD_DT)."""
    from pavedesign.metrics import record_substeps
    from pavedesign.sim import simulate

    return simulate(plant, controller, scenario, substeps=record_substeps(float(controller.dt)))


# --------------------------------------------------------------------------- simulation.md
@group("sim")
def _sim() -> dict[str, float]:
    """Scenarios, signal limits, the disturbances' static effect, the energy scale."""
    import inspect

    from pavedesign.metrics import (
        SETTLING_TAIL_FRACTION,
        SETTLING_TAIL_MIN_S,
        record_substeps,
        rise_time,
        steady_state_error,
    )
    from pavedesign.report import CONTROLLERS, SCENARIOS
    from pavedesign.scenarios import (
        block_scenario,
        disturbance_scenario,
        step_scenario,
        wheel_pass_scenario,
    )

    plant = _plant()

    def defaults(func) -> dict[str, float]:
        return {
            k: v.default
            for k, v in inspect.signature(func).parameters.items()
            if isinstance(v.default, (int, float)) and not isinstance(v.default, bool)
        }

    out: dict[str, float] = {}
    for name, func in (
        ("step", step_scenario),
        ("block", block_scenario),
        ("disturbance", disturbance_scenario),
        ("wheel", wheel_pass_scenario),
    ):
        out.update({f"{name}.{k}": float(v) for k, v in defaults(func).items()})
    P = plant.params
    out["Q_B_L_s"] = P["Q_B"] * 1e3
    out["dQ_B_L_s"] = out["disturbance.dQ_B"] * 1e3
    out["dQ_B_pct"] = 100 * out["disturbance.dQ_B"] / P["Q_B"]
    lim = plant.signal_limits()
    out.update({"y_min": lim.y_min, "y_max": lim.y_max, "r_min": lim.r_min, "r_max": lim.r_max})
    # static effect of the disturbances on the load: -C A^-1 E
    lin = plant.linearize()
    A, E, C = (np.asarray(m, float) for m in (lin.A, lin.E, lin.C))
    dc = -(C @ np.linalg.solve(A, E))[0]
    out["dQ_B_effect_t"] = float(dc[0] * out["disturbance.dQ_B"])
    out["F_d_effect_t"] = float(dc[1] * out["disturbance.F_d"])
    out["F_d_gain_t_N"] = float(dc[1])
    # the equilibrium at 4 t (Eq. 5): relief-valve flow and power
    x = plant.steady_state(plant.voltage_for_load(4.0))
    q_s = P["k_q"] * x[2] + P["k_c1"] * x[4]
    out["energy.load_t"] = 4.0
    out["energy.x_m"] = float(x[0])
    out["energy.spool_m"] = float(x[2])
    out["energy.Q_S_L_s"] = float(q_s * 1e3)
    out["energy.Q_S_over_Q_B"] = float(q_s / P["Q_B"])
    out["energy.power_MW"] = float(x[4] * q_s / 1e6)
    out["voltage_for_4t"] = float(plant.voltage_for_load(4.0))
    out["substeps_0.1"] = float(record_substeps(0.1))
    out["substeps_0.01"] = float(record_substeps(0.01))
    out["tail_min_s"] = SETTLING_TAIL_MIN_S
    out["tail_pct"] = 100 * SETTLING_TAIL_FRACTION
    rt = inspect.signature(rise_time).parameters
    out["rise_low_pct"] = 100 * rt["low"].default
    out["rise_high_pct"] = 100 * rt["high"].default
    out["ss_window_s"] = inspect.signature(steady_state_error).parameters["window_s"].default
    out["metrics_rows"] = float(len(CONTROLLERS) * len(SCENARIOS))
    return out


@group("pid")
def _pid() -> dict[str, float]:
    """The PID's MIGO gains and its loop on the ZOH plant (pavedesign.pid)."""
    from pavedesign.pid import DEFAULT_DT, DEFAULT_GAINS, max_sensitivity, pid_loop

    plant = _plant()
    g = DEFAULT_GAINS
    d = plant.linearize().discretize(DEFAULT_DT, warn=False)
    Ad, Bd, Cd = np.asarray(d.A), np.asarray(d.B)[:, :1], np.asarray(d.C)[:1]
    lin = plant.linearize()
    A, B, C = np.asarray(lin.A), np.asarray(lin.B)[:, :1], np.asarray(lin.C)[:1]
    mode = _plant_values()["mode_low_rad_s"]
    w = np.linspace(0.95 * mode, 1.05 * mode, 2001)
    G = np.array(
        [abs((C @ np.linalg.solve(1j * wk * np.eye(A.shape[0]) - A, B))[0, 0]) for wk in w]
    )
    return {
        "Kp": g.Kp,
        "Ki": g.Ki,
        "Kd": g.Kd,
        "Tf": g.Tf,
        "dt": DEFAULT_DT,
        "rate_Hz": 1.0 / DEFAULT_DT,
        "Ms": max_sensitivity(g, Ad, Bd, Cd, DEFAULT_DT),
        "spectral_radius": float(
            np.max(np.abs(np.linalg.eigvals(pid_loop(g, Ad, Bd, Cd, DEFAULT_DT))))
        ),
        "peak_gain_t_V": float(G.max()),
        "static_gain_t_V": float(abs((C @ np.linalg.solve(-A, B))[0, 0])),
    }


@group("constraints")
def _constraints() -> dict[str, float]:
    """The constraint study of `pavedesign reproduce` (run_constraint_study) and the paper
    design's dmpc_constrained runs on the three paper scenarios."""
    from pavedesign.defaults import default_controller
    from pavedesign.report import run_constraint_study
    from pavedesign.scenarios import paper_scenarios

    plant = _plant()
    study = run_constraint_study(plant)
    out: dict[str, float] = {}
    for name, m in study.metrics.items():
        for k in (
            "settling_time_s",
            "overshoot_pct",
            "iae",
            "u_max_V",
            "u_min_V",
            "u_applied_max_V",
            "u_applied_min_V",
            "samples",
            "valve_clipped_samples",
            "clamp_uses",
            "fallback_uses",
            "qp_solver_calls",
            "qp_skipped",
            "qp_solved",
            "qp_failures",
        ):
            out[f"{name}.{k}"] = m[k]
    a = study.results["dmpc_fast"]
    late = a.t >= a.t[-1] - 10.0
    out["dmpc_fast.late_y_min"] = float(a.y[late].min())
    out["dmpc_fast.late_y_max"] = float(a.y[late].max())
    b, c = study.metrics["dmpc_fast_clamped"], study.metrics["dmpc_fast_constrained"]
    out["iae_ratio"] = c["iae"] / b["iae"]
    from pavedesign.report import qp_counts

    # the paper's design: dmpc_constrained on the three scenarios (its QP never runs, so
    # its voltages are those of the unconstrained dmpc: tests/test_report.py)
    u_max, calls, samples = 0.0, 0, 0
    for sname in ("step", "block", "disturbance"):
        res = simulate_recorded(
            plant, default_controller("dmpc_constrained", plant), paper_scenarios()[sname]
        )
        counts = qp_counts(res)
        u_max = max(u_max, float(np.max(res.u)))
        calls += int(counts["qp_solver_calls"])
        samples += int(counts["samples"])
    out["paper.u_max"] = u_max
    out["paper.solver_calls"] = float(calls)
    out["paper.samples"] = float(samples)
    return out


# --------------------------------------------------------------------------- tuning
#: Parameters of trials quoted in docs/tuning.md, as `pavedesign tune dmpc --trials 40`
#: (seed 0) sampled them (its trials.csv); the docs quote their evaluation.
TUNE_DMPC_TRIALS: dict[str, dict[str, float]] = {
    "trial8": {"a": 0.5300157539326741, "N": 8, "Np": 150, "r_w": 0.04740350965808577, "dt": 0.01},
    "trial25": {"a": 0.09352247853045048, "N": 7, "Np": 80, "r_w": 7.311325069200448, "dt": 0.2},
    "paper": {"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1},
    "fast_small_weight": {"a": 0.5, "N": 5, "Np": 120, "r_w": 0.01, "dt": 0.01},
}


@group("tuning.dmpc")
def _tuning_dmpc() -> dict[str, float]:
    """The tuning's own evaluation (make_evaluator) of the trials of TUNE_DMPC_TRIALS."""
    from pavedesign.tuning.config import StudyConfig
    from pavedesign.tuning.evaluate import make_evaluator

    evaluator = make_evaluator(StudyConfig("dmpc"))
    out: dict[str, float] = {}
    for name, params in TUNE_DMPC_TRIALS.items():
        ev = evaluator.evaluate(params)
        out[f"{name}.iae"] = ev.objectives["iae"]
        out[f"{name}.tv"] = ev.objectives["tv"]
        out[f"{name}.c_voltage"] = ev.constraints["voltage"]
        out[f"{name}.u_peak"] = ev.info["u_peak_V"]
        out[f"{name}.u_low"] = ev.info["u_low_V"]
        out[f"{name}.feasible"] = float(ev.feasible)
    return out


@group("tuning.space")
def _tuning_space() -> dict[str, float]:
    """The default search spaces (pavedesign.tuning.config.default_space): range bounds,
    the step of an integer range, the options of a choice."""
    from pavedesign.tuning import Choice, FloatRange, IntRange
    from pavedesign.tuning.config import default_space

    out: dict[str, float] = {}
    for controller in ("dmpc", "mrac", "pid"):
        space = default_space(controller)
        for name, spec in vars(space).items():
            key = f"{controller}.{name}"
            if isinstance(spec, (FloatRange, IntRange)):
                out[f"{key}.low"], out[f"{key}.high"] = spec.low, spec.high
                if isinstance(spec, IntRange):
                    out[f"{key}.step"] = spec.step
            elif isinstance(spec, Choice):
                out.update({f"{key}.{i}": v for i, v in enumerate(spec.options)})
    q = default_space("dmpc", observer=True).process_noise  # tune dmpc --observer's q range
    out["dmpc_observer.process_noise.low"], out["dmpc_observer.process_noise.high"] = q.low, q.high
    return out


@group("tuning.config")
def _tuning_config() -> dict[str, float]:
    """Defaults of StudyConfig, of the storage and of the metrics' caps."""
    from pavedesign.metrics import ERROR_CAP_STEPS, U_CAP
    from pavedesign.tuning.config import DEFAULT_GRACE_S, DEFAULT_HEARTBEAT_S, StudyConfig
    from pavedesign.tuning.study import MAX_RETRY, SQLITE_TIMEOUT_S

    c = StudyConfig("dmpc")
    return {
        "window_s": c.window_s,
        "tol": c.tol,
        "max_qp_failure_rate": c.max_qp_failure_rate,
        "rel_spread": c.rel_spread,
        "spread_pct": 100 * c.rel_spread,
        "plant_seed": c.plant_seed,
        "population_size": c.population_size,
        "error_cap_steps": ERROR_CAP_STEPS,
        "u_cap": U_CAP,
        "heartbeat_s": DEFAULT_HEARTBEAT_S,
        "grace_s": DEFAULT_GRACE_S,
        "max_retry": MAX_RETRY,
        "sqlite_timeout_s": SQLITE_TIMEOUT_S,
    }


#: Trials of `pavedesign tune mrac --trials 20` (seed 0) quoted in docs/tuning.md.
TUNE_MRAC_TRIALS: dict[str, dict[str, float]] = {
    "trial18": {"gamma_1": 0.27739536751531757, "gamma_2": 0.7644806273108754,
                "t_s": 6.231903915001118, "rho": 0.8200356404806604},
    "trial3": {"gamma_1": 1.6014987745427098, "gamma_2": 0.01265540395107686,
               "t_s": 15.015436268351651, "rho": 0.6727125668405293},
    "trial7": {"gamma_1": 0.009184060073744537, "gamma_2": 0.0013472171378083877,
               "t_s": 16.76098174433934, "rho": 1.301515117450673},
}  # fmt: skip


@group("tuning.mrac")
def _tuning_mrac() -> dict[str, float]:
    """The tuning's evaluation of TUNE_MRAC_TRIALS and of the default MRAC (Table II model);
    gamma_0 and dt are the search space's fixed values."""
    from pavedesign.defaults import default_parameters
    from pavedesign.tuning.config import StudyConfig, default_space
    from pavedesign.tuning.evaluate import make_evaluator

    space = default_space("mrac")
    fixed = {"gamma_0": space.gamma_0, "dt": space.dt}
    evaluator = make_evaluator(StudyConfig("mrac"))
    d = default_parameters("mrac")
    trials = {
        **TUNE_MRAC_TRIALS,
        "defaults": {k: d[k] for k in ("gamma_1", "gamma_2", "t_s", "rho")},
    }
    out: dict[str, float] = {}
    for name, params in trials.items():
        ev = evaluator.evaluate({**params, **fixed})
        out[f"{name}.iae"] = ev.objectives["iae"]
        out[f"{name}.c_instability"] = ev.constraints["instability"]
    return out


# --------------------------------------------------------------------------- mrac.md
@group("mrac")
def _mrac() -> dict[str, float]:
    """The MRAC's defaults and Table II, the reference model's settling, the second-order
    fit of Eq. 8 (fit_second_order, about 3 s) and the static output feedback limits."""
    import inspect

    from pavedesign.analysis import stability_map
    from pavedesign.mrac import DEFAULT_M0, DEFAULT_SIGMA_S, MRAC, TABLE_II_RATES, fit_second_order

    plant = _plant()
    ctrl = MRAC()
    ref = ctrl.reference
    fit = fit_second_order(plant)
    sig = inspect.signature(fit_second_order).parameters
    g1, g2 = fit.paper_gains()
    m0_bias = float(ctrl.m0[2])  # the bias's switching radius (MRAC: 40 % of its box)
    out = {
        "table_ii_rate_1": TABLE_II_RATES[0],
        "table_ii_rate_2": TABLE_II_RATES[1],
        "table_ii_t_s": ref.t_s,
        # Eq. 23's factor: t_s = 4.6 / (rho w_n), read back from the model Table II builds
        "eq23_factor": ref.t_s * ref.rho * ref.w_n,
        "one_pct": 1.0,
        "model_settling_2pct_s": ref.settling_time(),
        "model_settling_1pct_s": ref.settling_time(band=0.01),
        "sigma_s": DEFAULT_SIGMA_S,
        "M0_1": DEFAULT_M0[0],
        "M0_2": DEFAULT_M0[1],
        "M0_0": m0_bias,
        "M0_0_pct": 100 * m0_bias / (ctrl.u_max - ctrl.u_min),
        "theta_max": ctrl.theta_max,
        "map_window_s": inspect.signature(stability_map).parameters["window_s"].default,
        "fit.v0": fit.v0,
        "fit.v1": fit.v1,
        "fit.t_end": sig["t_end"].default,
        "fit.dt_ms": 1e3 * sig["dt"].default,
        "fit.a_1": fit.a_1,
        "fit.a_0": fit.a_0,
        "fit.b": fit.b,
        "fit.dc_gain": fit.dc_gain,
        "fit.w_n": fit.w_n,
        "fit.zeta": fit.zeta,
        "fit.rms_error": fit.rms_error,
        "fit.relative_error_pct": 100 * fit.relative_error,
        "fit.max_error": fit.max_error,
        "fit.r_squared": fit.r_squared,
        "fit.paper_gamma_1": g1,
        "fit.paper_gamma_2": g2,
    }
    # static output feedback u = -k y on the ZOH plant: the stable interval around k = 0
    # (the open loop is stable), found by bisection on the spectral radius
    for dt in (0.01, 0.1):
        d = plant.linearize("load_t").discretize(dt, warn=False)
        loop = (np.asarray(d.A), np.asarray(d.B)[:, :1], np.asarray(d.C)[:1])
        out[f"static_k_min_{dt}"] = _static_feedback_edge(*loop, far=-100.0)
        out[f"static_k_max_{dt}"] = _static_feedback_edge(*loop, far=100.0)
    return out


def _static_feedback_edge(A, B, C, far: float) -> float:
    """The stability edge of ``u = -k y`` (spectral radius of ``A - k B C`` below 1) between
    ``k = 0`` (stable) and ``far``, by bisection."""
    lo, hi = 0.0, far
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        stable = np.max(np.abs(np.linalg.eigvals(A - mid * B @ C))) < 1.0
        lo, hi = (mid, hi) if stable else (lo, mid)
    return lo


# --------------------------------------------------------------------------- the paper
@group("paper")
def _paper() -> dict[str, float]:
    """Numbers the paper prints, as pavedesign.report.claims stores them."""
    from pavedesign.report import PAPER_CLOSED_LOOP_SETTLING_S, PAPER_OPEN_LOOP_SETTLING_S

    return {
        "open_loop_settling_s": float(PAPER_OPEN_LOOP_SETTLING_S),
        "closed_loop_settling_s": float(PAPER_CLOSED_LOOP_SETTLING_S),
    }


# --------------------------------------------------------------------------- lookup
@cache
def _all() -> dict[str, float]:
    out: dict[str, float] = {}
    for gname, func in GROUPS.items():
        for key, value in func().items():
            out[f"{gname}.{key}"] = float(value)
    return out


def named_value(name: str) -> float:
    """The value of the named result ``name`` (``group.key``)."""
    gname = next(
        (g for g in sorted(GROUPS, key=len, reverse=True) if name.startswith(g + ".")), None
    )
    if gname is None:
        raise KeyError(f"no group of named results for {name!r}; groups: {sorted(GROUPS)}")
    values = GROUPS[gname]()
    key = name[len(gname) + 1 :]
    if key not in values:
        raise KeyError(f"{name!r}: group {gname!r} has {sorted(values)}")
    return float(values[key])


def all_names() -> tuple[str, ...]:
    """Every named result (computes every group)."""
    return tuple(sorted(_all()))
