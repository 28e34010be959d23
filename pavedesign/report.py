"""``pavedesign reproduce``: re-run the paper's study and compare it with its claims.

:func:`reproduce` runs the four controllers (``pid``, ``mrac``, ``dmpc``,
``dmpc_constrained``) on the three scenarios of Section III (``step``, ``block``,
``disturbance``), plus two studies beyond the paper (haversine wheel passes and a
Monte Carlo over perturbed Table I parameters), and writes into one directory:

- the figures ``fig03_open_loop.png``, ``fig05_step.png``, ``fig06_block.png``,
  ``fig07_step_control.png``, ``fig08_block_control.png``, ``fig09_disturbance.png``,
  ``fig10_mrac_error.png``, ``fig11_mpc_error.png``, ``fig12_mrac_tracking.png``
  (and ``fig13_wheel_pass.png``, ``fig14_monte_carlo.png``);
- ``metrics.csv``: one row per controller x scenario (finite numbers);
- ``metrics_beyond.csv`` (wheel passes) and ``monte_carlo.csv`` (one row per
  controller: the distribution over the perturbed plants);
- ``report.md``: a table "paper's claim | measured here | holds?" for the claims of
  Section III, the metrics, every figure, and why the model disagrees where it does.

The controllers are the packages' defaults (see ``docs/simulation.md``): the PID of
:mod:`pavedesign.pid` (MIGO tuning, 0.01 s), the MRAC of :mod:`pavedesign.mrac`
(Table II reference model, 0.1 s), the Laguerre DMPC with Table II settings (a = 0.5,
N = 5, Np = 120, 0.1 s) unconstrained and constrained to 0-24 V with OSQP.  Every run
is recorded every 0.01 s (the plant between samples by exact ZOH), so the figures and
metrics see the lightly damped modes that a 0.1 s sampling would alias.
"""

from __future__ import annotations

import csv
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .batch import discrete_models, simulate_batch_scenario, simulate_pid_batch
from .errors import SettingsError
from .lti import DiscretizationWarning
from .metrics import detect_events, settling_time, summarize
from .openloop import OpenLoopResponse, open_loop_step
from .plant import Plant, load_model
from .scenarios import Scenario, paper_scenarios, perturbed_plants, wheel_pass_scenario
from .simulate import SimResult, simulate

#: Controller names, in the order of the tables.
CONTROLLERS: tuple[str, ...] = ("pid", "mrac", "dmpc", "dmpc_constrained")
#: Scenario names of the paper, in the order of the tables.
SCENARIOS: tuple[str, ...] = ("step", "block", "disturbance")
#: The figures written by :func:`reproduce`.
FIGURES: tuple[str, ...] = (
    "fig03_open_loop.png",
    "fig05_step.png",
    "fig06_block.png",
    "fig07_step_control.png",
    "fig08_block_control.png",
    "fig09_disturbance.png",
    "fig10_mrac_error.png",
    "fig11_mpc_error.png",
    "fig12_mrac_tracking.png",
)
BEYOND_FIGURES: tuple[str, ...] = ("fig13_wheel_pass.png", "fig14_monte_carlo.png")
#: Columns of ``metrics.csv``.
METRIC_COLUMNS: tuple[str, ...] = (
    "controller",
    "scenario",
    "settling_time_s",
    "overshoot_pct",
    "iae",
    "ise",
    "iae_model",
    "ise_model",
    "rise_time_s",
    "steady_state_error",
    "max_deviation",
    "u_max_V",
    "u_min_V",
    "saturated_pct",
    "u_total_variation_V",
    "qp_failures",
    "energy_kJ",
    "energy_excess_kJ",
    "settled",
)
#: Recording step of every run (s).
RECORD_DT = 0.01
#: Paper's figures quoted in Section III.
PAPER_OPEN_LOOP_SETTLING_S = 12.0
PAPER_CLOSED_LOOP_SETTLING_S = 18.0


