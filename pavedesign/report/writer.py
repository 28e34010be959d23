"""The tables and the text of ``pavedesign reproduce``: CSV files and ``report.md``."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..dmpc import QPStatus
from ..metrics import RECORD_DT
from ..scenarios import paper_scenarios, wheel_pass_scenario
from .claims import Claim, tally_text
from .constraints import CONSTRAINT_EXTRA_COLUMNS, ConstraintStudy, paper_design_difference
from .figures import CONSTRAINT_FIGURE, PAPER_FIGURE_CAPTIONS
from .study import CONTROLLERS, SCENARIOS, Study
from .text import render, render_text
from .validation import validation_csv_rows, validation_text

__all__ = [
    "CONSTRAINT_COLUMNS",
    "METRIC_COLUMNS",
    "REPORT_SECTIONS",
    "beyond_section",
    "claims_section",
    "controllers_section",
    "defects_section",
    "general_section",
    "leakage_section",
    "sampling_section",
    "constraints_section",
    "validation_section",
    "constraints_table",
    "md_table",
    "metrics_markdown",
    "metrics_row",
    "metrics_table",
    "write_csv",
    "write_report",
    "write_tables",
]


#: The error integrals against r and against the reference model, in both CSV files.
_ERROR_COLUMNS: tuple[str, ...] = ("iae", "ise", "iae_model", "ise_model")
#: The control-signal, QP and energy columns, in both CSV files.
_CONTROL_COLUMNS: tuple[str, ...] = (
    "u_max_V",
    "u_min_V",
    "saturated_pct",
    "u_total_variation_V",
    "qp_failures",
    "energy_kJ",
    "energy_excess_kJ",
)
#: The step metrics after the error integrals (defined for a constant reference only).
_STEP_TAIL_COLUMNS: tuple[str, ...] = ("rise_time_s", "steady_state_error", "max_deviation")
#: Columns of ``metrics.csv``.
METRIC_COLUMNS: tuple[str, ...] = (
    "controller",
    "scenario",
    "settling_time_s",
    "overshoot_pct",
    *_ERROR_COLUMNS,
    *_STEP_TAIL_COLUMNS,
    *_CONTROL_COLUMNS,
    "settled",
)
#: Columns of ``metrics_constraints.csv``: those of ``metrics.csv``, then the valve,
#: clamp and QP-status counts of :func:`pavedesign.report.constraints.qp_counts`.
CONSTRAINT_COLUMNS: tuple[str, ...] = METRIC_COLUMNS + CONSTRAINT_EXTRA_COLUMNS
#: Columns of the metrics tables of report.md: (key, header, format).
_SHOWN_METRICS: tuple[tuple[str, str, str], ...] = (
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


#: Columns of ``metrics_beyond.csv`` (a time-varying reference: the wheel passes).  The
#: tracking metrics first; the step metrics do not apply and read ``n/a``.
BEYOND_COLUMNS: tuple[str, ...] = (
    "controller",
    "scenario",
    "rms_error",
    "peak_error",
    "lag_s",
    *_ERROR_COLUMNS,
    *_CONTROL_COLUMNS,
    "settling_time_s",
    "overshoot_pct",
    *_STEP_TAIL_COLUMNS,
    "settled",
)


def metrics_row(
    controller: str,
    scenario: str,
    m: dict[str, float],
    columns: tuple[str, ...] = METRIC_COLUMNS,
) -> dict[str, float | str]:
    """One row of ``metrics.csv`` (``columns`` after the first two) from a
    :func:`pavedesign.metrics.summarize` row.

    The values are kept as they are: ``inf`` is the settling time of a run that did not
    settle (``settled = 0``), NaN a metric that does not apply (the step metrics of a
    time-varying reference, the overshoot of a scenario without a set-point step),
    written ``n/a`` by :func:`write_csv`.
    """
    row: dict[str, float | str] = {"controller": controller, "scenario": scenario}
    for col in columns[2:]:
        row[col] = float(m[col])
    return row


def csv_value(v: float) -> str:
    """A CSV cell: 6 significant digits, ``inf`` for an unsettled time, ``n/a`` for NaN."""
    return "n/a" if math.isnan(v) else f"{v:.6g}"


def metrics_table(study: Study) -> list[dict[str, float | str]]:
    """Rows of ``metrics.csv`` (:func:`metrics_row`), scenario by scenario."""
    return [
        metrics_row(c, s, study.metrics[(c, s)])
        for s in SCENARIOS
        for c in CONTROLLERS
        if (c, s) in study.metrics
    ]


def constraints_table(cs: ConstraintStudy) -> list[dict[str, float | str]]:
    """Rows of ``metrics_constraints.csv`` (:data:`CONSTRAINT_COLUMNS`), scenario ``step``."""
    return [metrics_row(name, "step", m, CONSTRAINT_COLUMNS) for name, m in cs.metrics.items()]


def write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> Path:
    """Write ``rows`` with ``columns`` (floats by :func:`csv_value`); return ``path``."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({k: (csv_value(v) if isinstance(v, float) else v) for k, v in row.items()})
    return path


