"""The figures of ``pavedesign reproduce``, drawn by :mod:`pavedesign.plots`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..sim import SimResult
from .study import CONTROLLERS, Study
from .validation import VALIDATION_FIGURES, write_validation_figures

if TYPE_CHECKING:  # matplotlib is imported where a figure is drawn
    from matplotlib.figure import Figure

__all__ = [
    "BEYOND_FIGURES",
    "CONSTRAINT_FIGURE",
    "CONSTRAINT_WINDOW_S",
    "FIGURES",
    "PAPER_FIGURE_CAPTIONS",
    "legend_labels",
    "monte_carlo_window",
    "write_figures",
]


#: The paper's figures written by :func:`write_figures`, with their captions in report.md.
PAPER_FIGURE_CAPTIONS: dict[str, str] = {
    "fig03_open_loop.png": "Open loop (Fig. 3)",
    "fig05_step.png": "Step (Fig. 5)",
    "fig06_block.png": "Block (Fig. 6)",
    "fig07_step_control.png": "Control signal, step (Fig. 7)",
    "fig08_block_control.png": "Control signal, block (Fig. 8)",
    "fig09_disturbance.png": "Disturbance (Fig. 9)",
    "fig10_mrac_error.png": "MRAC error (Fig. 10)",
    "fig11_mpc_error.png": "MPC error (Fig. 11)",
    "fig12_mrac_tracking.png": "MRAC tracking (Fig. 12)",
}
#: The paper's figures written by :func:`write_figures`.
FIGURES: tuple[str, ...] = tuple(PAPER_FIGURE_CAPTIONS)
#: The figure of the constraint study (:mod:`pavedesign.report.constraints`).
CONSTRAINT_FIGURE = "fig15_constraints.png"
#: The figures of the studies beyond the paper.
BEYOND_FIGURES: tuple[str, ...] = (
    "fig13_wheel_pass.png",
    "fig14_monte_carlo.png",
    CONSTRAINT_FIGURE,
    "fig16_loops.png",
    *VALIDATION_FIGURES,
)
#: Time window (s) of the zoom on the DMPC's transient in Fig. 5 (the step is at 1 s).
STEP_ZOOM_S = (0.5, 4.0)
#: Time window (s) of the transient panels of the constraint figure (the step is at 1 s).
CONSTRAINT_WINDOW_S = (0.9, 2.0)


def legend_labels(study: Study) -> dict[str, str]:
    """Legend labels that say what ran: the constrained DMPC's QP solver calls on the
    paper's scenarios (none: the unconstrained optimum was admissible every sample)."""
    from .constraints import paper_design_difference

    _, calls, samples = paper_design_difference(study.results, ("step", "block", "disturbance"))
    if samples == 0:
        return {}
    what = "QP never active" if calls == 0 else f"OSQP on {calls} samples"
    return {"dmpc_constrained": f"DMPC (constrained; {what})"}


def monte_carlo_window(study: Study, controller: str) -> tuple[float, float]:
    """Time window of a controller's panel of Fig. 14: from just before the step to past
    its 95th-percentile settling time on the perturbed plants (the whole run where that
    is not finite)."""
    import math

    runs = study.monte_carlo_runs[controller]
    t, r = runs.t, runs.r
    k = int(np.flatnonzero(np.diff(r) != 0)[0]) + 1 if np.any(np.diff(r) != 0) else 0
    t0 = float(t[k])
    p95 = study.monte_carlo[controller]["settling_p95_s"]
    span = p95 if math.isfinite(p95) and p95 > 0 else float(t[-1] - t0)
    return max(float(t[0]), t0 - 0.1 * span), min(float(t[-1]), t0 + 1.5 * span)