@dataclass(frozen=True)
class ReproduceSettings:
    """What :func:`reproduce` runs.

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


@dataclass(frozen=True)
class Claim:
    """One claim of Section III, checked on the model.

    Attributes
    ----------
    claim
        The paper's claim, quoted or paraphrased with its figure.
    measured
        What the model gives (numbers).
    holds
        ``True``/``False``.
    why
        Explanation where the model disagrees (or a note where it agrees).
    """

    claim: str
    measured: str
    holds: bool
    why: str = ""


@dataclass
class Study:
    """Everything :func:`run_study` computed (input of the writers)."""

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
    runtime_s: float = 0.0


# --------------------------------------------------------------------------- controllers
def controller_factories(plant: Plant) -> tuple[dict[str, Callable[[], Any]], dict[str, str]]:
    """Factories of the four controllers with the packages' defaults, and a note on each.

    Returns
    -------
    (factories, notes)
        ``name -> () -> controller`` and ``name -> description`` (settings, gains).
    """
    from .dmpc import DMPCController, design_for_plant
    from .dmpc.constrained import ConstrainedDMPC
    from .mrac import MRAC
    from .pid import DEFAULT_DT, DEFAULT_GAINS, PID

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
        "dmpc_constrained": lambda: _named(ConstrainedDMPC(design, 0.0, 24.0), "dmpc_constrained"),
    }
    return factories, notes


def _named(controller: Any, name: str) -> Any:
    controller.name = name
    return controller


def reference_model_output(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Output of the paper's reference model (Eq. 22-23, Table II) driven by ``r(t)``.

    The model starts at rest at ``r(0)`` and sees ``r`` held over each record step, as
    the MRAC does; it is the common yardstick of ``iae_model`` for every controller.
    """
    from .mrac import reference_model

    dt = float(t[1] - t[0])
    Ad, Bd = reference_model().discretize(dt)
    xm = np.zeros(2)
    out = np.empty_like(r, dtype=float)
    for k in range(r.size):
        out[k] = r[0] + xm[0]
        xm = Ad @ xm + Bd * (r[k] - r[0])
    return out


def static_power_function(plant: Plant) -> Callable[[np.ndarray], np.ndarray]:
    """``r -> p Q_S`` (W) at the equilibrium whose static load is ``r`` (Eq. 5)."""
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


# --------------------------------------------------------------------------- the study
def _run(plant: Plant, controller: Any, scenario: Scenario, noise_std: float) -> SimResult:
    substeps = max(1, int(round(controller.dt / RECORD_DT)))
    return simulate(plant, controller, scenario, substeps=substeps, noise_std=noise_std)


def _metrics(plant: Plant, res: SimResult) -> dict[str, float]:
    row = summarize(
        res,
        k_q=plant.params["k_q"],
        k_c1=plant.params["k_c1"],
        y_model=reference_model_output(res.t, res.r),
        static_power=static_power_function(plant),
    )
    if res.controller == "mrac" and res.y_model is not None:
        # the MRAC's own error (Eq. 10) is against its model with its own start
        from .metrics import iae, ise

        row["iae_model"] = iae(res.t, res.y - res.y_model)
        row["ise_model"] = ise(res.t, res.y - res.y_model)
    return row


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
    t_start = time.perf_counter()
    plant = load_model(settings.model)
    factories, notes = controller_factories(plant)
    scenarios = paper_scenarios()
    tasks: list[tuple[str, Any]] = [("open loop", None)]
    tasks += [(f"{c} / {s}", (c, s)) for s in SCENARIOS for c in CONTROLLERS]
    if settings.wheel_pass:
        tasks += [(f"{c} / wheel_pass", (c, "wheel_pass")) for c in CONTROLLERS]
    if settings.monte_carlo_runs:
        tasks += [(f"Monte Carlo {c}", ("mc", c)) for c in CONTROLLERS]
    bar = tqdm(tasks, desc="reproduce", unit="run", disable=not progress, leave=False)
    open_loop = None
    results: dict[tuple[str, str], SimResult] = {}
    metrics: dict[tuple[str, str], dict[str, float]] = {}
    beyond: dict[tuple[str, str], SimResult] = {}
    beyond_metrics: dict[tuple[str, str], dict[str, float]] = {}
    mc: dict[str, dict[str, float]] = {}
    mc_batch = None
    mc_plants: list[Plant] = []
    wheel = wheel_pass_scenario()
    for label, task in bar:
        bar.set_postfix_str(label)
        if task is None:
            open_loop = open_loop_step(plant)
            continue
        if task[0] == "mc":
            if not mc_plants:
                mc_plants = perturbed_plants(
                    plant,
                    settings.monte_carlo_runs,
                    rel_spread=settings.monte_carlo_spread,
                    seed=settings.monte_carlo_seed,
                )
            row, batch = _monte_carlo(plant, mc_plants, task[1], factories[task[1]])
            mc[task[1]] = row
            if batch is not None:
                mc_batch = batch
            continue
        cname, sname = task
        sc = wheel if sname == "wheel_pass" else scenarios[sname]
        res = _run(plant, factories[cname](), sc, settings.noise_std)
        if sname == "wheel_pass":
            beyond[task] = res
            beyond_metrics[task] = _metrics(plant, res)
        else:
            results[task] = res
            metrics[task] = _metrics(plant, res)
    bar.close()
    assert open_loop is not None
    event_settling = {}
    for key, res in results.items():
        event_settling[key] = _event_settling(res)
    return Study(
        plant=plant,
        settings=settings,
        open_loop=open_loop,
        results=results,
        metrics=metrics,
        beyond=beyond,
        beyond_metrics=beyond_metrics,
        monte_carlo=mc,
        monte_carlo_batch=mc_batch,
        controller_notes=notes,
        event_settling=event_settling,
        runtime_s=time.perf_counter() - t_start,
    )