def write_tables(study: Study, rows: list[dict[str, float | str]], out: Path) -> list[Path]:
    """Write ``metrics.csv`` (``rows``) and, where run, ``metrics_beyond.csv``,
    ``monte_carlo.csv``, ``metrics_constraints.csv`` and ``validation.csv``; return the
    paths."""
    files = [write_csv(out / "metrics.csv", rows, METRIC_COLUMNS)]
    if study.beyond_metrics:
        brows = [metrics_row(c, s, m, BEYOND_COLUMNS) for (c, s), m in study.beyond_metrics.items()]
        files.append(write_csv(out / "metrics_beyond.csv", brows, BEYOND_COLUMNS))
    if study.monte_carlo:
        mrows = [{"controller": c, **m} for c, m in study.monte_carlo.items()]
        files.append(write_csv(out / "monte_carlo.csv", mrows, tuple(mrows[0])))
    if study.constraints is not None:
        crows = constraints_table(study.constraints)
        files.append(write_csv(out / "metrics_constraints.csv", crows, CONSTRAINT_COLUMNS))
    if study.validation is not None:
        vrows = validation_csv_rows(study.validation)
        files.append(write_csv(out / "validation.csv", vrows, tuple(vrows[0])))
    return files


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table; a ``|`` inside a cell is escaped (it would split the cell)."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
    return "\n".join(lines)


def _cell(key: str, value: float, fmt: str) -> str:
    """A markdown cell: ``n/a`` for NaN, ``not settled`` for an infinite settling time."""
    if math.isnan(value):
        return "n/a"
    if key == "settling_time_s" and math.isinf(value):
        return "not settled"
    return fmt.format(value)


def metrics_markdown(
    rows: list[dict[str, float | str]],
    show: tuple[tuple[str, str, str], ...] = _SHOWN_METRICS,
) -> str:
    """Markdown table of metrics rows (:func:`metrics_row`): ``(key, header, format)``
    columns after controller and scenario; an unsettled run's t_s says so."""
    return md_table(
        ["controller", "scenario"] + [h for _, h, _ in show],
        [
            [str(r["controller"]), str(r["scenario"])]
            + [_cell(k, float(r[k]), f) for k, _, f in show]
            for r in rows
        ],
    )


def _qp_statuses(m: dict[str, float]) -> str:
    counts = [(st.name, int(m[f"qp_{st.name.lower()}"])) for st in QPStatus]
    return ", ".join(f"{name} {n}" for name, n in counts if n) or "none (no QP)"


def _settles(row: dict[str, float | str]) -> str:
    t_s = float(row["settling_time_s"])
    return f"settles in {t_s:.2f} s" if row["settled"] == 1 else "does not settle"


#: The last seconds of the window over which the report gives the swing of a run.
_TAIL_S = 10.0


#: Columns of the constraint study's table in report.md: (key, header, format).
_CONSTRAINT_SHOWN: tuple[tuple[str, str, str], ...] = (
    ("settling_time_s", "t_s (s)", "{:.2f}"),
    ("overshoot_pct", "OS (%)", "{:.1f}"),
    ("iae", "IAE (t s)", "{:.3f}"),
    ("u_max_V", "u cmd max (V)", "{:.4g}"),
    ("u_min_V", "u cmd min (V)", "{:.4g}"),
    ("u_applied_max_V", "u applied max (V)", "{:.2f}"),
    ("u_applied_min_V", "u applied min (V)", "{:.2f}"),
    ("valve_clipped_samples", "valve clipped", "{:.0f}"),
    ("clamp_uses", "clamp uses", "{:.0f}"),
    ("qp_solver_calls", "QP solved by OSQP", "{:.0f}"),
    ("qp_skipped", "QP skipped", "{:.0f}"),
    ("fallback_uses", "fallbacks", "{:.0f}"),
)


