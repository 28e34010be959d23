"""Figures of a tuning study (matplotlib).  Imported only by the CLI, the notebooks and
:mod:`pavedesign.tuning.outputs` -- never by the study logic."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ..analysis import StabilityMap  # noqa: E402
from ..audit import mrac_rate_units  # noqa: E402
from ._optuna import TrialState, optuna  # noqa: E402
from .config import OBJECTIVES  # noqa: E402
from .results import (  # noqa: E402
    is_feasible,
    map_parameters,
    objective_names,
    pareto_front,
)
from .study import study_config  # noqa: E402

#: The parameters other than the gains that define the map of an MRAC (a trial with other
#: values ran another reference model, and is not drawn on the map).
MAP_PARAMETERS: tuple[str, ...] = ("t_s", "rho", "gamma_0", "dt")

__all__ = [
    "MAP_PARAMETERS",
    "plot_param_importances",
    "plot_pareto_front",
    "plot_stability_region",
]


def _label(name: str, study: optuna.Study | None = None) -> str:
    """The objective's label; with several plants, how it is aggregated over them."""
    label = OBJECTIVES.get(name, name)
    if study is not None and (c := study_config(study)).n_plants > 1:
        label = f"{label}, {c.robust} of {c.n_plants} plants"
    return label


def plot_pareto_front(study: optuna.Study, *, objectives: tuple[int, int] = (0, 1)) -> Figure:
    """Trials in the plane of two objectives with the feasible Pareto front.

    Feasible trials are dots, infeasible ones (a constraint > 0) grey crosses, the
    feasible non-dominated trials (:func:`~pavedesign.tuning.results.pareto_front`)
    a red staircase labelled with their trial numbers.  A single-objective study is
    drawn as its history (value per trial, best feasible so far).

    Parameters
    ----------
    study
        A pavedesign tuning study.
    objectives
        Indices of the two objectives on the x and y axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = objective_names(study)
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    feas = [t for t in trials if is_feasible(t)]
    infeas = [t for t in trials if not is_feasible(t)]
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    if len(names) == 1:
        _draw_history(ax, feas, infeas)
        ax.set_xlabel("trial")
        ax.set_ylabel(_label(names[0], study))
        ax.set_title(f"Study '{study.study_name}': history of {names[0]}")
    else:
        i, j = objectives
        _draw_front(ax, feas, infeas, sorted(pareto_front(study), key=lambda t: t.values[i]), i, j)
        ax.set_xlabel(_label(names[i], study))
        ax.set_ylabel(_label(names[j], study))
        ax.set_title(f"Study '{study.study_name}': feasible Pareto front")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")
    return fig


def _draw_history(ax: Any, feas: list, infeas: list) -> None:
    """Value per trial (feasible dots, infeasible crosses) and the best feasible so far."""
    styles = ({"marker": "o", "color": "C0", "label": "feasible"},
              {"marker": "x", "color": "0.6", "label": "infeasible"})  # fmt: skip
    for group, style in zip((feas, infeas), styles, strict=True):
        if group:
            ax.plot([t.number for t in group], [t.values[0] for t in group], ls="", **style)
    if feas:
        order = sorted(feas, key=lambda t: t.number)
        best = np.minimum.accumulate([t.values[0] for t in order])
        ax.step([t.number for t in order], best, where="post", color="C3", label="best feasible")


def _draw_front(ax: Any, feas: list, infeas: list, front: list, i: int, j: int) -> None:
    """Objectives ``i`` and ``j`` of the trials and the front, the axes scaled to the
    feasible trials (log axes when they span more than two decades)."""
    if infeas:
        ax.scatter([t.values[i] for t in infeas], [t.values[j] for t in infeas], marker="x",
                   color="0.75", alpha=0.6, zorder=1,
                   label=f"infeasible ({len(infeas)})")  # fmt: skip
    if feas:
        ax.scatter([t.values[i] for t in feas], [t.values[j] for t in feas], color="C0", s=18,
                   label=f"feasible ({len(feas)})")  # fmt: skip
        values = np.array([[t.values[i], t.values[j]] for t in feas])
        log = bool(np.all(values > 0) and np.ptp(np.log10(values), axis=0).max() > 2)
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.set_xlim(*_limits(values[:, 0], log))
        ax.set_ylim(*_limits(values[:, 1], log))
    if front:
        fx = [t.values[i] for t in front]
        fy = [t.values[j] for t in front]
        ax.step(fx, fy, where="post", color="C3", lw=1.2)
        ax.scatter(fx, fy, color="C3", s=30, zorder=3, label=f"Pareto front ({len(front)})")
        _annotate(ax, front, fx, fy)


def plot_param_importances(
    importances: Mapping[str, Mapping[str, float]], *, title: str = "Parameter importance"
) -> Figure:
    """Horizontal bars: importance of each parameter, one group per objective.

    Parameters
    ----------
    importances
        :func:`~pavedesign.tuning.results.param_importances` (objective -> parameter ->
        importance).
    title
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    objs = list(importances)
    params = sorted({p for imp in importances.values() for p in imp})
    if objs:  # most important first (of the first objective)
        params.sort(key=lambda p: -importances[objs[0]].get(p, 0.0))
    fig, ax = plt.subplots(figsize=(7, 1.2 + 0.45 * max(len(params), 1)), layout="constrained")
    height = 0.8 / max(len(objs), 1)
    y = np.arange(len(params))
    for k, obj in enumerate(objs):
        vals = [importances[obj].get(p, 0.0) for p in params]
        offset = (k - (len(objs) - 1) / 2) * height
        ax.barh(y + offset, vals, height=height, color=f"C{k}", label=_label(obj))
    ax.set_yticks(y, params)
    ax.invert_yaxis()
    ax.set_xlabel("importance (PED-ANOVA, normalised per objective)")
    ax.set_ylabel("parameter")
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3)
    if objs:
        ax.legend(loc="lower right")
    return fig


