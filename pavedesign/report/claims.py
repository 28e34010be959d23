"""The claims of the paper's Section III, each measured on the model.

:func:`evaluate_claims` turns a :class:`~pavedesign.report.study.Study` into the rows
"paper's claim | measured here | holds?" of ``report.md``, with the reason where the
model disagrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .study import CONTROLLERS, SCENARIOS, Study

__all__ = [
    "Claim",
    "PAPER_CLOSED_LOOP_SETTLING_S",
    "PAPER_OPEN_LOOP_SETTLING_S",
    "evaluate_claims",
]


#: Paper's figures quoted in Section III.
PAPER_OPEN_LOOP_SETTLING_S = 12.0
PAPER_CLOSED_LOOP_SETTLING_S = 18.0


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
    best = min(dist, key=dist.__getitem__)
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
    smooth = min(tv, key=tv.__getitem__)
    claims.append(
        Claim(
            "MRAC tracks its reference model most smoothly (Fig. 10, 12)",
            "total variation of u on step + block (V): "
            + ", ".join(f"{c} {v:.2f}" for c, v in tv.items())
            + "; IAE against the reference model on the step (t s): "
            + ", ".join(f"{c} {v:.3f}" for c, v in em.items()),
            smooth == "mrac" and min(em, key=em.__getitem__) == "mrac",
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
    if "dmpc_constrained" in have:
        failures = sum(M[("dmpc_constrained", s)]["qp_failures"] for s in SCENARIOS)
        claims.append(
            Claim(
                "(beyond the paper) the constrained DMPC solves its QP every sample",
                f"QP failures over the three scenarios: {int(failures)}",
                failures == 0,
                "Counted from the QP status (max iterations, infeasible, solver error).",
            )
        )
    return claims