def _event_settling(res: SimResult) -> list[float]:
    out = []
    for ev in detect_events(res.t, res.r, res.d):
        if ev.kind != "reference":
            continue
        i = (res.t >= ev.t0) & (res.t <= ev.t1)
        out.append(settling_time(res.t[i], res.y[i], y_final=ev.r_after, y_initial=ev.r_before))
    return out


def _monte_carlo(
    nominal: Plant, plants: list[Plant], name: str, factory: Callable[[], Any]
) -> tuple[dict[str, float], Any]:
    """Step scenario on every perturbed plant; controllers designed on the nominal one."""
    from .scenarios import step_scenario

    sc = step_scenario()
    batch = None
    ctrl = factory()
    full = 0  # runs that needed the full closed-loop simulation
    if name in ("dmpc", "dmpc_constrained"):
        # The paper's unclamped gain law for all plants at once.  Where its u stays in
        # the valve range it is exact for both controllers (the valve does not clip and
        # the constrained DMPC's QP is inactive: it equals the gain law); elsewhere the
        # controller itself is simulated.
        K = np.hstack([np.asarray(ctrl.design.Kx)[0], np.asarray(ctrl.design.Ky)[0]])
        b = simulate_batch_scenario(plants, K, sc, ctrl.dt, clamp=False)
        t, Ys, Us = b.t, list(b.y), list(b.u)
        lo, hi = nominal.valve_range
        outside = np.nonzero(np.any((b.u < lo) | (b.u > hi), axis=1) | b.diverged)[0]
        for i in outside:
            res = simulate(plants[i], factory(), sc)
            Ys[i], Us[i] = res.y, res.u
            full += 1
        if name == "dmpc":
            batch = b
    elif name == "pid":
        # the linear PID loop, exact while u stays in the valve range (checked below)
        Ad, Bd, Cd, _ = discrete_models(plants, ctrl.dt)
        t = np.arange(int(round(sc.duration_s / ctrl.dt)) + 1) * ctrl.dt
        r = sc.signals(t)[0]
        u0 = np.array([p.voltage_for_load(float(r[0])) for p in plants])
        b = simulate_pid_batch(Ad, Bd, Cd, ctrl.gains, r, dt=ctrl.dt, u0=u0, y0=float(r[0]))
        Ys, Us = list(b.y), list(b.u)
        for i in np.nonzero(b.n_clamped)[0]:  # saturated: run the real PID instead
            res = simulate(plants[i], factory(), sc)
            Ys[i], Us[i] = res.y, res.u
            full += 1
    else:
        Ys, Us = [], []
        for p in plants:
            res = simulate(p, factory(), sc)
            t = res.t
            Ys.append(res.y)
            Us.append(res.u)
            full += 1
    ts, over, sse, umax, umin, finite = [], [], [], [], [], 0
    i = t >= 1.0
    for y, u in zip(Ys, Us, strict=True):
        if not np.all(np.isfinite(y)):
            continue
        finite += 1
        ts.append(settling_time(t[i], y[i], y_final=4.0, y_initial=0.5))
        over.append(max(0.0, (np.max(y) - 4.0) / 3.5 * 100))
        sse.append(abs(np.mean(y[t >= t[-1] - 5.0]) - 4.0))
        umax.append(float(np.max(u)))
        umin.append(float(np.min(u)))
    ts_arr = np.array(ts)
    settled = np.isfinite(ts_arr)
    row = {
        "runs": float(len(Ys)),
        "full_simulations": float(full),
        "finite_runs": float(finite),
        "settled_runs": float(np.count_nonzero(settled)),
        "settling_median_s": float(np.median(ts_arr[settled])) if settled.any() else math.nan,
        "settling_p95_s": float(np.percentile(ts_arr[settled], 95)) if settled.any() else math.nan,
        "overshoot_max_pct": float(np.max(over)) if over else math.nan,
        "steady_state_error_max_t": float(np.max(sse)) if sse else math.nan,
        "u_max_V": float(np.max(umax)) if umax else math.nan,
        "u_min_V": float(np.min(umin)) if umin else math.nan,
    }
    return row, batch