def write_figures(study: Study, out: Path) -> list[Path]:
    """Write the paper's figures (and those of the studies beyond it) into ``out``.

    Returns
    -------
    list of Path
        The PNG files written.
    """
    from ..plots import (
        ENVELOPE_S,
        plot_controls,
        plot_errors,
        plot_open_loop,
        plot_responses,
        plot_tracking,
        save_figure,
    )

    R = study.results
    have = [c for c in CONTROLLERS if (c, "step") in R]

    def runs(s: str, names: tuple[str, ...] | list[str] = tuple(have)) -> list[SimResult]:
        return [R[(c, s)] for c in names if (c, s) in R]

    labels = legend_labels(study)
    figs = {
        "fig03_open_loop.png": plot_open_loop(study.open_loop),
        "fig05_step.png": plot_responses(
            runs("step"),
            title="Step 0.5 t -> 4 t at 1 s (paper Fig. 5)",
            labels=labels,
            inset=STEP_ZOOM_S,
        ),
        "fig06_block.png": plot_responses(
            runs("block"),
            title="Block 0.5 t -> 4 t -> 0.5 t (paper Fig. 6)",
            labels=labels,
            show_model=True,
        ),
        "fig07_step_control.png": plot_controls(
            runs("step"), title="Valve voltage, step (paper Fig. 7)", labels=labels
        ),
        "fig08_block_control.png": plot_controls(
            runs("block"), title="Valve voltage, block (paper Fig. 8)", labels=labels
        ),
        "fig09_disturbance.png": plot_responses(
            runs("disturbance"),
            title="4 t held; pump flow -50 % at 5 s, 2500 N reaction force at 30 s (Fig. 9)",
            labels=labels,
            envelope_s=ENVELOPE_S,
        ),
        "fig10_mrac_error.png": plot_errors(
            runs("step", ["mrac"]),
            title="MRAC error against its reference model, step (paper Fig. 10)",
            against="model",
        ),
        "fig11_mpc_error.png": plot_errors(
            runs("step", ["dmpc", "dmpc_constrained", "dmpc_observer", "pid"]),
            title="Error against the set-point, step (paper Fig. 11)",
            labels=labels,
        ),
    }
    if ("mrac", "step") in R:
        figs["fig12_mrac_tracking.png"] = plot_tracking(
            R[("mrac", "step")], title="MRAC: set-point, reference model, load (paper Fig. 12)"
        )
    figs.update(_beyond_paper_figures(study, have, labels))
    paths = []
    if study.loops:
        from .loops import write_loops_figure

        paths.append(write_loops_figure(study.loops, study.plant, out))
    for name, fig in figs.items():
        paths.append(save_figure(fig, out / name))
    if study.validation is not None:
        paths += write_validation_figures(study.validation, out)
    return paths


def _beyond_paper_figures(
    study: Study, have: list[str], labels: dict[str, str]
) -> dict[str, Figure]:
    """The figures of the studies beyond the paper that ran: wheel passes (Fig. 13),
    Monte Carlo envelopes (Fig. 14) and the constraint study."""
    from ..plots import plot_constraint_study, plot_envelopes, plot_responses

    figs: dict[str, Figure] = {}
    if study.beyond:
        figs["fig13_wheel_pass.png"] = plot_responses(
            [study.beyond[(c, "wheel_pass")] for c in have if (c, "wheel_pass") in study.beyond],
            title="Wheel passes: haversine 0.5 t -> 4 t, 5 s wide, every 10 s (beyond the paper)",
        )
    if study.monte_carlo_runs:
        spread = study.settings.monte_carlo_spread
        n = study.settings.monte_carlo_runs
        figs["fig14_monte_carlo.png"] = plot_envelopes(
            study.monte_carlo_runs,
            title=f"Step on {n} plants, Table I values +-{spread * 100:g} %, every controller "
            "designed on the nominal plant",
            windows={c: monte_carlo_window(study, c) for c in study.monte_carlo_runs},
            labels=labels,
        )
    cs = study.constraints
    if cs is not None:
        figs[CONSTRAINT_FIGURE] = plot_constraint_study(
            cs.results.values(),
            title=f"Step 0.5 t -> 4 t with a fast DMPC design ({cs.settings.description}): "
            "how the 0-24 V limit is met (beyond the paper)",
            window=CONSTRAINT_WINDOW_S,
        )
    return figs