def constraints_section(cs: ConstraintStudy, study: Study) -> str:
    """The constraint study's section of report.md: setting, table, figure and verdict.

    ``study`` gives the paper's-design runs of ``dmpc`` and ``dmpc_constrained`` (how
    far apart they are).
    """
    lo, hi = cs.design.valve_range
    M = cs.metrics
    rows = {r["controller"]: r for r in constraints_table(cs)}
    c = M["dmpc_fast_constrained"]
    lin = cs.linear
    r = np.asarray(cs.results["dmpc_fast"].r, float)
    return render(
        "constraints.md",
        lo=f"{lo:g}",
        hi=f"{hi:g}",
        paper_line=_paper_design_line(study),
        description=cs.settings.description,
        spectral_radius=f"{cs.design.spectral_radius:.4f}",
        lin_umax=f"{float(lin.u.max()):.1f}",
        lin_umin=f"{float(lin.u.min()):.1f}",
        r0=f"{r[0]:g}",
        r1=f"{r[-1]:g}",
        c_calls=f"{c['qp_solver_calls']:.0f}",
        c_samples=f"{c['samples']:.0f}",
        table=metrics_markdown(list(rows.values()), _CONSTRAINT_SHOWN),
        statuses="\n".join(f"- `{name}`: {_qp_statuses(m)}" for name, m in M.items()),
        **_fast_design_texts(cs, rows),
        figure=CONSTRAINT_FIGURE,
    )


def _paper_design_line(study: Study) -> str:
    """How far apart ``dmpc`` and ``dmpc_constrained`` are on the paper's design ("" when
    the study has no ``dmpc`` run)."""
    du, calls, samples = paper_design_difference(study.results, SCENARIOS)
    paper_u = [
        study.metrics[("dmpc", x)]["u_max_V"] for x in SCENARIOS if ("dmpc", x) in study.metrics
    ]
    if not paper_u:
        return ""
    return (
        f"On the paper's design (dt = 0.1 s, r_w = 1) the unconstrained law asks for at most "
        f"{max(paper_u):.2f} V over the three scenarios, so the 0-24 V limit is never touched "
        f"and `dmpc` and `dmpc_constrained` above are the same runs: their voltages differ "
        f"by at most {du:.2g} V, and the QP solver ran on {calls} of {samples} samples (where it "
        "did not run, the unconstrained optimum was admissible and was applied as the QP's "
        "solution).\n"
    )


