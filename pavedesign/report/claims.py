"""The claims of the paper, each measured on the model.

Each claim is data: its words, its section, what is measured and the test live in
``templates/claims.toml`` (:func:`pavedesign.report.text.claim_texts`); this module
computes, from a :class:`~pavedesign.report.study.Study`, the numbers those texts name
and the verdict, and :func:`evaluate_claims` fills the texts.  No number is written in
this module's prose: the paper's own figures are the named constants below, every
other number comes from the run or the model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..lti import discretization_diagnostics
from ..metrics import SETTLING_BAND
from .study import CONTROLLERS, FAST_SAMPLING_DT, MRAC_TABLE_II, SCENARIOS, Study
from .text import claim_texts, render_text

__all__ = [
    "Claim",
    "NOT_EXERCISED",
    "NOT_RUN",
    "PAPER_CLOSED_LOOP_SETTLING_S",
    "PAPER_OPEN_LOOP_SETTLING_S",
    "PAPER_VALVE_MAX_V",
    "UNTESTABLE",
    "VERDICTS",
    "evaluate_claim",
    "evaluate_claims",
    "model_modes",
]


#: Paper's figures quoted in Section III.
PAPER_OPEN_LOOP_SETTLING_S = 12.0
PAPER_CLOSED_LOOP_SETTLING_S = 18.0
PAPER_VALVE_MAX_V = 24.0
#: Tolerances of the verdicts: open-loop settling (share of the paper's 12 s), closed-loop
#: settling (s), rise against fall settling (share).
OPEN_LOOP_TOLERANCE = 0.25
CLOSED_LOOP_TOLERANCE_S = 4.5
SYMMETRY_TOLERANCE = 0.15

HOLDS = "holds"
FAILS = "does not hold"
NOT_EXERCISED = "not exercised"
UNTESTABLE = "not testable here"
NOT_RUN = "not run"
#: Every verdict a claim can have.
VERDICTS: tuple[str, ...] = (HOLDS, FAILS, NOT_EXERCISED, UNTESTABLE, NOT_RUN)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, checked on the model (a row of report.md).

    Attributes
    ----------
    id
        Key in ``claims.toml``.
    section
        Where the paper makes it.
    paper
        The paper's words (its numbers filled from the named constants).
    measures
        What this project measures.
    test
        The criterion of the verdict.
    measured
        What the model gives.
    verdict
        One of :data:`VERDICTS`.
    why
        Explanation where the model disagrees (or a note where it agrees).
    values
        The numbers filled into the texts, as written.
    """

    id: str
    section: str
    paper: str
    measures: str
    test: str
    measured: str
    verdict: str
    why: str = ""
    values: dict[str, str] = field(default_factory=dict)

    @property
    def claim(self) -> str:
        """The paper's words."""
        return self.paper

    @property
    def holds(self) -> bool:
        """``True`` only for the verdict ``holds``."""
        return self.verdict == HOLDS


def _f(v: float, fmt: str = "{:.3g}") -> str:
    """A number for the text; ``not settled`` for an infinite settling time."""
    if isinstance(v, float) and math.isinf(v):
        return "not settled"
    return fmt.format(v)


def _join(items: dict[str, str]) -> str:
    return ", ".join(f"{k} {v}" for k, v in items.items())


def model_modes(study: Study) -> dict[str, float]:
    """The modes of the linearised model that the report names.

    Returns
    -------
    dict
        ``pressure_pole`` (the fastest real eigenvalue, 1/s), ``mode_w`` and
        ``mode_zeta`` (natural frequency, rad/s, and damping of the slowest lightly
        damped mode), ``mode_tau_s`` (its time constant ``1/(zeta w)``), ``fast_w`` (the
        fastest lightly damped mode, rad/s).
    """
    lin = study.plant.linearize()
    diag = discretization_diagnostics(lin, FAST_SAMPLING_DT)
    ev = np.linalg.eigvals(lin.A)
    real = ev[np.abs(ev.imag) < 1e-9].real
    modes = sorted(diag.lightly_damped)
    w, z = modes[0] if modes else (math.nan, math.nan)
    return {
        "pressure_pole": float(real.min()),
        "mode_w": float(w),
        "mode_zeta": float(z),
        "mode_tau_s": float(1.0 / (z * w)) if modes else math.nan,
        "fast_w": float(modes[-1][0]) if modes else math.nan,
    }


