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
from ..metrics import RECORD_DT, SETTLING_BAND, overshoot_pct, steady_state_error
from ..sim import SimResult
from .study import CONTROLLERS, FAST_SAMPLING_DT, MRAC_TABLE_II, SCENARIOS, Study
from .text import claim_texts, render_text

__all__ = [
    "Claim",
    "NOT_EXERCISED",
    "NOT_RUN",
    "PAPER_CLOSED_LOOP_SETTLING_S",
    "PAPER_OPEN_LOOP_SETTLING_S",
    "PAPER_VALVE_MAX_V",
    "BEYOND_THE_PAPER",
    "UNTESTABLE",
    "VERDICTS",
    "evaluate_claim",
    "evaluate_claims",
    "model_modes",
    "mrac_fall",
    "tally",
    "tally_text",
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
    three = [c for c in ("pid", "mrac", "dmpc") if c in crit]
    ok = bool(three) and all(crit[c] for c in three)
    from ..defaults import default_parameters

    ref = reference_model()
    ref_ts = ref.settling_time(SETTLING_BAND)

    d = default_parameters("dmpc")
    return (HOLDS if ok else FAILS), {
        "per_controller": "; ".join(
            f"{c}: {_f(ts[c], '{:.1f} s')}, overshoot {os_[c]:.2g} %" for c in have
        ),
        "passing": ", ".join(c for c in have if crit[c]) or "none",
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
    vals.update(mrac_fall(study.results.get(("mrac", "block"))))
    return (HOLDS if ok else FAILS), vals


#: The values of :func:`mrac_fall`.
_FALL_KEYS = ("mrac_min_t", "r_low", "mrac_under_t", "mrac_min_after_s", "theta1_fall",
              "u_before", "u_after", "ym_after", "u_min_after", "side_end", "side_from_s",
              "side_pct", "e_end", "sse", "regressor", "y0", "dtheta1", "theta0_fall",
              "theta0_peak", "theta0_peak_after_s", "theta0_end", "theta2_fall",
              "theta2_end")  # fmt: skip


def mrac_fall(res: SimResult | None) -> Values:
    """What the MRAC does after the block's falling edge, computed from its run.

    The undershoot (where, how deep, the voltage step), the side of y_m the load ends
    on and since when, the final error, and how far each adapted parameter moved
    (``theta_1`` is frozen when its regressor ``r - y_0`` is zero).  Every value is
    ``"n/a"`` for a run without a falling edge or without the MRAC's telemetry.
    """
    fall = np.flatnonzero(np.diff(res.r) < 0) if res is not None else np.array([])
    if res is None or not fall.size or "theta_1" not in res.telemetry or res.y_model is None:
        return dict.fromkeys(_FALL_KEYS, "n/a")
    k0 = int(fall[0]) + 1
    i = k0 + int(np.argmin(res.y[k0:]))
    r_low = float(res.r[k0])
    ym = res.y_model
    tel = {k: np.asarray(res.telemetry[k], float) for k in ("theta_0", "theta_1", "theta_2")}
    d = (res.y - ym)[k0:]
    above = bool(d[-1] > 0)
    other = np.flatnonzero((d > 0) != above)  # samples on the other side of y_m
    j = int(other[-1]) + 1 if other.size else 0
    th0 = tel["theta_0"][k0:]
    ipk = int(np.argmax(np.abs(th0 - th0[0])))
    y0 = float(res.y[0])
    out = {
        "side_end": "above" if above else "below",
        "side_from_s": f"{float(res.t[k0 + j] - res.t[k0]):.1f}",
        "side_pct": f"{100.0 * float(np.mean((d > 0) == above)):.0f}",
        "e_end": f"{float(d[-1]):+.3f}",
        "sse": f"{steady_state_error(res.t, res.r - res.y):+.3f}",
        "regressor": f"{r_low - y0:.2f}",
        "y0": f"{y0:g}",
        "dtheta1": f"{float(np.max(np.abs(tel['theta_1'][k0:] - tel['theta_1'][k0]))):.2g}",
        "theta0_fall": f"{float(th0[0]):.2f}",
        "theta0_peak": f"{float(th0[ipk]):.2f}",
        "theta0_peak_after_s": f"{float(res.t[k0 + ipk] - res.t[k0]):.1f}",
        "theta0_end": f"{float(th0[-1]):.2f}",
        "theta2_fall": f"{float(tel['theta_2'][k0]):.4f}",
        "theta2_end": f"{float(tel['theta_2'][-1]):.4f}",
    }
    return out | {
        "mrac_min_t": f"{float(res.y[i]):.3f}",
        "r_low": f"{r_low:g}",
        "mrac_under_t": f"{r_low - float(res.y[i]):.3f}",
        "mrac_min_after_s": f"{float(res.t[i] - res.t[k0]):.2f}",
        "theta1_fall": f"{float(res.telemetry['theta_1'][k0]):.3f}",
        "u_before": f"{float(res.u[k0 - 1]):.2f}",
        "u_after": f"{float(res.u[k0]):.2f}",
        "ym_after": f"{float(ym[k0]):.2f}",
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


def _overshoot_events(res: SimResult, stride: int = 1) -> float:
    """Largest overshoot (%) over the set-point steps of a run, read every ``stride``-th
    recorded sample (``stride = record_substeps(dt)``: the controller's own samples)."""
    from ..metrics import detect_events

    t, y = res.t[::stride], res.y[::stride]
    over = [
        overshoot_pct(y[(t >= ev.t0) & (t <= ev.t1)], y_final=ev.r_after, y_initial=ev.r_before)
        for ev in detect_events(res.t, res.r, res.d)
        if ev.kind == "reference"
    ]
    return max(over) if over else math.nan


def _mpc_no_peaks(study: Study, common: Values) -> tuple[str, Values]:
    from ..metrics import record_substeps

    M = study.metrics
    band = SETTLING_BAND * 100
    keys = [(c, s) for c in _have(study) if c.startswith("dmpc") for s in ("step", "block")
            if (c, s) in M]  # fmt: skip
    rows = {k: M[k]["overshoot_pct"] for k in keys}
    on_dt = {
        k: _overshoot_events(study.results[k], record_substeps(float(study.results[k].dt)))
        for k in keys
    }
    ok = bool(rows) and all(v <= band for v in rows.values())
    worst, worst_dt = max(rows.values(), default=math.nan), max(on_dt.values(), default=math.nan)
    return (HOLDS if ok else FAILS), {
        "per_controller": ", ".join(f"{c} {s} {v:.2f} %" for (c, s), v in rows.items()),
        "per_controller_dt": ", ".join(f"{c} {s} {v:.2f} %" for (c, s), v in on_dt.items()),
        "margin_pts": f"{abs(worst - band):.2f}",
        "os_max": f"{worst:.2f}",
        "os_max_dt": f"{worst_dt:.2f}",
        "dt_verdict": "inside" if worst_dt <= band else "outside",
    }


def _control_difference(study: Study, common: Values) -> tuple[str, Values]:
    R = study.results
    lo_v, hi_v = (study.plant.voltage_for_load(x) for x in (0.5, _step_target()))
    tol = SETTLING_BAND * abs(hi_v - lo_v)
    per, ok = [], True
    for s in ("step", "block"):
        if ("mrac", s) not in R or ("pid", s) not in R:
            return NOT_RUN, {"per_scenario": "not run"}
        a, b = R[("mrac", s)], R[("pid", s)]
        du = np.abs(np.asarray(a.u, float) - np.asarray(b.u, float))
        k = int(np.argmax(du))
        M = study.metrics
        per.append(
            f"{s}: largest |u_mrac - u_pid| {du[k]:.2f} V at {a.t[k]:.1f} s, "
            f"TV(u) mrac {M[('mrac', s)]['u_total_variation_V']:.2f} V, pid "
            f"{M[('pid', s)]['u_total_variation_V']:.2f} V"
        )
        ok &= bool(du[k] > tol)
    return (HOLDS if ok else FAILS), {"per_scenario": "; ".join(per)}


def _disturbance(study: Study, common: Values) -> tuple[str, Values]:
    M = study.metrics
    dist = {c: M[(c, "disturbance")]["iae"] for c in _have(study) if (c, "disturbance") in M}
    best = min(dist, key=dist.__getitem__)
    return (HOLDS if best.startswith("dmpc") else FAILS), {
        "per_controller": _join({c: f"{v:.3f}" for c, v in dist.items()})
    }


def _oil_volume(study: Study, common: Values) -> tuple[str, Values]:
    from ..scenarios import paper_scenarios

    mag = paper_scenarios()["disturbance"].magnitudes
    return NOT_EXERCISED, {
        "dq_lps": f"{mag['dQ_B_m3_s'] * 1e3:g}",
        "t_pump_s": f"{mag['t_pump_s']:g}",
        "force_n": f"{mag['F_d_N']:g}",
        "t_force_s": f"{mag['t_force_s']:g}",
        "spread_pct": f"{study.settings.monte_carlo_spread * 100:g}",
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
    ok = min(tv, key=tv.__getitem__) == "mrac"
    em = {s: M[("mrac", s)]["iae_model"] if ("mrac", s) in M else math.nan
          for s in ("step", "block")}  # fmt: skip
    return (HOLDS if ok else FAILS), {
        "tv": _join({c: f"{v:.2f}" for c, v in tv.items()}),
        "em_step": f"{em['step']:.3f}",
        "em_block": f"{em['block']:.3f}",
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
    dist = {c: M[(c, "disturbance")]["energy_excess_kJ"] for c in have}
    ok = all(dist[c] < dist["pid"] for c in _model_based(study))
    vals = {
        "tot": _join({c: f"{tot[c] / 1e3:.2f}" for c in have}),
        "excess": _join({c: f"{en[c]:+.1f}" for c in have}),
        "excess_dist": _join({c: f"{dist[c]:+.1f}" for c in have}),
        "pid_excess": f"{en['pid']:+.0f}",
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
        "sse_margin": "n/a",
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
    worst = sse * r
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
        worst = max(worst, float(mc_o["steady_state_error_max_t"]))
        values["mc_text"] = (
            f"on the {runs} perturbed plants it settles on {int(mc_o['settled_runs'])}, "
            f"steady-state error at most {mc_o['steady_state_error_max_t']:.2g} t, t_s p95 "
            f"{mc_o['settling_p95_s']:.2f} s and overshoot up to "
            f"{mc_o['overshoot_max_pct']:.1f} % against {mc_f['settling_p95_s']:.2f} s and "
            f"{mc_f['overshoot_max_pct']:.1f} % with the full state"
        )
    values["sse_margin"] = (
        f"{worst:.2g} t against the {OFFSET_FREE_TOLERANCE * r:.2g} t allowed, "
        f"{OFFSET_FREE_TOLERANCE * r / worst:.0f} times inside"
        if worst > 0
        else f"0 t against the {OFFSET_FREE_TOLERANCE * r:.2g} t allowed"
    )
    return (FAILS if ok else HOLDS), values


def _math_development(study: Study, common: Values) -> tuple[str, Values]:
    from ..defaults import default_design
    from ..mrac import DEFAULT_GAMMA

    d = default_design(study.plant)
    return UNTESTABLE, {
        "n_lag": str(d.A_l.shape[0]),
        "N": str(d.Omega.shape[0]),
        "n_aug": str(d.Ae.shape[0]),
        "Np": str(int(d.Np)),
        "n_theta": str(len(DEFAULT_GAMMA)),
    }


def _mrac_open_loop(study: Study, common: Values) -> tuple[str, Values]:
    from ..mrac import fit_second_order, reference_model

    fit = fit_second_order(study.plant, dt=RECORD_DT)  # on the record grid of every metric
    ref = reference_model()
    m = study.metrics.get(("mrac", "step"))
    return UNTESTABLE, {
        "r2": f"{fit.r_squared:.2f}",
        "w_n": f"{fit.w_n:.1f}",
        "zeta": f"{fit.zeta:.2g}",
        "ref_ts": f"{ref.t_s:g}",
        "ref_rho": f"{ref.rho:g}",
        "mrac_ts": _f(m["settling_time_s"], "{:.1f} s") if m else "n/a",
    }


def _mrac_low_error(study: Study, common: Values) -> tuple[str, Values]:
    from ..metrics import rms_error

    R = study.results
    vals: Values = {}
    ok = True
    for s in ("step", "block"):
        rms = {}
        for c in _have(study):
            if (c, s) not in R:
                continue
            res = R[(c, s)]
            ref = res.y_model if c == "mrac" and res.y_model is not None else res.r
            rms[c] = rms_error(res.t, res.y - ref)
        ok &= bool(rms) and min(rms, key=rms.__getitem__) == "mrac"
        vals[f"rms_{s}"] = _join({c: f"{v:.3f}" for c, v in rms.items()})
    blk = R.get(("mrac", "block"))
    if blk is not None and blk.y_model is not None:
        k0 = int(np.flatnonzero(np.diff(blk.r) < 0)[0]) + 1
        e = np.abs(blk.y - blk.y_model)[k0:]
        level = SETTLING_BAND * abs(float(blk.r[0]) - float(np.max(blk.r)))
        vals["e_hold"] = f"{level:.2g}"
        vals["hold_s"] = f"{float(np.sum(e > level)) * float(blk.t[1] - blk.t[0]):.0f}"
    else:
        vals.update(e_hold="n/a", hold_s="n/a")
    return (HOLDS if ok else FAILS), vals


def _feasibility(study: Study, common: Values) -> tuple[str, Values]:
    M, MC = study.metrics, study.monte_carlo
    lo, hi = study.plant.valve_range
    per, ok = [], True
    for c in ("dmpc", "mrac"):
        rows = [M[(c, s)] for s in SCENARIOS if (c, s) in M]
        unsettled = [s for s in SCENARIOS if (c, s) in M and not M[(c, s)]["settled"]]
        inside = all(lo <= m["u_min_V"] and m["u_max_V"] <= hi for m in rows)
        mc = MC.get(c)
        mc_txt = (f", settled on {mc['settled_runs']:.0f} of {mc['runs']:.0f} plants"
                  if mc else "")  # fmt: skip
        mc_ok = mc is None or mc["settled_runs"] == mc["runs"]
        state = f"not settled in {', '.join(unsettled)}" if unsettled else "settled everywhere"
        per.append(f"{c}: {state}, u {'inside' if inside else 'outside'} {lo:g}-{hi:g} V{mc_txt}")
        ok &= not unsettled and inside and mc_ok
    return (HOLDS if ok else FAILS), {"per_controller": "; ".join(per)}


def _laguerre_cost(study: Study, common: Values) -> tuple[str, Values]:
    from ..defaults import default_design
    from ..dmpc import classical_dmpc

    d = default_design(study.plant)
    N, Np, r_w = int(d.Omega.shape[0]), int(d.Np), float(d.r_w_i[0])

    def rho(Nc: int) -> float:
        K = classical_dmpc(d.Ae, d.Be, d.Ce, Nc=Nc, Np=Np, r_w=r_w).K
        return float(np.max(np.abs(np.linalg.eigvals(d.Ae - d.Be @ K))))

    rho_lag, rho_cls, rho_full = d.spectral_radius, rho(N), rho(Np)
    reach = next((nc for nc in range(N, Np + 1) if rho(nc) <= rho_lag), None)
    return (HOLDS if rho_cls > rho_lag else FAILS), {
        "N": str(N),
        "Np": str(Np),
        "ratio": f"{Np / N:.0f}",
        "hratio": f"{(Np / N) ** 2:.0f}",
        "rho_lag": f"{rho_lag:.4f}",
        "rho_cls": f"{rho_cls:.4f}",
        "rho_full": f"{rho_full:.4f}",
        "reach": f"from Nc = {reach}" if reach is not None else f"at no Nc up to {Np}",
        "cls_word": "slower" if rho_cls > rho_lag else "at least as fast",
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
    if calls + fast_calls == 0:  # no QP ran anywhere: nothing to judge
        return NOT_EXERCISED, vals
    return (HOLDS if failures + fast_failures == 0 else FAILS), vals


_EVALUATORS: dict[str, Callable[[Study, Values], tuple[str, Values]]] = {
    "open_loop": _open_loop,
    "closed_loop_settling": _closed_loop,
    "symmetric": _symmetric,
    "control_signal": _control_signal,
    "valve_opening": _valve_opening,
    "control_difference": _control_difference,
    "mpc_no_peaks": _mpc_no_peaks,
    "disturbance": _disturbance,
    "oil_volume": _oil_volume,
    "efficiency": _efficiency,
    "mrac_smooth": _mrac_smooth,
    "error_peak": _error_peak,
    "mrac_table_ii": _mrac_table_ii,
    "power": _power,
    "full_state": _full_state,
    "math_development": _math_development,
    "mrac_open_loop": _mrac_open_loop,
    "mrac_low_error": _mrac_low_error,
    "feasibility": _feasibility,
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
        "pid_assumed": (
            f"The PID is an assumed one (MIGO tuning, Kp = {float(pid['Kp']):g} V/t): the "
            "paper's gains are unknown, so every comparison with it is with this PID."
        ),
        "record_dt": f"{RECORD_DT:g}",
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


#: The section of a row that is no claim of the paper (not counted by :func:`tally`).
BEYOND_THE_PAPER = "beyond the paper"


def tally(claims: list[Claim] | tuple[Claim, ...]) -> dict[str, int]:
    """Count the verdicts over the paper's testable claims.

    Returns
    -------
    dict
        ``testable`` (the denominator: claims of the paper with a verdict other than
        ``not testable here`` or ``not run``), one count per verdict among them,
        ``untestable`` and ``not_run`` (claims of the paper left out of the
        denominator) and ``beyond`` (rows that are no claim of the paper).
    """
    paper = [c for c in claims if c.section != BEYOND_THE_PAPER]
    testable = [c for c in paper if c.verdict not in (UNTESTABLE, NOT_RUN)]
    out = {v: sum(c.verdict == v for c in testable) for v in (HOLDS, FAILS, NOT_EXERCISED)}
    return out | {
        "testable": len(testable),
        "untestable": sum(c.verdict == UNTESTABLE for c in paper),
        "not_run": sum(c.verdict == NOT_RUN for c in paper),
        "beyond": len(claims) - len(paper),
    }


def tally_text(claims: list[Claim] | tuple[Claim, ...]) -> str:
    """:func:`tally` in words, each count with its denominator."""
    n = tally(claims)
    d = n["testable"]
    text = (
        f"Of the {d} claims of the paper testable here, {n[HOLDS]} of {d} hold, "
        f"{n[FAILS]} of {d} do not hold and {n[NOT_EXERCISED]} of {d} not exercised"
    )
    left = []
    if n["untestable"]:
        left.append(f"{n['untestable']} more claims of the paper are not testable here")
    if n["not_run"]:
        left.append(f"{n['not_run']} were not run")
    if n["beyond"]:
        left.append(f"{n['beyond']} row goes beyond the paper")
    return text + (f"; {', '.join(left)} (none of them counted)." if left else ".")
