"""The tables and the text of ``pavedesign reproduce``: CSV files and ``report.md``."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from ..dmpc import QPStatus
from ..metrics import RECORD_DT
from ..scenarios import paper_scenarios, wheel_pass_scenario
from .claims import Claim
from .constraints import CONSTRAINT_EXTRA_COLUMNS, ConstraintStudy, paper_design_difference
from .figures import CONSTRAINT_FIGURE, PAPER_FIGURE_CAPTIONS
from .study import CONTROLLERS, SCENARIOS, Study

__all__ = [
    "CONSTRAINT_COLUMNS",
    "METRIC_COLUMNS",
    "constraints_section",
    "constraints_table",
    "md_table",
    "metrics_markdown",
    "metrics_row",
    "metrics_table",
    "write_csv",
    "write_report",
    "write_tables",
]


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
    "iae",
    "ise",
    "iae_model",
    "ise_model",
    "u_max_V",
    "u_min_V",
    "saturated_pct",
    "u_total_variation_V",
    "qp_failures",
    "energy_kJ",
    "energy_excess_kJ",
    "settling_time_s",
    "overshoot_pct",
    "rise_time_s",
    "steady_state_error",
    "max_deviation",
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
    ``monte_carlo.csv`` and ``metrics_constraints.csv``; return the paths."""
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