# --------------------------------------------------------------------------- the claims
# Each function returns (verdict, values); the values fill the claim's texts.
Values = dict[str, str]


def _open_loop(study: Study, common: Values) -> tuple[str, Values]:
    ol = study.open_loop
    ok = (
        abs(ol.settling_time_s - PAPER_OPEN_LOOP_SETTLING_S)
        <= OPEN_LOOP_TOLERANCE * PAPER_OPEN_LOOP_SETTLING_S
    )
    return (HOLDS if ok else FAILS), {
        "slowest_tau_s": _f(ol.slowest_time_constant_s, "{:.1f}"),
        "settling_s": _f(ol.settling_time_s, "{:.1f}"),
        "v0": _f(ol.v0, "{:g}"),
        "v1": _f(ol.v1, "{:g}"),
        "peak_ratio": _f(float(ol.y.max() / ol.final_value), "{:.2f}"),
        "tol_open_loop_pct": _f(OPEN_LOOP_TOLERANCE * 100, "{:g}"),
    }


def _have(study: Study) -> list[str]:
    return [c for c in CONTROLLERS if (c, "step") in study.metrics]


def _model_based(study: Study) -> list[str]:
    return [c for c in _have(study) if c != "pid"]


def _closed_loop(study: Study, common: Values) -> tuple[str, Values]:
    from ..mrac import reference_model

    M = study.metrics
    have = _have(study)
    ts = {c: M[(c, "step")]["settling_time_s"] for c in have}
    os_ = {c: M[(c, "step")]["overshoot_pct"] for c in have}
    band = SETTLING_BAND * 100
    crit = {
        c: os_[c] <= band and abs(ts[c] - PAPER_CLOSED_LOOP_SETTLING_S) <= CLOSED_LOOP_TOLERANCE_S
        for c in have
    }
    ok = all(crit[c] for c in _model_based(study))
    from ..defaults import default_parameters

    ref = reference_model()
    ref_ts = ref.settling_time(SETTLING_BAND)

    d = default_parameters("dmpc")
    return (HOLDS if ok else FAILS), {
        "per_controller": "; ".join(
            f"{c}: {_f(ts[c], '{:.1f} s')}, overshoot {os_[c]:.1f} %" for c in have
        ),
        "tol_closed_loop_s": _f(CLOSED_LOOP_TOLERANCE_S, "{:g}"),
        "ref_ts": _f(ref.t_s, "{:g}"),
        "ref_rho": _f(ref.rho, "{:g}"),
        "ref_settling_s": _f(ref_ts, "{:.1f}"),
        "N": str(int(d["N"])),
        "a": _f(float(d["a"]), "{:g}"),
        "Np": str(int(d["Np"])),
        "dt_dmpc": _f(float(d["dt"]), "{:g}"),
        "r_w": _f(float(d["r_w"]), "{:g}"),
        "dmpc_ts": _f(ts.get("dmpc", math.nan), "{:.1f}"),
    }


def _symmetric(study: Study, common: Values) -> tuple[str, Values]:
    ev = study.event_settling
    sym, ok = [], True
    for c in _have(study):
        up_down = ev.get((c, "block"), [])
        if len(up_down) == 2 and all(math.isfinite(v) for v in up_down):
            ratio = up_down[1] / up_down[0] if up_down[0] > 0 else math.inf
            sym.append(f"{c}: rise {up_down[0]:.1f} s, fall {up_down[1]:.1f} s")
            ok &= abs(ratio - 1.0) <= SYMMETRY_TOLERANCE
        else:
            sym.append(f"{c}: not settled")
            ok = False
    vals = {"per_controller": "; ".join(sym), "tol_sym_pct": _f(SYMMETRY_TOLERANCE * 100, "{:g}")}
    vals.update(_mrac_undershoot(study))
    return (HOLDS if ok else FAILS), vals