def _limits(v: np.ndarray, log: bool) -> tuple[float, float]:
    """Axis limits around ``v`` with a margin of 8 % of the span (in decades on log axes)."""
    lo, hi = float(np.min(v)), float(np.max(v))
    if log:
        a, b = np.log10(lo), np.log10(hi)
        pad = 0.08 * (b - a) if b > a else 0.1
        return 10 ** (a - pad), 10 ** (b + pad)
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi) * 0.1, 1e-9)
    return lo - pad, hi + pad


def _annotate(ax: Any, front: list, fx: list[float], fy: list[float]) -> None:
    """Label the front's points with their trial numbers; a label that would overlap one
    already placed (within 10 points on screen) is stacked above it."""
    fig = ax.figure
    fig.canvas.draw()  # the limits and scales are final: screen positions are valid
    to_px = ax.transData.transform
    placed: list[tuple[float, float]] = []
    scale = fig.dpi / 72.0  # points -> pixels
    for t, x, y in zip(front, fx, fy, strict=True):
        px, py = to_px((x, y))
        dy = 4.0
        while any(abs(px - qx) < 14 * scale and abs(py + dy * scale - qy) < 9 * scale
                  for qx, qy in placed):  # fmt: skip
            dy += 9.0
        placed.append((px, py + dy * scale))
        ax.annotate(str(t.number), (x, y), textcoords="offset points", xytext=(4, dy),
                    fontsize=7, color="C3")  # fmt: skip


def _same_map(params: Mapping[str, Any], ref: Mapping[str, float]) -> bool:
    """Whether a trial ran with the map's :data:`MAP_PARAMETERS` (relative 1e-9: the
    values are stored floats, equal when set from the same number)."""
    return all(
        k not in params or k not in ref or math.isclose(float(params[k]), float(ref[k]),
                                                         rel_tol=1e-9)
        for k in MAP_PARAMETERS
    )  # fmt: skip


def plot_stability_region(
    smap: StabilityMap,
    study: optuna.Study | None = None,
    *,
    note: str | None = None,
    at: Mapping[str, float] | None = None,
) -> Figure:
    """The MRAC's stable region over ``(gamma_1, gamma_2)`` (log axes), with the trials.

    Squares are the nodes of :func:`pavedesign.analysis.stability_map` (green:
    stable, red: not); a study's trials are overlaid (dots: feasible, crosses: not).
    The map is drawn at its nodes only: a trial between nodes can lie on either side
    of the boundary (:func:`~pavedesign.tuning.results.map_at_trials` classifies the
    trials' own points, which agree with their feasibility).

    Parameters
    ----------
    smap
        :func:`~pavedesign.tuning.results.stability_region` or
        :func:`~pavedesign.analysis.stability_map`.
    study
        Optional MRAC study whose trials are drawn on the map.
    note
        Second title line, e.g. the reference model the map was computed with.
    at
        The parameters other than the gains the map was computed with
        (:func:`~pavedesign.tuning.results.map_parameters`, its default for ``study``):
        only trials with the same :data:`MAP_PARAMETERS` are drawn on the map, the others
        ran another reference model and are counted in the legend.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(8.5, 5), layout="constrained")
    # the map is known at its nodes only: squares there, no cells (a cell would claim
    # a verdict for the trials between nodes, which may lie across the boundary)
    g2, g1 = np.meshgrid(smap.gamma_2, smap.gamma_1)
    for flag, color, label in ((True, "#5fb85f", "stable (map node)"),
                               (False, "#d46a6a", "not stable (map node)")):  # fmt: skip
        sel = smap.stable == flag
        if np.any(sel):
            ax.plot(g2[sel], g1[sel], "s", color=color, ms=14, alpha=0.6, ls="", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    if study is not None:
        trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        ref = dict(map_parameters(study) if at is None else at)
        same = [t for t in trials if _same_map(t.params, ref)]
        other = len(trials) - len(same)
        if other:
            ax.plot([], [], ls="", label=f"{other} trials with another reference model (not shown)")
        pts = [(t.params.get("gamma_2"), t.params.get("gamma_1"), is_feasible(t)) for t in same]
        pts = [p for p in pts if p[0] is not None and p[1] is not None]
        styles: tuple[tuple[bool, dict[str, Any]], ...] = (
            (True, {"marker": "o", "ms": 5, "color": "#1a7f1a", "label": "trial, feasible"}),
            (False, {"marker": "x", "ms": 6, "color": "#a01010", "label": "trial, infeasible"}),
        )
        for flag, style in styles:
            sel = [(x, y) for x, y, f in pts if f == flag]
            if sel:
                ax.plot(*zip(*sel, strict=True), ls="", **style)
    units = mrac_rate_units()
    ax.set_xlabel(f"gamma_2 ({units['gamma_2']}), Eq. 19")
    ax.set_ylabel(f"gamma_1 ({units['gamma_1']}), Eq. 18")
    title = (
        f"MRAC stable region: tracks y_m within {100 * smap.tol:g} % over the last "
        f"{smap.window_s:g} s ({smap.scenario})"
    )
    ax.set_title(title if note is None else f"{title}\n{note}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)  # hides no point
    return fig