# --------------------------------------------------------------------------- claims
def evaluate_claims(study: Study) -> list[Claim]:
    """The claims of Section III, each measured on the model."""
    M = study.metrics
    have = [c for c in CONTROLLERS if (c, "step") in M]
    claims: list[Claim] = []
    ol = study.open_loop
    claims.append(
        Claim(
            "Open loop (Fig. 3): stable, with a steady-state error, settles in about 12 s",
            f"stable (slowest time constant {ol.slowest_time_constant_s:.1f} s); 2 % settling "
            f"{ol.settling_time_s:.1f} s for {ol.v0:g} -> {ol.v1:g} V; peak "
            f"{ol.y.max() / ol.final_value:.2f} x the final value",
            abs(ol.settling_time_s - PAPER_OPEN_LOOP_SETTLING_S)
            <= 0.25 * PAPER_OPEN_LOOP_SETTLING_S,
            "The model's load responds almost at once (pressure pole at -4536 1/s) but rings "
            "in the cylinder mode at 19.7 rad/s with damping ratio 0.0037 (time constant "
            "13.6 s), so the 2 % band is reached after about 42 s.  The paper's 12 s may "
            "read a coarser band or a differently damped model; Table I does not give it.",
        )
    )
    ts = {c: M[(c, "step")]["settling_time_s"] for c in have}
    os_ = {c: M[(c, "step")]["overshoot_pct"] for c in have}
    crit = {c: os_[c] <= 2.0 and abs(ts[c] - PAPER_CLOSED_LOOP_SETTLING_S) <= 4.5 for c in have}
    model_based = [c for c in have if c != "pid"]
    claims.append(
        Claim(
            "Closed loop (Fig. 5, 6): critically damped, settles in 18 s, for MPC and MRAC",
            "; ".join(f"{c}: {ts[c]:.1f} s, overshoot {os_[c]:.1f} %" for c in have),
            all(crit[c] for c in model_based),
            "Critically damped (no overshoot beyond the 2 % band) and 18 +- 4.5 s is "
            "required of every model-based controller.  The MRAC follows its reference "
            "model (t_s = 20 s, rho = 1), which truly settles in about 25 s (the 4.6/(rho "
            "w_n) rule of Eq. 23 holds for underdamped envelopes only).  The DMPC with "
            "Table II settings is much faster than 18 s: N = 5 Laguerre functions with "
            "a = 0.5 and Np = 120 at dt = 0.1 s and r_w = 1 leave the increments almost "
            "free; the paper's 18 s is not a property of these settings.",
        )
    )
    ev = study.event_settling
    sym = []
    sym_ok = True
    for c in have:
        up_down = ev.get((c, "block"), [])
        if len(up_down) == 2 and all(math.isfinite(v) for v in up_down):
            ratio = up_down[1] / up_down[0] if up_down[0] > 0 else math.inf
            sym.append(f"{c}: rise {up_down[0]:.1f} s, fall {up_down[1]:.1f} s")
            sym_ok &= abs(ratio - 1.0) <= 0.15
        else:
            sym.append(f"{c}: not settled")
            sym_ok = False
    claims.append(
        Claim(
            "Same response for positive and negative errors (block, Fig. 6)",
            "; ".join(sym),
            sym_ok,
            "Rise and fall settling times within 15 % of each other for every controller "
            "is required.  The plant is linear, so a linear loop (PID, DMPC) responds "
            "symmetrically while the valve limits stay inactive.  The MRAC is not linear: "
            "the parameters adapted during the rise multiply r - y_0 and y - y_0 on the "
            "way down, so its fall differs from its rise (Fig. 6, 8).",
        )
    )
    u_rows = [(c, s) for c in model_based for s in SCENARIOS if (c, s) in M]
    umax = max(M[k]["u_max_V"] for k in u_rows)
    umin = min(M[k]["u_min_V"] for k in u_rows)
    claims.append(
        Claim(
            "Control signals (Fig. 7, 8) stay below 24 V, the valve's maximum",
            f"model-based controllers over the three scenarios: u from {umin:.2f} V to "
            f"{umax:.2f} V; PID {M[('pid', 'step')]['u_min_V']:.2f}-"
            f"{max(M[('pid', s)]['u_max_V'] for s in SCENARIOS):.2f} V",
            umax <= 24.0 and umin >= 0.0,
            "A 4 t load needs 12.2 V in steady state; the paper's Table II settings at "
            "0.1 s ask for little more.  Faster sampling or a smaller r_w makes the "
            "unconstrained DMPC leave 0-24 V (docs/dmpc.md); the constrained DMPC cannot.",
        )
    )
    dist = {c: M[(c, "disturbance")]["iae"] for c in have if (c, "disturbance") in M}
    best = min(dist, key=dist.get)
    claims.append(
        Claim(
            "MPC responds best to external variations (disturbance, Fig. 9)",
            "IAE (t s): " + ", ".join(f"{c} {v:.3f}" for c, v in dist.items()),
            best.startswith("dmpc"),
            "Full-state feedback sees the force disturbance in the cylinder states before "
            "it reaches the load; this is where the model-based design pays off.",
        )
    )
    iae_all = {c: sum(M[(c, s)]["iae"] for s in SCENARIOS) for c in have}
    claims.append(
        Claim(
            "MPC and MRAC respond more efficiently than the PID to reference changes and "
            "disturbances",
            "total IAE over the three scenarios (t s): "
            + ", ".join(f"{c} {v:.2f}" for c, v in iae_all.items()),
            all(iae_all[c] < iae_all["pid"] for c in model_based),
            "The PID is limited by the 19.7 rad/s resonance (Ms <= 1.4 allows almost only "
            "integral action); the model-based designs account for it.",
        )
    )
    tv = {
        c: M[(c, "step")]["u_total_variation_V"] + M[(c, "block")]["u_total_variation_V"]
        for c in have
    }
    em = {c: M[(c, "step")]["iae_model"] for c in have}
    smooth = min(tv, key=tv.get)
    claims.append(
        Claim(
            "MRAC tracks its reference model most smoothly (Fig. 10, 12)",
            "total variation of u on step + block (V): "
            + ", ".join(f"{c} {v:.2f}" for c, v in tv.items())
            + "; IAE against the reference model on the step (t s): "
            + ", ".join(f"{c} {v:.3f}" for c, v in em.items()),
            smooth == "mrac" and min(em, key=em.get) == "mrac",
            "Smoothest = smallest total variation of the valve voltage and smallest error "
            "against the Table II reference model, both required.",
        )
    )
    R = study.results
    if ("mrac", "step") in R and R[("mrac", "step")].y_model is not None:
        mr = R[("mrac", "step")]
        e_m = float(np.max(np.abs(mr.y - mr.y_model)))
        peaks = {c: float(np.max(np.abs(R[(c, "step")].error))) for c in have if c != "mrac"}
        claims.append(
            Claim(
                "MPC and PID see the set-point step as an error peak (Fig. 11); the MRAC's "
                "error against its model suppresses the jump (Fig. 10, 12)",
                f"step: peak |y - y_m| of the MRAC {e_m:.3f} t; peak |y - r| "
                + ", ".join(f"{c} {v:.3f} t" for c, v in peaks.items()),
                all(e_m < v for v in peaks.values()),
                "Holds by construction: the MRAC's error (Eq. 10) is measured against a "
                "reference model that starts from the old load, not against the step.  "
                "It says nothing about how fast the load follows the set-point (see the "
                "IAE against r in the metrics).",
            )
        )
    en = {c: sum(M[(c, s)]["energy_excess_kJ"] for s in SCENARIOS) for c in have}
    tot = {c: sum(M[(c, s)]["energy_kJ"] for s in SCENARIOS) for c in have}
    claims.append(
        Claim(
            "Model-based control lowers the power consumption (Conclusion)",
            "energy through the relief valve, sum of the three scenarios (MJ): "
            + ", ".join(f"{c} {tot[c] / 1e3:.2f}" for c in have)
            + "; above the ideal tracking of r (kJ): "
            + ", ".join(f"{c} {en[c]:+.1f}" for c in have),
            all(tot[c] < tot["pid"] for c in model_based),
            "The dissipated power p Q_S depends on the load, which every controller "
            "tracks; the controllers differ only in the transients (the 'above ideal' "
            "figures).  A faster controller reaches the higher load sooner and therefore "
            "dissipates more in a rising step, less in a falling one.  Note the model's "
            "flow scale: at 4 t Eq. 5 gives Q_S = 128 L/s, 355 times the pump's 0.36 L/s "
            "(K_Q x with x = 20 m of cylinder travel at equilibrium): the absolute figures "
            "are those of the model, not of the machine.",
        )
    )
    fmax = {c: M[(c, s)]["qp_failures"] for c in have for s in SCENARIOS if c == "dmpc_constrained"}
    if fmax:
        claims.append(
            Claim(
                "(beyond the paper) the constrained DMPC solves its QP every sample",
                f"QP failures over the three scenarios: {int(sum(fmax.values()))}",
                sum(fmax.values()) == 0,
                "Counted from the QP status (max iterations, infeasible, solver error).",
            )
        )
    return claims