def _mrac_undershoot(study: Study) -> Values:
    """Where and why the MRAC undershoots on the block's falling edge."""
    res = study.results.get(("mrac", "block"))
    keys = ("mrac_min_t", "r_low", "mrac_under_t", "mrac_min_after_s", "theta1_fall",
            "u_before", "u_after", "ym_after", "u_min_after")  # fmt: skip
    fall = np.flatnonzero(np.diff(res.r) < 0) if res is not None else np.array([])
    if res is None or not fall.size or "theta_1" not in res.telemetry:
        return dict.fromkeys(keys, "n/a")
    k0 = int(fall[0]) + 1
    i = k0 + int(np.argmin(res.y[k0:]))
    r_low = float(res.r[k0])
    ym = res.y_model
    return {
        "mrac_min_t": f"{float(res.y[i]):.3f}",
        "r_low": f"{r_low:g}",
        "mrac_under_t": f"{r_low - float(res.y[i]):.3f}",
        "mrac_min_after_s": f"{float(res.t[i] - res.t[k0]):.2f}",
        "theta1_fall": f"{float(res.telemetry['theta_1'][k0]):.3f}",
        "u_before": f"{float(res.u[k0 - 1]):.2f}",
        "u_after": f"{float(res.u[k0]):.2f}",
        "ym_after": f"{float(ym[k0]):.2f}" if ym is not None else "n/a",
        "u_min_after": f"{float(np.min(res.u[k0:])):.2f}",
    }