def _fast_design_texts(
    cs: ConstraintStudy, rows: dict[Any, dict[str, float | str]]
) -> dict[str, str]:
    """``a_text``, ``b_text``, ``c_text`` and ``verdict`` of the constraint section: the
    fast design (a) unconstrained, (b) clamped, (c) constrained."""
    lo, hi = cs.design.valve_range
    M = cs.metrics
    a, b, c = (M[name] for name in ("dmpc_fast", "dmpc_fast_clamped", "dmpc_fast_constrained"))
    res_a = cs.results["dmpc_fast"]
    tail = res_a.t >= res_a.t[-1] - _TAIL_S
    a_left = a["u_max_V"] > hi or a["u_min_V"] < lo
    a_text = (
        f"(a) The paper's law asks for {a['u_min_V']:.4g} to {a['u_max_V']:.4g} V; the valve "
        f"clipped it on {a['valve_clipped_samples'] / a['samples'] * 100:.0f} % of the samples. "
        + (
            "It does not settle: the law's u(k-1) is its own unclipped command, so its "
            "integral action winds up while the valve holds 0 or 24 V, and over the last "
            f"{_TAIL_S:g} s the load swings between {float(res_a.y[tail].min()):.1f} and "
            f"{float(res_a.y[tail].max()):.1f} t (the linear model has no end stops)."
            if not a["settled"]
            else f"It still settles, in {a['settling_time_s']:.2f} s."
        )
    )
    c_in = lo <= c["u_min_V"] and c["u_max_V"] <= hi
    b_text = (
        f"(b) Clamped, the same law {_settles(rows['dmpc_fast_clamped'])} "
        f"with {b['overshoot_pct']:.1f} % overshoot (IAE {b['iae']:.3f} t s); the clamp "
        f"acted on {b['clamp_uses']:.0f} samples."
    )
    c_text = (
        f"(c) The constrained DMPC keeps u in [{c['u_min_V']:.2f}, {c['u_max_V']:.2f}] V "
        f"{'(inside' if c_in else '(OUTSIDE'} {lo:g}-{hi:g} V) and "
        f"{_settles(rows['dmpc_fast_constrained'])} with "
        f"{c['overshoot_pct']:.1f} % overshoot (IAE {c['iae']:.3f} t s).  It called OSQP on "
        f"{c['qp_solver_calls']:.0f} of {c['samples']:.0f} samples and skipped the QP on "
        f"{c['qp_skipped']:.0f} (the unconstrained optimum respected every limit of the "
        f"window); QP failures {c['qp_failures']:.0f}, fallbacks {c['fallback_uses']:.0f}, "
        f"final-clamp uses {c['clamp_uses']:.0f}."
    )
    needed = a_left and not a["settled"] and c_in and bool(c["settled"])
    verdict = (
        "**Verdict:** handling the valve limit is what makes a fast design usable on the "
        "0-24 V valve: the paper's unconstrained law, harmless with the paper's settings, "
        "fails once the design asks for more than the valve gives, while the constrained "
        "DMPC stays inside the range and settles."
        if needed
        else "**Verdict:** on this design the unconstrained law does not fail on the valve; "
        "the constrained DMPC is not needed here."
    )
    tc, tb = (float(rows[n]["settling_time_s"]) for n in ("dmpc_fast_constrained",
                                                          "dmpc_fast_clamped"))  # fmt: skip
    verdict += (
        f"  A plain clamp of the law {'settles too' if b['settled'] else 'does not settle'}"
        f" (t_s {tb:.3f} s against the QP's {tc:.3f} s) with "
        f"{'a smaller' if b['iae'] < c['iae'] else 'a larger'} IAE ({b['iae']:.3f} against "
        f"{c['iae']:.3f} t s): what the QP adds over the clamp is the overshoot, "
        f"{c['overshoot_pct']:.1f} % instead of {b['overshoot_pct']:.1f} % "
        f"({c['overshoot_pct'] / b['overshoot_pct']:.2f} times the clamp's), because it plans "
        "the limit over its window."
    )
    return {"a_text": a_text, "b_text": b_text, "c_text": c_text, "verdict": verdict}


Section = Callable[[Study, list[Claim]], dict[str, str]]


def claims_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``claims_table`` and ``claims_why`` of report.md: one row per claim (its section,
    words, what is measured, the result, the test and the verdict)."""
    table = md_table(
        ["section", "paper's claim", "what is measured", "measured here", "test", "verdict"],
        [
            [c.section, c.paper, c.measures, c.measured, c.test,
             c.verdict if c.holds else f"**{c.verdict}**"]
            for c in claims
        ],
    )  # fmt: skip
    why = "\n".join(f"- **{c.paper}** ({c.verdict}) — {c.why}" for c in claims if c.why)
    return {"claims_table": table, "claims_why": why, "claims_count": tally_text(claims)}


def _gram_deviation(A_l: np.ndarray, L0: np.ndarray, samples: int = 3000) -> float:
    """Largest deviation from the identity of the Gram matrix of a Laguerre network."""
    L, G = L0.copy(), np.zeros_like(A_l)
    for _ in range(samples):
        G += np.outer(L, L)
        L = A_l @ L
    return float(np.max(np.abs(G - np.eye(A_l.shape[0]))))


def _eq29_values() -> dict[str, str]:
    """``eq29_dev`` and ``eq29_dev_wang``: the Gram deviation of the network of Eq. 29 as
    printed (``a^2`` on its fourth diagonal) and as corrected, at the default ``a`` and
    ``N``."""
    from ..defaults import default_parameters
    from ..laguerre import laguerre_network

    d = default_parameters("dmpc")
    a, N = float(d["a"]), int(d["N"])
    A_l, L0 = laguerre_network(a, N)
    printed = A_l.copy()
    for j in range(N - 3):
        printed[3 + j, j] = a**2
    return {
        "eq29_dev": f"{_gram_deviation(printed, L0):.2g}",
        "eq29_dev_wang": f"{_gram_deviation(A_l, L0):.1g}",
    }


def defects_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``defects``: every defect of the paper the project found.  The named checks of
    ``pavedesign audit`` (the model) and ``pavedesign verify`` (the MRAC derivation),
    the corrections and notes of the model file (units, the spool sign, the Q_B sign of
    Eq. 6) and the Laguerre DMPC's (``templates/defects.toml``)."""
    import tomllib

    from ..audit import model_checks
    from ..symbolic import PAPER_DEFECTS, run_audit
    from .text import read_template

    spec = study.plant.spec
    lines = [f"- `corrections.{name}` (model file): printed `{c.printed}`, used `{c.used}`. "
             f"{' '.join(c.reason.split())}" for name, c in spec.corrections.items()]  # fmt: skip
    lines += [f"- `notes.{name}` (model file): {' '.join(str(text).split())}"
              for name, text in spec.notes.items() if "sign" in name]  # fmt: skip
    lines += [f"- `{c.name}` (audit): {c.detail}." for c in model_checks(study.plant) if c.defect]
    results = {r.name: r for r in run_audit()}
    for name, text in PAPER_DEFECTS.items():
        r = results[name]
        lines.append(
            f"- `{name}` (verify): {text}  Residual dV/dt - claim: `{r.residual}` "
            f"({'closes' if r.holds else 'does not close'})."
        )
    values = _eq29_values()
    for name, d in tomllib.loads(read_template("defects.toml")).items():
        used = render_text(d["used"], values, f"defects.toml [{name}].used")
        lines.append(
            f"- `{name}` ({d['where']}): printed {d['printed']}; used {used} ({d['shown_by']})."
        )
    return {"defects": "\n".join(lines)}


