"""The tables and the text of ``pavedesign reproduce``: CSV files and ``report.md``."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from ..scenarios import paper_scenarios, wheel_pass_scenario
from .claims import Claim
from .figures import PAPER_FIGURE_CAPTIONS
from .study import CONTROLLERS, RECORD_DT, SCENARIOS, Study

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


def _finite(value: float, fallback: float) -> float:
    return value if math.isfinite(value) else fallback


def metrics_row(controller: str, scenario: str, m: dict[str, float]) -> dict[str, float | str]:
    """One row of ``metrics.csv`` (columns :data:`METRIC_COLUMNS`), finite numbers only.

    A run that did not settle gets the time from the unsettled event to the end of
    the run as ``settling_time_s`` (a lower bound) and ``settled = 0``.  A metric that
    does not apply (``rise_time_s`` of a scenario without a set-point step) is 0.
    """
    m = dict(m)
    m["settling_time_s"] = _finite(m["settling_time_s"], m["settling_lower_bound_s"])
    m["rise_time_s"] = _finite(m["rise_time_s"], 0.0)
    row: dict[str, float | str] = {"controller": controller, "scenario": scenario}
    for col in METRIC_COLUMNS[2:]:
        row[col] = _finite(float(m[col]), 0.0)
    return row


def metrics_table(study: Study) -> list[dict[str, float | str]]:
    """Rows of ``metrics.csv`` (:func:`metrics_row`), scenario by scenario."""
    return [
        metrics_row(c, s, study.metrics[(c, s)])
        for s in SCENARIOS
        for c in CONTROLLERS
        if (c, s) in study.metrics
    ]


def write_csv(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...]) -> Path:
    """Write ``rows`` with ``columns`` (floats with 6 significant digits); return ``path``."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return path


def write_tables(study: Study, rows: list[dict[str, float | str]], out: Path) -> list[Path]:
    """Write ``metrics.csv`` (``rows``) and, where run, ``metrics_beyond.csv`` and
    ``monte_carlo.csv``; return the paths."""
    files = [write_csv(out / "metrics.csv", rows, METRIC_COLUMNS)]
    if study.beyond_metrics:
        brows = [
            {"controller": c, "scenario": s, **{k: float(v) for k, v in m.items()}}
            for (c, s), m in study.beyond_metrics.items()
        ]
        files.append(write_csv(out / "metrics_beyond.csv", brows, tuple(brows[0])))
    if study.monte_carlo:
        mrows = [{"controller": c, **m} for c, m in study.monte_carlo.items()]
        files.append(write_csv(out / "monte_carlo.csv", mrows, tuple(mrows[0])))
    return files


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table; a ``|`` inside a cell is escaped (it would split the cell)."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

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
    mt = md_table(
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