def _control_signal(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    rows = [(c, s) for c in _model_based(study) for s in SCENARIOS if (c, s) in M]
    umax = max(M[k]["u_max_V"] for k in rows)
    umin = min(M[k]["u_min_V"] for k in rows)
    lo, hi = study.plant.valve_range
    return (HOLDS if (umax <= hi and umin >= lo) else FAILS), {
        "umin": f"{umin:.2f}",
        "umax": f"{umax:.2f}",
        "pid_umin": f"{min(M[('pid', s)]['u_min_V'] for s in SCENARIOS):.2f}",
        "pid_umax": f"{max(M[('pid', s)]['u_max_V'] for s in SCENARIOS):.2f}",
    }


def _valve_opening(study: Study, common: Values) -> tuple[str, Values]:
    lo, hi = study.plant.valve_range
    per, ok = [], True
    for c in _have(study):
        res = study.results[(c, "step")]
        u = np.asarray(res.u, float)
        jump = float(np.max(np.abs(np.diff(u)))) if u.size > 1 else 0.0
        m = study.metrics[(c, "step")]
        per.append(
            f"{c}: {m['u_min_V']:.2f}-{m['u_max_V']:.2f} V, TV {m['u_total_variation_V']:.2f} V, "
            f"largest change {jump:.2f} V"
        )
        if c != "pid":
            ok &= lo <= m["u_min_V"] and m["u_max_V"] <= hi and jump <= (hi - lo) / 2
    return (HOLDS if ok else FAILS), {"per_controller": "; ".join(per)}


def _mpc_no_peaks(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    band = SETTLING_BAND * 100
    rows = {
        (c, s): M[(c, s)]["overshoot_pct"]
        for c in _have(study)
        if c.startswith("dmpc")
        for s in ("step", "block")
        if (c, s) in M
    }
    ok = bool(rows) and all(v <= band for v in rows.values())
    return (HOLDS if ok else FAILS), {
        "per_controller": ", ".join(f"{c} {s} {v:.2f} %" for (c, s), v in rows.items())
    }


def _disturbance(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    dist = {c: M[(c, "disturbance")]["iae"] for c in _have(study) if (c, "disturbance") in M}
    best = min(dist, key=dist.__getitem__)
    return (HOLDS if best.startswith("dmpc") else FAILS), {
        "per_controller": _join({c: f"{v:.3f}" for c, v in dist.items()})
    }


def _efficiency(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    tot = {c: sum(M[(c, s)]["iae"] for s in SCENARIOS) for c in _have(study)}
    ok = all(tot[c] < tot["pid"] for c in _model_based(study))
    return (HOLDS if ok else FAILS), {
        "per_controller": _join({c: f"{v:.2f}" for c, v in tot.items()})
    }


def _mrac_smooth(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    have = _have(study)
    tv = {c: M[(c, "step")]["u_total_variation_V"] + M[(c, "block")]["u_total_variation_V"]
          for c in have}  # fmt: skip
    em = {c: M[(c, "step")]["iae_model"] for c in have}
    ok = min(tv, key=tv.__getitem__) == "mrac" and min(em, key=em.__getitem__) == "mrac"
    return (HOLDS if ok else FAILS), {
        "tv": _join({c: f"{v:.2f}" for c, v in tv.items()}),
        "em": _join({c: f"{v:.3f}" for c, v in em.items()}),
    }


def _error_peak(study: Study, common: Values) -> tuple[str, Values]:
    R = study.results
    mr = R.get(("mrac", "step"))
    if mr is None or mr.y_model is None:
        return NOT_RUN, {"e_m": "n/a", "peaks": "n/a"}
    e_m = float(np.max(np.abs(mr.y - mr.y_model)))
    peaks = {c: float(np.max(np.abs(R[(c, "step")].error))) for c in _have(study) if c != "mrac"}
    return (HOLDS if all(e_m < v for v in peaks.values()) else FAILS), {
        "e_m": f"{e_m:.3f}",
        "peaks": ", ".join(f"{c} {v:.3f} t" for c, v in peaks.items()),
    }


def _mrac_table_ii(study: Study, common: Values) -> tuple[str, Values]:
    from ..defaults import default_parameters
    from ..mrac import TABLE_II_RATES

    p = default_parameters("mrac")
    vals = {
        "g1_paper": f"{TABLE_II_RATES[0]:g}",
        "g2_paper": f"{TABLE_II_RATES[1]:g}",
        "g1_used": f"{float(p['gamma_1']):g}",
        "g2_used": f"{float(p['gamma_2']):g}",
        "g0_used": f"{float(p['gamma_0']):g}",
        "gain_ratio": f"{TABLE_II_RATES[0] / float(p['gamma_1']):.0f}",
    }
    S, SM = study.side, study.side_metrics
    used = study.metrics.get(("mrac", "step"))
    if (MRAC_TABLE_II, "step") not in S or used is None:
        keys = ("t2_ymin", "t2_ymax", "t2_sat", "t2_settles", "t2b_ymin", "t2b_ymax",
                "t2b_sat", "used_settles", "used_sat")  # fmt: skip
        return NOT_RUN, {**vals, **dict.fromkeys(keys, "n/a")}
    s, m = S[(MRAC_TABLE_II, "step")], SM[(MRAC_TABLE_II, "step")]
    b, mb = S[(MRAC_TABLE_II, "block")], SM[(MRAC_TABLE_II, "block")]

    def settles(row: dict[str, float]) -> str:
        t_s = row["settling_time_s"]
        return f"settles in {t_s:.1f} s" if math.isfinite(t_s) else "does not settle"

    ok = math.isfinite(m["settling_time_s"]) and m["saturated_pct"] < 50.0
    vals.update(
        t2_ymin=f"{float(s.y.min()):.1f}",
        t2_ymax=f"{float(s.y.max()):.1f}",
        t2_sat=f"{m['saturated_pct']:.1f}",
        t2_settles=settles(m),
        t2b_ymin=f"{float(b.y.min()):.1f}",
        t2b_ymax=f"{float(b.y.max()):.1f}",
        t2b_sat=f"{mb['saturated_pct']:.1f}",
        used_settles=settles(used),
        used_sat=f"{used['saturated_pct']:.1f}",
    )
    return (HOLDS if ok else FAILS), vals


def _power(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    have = _have(study)
    tot = {c: sum(M[(c, s)]["energy_kJ"] for s in SCENARIOS) for c in have}
    en = {c: sum(M[(c, s)]["energy_excess_kJ"] for s in SCENARIOS) for c in have}
    ok = all(tot[c] < tot["pid"] for c in _model_based(study))
    vals = {
        "tot": _join({c: f"{tot[c] / 1e3:.2f}" for c in have}),
        "excess": _join({c: f"{en[c]:+.1f}" for c in have}),
    }
    vals.update(_flows(study))
    step = M.get(("dmpc", "step"))
    vals["step_mj"] = f"{step['energy_kJ'] / 1e3:.0f}" if step else "n/a"
    return (HOLDS if ok else FAILS), vals


def _flows(study: Study) -> Values:
    """The model's flows at the step's target load: Q_S, the pump flow and the travel."""
    plant = study.plant
    P = plant.params
    r = _step_target()
    x = plant.steady_state(plant.voltage_for_load(r))
    names = plant.state_names
    q_s = P["k_q"] * x[names.index("y")] + P["k_c1"] * x[names.index("p")]
    return {
        "q_s_lps": f"{q_s * 1e3:.0f}",
        "q_b_lps": f"{P['Q_B'] * 1e3:.2f}",
        "q_ratio": f"{q_s / P['Q_B']:.0f}",
        "x_travel_m": f"{x[names.index('x')]:.1f}",
    }


#: Offset-free criterion of the output-feedback DMPC (share of the set-point): the mean
#: load over the last 5 s of the step within 0.1 % of it (issue 15).
OFFSET_FREE_TOLERANCE = 1e-3
#: The window of that mean (s): the steady-state error of :mod:`pavedesign.metrics`.
OFFSET_FREE_WINDOW_S = 5.0


def _full_state(study: Study, common: Values) -> tuple[str, Values]:
    from ..defaults import default_design, default_parameters
    from ..estimation import PRESSURE_FULL_SCALE, SENSOR_ACCURACY

    design = default_design(study.plant)
    n = len(study.plant.state_names)
    K = np.asarray(design.Kx, float).ravel()
    nonzero = int(np.sum(np.abs(K[:n]) > 1e-12))
    r = _step_target()
    lo, hi = study.plant.valve_range
    values = {
        "n_states": str(n),
        "nonzero": str(nonzero),
        "tol_sse_pct": f"{OFFSET_FREE_TOLERANCE * 100:g}",
        "window_s": f"{OFFSET_FREE_WINDOW_S:g}",
        "sensor_pct": f"{SENSOR_ACCURACY * 100:g}",
        "full_scale_mpa": f"{PRESSURE_FULL_SCALE / 1e6:g}",
        "q": f"{float(default_parameters('dmpc_observer')['process_noise']):g}",
        "iae_obs": "n/a",
        "iae_full": "n/a",
        "sse_obs_pct": "n/a",
        "u_range": "n/a",
        "mc_text": "no Monte Carlo run",
    }
    obs, full = study.metrics.get(("dmpc_observer", "step")), study.metrics.get(("dmpc", "step"))
    if obs is None or full is None:
        return NOT_RUN, values
    sse = abs(float(obs["steady_state_error"])) / r
    values.update(
        iae_obs=_f(obs["iae"], "{:.3f}"),
        iae_full=_f(full["iae"], "{:.3f}"),
        sse_obs_pct=_f(sse * 100, "{:.2g}"),
        u_range=f"{float(obs['u_min_V']):.2f}-{float(obs['u_max_V']):.2f} V",
    )
    ok = sse <= OFFSET_FREE_TOLERANCE and lo <= obs["u_min_V"] and obs["u_max_V"] <= hi
    mc_o, mc_f = study.monte_carlo.get("dmpc_observer"), study.monte_carlo.get("dmpc")
    if mc_o is not None and mc_f is not None:
        runs = int(mc_o["runs"])
        mc_ok = (
            mc_o["finite_runs"] == runs
            and mc_o["settled_runs"] == runs
            and mc_o["steady_state_error_max_t"] <= OFFSET_FREE_TOLERANCE * r
            and lo <= mc_o["u_min_V"]
            and mc_o["u_max_V"] <= hi
        )
        ok = ok and mc_ok
        values["mc_text"] = (
            f"on the {runs} perturbed plants it settles on {int(mc_o['settled_runs'])}, "
            f"steady-state error at most {mc_o['steady_state_error_max_t']:.2g} t, t_s p95 "
            f"{mc_o['settling_p95_s']:.2f} s and overshoot up to "
            f"{mc_o['overshoot_max_pct']:.1f} % against {mc_f['settling_p95_s']:.2f} s and "
            f"{mc_f['overshoot_max_pct']:.1f} % with the full state"
        )
    return (FAILS if ok else HOLDS), values


def _laguerre_cost(study: Study, common: Values) -> tuple[str, Values]:
    from ..defaults import default_parameters

    d = default_parameters("dmpc")
    N, Np = int(d["N"]), int(d["Np"])
    return (HOLDS if N < Np else FAILS), {
        "N": str(N),
        "Np": str(Np),
        "ratio": f"{Np / N:.0f}",
        "hratio": f"{(Np / N) ** 2:.0f}",
    }


def _mrac_heavy_vehicle(study: Study, common: Values) -> tuple[str, Values]:
    B = study.beyond_metrics
    if not B:
        return NOT_RUN, {"per_controller": "wheel passes not run"}
    rms = {c: m["rms_error"] for (c, _), m in B.items()}
    best = min(rms, key=rms.__getitem__)
    per = "; ".join(
        f"{c}: RMS {m['rms_error']:.3f} t, peak {m['peak_error']:.3f} t" for (c, _), m in B.items()
    )
    return (HOLDS if best == "mrac" else FAILS), {"per_controller": per}


def _mrac_plc(study: Study, common: Values) -> tuple[str, Values]:
    return UNTESTABLE, {}


def _adaptive_robust(study: Study, common: Values) -> tuple[str, Values]:
    MC = study.monte_carlo
    if not MC:
        return NOT_RUN, {"per_controller": "Monte Carlo not run"}
    per = "; ".join(
        f"{c}: settled {m['settled_runs']:.0f} of {m['runs']:.0f}, t_s p95 "
        f"{m['settling_p95_s']:.1f} s" for c, m in MC.items()
    )  # fmt: skip
    m = MC.get("mrac")
    ok = m is not None and m["settled_runs"] == m["runs"]
    return (HOLDS if ok else FAILS), {"per_controller": per}


def _qp_every_sample(study: Study, common: Values) -> tuple[str, Values]:
    from .constraints import paper_design_difference

    M = study.metrics
    _, calls, samples = paper_design_difference(study.results, SCENARIOS)
    failures = int(sum(M[("dmpc_constrained", s)]["qp_failures"] for s in SCENARIOS
                       if ("dmpc_constrained", s) in M))  # fmt: skip
    vals = {"calls": str(calls), "samples": str(samples), "failures": str(failures)}
    cs = study.constraints
    fast_calls = 0
    if cs is not None and "dmpc_fast_constrained" in cs.metrics:
        c = cs.metrics["dmpc_fast_constrained"]
        fast_calls = int(c["qp_solver_calls"])
        vals.update(
            dt_fast=f"{cs.design.dt:g}",
            fast_calls=str(fast_calls),
            fast_samples=f"{c['samples']:.0f}",
            fast_failures=f"{c['qp_failures']:.0f}",
        )
        fast_failures = int(c["qp_failures"])
    else:
        vals.update(dt_fast="n/a", fast_calls="n/a", fast_samples="n/a", fast_failures="n/a")
        fast_failures = 0
    if calls == 0:  # the claim's subject, the paper's design, never solved a QP
        return NOT_EXERCISED, vals
    return (HOLDS if failures + fast_failures == 0 else FAILS), vals


_EVALUATORS: dict[str, Callable[[Study, Values], tuple[str, Values]]] = {
    "open_loop": _open_loop,
    "closed_loop_settling": _closed_loop,
    "symmetric": _symmetric,
    "control_signal": _control_signal,
    "valve_opening": _valve_opening,
    "mpc_no_peaks": _mpc_no_peaks,
    "disturbance": _disturbance,
    "efficiency": _efficiency,
    "mrac_smooth": _mrac_smooth,
    "error_peak": _error_peak,
    "mrac_table_ii": _mrac_table_ii,
    "power": _power,
    "full_state": _full_state,
    "laguerre_cost": _laguerre_cost,
    "mrac_heavy_vehicle": _mrac_heavy_vehicle,
    "mrac_plc": _mrac_plc,
    "adaptive_robust": _adaptive_robust,
    "qp_every_sample": _qp_every_sample,
}


def _step_target() -> float:
    """The load the paper's step scenario ends at (t)."""
    from ..scenarios import paper_scenarios

    sc = paper_scenarios()["step"]
    return float(sc.reference(np.array([sc.duration_s]))[0])


def common_values(study: Study) -> Values:
    """The values every claim text may use: the paper's figures, the model's modes, the
    valve range, the step's target and the settling band."""
    modes = model_modes(study)
    lo, hi = study.plant.valve_range
    r = _step_target()
    from ..defaults import default_parameters

    pid = default_parameters("pid")
    return {
        "paper_open_loop_s": f"{PAPER_OPEN_LOOP_SETTLING_S:g}",
        "paper_closed_loop_s": f"{PAPER_CLOSED_LOOP_SETTLING_S:g}",
        "paper_u_max": f"{PAPER_VALVE_MAX_V:g}",
        "pressure_pole": f"{modes['pressure_pole']:.0f}",
        "mode_w": f"{modes['mode_w']:.1f}",
        "mode_zeta": f"{modes['mode_zeta']:.2g}",
        "mode_tau_s": f"{modes['mode_tau_s']:.1f}",
        "band_pct": f"{SETTLING_BAND * 100:g}",
        "u_lo": f"{lo:g}",
        "u_hi": f"{hi:g}",
        "r_step": f"{r:g}",
        "v_step": f"{study.plant.voltage_for_load(r):.2f}",
        "pid_kp": f"{float(pid['Kp']):g}",
        "dt_dmpc": f"{float(default_parameters('dmpc')['dt']):g}",
    }


def evaluate_claim(study: Study, cid: str, common: Values | None = None) -> Claim:
    """The claim ``cid`` of ``claims.toml``, measured on ``study`` and its texts filled.

    Raises
    ------
    SettingsError
        For an unknown ``cid``, or when the claim's text names a value its evaluator
        does not give.
    """
    from ..errors import SettingsError

    texts = claim_texts()
    if cid not in texts or cid not in _EVALUATORS:
        raise SettingsError(f"claim {cid!r} is unknown; choose from {list(texts)}")
    common = common_values(study) if common is None else common
    verdict, vals = _EVALUATORS[cid](study, common)
    values = {**common, **vals}
    text = texts[cid]

    def fill(key: str) -> str:
        return render_text(text[key], values, f"claims.toml [{cid}].{key}")

    return Claim(
        cid,
        fill("section"),
        fill("paper"),
        fill("measures"),
        fill("test"),
        fill("measured"),
        verdict,
        fill("why"),
        values,
    )


def evaluate_claims(study: Study) -> list[Claim]:
    """The claims of ``claims.toml`` in order (:func:`evaluate_claim`)."""
    common = common_values(study)
    return [evaluate_claim(study, cid, common) for cid in claim_texts()]