def leakage_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``kl_*``: the leakage sensitivity (:func:`pavedesign.audit.leakage_sensitivity`)."""
    from ..audit import leakage_sensitivity

    P = study.plant.params
    rows = leakage_sensitivity(study.plant)
    hi = float(study.plant.valve_range[1])
    table = md_table(
        ["K_l (m^3/(s Pa))", f"load at {hi:g} V (t)", "pressure pole (1/s)"],
        [[f"{r.K_l:.3g}", f"{r.load_max_t:.4f}", f"{r.pressure_pole:.1f}"] for r in rows],
    )
    mid = [r for r in rows if 0 < r.K_l < P["k_c1"] / 10]
    spread = abs(mid[-1].load_max_t - rows[0].load_max_t) / rows[0].load_max_t * 100
    return {
        "kl_used": f"{P['K_l']:.3g}",
        "kl_printed": study.plant.spec.corrections["K_l"].printed,
        "kl_table": table,
        "kl_mid": f"{mid[-1].K_l:.3g}",
        "kl_load_spread_pct": f"{spread:.1f}",
        "k_c1": f"{P['k_c1']:.3g}",
        "pole_kc1_only": f"{-P['beta_e'] * P['k_c1'] / P['V_b']:.0f}",
    }


def sampling_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``dt_*``, ``nyquist``, ``fast_w``, ``fast_table``: the sampling time, its Nyquist
    frequency against the model's modes, and the step at the fast sampling time."""
    import math as _m

    from ..defaults import default_parameters
    from .claims import model_modes
    from .study import FAST_SAMPLING_DT

    dt = float(default_parameters("dmpc")["dt"])
    rows = [
        metrics_row(c, f"step, dt = {FAST_SAMPLING_DT:g} s", m)
        for (c, sc), m in study.side_metrics.items()
        if sc == "step_fast"
    ]
    return {
        "dt_default": f"{dt:g}",
        "dt_pid": f"{float(default_parameters('pid')['dt']):g}",
        "nyquist": f"{_m.pi / dt:.1f}",
        "fast_w": f"{model_modes(study)['fast_w']:.1f}",
        "dt_fast": f"{FAST_SAMPLING_DT:g}",
        "fast_table": metrics_markdown(rows) if rows else "(not run)",
    }