# --------------------------------------------------------------------------- writers
def write_figures(study: Study, out: Path) -> list[Path]:
    """Write the paper's figures (and the two beyond it) into ``out``."""
    import matplotlib.pyplot as plt

    from .plots import (
        plot_controls,
        plot_envelope,
        plot_errors,
        plot_open_loop,
        plot_responses,
        plot_tracking,
    )

    R = study.results
    have = [c for c in CONTROLLERS if (c, "step") in R]

    def runs(s: str, names: tuple[str, ...] | list[str] = tuple(have)) -> list[SimResult]:
        return [R[(c, s)] for c in names if (c, s) in R]

    figs = {
        "fig03_open_loop.png": plot_open_loop(study.open_loop),
        "fig05_step.png": plot_responses(
            runs("step"), title="Step 0.5 t -> 4 t at 1 s (paper Fig. 5)"
        ),
        "fig06_block.png": plot_responses(
            runs("block"), title="Block 0.5 t -> 4 t -> 0.5 t (paper Fig. 6)"
        ),
        "fig07_step_control.png": plot_controls(
            runs("step"), title="Valve voltage, step (paper Fig. 7)"
        ),
        "fig08_block_control.png": plot_controls(
            runs("block"), title="Valve voltage, block (paper Fig. 8)"
        ),
        "fig09_disturbance.png": plot_responses(
            runs("disturbance"),
            title="4 t held; pump flow -50 % at 5 s, 2500 N reaction force at 30 s (Fig. 9)",
        ),
        "fig10_mrac_error.png": plot_errors(
            runs("step", ["mrac"]),
            title="MRAC error against its reference model, step (paper Fig. 10)",
            against="model",
        ),
        "fig11_mpc_error.png": plot_errors(
            runs("step", ["dmpc", "dmpc_constrained", "pid"]),
            title="Error against the set-point, step (paper Fig. 11)",
        ),
    }
    if ("mrac", "step") in R:
        figs["fig12_mrac_tracking.png"] = plot_tracking(
            R[("mrac", "step")], title="MRAC: set-point, reference model, load (paper Fig. 12)"
        )
    if study.beyond:
        figs["fig13_wheel_pass.png"] = plot_responses(
            [study.beyond[(c, "wheel_pass")] for c in have if (c, "wheel_pass") in study.beyond],
            title="Wheel passes: haversine 0.5 t -> 4 t, 5 s wide, every 10 s (beyond the paper)",
        )
    b = study.monte_carlo_batch
    if b is not None:
        spread = study.settings.monte_carlo_spread
        figs["fig14_monte_carlo.png"] = plot_envelope(
            b.t,
            b.y,
            b.r[0],
            title=f"DMPC on {b.n_runs} plants, Table I values +-{spread * 100:g} %",
            label="DMPC",
        )
    paths = []
    for name, fig in figs.items():
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def _finite(value: float, fallback: float) -> float:
    return value if math.isfinite(value) else fallback