def constraints_section(cs: ConstraintStudy, study: Study) -> str:
    """The constraint study's section of report.md: setting, table, figure and verdict.

    ``study`` gives the paper's-design runs of ``dmpc`` and ``dmpc_constrained`` (how
    far apart they are).
    """
    lo, hi = cs.design.valve_range
    M = cs.metrics
    rows = {r["controller"]: r for r in constraints_table(cs)}
    du, calls, samples = paper_design_difference(study.results, SCENARIOS)
    paper_u = [
        study.metrics[("dmpc", x)]["u_max_V"] for x in SCENARIOS if ("dmpc", x) in study.metrics
    ]
    paper_line = (
        f"On the paper's design (dt = 0.1 s, r_w = 1) the unconstrained law asks for at most "
        f"{max(paper_u):.2f} V over the three scenarios, so the 0-24 V limit is never touched "
        f"and `dmpc` and `dmpc_constrained` above are the same runs: their voltages differ "
        f"by at most {du:.2g} V, and the QP solver ran on {calls} of {samples} samples (where it "
        "did not run, the unconstrained optimum was admissible and was applied as the QP's "
        "solution).\n"
        if paper_u
        else ""
    )
    shown = (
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
    table = metrics_markdown(list(rows.values()), shown)
    statuses = "\n".join(f"- `{name}`: {_qp_statuses(m)}" for name, m in M.items())
    a, b, c = (M[name] for name in ("dmpc_fast", "dmpc_fast_clamped", "dmpc_fast_constrained"))
    res_a = cs.results["dmpc_fast"]
    tail = res_a.t >= res_a.t[-1] - 10.0
    a_left = a["u_max_V"] > hi or a["u_min_V"] < lo
    a_text = (
        f"(a) The paper's law asks for {a['u_min_V']:.4g} to {a['u_max_V']:.4g} V; the valve "
        f"clipped it on {a['valve_clipped_samples'] / a['samples'] * 100:.0f} % of the samples. "
        + (
            "It does not settle: the law's u(k-1) is its own unclipped command, so its "
            "integral action winds up while the valve holds 0 or 24 V, and over the last "
            f"10 s the load swings between {float(res_a.y[tail].min()):.1f} and "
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
        "**Verdict:** the constraint handling is what makes a fast design usable on the "
        "0-24 V valve: the paper's unconstrained law, harmless with the paper's settings, "
        "fails once the design asks for more than the valve gives, while the constrained "
        "DMPC stays inside the range and settles."
        if needed
        else "**Verdict:** on this design the unconstrained law does not fail on the valve; "
        "the constrained DMPC is not needed here."
    )
    verdict += (
        f"  Against a plain clamp of the law the QP plans the limit over its window: "
        f"overshoot {c['overshoot_pct']:.1f} % instead of {b['overshoot_pct']:.1f} %, IAE "
        f"{c['iae'] / b['iae']:.2f} times the clamp's, t_s "
        f"{rows['dmpc_fast_constrained']['settling_time_s']:.3f} s instead of "
        f"{rows['dmpc_fast_clamped']['settling_time_s']:.3f} s."
    )
    lin = cs.linear
    fast_line = (
        f"A fast design ({cs.settings.description}; closed-loop spectral radius "
        f"{cs.design.spectral_radius:.4f}): on the linear plant without a valve its "
        f"unconstrained law asks for {float(lin.u.max()):.1f} V peak and "
        f"{float(lin.u.min()):.1f} V minimum on the step 0.5 t -> 4 t.  The same step on "
        "the plant (metrics_constraints.csv):"
    )
    return f"""### Why the constrained DMPC exists: a fast design on the 0-24 V valve

{paper_line}
{fast_line}

- (a) `dmpc_fast`: the paper's law (Eq. 39), unclamped; the valve clips what reaches the
  plant, the law does not know it;
- (b) `dmpc_fast_clamped`: the law clamped to {lo:g}-{hi:g} V (its u(k-1) is the applied
  voltage);
- (c) `dmpc_fast_constrained`: ConstrainedDMPC, the {lo:g}-{hi:g} V limit on a window of
  future inputs in a QP (OSQP).

{table}

QP statuses per sample (telemetry `qp_status`; a skipped QP reports SOLVED):

{statuses}

{a_text}

{b_text}

{c_text}

{verdict}

![Constraint study]({CONSTRAINT_FIGURE})
"""


def write_report(study: Study, claims: list[Claim], out: Path, runtime_s: float) -> Path:
    """Write ``report.md`` (claims, metrics, figures, explanations)."""
    s = study.settings
    mt = metrics_markdown(metrics_table(study))
    ct = md_table(
        ["paper's claim", "measured here", "holds?"],
        [[c.claim, c.measured, "yes" if c.holds else "**no**"] for c in claims],
    )
    why = "\n".join(f"- **{c.claim}** — {c.why}" for c in claims if c.why)
    notes = "\n".join(f"- `{k}`: {v}" for k, v in study.controller_notes.items())
    sc = paper_scenarios()
    scen = "\n".join(f"- `{k}`: {v.description}" for k, v in sc.items())
    fig_md = "\n\n".join(
        f"### {cap}\n\n![{cap}]({name})" for name, cap in PAPER_FIGURE_CAPTIONS.items()
    )
    beyond = []
    if study.beyond_metrics:
        wheel = wheel_pass_scenario()
        beyond.append(f"### Wheel passes\n\n{wheel.description}.\n")
        beyond.append(
            md_table(
                [
                    "controller",
                    "RMS error (t)",
                    "peak error (t)",
                    "lag (s)",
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
                        f"{m['rms_error']:.3f}",
                        f"{m['peak_error']:.3f}",
                        f"{m['lag_s']:.2f}",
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
        beyond.append(
            "\nA periodic reference has no settling time, overshoot or steady-state error "
            "(metrics_beyond.csv: n/a); it is judged by the RMS and peak of y - r and by the "
            "lag, the delay d (within half a period; negative: a lead) at which y(t) "
            "correlates best with r(t - d).\n"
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
    if study.constraints is not None:
        beyond.append(constraints_section(study.constraints, study))
    if study.loops:
        from .loops import loops_section

        beyond.append(loops_section(study.loops, study.plant))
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

All metrics are taken on the {RECORD_DT} s record, the continuous-time load the machine
sees (docs/simulation.md).  t_s: 2 % settling time, worst over the events of the
scenario, measured from each event (after a disturbance: into 2 % of the set-point),
counted only when the record goes on inside the band for max(2 s, 10 % of the window)
after it; "not settled" otherwise.  OS: overshoot in % of the set-point step (n/a
without one).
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
