"""The report's validation section: the controllers on the physical nonlinear plant
(:mod:`pavedesign.validation`), its tables, ``validation.csv`` and two figures."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..validation import (
    CONTROLLERS,
    DESIGN_LOAD_T,
    DMPC_DURATION_S,
    DURATION_S,
    HOLD_IAE_RATIO,
    HOLD_OVERSHOOT_PP,
    START_T,
    Validation,
    ValidationRow,
)

__all__ = [
    "VALIDATION_FIGURES",
    "validation_csv_rows",
    "validation_text",
    "write_validation_figures",
]

#: The figures of the validation section: designed on Table I, designed at 4 t.
VALIDATION_FIGURES: tuple[str, ...] = ("fig17_validation_table_i.png", "fig18_validation_4t.png")

#: What each controller's linear run is, in the two studies.
_LINEAR = {"table_i": "Table I model", "at_4t": f"linearisation at {DESIGN_LOAD_T:g} t"}


def validation_csv_rows(v: Validation) -> list[dict[str, Any]]:
    """The rows of ``validation.csv``: every field of every :class:`ValidationRow`."""
    return [dataclasses.asdict(r) for r in v.rows]


def _ts(value: float) -> str:
    return "not settled" if math.isinf(value) else f"{value:.2f}"


def _pair_cells(lin: ValidationRow, non: ValidationRow) -> list[str]:
    """Linear, then nonlinear: settling, overshoot, IAE; the nonlinear run's u and spool."""
    return [
        _ts(lin.settling_time_s), _ts(non.settling_time_s),
        f"{lin.overshoot_pct:.1f}", f"{non.overshoot_pct:.1f}",
        f"{lin.iae:.3f}", f"{non.iae:.3f}",
        f"{non.u_min_V:.2f} to {non.u_max_V:.2f}",
        f"{non.spool_min_mm:.4f} to {non.spool_max_mm:.3f}",
    ]  # fmt: skip


_HEADER = [
    "t_s linear (s)", "t_s nonlinear (s)", "OS linear (%)", "OS nonlinear (%)",
    "IAE linear (t s)", "IAE nonlinear (t s)", "u nonlinear (V)", "spool nonlinear (mm)",
]  # fmt: skip


def _tables(v: Validation) -> tuple[list[list[str]], list[list[str]]]:
    """The rows of the two markdown tables (study ``"table_i"``, then ``"at_4t"``)."""
    pairs: dict[tuple[str, str, float], dict[str, ValidationRow]] = {}
    for r in v.rows:
        pairs.setdefault((r.study, r.controller, r.r1_t), {})[r.model] = r
    a, b = [], []
    for (study, name, r1), p in pairs.items():
        lin, non = p["linear"], p["nonlinear"]
        held = "yes" if v.holds(name, r1, study) else "**no**"
        cells = _pair_cells(lin, non) + [held]
        if study == "table_i":
            a.append([name, lin.designed_on, _LINEAR["table_i"] if name in ("pid", "mrac")
                      else _LINEAR["at_4t"], *cells])  # fmt: skip
        else:
            b.append([name, f"{r1:g}", *cells])
    return a, b


def _verdict(v: Validation) -> str:
    """Where one linear design at 4 t holds over the range, computed from the rows."""
    fails = v.failures("at_4t")
    loads = sorted({r.r1_t for r in v.rows if r.study == "at_4t"})
    span = f"{START_T:g}-{loads[-1]:g} t"
    rule = (
        f"A design holds at a set-point when on the nonlinear plant it settles whenever "
        f"it does on its linear model, its IAE is at most {HOLD_IAE_RATIO:g} times the "
        f"linear model's and its overshoot at most {HOLD_OVERSHOOT_PP:g} points more."
    )
    if not fails:
        return f"{rule} Every design at {DESIGN_LOAD_T:g} t holds over {span}."
    parts = []
    for name, r1 in fails:
        lin = v.row("at_4t", name, r1, "linear")
        non = v.row("at_4t", name, r1, "nonlinear")
        parts.append(
            f"`{name}` at {r1:g} t (overshoot {non.overshoot_pct:.1f} % against "
            f"{lin.overshoot_pct:.1f} %, IAE {non.iae:.3f} against {lin.iae:.3f} t s, "
            f"t_s {_ts(non.settling_time_s)} against {_ts(lin.settling_time_s)} s)"
        )
    held = [n for n in CONTROLLERS if not any(f[0] == n for f in fails)]
    return (
        f"{rule} One linear design at {DESIGN_LOAD_T:g} t does **not** hold over {span}: "
        + "; ".join(parts)
        + ". "
        + (f"It holds for {', '.join(f'`{n}`' for n in held)}. " if held else "")
        + "A DMPC scheduled on the load (designs at a few operating points) is the next "
        "step; it is not built here."
    )