def metrics_table(study: Study) -> list[dict[str, float | str]]:
    """Rows of ``metrics.csv``: finite numbers only.

    A run that did not settle gets the time from the unsettled event to the end of
    the run as ``settling_time_s`` (a lower bound) and ``settled = 0``.  A metric that
    does not apply (``rise_time_s`` of the disturbance scenario, which has no set-point
    step) is 0.
    """
    rows: list[dict[str, float | str]] = []
    for s in SCENARIOS:
        for c in CONTROLLERS:
            if (c, s) not in study.metrics:
                continue
            m = dict(study.metrics[(c, s)])
            m["settling_time_s"] = _finite(m["settling_time_s"], m["settling_lower_bound_s"])
            m["rise_time_s"] = _finite(m["rise_time_s"], 0.0)
            row: dict[str, float | str] = {"controller": c, "scenario": s}
            for col in METRIC_COLUMNS[2:]:
                row[col] = _finite(float(m[col]), 0.0)
            rows.append(row)
    return rows


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    def cell(text: str) -> str:
        return text.replace("|", "\\|")  # a pipe inside a cell would split it

    lines = ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
    return "\n".join(lines)


def write_report(study: Study, claims: list[Claim], out: Path, runtime_s: float) -> Path:
    """Write ``report.md`` (claims, metrics, figures, explanations)."""
    s = study.settings
    rows = metrics_table(study)
    show = (
        ("settling_time_s", "t_s (s)", "{:.1f}"),
        ("overshoot_pct", "OS (%)", "{:.1f}"),
        ("iae", "IAE (t s)", "{:.3f}"),
        ("iae_model", "IAE vs model (t s)", "{:.3f}"),
        ("u_max_V", "u max (V)", "{:.2f}"),
        ("u_min_V", "u min (V)", "{:.2f}"),
        ("saturated_pct", "sat. (%)", "{:.1f}"),
        ("u_total_variation_V", "TV(u) (V)", "{:.2f}"),
        ("qp_failures", "QP fail", "{:.0f}"),
        ("energy_kJ", "energy (kJ)", "{:.0f}"),
        ("energy_excess_kJ", "above ideal (kJ)", "{:+.1f}"),
    )
    mt = _md_table(
        ["controller", "scenario"] + [h for _, h, _ in show],
        [
            [str(r["controller"]), str(r["scenario"])]
            + [
                f.format(float(r[k]))
                + ("" if k != "settling_time_s" or r["settled"] else " (not settled)")
                for k, _, f in show
            ]
            for r in rows
        ],
    )
    ct = _md_table(
        ["paper's claim", "measured here", "holds?"],
        [[c.claim, c.measured, "yes" if c.holds else "**no**"] for c in claims],
    )
    why = "\n".join(f"- **{c.claim}** — {c.why}" for c in claims if c.why)
    notes = "\n".join(f"- `{k}`: {v}" for k, v in study.controller_notes.items())
    sc = paper_scenarios()
    scen = "\n".join(f"- `{k}`: {v.description}" for k, v in sc.items())
    figs = [
        ("fig03_open_loop.png", "Open loop (Fig. 3)"),
        ("fig05_step.png", "Step (Fig. 5)"),
        ("fig06_block.png", "Block (Fig. 6)"),
        ("fig07_step_control.png", "Control signal, step (Fig. 7)"),
        ("fig08_block_control.png", "Control signal, block (Fig. 8)"),
        ("fig09_disturbance.png", "Disturbance (Fig. 9)"),
        ("fig10_mrac_error.png", "MRAC error (Fig. 10)"),
        ("fig11_mpc_error.png", "MPC error (Fig. 11)"),
        ("fig12_mrac_tracking.png", "MRAC tracking (Fig. 12)"),
    ]
    fig_md = "\n\n".join(f"### {cap}\n\n![{cap}]({name})" for name, cap in figs)
    beyond = []
    if study.beyond_metrics:
        wheel = wheel_pass_scenario()
        beyond.append(f"### Wheel passes\n\n{wheel.description}.\n")
        beyond.append(
            _md_table(
                [
                    "controller",
                    "IAE (t s)",
                    "ISE (t^2 s)",
                    "u max (V)",
                    "u min (V)",
                    "TV(u) (V)",
                    "energy (kJ)",
                ],
                [
                    [
                        c,
                        f"{m['iae']:.3f}",
                        f"{m['ise']:.3f}",
                        f"{m['u_max_V']:.2f}",
                        f"{m['u_min_V']:.2f}",
                        f"{m['u_total_variation_V']:.2f}",
                        f"{m['energy_kJ']:.0f}",
                    ]
                    for (c, _), m in study.beyond_metrics.items()
                ],
            )
        )
        beyond.append("\n![Wheel passes](fig13_wheel_pass.png)\n")
    if study.monte_carlo:
        beyond.append(
            f"### Monte Carlo over the plant parameters\n\n{s.monte_carlo_runs} plants, "
            f"every Table I value multiplied by an independent factor from "
            f"U(1 - {s.monte_carlo_spread:g}, 1 + {s.monte_carlo_spread:g}) (seed "
            f"{s.monte_carlo_seed}); each controller designed on the nominal plant; step "
            "0.5 t -> 4 t.  Vectorised paths (pavedesign.batch): the DMPC gain law and the "
            "linear PID loop run for all plants at once; they are exact while u stays "
            "inside 0-24 V (then the valve does not clip, the PID's anti-windup and the "
            "constrained DMPC's QP are inactive); runs that leave the range, and every "
            "MRAC run, are simulated with the controller itself ('full sims').\n"
        )
        beyond.append(
            _md_table(
                [
                    "controller",
                    "full sims",
                    "finite runs",
                    "settled runs",
                    "t_s median (s)",
                    "t_s p95 (s)",
                    "max OS (%)",
                    "max |e_ss| (t)",
                    "u range (V)",
                ],
                [
                    [
                        c,
                        f"{m['full_simulations']:.0f}",
                        f"{m['finite_runs']:.0f}/{m['runs']:.0f}",
                        f"{m['settled_runs']:.0f}",
                        f"{m['settling_median_s']:.1f}",
                        f"{m['settling_p95_s']:.1f}",
                        f"{m['overshoot_max_pct']:.1f}",
                        f"{m['steady_state_error_max_t']:.4f}",
                        f"{m['u_min_V']:.2f} to {m['u_max_V']:.2f}",
                    ]
                    for c, m in study.monte_carlo.items()
                ],
            )
        )
        if study.monte_carlo_batch is not None:
            beyond.append("\n![Monte Carlo](fig14_monte_carlo.png)\n")
    text = f"""# pavedesign reproduce: the paper's Section III on the model

Reyes Ortiz et al., "MRAC and MPC Controllers for Load Application System of the
Accelerated Testing Equipment of Pavements", re-run on the corrected model
`{s.model}` (Table I with the corrections listed by `pavedesign audit`).
Generated by `pavedesign reproduce` in {runtime_s:.1f} s.

## Claims of Section III

{ct}

### Where the model disagrees, and why

{why}

## Controllers

{notes}

## Scenarios (magnitudes: docs/simulation.md)

{scen}

Every run starts in equilibrium at r(0); the plant is stepped by the exact ZOH of Eq. 6
and recorded every {RECORD_DT} s.  Load-sensor noise: {s.noise_std:g} t.

## Metrics (metrics.csv)

{mt}

t_s: 2 % settling time, worst over the events of the scenario, measured from each event
(after a disturbance: into 2 % of the set-point).  OS: overshoot in % of the step.
IAE vs model: against the Table II reference model (t_s = 20 s, rho = 1) driven by the
set-point (the MRAC: against its own model output y_m).  sat.: share of time with u at
a valve limit.  TV(u): total variation of u.  Energy: integral of p Q_S with
Q_S = k_q y + k_c1 p (Eq. 5); "above ideal": minus the energy of a load that followed
r exactly.

## Figures

{fig_md}

## Beyond the paper

{chr(10).join(beyond) if beyond else "(not run)"}
"""
    path = out / "report.md"
    path.write_text(text, encoding="utf-8")
    return path