def controllers_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``notes``, ``pid_note`` (why the PID's Kp is what it is) and ``mrac_note`` (the
    adaptation gains used and Table II's, with both runs)."""
    from ..defaults import default_parameters
    from .claims import model_modes

    pid = default_parameters("pid")
    w = model_modes(study)["mode_w"]
    kp = float(pid["Kp"])
    pid_note = f"The PID baseline has Kp = {kp:g} V/t" + (
        ": it is an integral controller with a derivative term.  MIGO tuning maximises "
        f"Ki subject to Ms <= {_migo_ms():g} on the exact ZOH plant, and under the lightly "
        f"damped {w:.1f} rad/s resonance any proportional gain raises the peak of the "
        "sensitivity above that bound, so the optimum puts Kp at zero."
        if kp == 0
        else "."
    )
    mrac = next((c for c in claims if c.id == "mrac_table_ii"), None)
    mrac_note = (
        f"The MRAC's adaptation gains: this report runs gamma_1 = {mrac.values['g1_used']}, "
        f"gamma_2 = {mrac.values['g2_used']} and a bias rate gamma_0 = "
        f"{mrac.values['g0_used']}; Table II gives gamma_1/b = {mrac.values['g1_paper']}, "
        f"gamma_2/b = {mrac.values['g2_paper']} and no bias.  Both runs: {mrac.measured}."
        if mrac is not None
        else ""
    )
    notes = "\n".join(f"- `{k}`: {v}" for k, v in study.controller_notes.items())
    return {"notes": notes, "pid_note": pid_note, "mrac_note": mrac_note}


def _migo_ms() -> float:
    """The Ms bound of the PID's MIGO tuning (the default of :func:`pavedesign.pid.tune_pid`)."""
    import inspect

    from ..pid import tune_pid

    return float(inspect.signature(tune_pid).parameters["ms_max"].default)


def general_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """The model, scenarios, metrics table, figures and the settings of the metrics."""
    from ..metrics import SETTLING_BAND, SETTLING_TAIL_FRACTION, SETTLING_TAIL_MIN_S
    from ..mrac import reference_model

    s = study.settings
    ref = reference_model()
    sc = paper_scenarios()
    return {
        "model": s.model,
        "scenarios": "\n".join(f"- `{k}`: {v.description}" for k, v in sc.items()),
        "record_dt": f"{RECORD_DT:g}",
        "noise_std": f"{s.noise_std:g}",
        "metrics_table": metrics_markdown(metrics_table(study)),
        "band_pct": f"{SETTLING_BAND * 100:g}",
        "tail_min_s": f"{SETTLING_TAIL_MIN_S:g}",
        "tail_pct": f"{SETTLING_TAIL_FRACTION * 100:g}",
        "ref_ts": f"{ref.t_s:g}",
        "ref_rho": f"{ref.rho:g}",
        "u_hi": f"{float(study.plant.valve_range[1]):g}",
        "figures": "\n\n".join(
            f"### {cap}\n\n![{cap}]({name})" for name, cap in PAPER_FIGURE_CAPTIONS.items()
        ),
        "beyond": beyond_section(study) or "(not run)",
    }


def validity_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``model_validity``: the model's steady states against the machine's physical
    ranges (:func:`pavedesign.audit.operating_points`), with the findings."""
    from ..audit import operating_points, operating_points_markdown

    audit = operating_points(study.plant)
    verdict = (
        "Every steady state lies within the machine's physical ranges."
        if audit.passed
        else f"{len(audit.findings)} steady-state values lie outside the machine's physical "
        "ranges (below): this model is not the machine there."
    )
    return {
        "model_validity": (
            f"The steady states of `{study.settings.model}` at the scenarios' set-points, "
            "across the machine's load range and at the valve's limits, each state and "
            "flow term of Eq. 4-5 against the physical ranges of the model file "
            f"(`pavedesign audit`). {verdict} Every verdict below is on this model.\n\n"
            + operating_points_markdown(audit)
        )
    }


def validation_section(study: Study, claims: list[Claim]) -> dict[str, str]:
    """``validation``: the controllers designed on linear models, run on the physical
    nonlinear plant (:mod:`pavedesign.report.validation`)."""
    return {"validation": validation_text(study.validation, md_table)}


#: The sections of report.md: each returns the values of its placeholders in
#: ``templates/report.md``.  A new section is a function here and its placeholder there.
REPORT_SECTIONS: list[Section] = [
    general_section,
    validity_section,
    claims_section,
    defects_section,
    leakage_section,
    sampling_section,
    controllers_section,
    validation_section,
]


#: Columns of the wheel-pass table in report.md: (key, header, format).
_WHEEL_SHOWN: tuple[tuple[str, str, str], ...] = (
    ("rms_error", "RMS error (t)", "{:.3f}"),
    ("peak_error", "peak error (t)", "{:.3f}"),
    ("lag_s", "lag (s)", "{:.2f}"),
    ("iae", "IAE (t s)", "{:.3f}"),
    ("ise", "ISE (t^2 s)", "{:.3f}"),
    ("u_max_V", "u max (V)", "{:.2f}"),
    ("u_min_V", "u min (V)", "{:.2f}"),
    ("u_total_variation_V", "TV(u) (V)", "{:.2f}"),
    ("energy_kJ", "energy (kJ)", "{:.0f}"),
)


def beyond_section(study: Study) -> str:
    """The wheel passes, the Monte Carlo and the constraint study (where run)."""
    beyond = []
    if study.beyond_metrics:
        beyond += _wheel_pass_parts(study)
    if study.monte_carlo:
        beyond += _monte_carlo_parts(study)
    if study.constraints is not None:
        beyond.append(constraints_section(study.constraints, study))
    if study.loops:
        from .loops import loops_section

        beyond.append(loops_section(study.loops, study.plant))
    return "\n".join(beyond)


def _wheel_pass_parts(study: Study) -> list[str]:
    """The wheel-pass subsection: scenario, tracking table, what is judged, figure."""
    table = md_table(
        ["controller"] + [h for _, h, _ in _WHEEL_SHOWN],
        [
            [c] + [_cell(k, float(m[k]), f) for k, _, f in _WHEEL_SHOWN]
            for (c, _), m in study.beyond_metrics.items()
        ],
    )
    return [
        f"### Wheel passes\n\n{wheel_pass_scenario().description}.\n",
        table,
        "\nA periodic reference has no settling time, overshoot or steady-state error "
        "(metrics_beyond.csv: n/a); it is judged by the RMS and peak of y - r and by the "
        "lag, the delay d (within half a period; negative: a lead) at which y(t) "
        "correlates best with r(t - d).\n",
        "\n![Wheel passes](fig13_wheel_pass.png)\n",
    ]


def _monte_carlo_parts(study: Study) -> list[str]:
    """The Monte Carlo subsection: the perturbation, the summary table, the figure."""
    s = study.settings
    parts = [
        f"### Monte Carlo over the plant parameters\n\n{s.monte_carlo_runs} plants, "
        f"every Table I value multiplied by an independent factor from "
        f"U(1 - {s.monte_carlo_spread:g}, 1 + {s.monte_carlo_spread:g}) (seed "
        f"{s.monte_carlo_seed}); each controller designed on the nominal plant; the "
        "step of the paper's step scenario.  Vectorised paths (pavedesign.sim.batch): the DMPC "
        "gain law and the "
        "linear PID loop run for all plants at once; they are exact while u stays "
        "inside 0-24 V (then the valve does not clip, the PID's anti-windup and the "
        "constrained DMPC's QP are inactive); runs that leave the range, and every "
        "MRAC run, are simulated with the controller itself ('full sims').\n",
        md_table(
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
            ],  # fmt: skip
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
        ),  # fmt: skip
    ]
    grids = {c: float(m.t[1] - m.t[0]) for c, m in study.monte_carlo_runs.items()}
    on = sorted({f"{g:g}" for g in grids.values() if abs(g - RECORD_DT) <= 1e-12})
    off = {c: g for c, g in grids.items() if abs(g - RECORD_DT) > 1e-12}
    if on:
        parts.append(
            f"\nEvery run above is recorded every {', '.join(on)} s, the record of "
            "metrics.csv (the plant between the controller's samples by exact ZOH, the "
            "input held): the t_s and overshoot see the ringing between samples, and on "
            "the nominal plant a run gives metrics.csv's step row.\n"
        )
    if off:
        parts.append(
            "\nThe Monte Carlo records these runs at their controller's sampling time ("
            + ", ".join(f"{c} {g:g} s" for c, g in off.items())
            + f"), not on the {RECORD_DT:g} s record of metrics.csv: their t_s and overshoot "
            "read those samples only, so on the nominal plant they differ from "
            "metrics.csv's row (the ringing between samples is not seen).\n"
        )
    if study.monte_carlo_runs:
        parts.append("\n![Monte Carlo](fig14_monte_carlo.png)\n")
    return parts


def write_report(study: Study, claims: list[Claim], out: Path, runtime_s: float) -> Path:
    """Write ``report.md``: ``templates/report.md`` filled by :data:`REPORT_SECTIONS`.

    Raises
    ------
    SettingsError
        When the template names a value no section gives.
    """
    values: dict[str, str] = {"runtime_s": f"{runtime_s:.1f}"}
    for section in REPORT_SECTIONS:
        values.update(section(study, claims))
    path = out / "report.md"
    path.write_text(render("report.md", **values), encoding="utf-8")
    return path