def validation_text(
    v: Validation | None, md_table: Callable[[list[str], list[list[str]]], str]
) -> str:
    """The validation section of report.md: both studies' tables (drawn by
    ``md_table``), the verdict and the figures; ``"(not run)"`` without a validation."""
    if v is None:
        return "(not run)"
    a, b = _tables(v)
    runs = ", ".join(f"the {n.upper()}'s {s:g} s" for n, s in DURATION_S.items())
    intro = (
        "Every controller below was designed on a linear model and runs here also on "
        "`models/apt_physical.toml`, the physical nonlinear plant (docs/physical_plant.md): "
        "its own equations integrated by CasADi's cvodes, the controller's voltage held "
        "between samples, the load measured at the samples.  Each run is a set-point step "
        f"from {START_T:g} t at 1 s, recorded at the controller's samples (the PID's "
        f"0.01 s, the others' 0.1 s); the runs last {runs} and the DMPCs' "
        f"{DMPC_DURATION_S:g} s.  'linear' is the model the design took: Table I, or "
        "the physical plant's "
        f"linearisation at {DESIGN_LOAD_T:g} t run in deviations from its operating point, "
        "from its own equilibrium at 0.5 t.  Metrics: pavedesign.metrics (t_s: 2 % of "
        "the step, from the step; OS: overshoot; IAE of y - r); validation.csv has every "
        "field."
    )
    table_a = (
        "### Designed on Table I, run on the physical plant\n\n"
        "The paper's MRAC and the PID run unchanged (their gains were chosen on Table I; "
        "the paper claims the MRAC needs no extensive model).  The full-state DMPC cannot "
        "run: its states are Table I's, whose piston travels 20 m at 4 t, and mean "
        "something else on the physical plant.  The load-only DMPC with its Kalman filter "
        f"is designed on the physical plant's linearisation at {DESIGN_LOAD_T:g} t.\n\n"
        + md_table(["controller", "designed on", "linear model", *_HEADER, "design holds"], a)
        + "\n\n![Designed on Table I, run on the physical plant]"
        f"({VALIDATION_FIGURES[0]})\n"
    )
    table_b = (
        f"### Designed on the physical plant's linearisation at {DESIGN_LOAD_T:g} t\n\n"
        "The DMPC and the constrained DMPC (OSQP), both measuring the load only through "
        "the default Kalman filter, designed on the linearisation; the PID and the MRAC "
        "as above (their laws take no model).\n\n"
        + md_table(["controller", "set-point (t)", *_HEADER, "design holds"], b)
        + f"\n\n{_verdict(v)}\n\n"
        f"![Designed at {DESIGN_LOAD_T:g} t, on set-point steps]({VALIDATION_FIGURES[1]})\n"
    )
    return f"{intro}\n\n{table_a}\n{table_b}"


def write_validation_figures(v: Validation, out: Path) -> list[Path]:
    """Write :data:`VALIDATION_FIGURES` into ``out`` (:func:`pavedesign.plots.plot_validation`)."""
    from ..plots import plot_validation, save_figure

    def panels(study: str) -> dict[str, list[tuple[Any, Any]]]:
        out_: dict[str, list[tuple[Any, Any]]] = {}
        for (s, name, r1, model), res in v.runs.items():
            if s == study and model == "linear":
                out_.setdefault(name, []).append((res, v.runs[(s, name, r1, "nonlinear")]))
        return out_

    a = panels("table_i")
    fig_a = plot_validation(
        a,
        title="Designed on Table I (PID, MRAC) or at 4 t (DMPC), run on the physical plant",
        linear_labels={
            n: ("Table I model" if n in ("pid", "mrac") else "linearisation at 4 t") for n in a
        },  # fmt: skip
    )
    b = panels("at_4t")
    fig_b = plot_validation(
        b,
        title=f"Designed at {DESIGN_LOAD_T:g} t: steps from {START_T:g} t to each set-point",
        linear_labels={n: f"linearisation at {DESIGN_LOAD_T:g} t" for n in b},
    )
    return [
        save_figure(fig_a, out / VALIDATION_FIGURES[0]),
        save_figure(fig_b, out / VALIDATION_FIGURES[1]),
    ]