@dataclass(frozen=True)
class ReproduceSummary:
    """What :func:`reproduce` wrote.

    Attributes
    ----------
    out
        Output directory.
    files
        Every file written.
    claims
        The claim verdicts.
    metrics
        Rows of ``metrics.csv``.
    runtime_s
        Wall-clock time of the whole run.
    """

    out: Path
    files: tuple[Path, ...]
    claims: tuple[Claim, ...]
    metrics: tuple[dict[str, float | str], ...]
    runtime_s: float


def reproduce(
    out: str | Path = "results",
    settings: ReproduceSettings | None = None,
    *,
    progress: bool = True,
) -> ReproduceSummary:
    """Re-run the paper's Section III and write figures, ``metrics.csv`` and ``report.md``.

    Parameters
    ----------
    out
        Output directory (created if missing).
    settings
        What to run (default: everything, Monte Carlo of 100 plants).
    progress
        Show a progress bar.

    Returns
    -------
    ReproduceSummary
    """
    t0 = time.perf_counter()
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SettingsError(f"cannot create output directory {str(out)!r}: {e}") from e
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        study = run_study(settings, progress=progress)
    claims = evaluate_claims(study)
    files = write_figures(study, out)
    rows = metrics_table(study)
    _write_csv(out / "metrics.csv", rows, METRIC_COLUMNS)
    files.append(out / "metrics.csv")
    if study.beyond_metrics:
        brows = [
            {"controller": c, "scenario": s, **{k: float(v) for k, v in m.items()}}
            for (c, s), m in study.beyond_metrics.items()
        ]
        _write_csv(out / "metrics_beyond.csv", brows, tuple(brows[0]))
        files.append(out / "metrics_beyond.csv")
    if study.monte_carlo:
        mrows = [{"controller": c, **m} for c, m in study.monte_carlo.items()]
        _write_csv(out / "monte_carlo.csv", mrows, tuple(mrows[0]))
        files.append(out / "monte_carlo.csv")
    runtime = time.perf_counter() - t0
    files.append(write_report(study, claims, out, runtime))
    return ReproduceSummary(out, tuple(files), tuple(claims), tuple(rows), runtime)
