"""Matplotlib figures.  Imported only by the report, the CLI and the notebooks."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .openloop import OpenLoopResponse  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import LoopAnalysis

__all__ = [
    "CONTROLLER_STYLE",
    "ENVELOPE_S",
    "FIGURE_METADATA_KEY",
    "figure_texts",
    "minmax_bins",
    "save_figure",
    "plot_constraint_study",
    "plot_controls",
    "plot_envelope",
    "plot_envelopes",
    "plot_errors",
    "plot_loop_bode",
    "plot_loop_nyquist",
    "plot_open_loop",
    "plot_responses",
    "plot_sensitivities",
    "plot_tracking",
    "plot_validation",
]


#: Bin width (s) of the min/max decimation of ringing records: more than one period
#: (0.32 s) of the 19.7 rad/s cylinder mode, so that each bin holds its envelope.
ENVELOPE_S = 0.5


def plot_open_loop(resp: OpenLoopResponse, *, paper_settling_s: float = 12.0) -> Figure:
    """The open-loop step response (paper Fig. 3) with its 2 % band and settling time.

    Parameters
    ----------
    resp
        Result of :func:`pavedesign.openloop.open_loop_step`.
    paper_settling_s
        Settling time the paper quotes, drawn for comparison.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    tm, lo, hi, mean = minmax_bins(resp.t, resp.y, ENVELOPE_S)
    ax.fill_between(tm, lo, hi, color="C0", alpha=0.3, lw=0,
                    label=f"model, step {resp.v0:g} -> {resp.v1:g} V: ringing, min-max "
                    f"over each {ENVELOPE_S:g} s")  # fmt: skip
    ax.plot(tm, mean, color="C0", lw=1.2, label=f"model: mean over each {ENVELOPE_S:g} s")
    band = 0.02 * abs(resp.final_value - resp.y[0])
    ax.axhspan(resp.final_value - band, resp.final_value + band, color="0.85", label="2 % band")
    if resp.settling_time_s < resp.t[-1]:
        ax.axvline(
            resp.settling_time_s,
            color="C1",
            ls="--",
            label=f"model settles at {resp.settling_time_s:.1f} s",
        )
    ax.axvline(paper_settling_s, color="C3", ls=":", label=f"paper: about {paper_settling_s:g} s")
    ax.set_xlabel("time (s)")
    unit = "t" if resp.unit == "tf" else resp.unit  # tonne-force reads "t" in every figure
    ax.set_ylabel(
        f"total load ({unit})" if resp.output.startswith("load") else f"{resp.output} ({unit})"
    )
    ax.set_title("Open-loop step response (paper Fig. 3)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    return fig


# --------------------------------------------------------------------------- closed loop
#: Colours, line styles and labels of the controllers, the same in every figure.  The
#: unconstrained DMPC is drawn wide and pale, the constrained one dashed on top, so that
#: both can be seen where they coincide.
CONTROLLER_STYLE: dict[str, dict[str, Any]] = {
    "pid": {"color": "C0", "label": "PID (assumed baseline, MIGO tuning)"},
    "mrac": {"color": "C2", "label": "MRAC"},
    "dmpc": {"color": "C1", "label": "DMPC (unconstrained)", "lw": 3.5, "alpha": 0.45},
    "dmpc_constrained": {"color": "C3", "label": "DMPC (constrained, OSQP)", "ls": "--",
                         "marker": "o", "markevery": (0.0, 0.08)},
    "dmpc_observer": {"color": "C9", "label": "DMPC measuring the load only (Kalman filter)",
                      "ls": ":", "lw": 1.8, "marker": "s", "markevery": (0.04, 0.08)},
    "dmpc_constrained_observer": {"color": "C5", "label": "constrained DMPC measuring the load "
                                  "only (Kalman filter)", "ls": "-."},
    "dmpc_fast": {"color": "C1", "label": "(a) fast DMPC, unconstrained law"},
    "dmpc_fast_clamped": {"color": "C4", "label": "(b) fast DMPC, law clamped to the range"},
    "dmpc_fast_constrained": {
        "color": "C3",
        "label": "(c) fast DMPC, constrained (QP)",
        "ls": "--",
    },
}  # fmt: skip


def _style(name: str, i: int, labels: Mapping[str, str] | None = None) -> dict[str, Any]:
    st: dict[str, Any] = {"ls": "-", "lw": 1.4, "alpha": 1.0, "marker": None, "markevery": None}
    base = name.split(" (")[0]  # a run named "mrac (Table II rates)" keeps the MRAC's colour
    default = {"color": f"C{4 + i % 6}", "label": name}
    st.update(CONTROLLER_STYLE.get(name, CONTROLLER_STYLE.get(base, default)))
    if name not in CONTROLLER_STYLE and base in CONTROLLER_STYLE:
        st["label"] = name
    if labels and name in labels:
        st["label"] = labels[name]
    return st


def _line(st: dict[str, Any], **kw: Any) -> dict[str, Any]:
    """Matplotlib line keywords of a style (markers at offset places, so that coinciding
    curves stay apart)."""
    out = {"color": st["color"], "ls": st["ls"], "lw": st["lw"], "alpha": st["alpha"]}
    if st.get("marker"):
        out.update(marker=st["marker"], markevery=st["markevery"], ms=4, mfc="none")
    return out | kw


def _inset_marks(st: dict[str, Any], t: np.ndarray, window: tuple[float, float]) -> Any:
    """Marker positions of a style inside a zoom window: offset as in the main axes."""
    if not st.get("marker"):
        return None
    idx = np.flatnonzero((t >= window[0]) & (t <= window[1]))
    start, step = st["markevery"]
    n = max(int(step * idx.size), 1)
    return list(idx[int(start * idx.size) :: n]) if idx.size else None


def minmax_bins(t: np.ndarray, y: np.ndarray, width_s: float) -> tuple[np.ndarray, ...]:
    """Min/max decimation: ``(t_mid, y_min, y_max, y_mean)`` over bins of ``width_s``.

    A lightly damped ringing faster than a figure's pixels draws as a filled band; its
    envelope (the min and max of each bin) and mean draw what the eye can read.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    edges = np.arange(t[0], t[-1] + width_s, width_s)
    k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, edges.size - 1)
    used = np.unique(k)
    lo = np.full(edges.size, np.inf)
    hi = np.full(edges.size, -np.inf)
    np.minimum.at(lo, k, y)
    np.maximum.at(hi, k, y)
    mean = np.bincount(k, y, edges.size) / np.maximum(np.bincount(k, None, edges.size), 1)
    mid = np.minimum(edges + width_s / 2, t[-1])
    return mid[used], lo[used], hi[used], mean[used]


def _output_label(result) -> str:
    if result.output == "load_t":
        return "total load (t)"
    units = {"pressure": "Pa", "force": "N", "load_kN": "kN"}
    return f"{result.output} ({units.get(result.output, '')})"


def plot_responses(
    results,
    *,
    title: str,
    show_model: bool = False,
    labels: Mapping[str, str] | None = None,
    envelope_s: float | None = None,
    inset: tuple[float, float] | None = None,
) -> Figure:
    """Output of several closed-loop runs of one scenario with its set-point (Fig. 5, 6, 9).

    Parameters
    ----------
    results
        :class:`pavedesign.sim.SimResult` of the same scenario.
    title
        Figure title.
    show_model
        Also draw each run's reference-model output ``y_m`` where it has one.
    labels
        Legend labels by controller name instead of :data:`CONTROLLER_STYLE`'s (to say
        what ran, e.g. a QP that was never solved).
    envelope_s
        Draw each run by min/max decimation over bins of this width (s), the min-max
        band pale and the bin mean as the line (:func:`minmax_bins`), instead of every
        sample: for records whose ringing would draw as a filled band.
    inset
        ``(t0, t1)``: also draw the runs, zoomed on that window, in an inset.

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = list(results)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ref = results[0]
    ax.plot(ref.t, ref.r, color="k", ls="--", lw=1.2, label="set-point r")
    if inset is not None:
        ins = ax.inset_axes((0.17, 0.1, 0.3, 0.5))  # left of the legend, lower right
        ins.plot(ref.t, ref.r, color="k", ls="--", lw=1.0)
        for i, res in enumerate(results):
            st = _style(res.controller, i, labels)
            ins.plot(res.t, res.y, **_line(st, markevery=_inset_marks(st, res.t, inset)))
        ins.set_xlim(*inset)
        ins.set_xlabel("time (s)", fontsize=7)
        ins.set_ylabel(_output_label(ref), fontsize=7)
        ins.tick_params(labelsize=7)
        ins.set_title(f"zoom on {inset[0]:g}-{inset[1]:g} s", fontsize=7)
        ins.grid(True, alpha=0.3)
    for i, res in enumerate(results):
        st = _style(res.controller, i, labels)
        if envelope_s:
            tm, lo, hi, mean = minmax_bins(res.t, res.y, envelope_s)
            ax.fill_between(tm, lo, hi, color=st["color"], alpha=0.18, lw=0)
            ax.plot(tm, mean, **_line(st, label=f"{st['label']} (mean; band: min-max)"))
        else:
            ax.plot(res.t, res.y, **_line(st, label=st["label"]))
        if show_model and res.y_model is not None:
            ax.plot(res.t, res.y_model, color=st["color"], ls="-.", lw=1.0,
                    label=f"{st['label']}: its reference model y_m")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_output_label(ref))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best" if inset is None else "lower right")
    return fig


def _valve_band(ax, lo: float, hi: float) -> None:
    """Shade the valve range and draw its limits (every voltage plot)."""
    ax.axhspan(lo, hi, color="C2", alpha=0.08, zorder=0, label=f"valve range {lo:g}-{hi:g} V")
    for v in (lo, hi):
        ax.axhline(v, color="C3", lw=1.0, ls=":", zorder=1)


def plot_validation(
    panels: Mapping[str, Sequence[tuple[Any, Any]]],
    *,
    title: str,
    linear_labels: Mapping[str, str],
) -> Figure:
    """Each controller's set-point steps on its linear design model and on the nonlinear
    plant, one panel per controller (:mod:`pavedesign.validation`).

    Parameters
    ----------
    panels
        Controller name -> ``(linear run, nonlinear run)`` of each set-point
        (:class:`pavedesign.sim.SimResult`).
    title
        Figure title.
    linear_labels
        Controller name -> what its linear run is (``"Table I model"``, ...).

    Returns
    -------
    matplotlib.figure.Figure
        The nonlinear plant solid, the linear model dashed, in the controller's colour of
        :data:`CONTROLLER_STYLE`; the set-points dotted black.
    """
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(10, 3.2 * rows), layout="constrained",
                             squeeze=False)  # fmt: skip
    for ax, (name, pairs) in zip(axes.ravel(), panels.items(), strict=False):
        st = _style(name, 0)
        for j, (lin, non) in enumerate(pairs):
            first = j == 0
            ax.plot(non.t, non.r, color="k", ls=":", lw=1.0, label="set-point" if first else None)
            ax.plot(lin.t, lin.y, color=st["color"], ls="--", lw=1.2,
                    label=linear_labels[name] if first else None)  # fmt: skip
            ax.plot(non.t, non.y, color=st["color"], ls="-", lw=1.6,
                    label="physical plant, nonlinear" if first else None)  # fmt: skip
        ax.set_title(st["label"], fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(_output_label(pairs[0][1]))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.remove()
    fig.suptitle(title)
    return fig


def plot_controls(results, *, title: str, labels: Mapping[str, str] | None = None) -> Figure:
    """Valve voltage of several runs with the valve's 0-24 V range shaded (Fig. 7, 8).

    The legend sits outside the axes, so that it covers neither limit of the valve.

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = list(results)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    lo, hi = results[0].valve_range
    _valve_band(ax, lo, hi)
    for i, res in enumerate(results):
        st = _style(res.controller, i, labels)
        ax.step(res.t, res.u, where="post", **_line(st, label=st["label"]))
    u_all = np.concatenate([np.asarray(r.u)[np.isfinite(r.u)] for r in results])
    ax.set_ylim(min(lo, float(u_all.min())) - 1.0, max(hi, float(u_all.max())) + 1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("valve voltage u (V)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.legend(loc="outside lower center", ncol=2)
    return fig


def plot_errors(
    results, *, title: str, against: str = "setpoint", labels: Mapping[str, str] | None = None
) -> Figure:
    """Tracking error of several runs (Fig. 10: MRAC vs its model; Fig. 11: MPC vs set-point).

    Parameters
    ----------
    results
        Runs to draw.
    title
        Figure title.
    against
        ``"setpoint"``: ``e = y - r``; ``"model"``: ``e = y - y_m`` (the MRAC's error
        of Eq. 10; runs without a reference model are skipped).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if against not in ("setpoint", "model"):
        raise ValueError(f"against = {against!r}; choose 'setpoint' or 'model'")
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    unit = _output_label(results[0]).split("(")[-1].rstrip(")")
    for i, res in enumerate(results):
        st = _style(res.controller, i, labels)
        if against == "model":
            if res.y_model is None:
                continue
            e, lab = res.y - res.y_model, f"{st['label']}: y - y_m"
        else:
            e, lab = res.y - res.r, f"{st['label']}: y - r"
        ax.plot(res.t, e, **_line(st, label=lab))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"error ({unit})")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_tracking(result, *, title: str) -> Figure:
    """Set-point, reference-model output and plant output of one run (Fig. 12)."""
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    st = _style(result.controller, 0)
    ax.plot(result.t, result.r, color="k", ls="--", lw=1.2, label="set-point r")
    if result.y_model is not None:
        ax.plot(
            result.t, result.y_model, color="0.4", lw=2.5, alpha=0.6, label="reference model y_m"
        )
    ax.plot(result.t, result.y, color=st["color"], lw=1.2, label=f"{st['label']}: y")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_output_label(result))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_envelope(
    t, Y, r, *, title: str, ylabel: str = "total load (t)", label: str = ""
) -> Figure:
    """Min-max envelope, median and a few runs of a batch (Monte Carlo over plants).

    Parameters
    ----------
    t
        Time (s), ``(T,)``.
    Y
        Outputs, ``(R, T)``; runs that diverged (non-finite) are left out.
    r
        Set-point, ``(T,)``.
    title, ylabel
        Texts of the figure.
    label
        The controller's name (its colour and words of :data:`CONTROLLER_STYLE`), or
        any words.

    Returns
    -------
    matplotlib.figure.Figure
    """
    Y = np.asarray(Y, dtype=float)
    ok = np.all(np.isfinite(Y), axis=1)
    st = _style(label, 0)  # a controller's name: its colour and words of CONTROLLER_STYLE
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ax.plot(t, r, color="k", ls="--", lw=1.2, label="set-point r")
    if ok.any():
        Yo = Y[ok]
        ax.fill_between(t, Yo.min(0), Yo.max(0), color=st["color"], alpha=0.25,
                        label=f"{st['label']}: min-max over the runs")  # fmt: skip
        ax.plot(t, np.median(Yo, 0), color=st["color"], lw=1.5, label=f"{st['label']}: median")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} ({int(ok.sum())} of {Y.shape[0]} runs finite)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_envelopes(
    runs: Mapping[str, Any],
    *,
    title: str,
    windows: Mapping[str, tuple[float, float]] | None = None,
    labels: Mapping[str, str] | None = None,
) -> Figure:
    """Min-max envelope and median of every controller on the perturbed plants (Fig. 14).

    Parameters
    ----------
    runs
        ``controller -> object with t, y (runs, T), r`` (:class:`~pavedesign.report.
        monte_carlo.MonteCarloRuns`); one panel each, sharing the load axis.
    title
        Figure title.
    windows
        Time window (s) of each controller's panel, where its transient can be seen
        (default: the whole run).
    labels
        Panel titles by controller instead of :data:`CONTROLLER_STYLE`'s labels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = list(runs)
    fig, axes = plt.subplots(
        1, max(len(names), 1), figsize=(3.4 * max(len(names), 1) + 1, 4.2), sharey=True,
        layout="constrained", squeeze=False,
    )  # fmt: skip
    for i, (ax, name) in enumerate(zip(axes[0], names, strict=False)):
        m = runs[name]
        st = _style(name, i, labels)
        Y = np.asarray(m.y, float)
        ok = np.all(np.isfinite(Y), axis=1)
        ax.plot(m.t, m.r, color="k", ls="--", lw=1.0, label="set-point r")
        if ok.any():
            ax.fill_between(m.t, Y[ok].min(0), Y[ok].max(0), color=st["color"], alpha=0.3,
                            label="min-max")  # fmt: skip
            ax.plot(m.t, np.median(Y[ok], 0), color=st["color"], lw=1.4, label="median")
        a, b = windows[name] if windows and name in windows else (m.t[0], m.t[-1])
        ax.set_xlim(a, b)
        words = st["label"].replace(" (", "\n(", 1)  # the name, then its note
        ax.set_title(f"{words}\n{int(ok.sum())}/{Y.shape[0]} finite; "
                     f"time {a:.3g} to {b:.3g} s: a {b - a:.3g} s window", fontsize=8)  # fmt: skip
        ax.set_xlabel("time (s), this panel's own range")
        ax.set_ylabel("total load (t)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{title}\nEACH PANEL HAS ITS OWN TIME RANGE (in its title)")
    return fig


def plot_constraint_study(results, *, title: str, window: tuple[float, float]) -> Figure:
    """Load and valve voltage of runs that differ in how they meet the 0-24 V limit.

    Left column: the time ``window`` (the transient); right column: the whole run.  Top:
    load with its set-point; bottom: the voltage that reached the plant (solid) with the
    valve range shaded, and for a run whose command left the range also the commanded
    voltage (dotted; the valve clipped it).  The bottom-right axis is symmetric-log so
    that a wound-up command and the 0-24 V band are both readable.  Used by the
    constraint study of ``pavedesign reproduce``.

    Parameters
    ----------
    results
        :class:`pavedesign.sim.SimResult` of the same scenario.
    title
        Figure title.
    window
        ``(t0, t1)`` of the left column (s).

    Returns
    -------
    matplotlib.figure.Figure
        With one figure legend below the axes.
    """
    results = list(results)
    t0, t1 = window
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise ValueError(f"window = {window!r} must be (t0, t1) with t0 < t1")
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained", sharex="col")
    lo, hi = results[0].valve_range
    ref = results[0]
    left_range = [not np.all((r.u >= lo) & (r.u <= hi)) for r in results]
    for col, (a, b) in enumerate(((t0, t1), (float(ref.t[0]), float(ref.t[-1])))):
        ax_y, ax_u = axes[0, col], axes[1, col]
        ax_y.plot(ref.t, ref.r, color="k", ls="--", lw=1.2, label="set-point r", zorder=3)
        _valve_band(ax_u, lo, hi)
        for i, res in enumerate(results):
            st = _style(res.controller, i)
            tag = st["label"].split(")")[0] + ")" if st["label"].startswith("(") else st["label"]
            kw = {"color": st["color"], "ls": st["ls"], "alpha": 0.6 if left_range[i] else 1.0}
            applied = res.u if res.u_applied is None else res.u_applied
            lab = (
                f"{tag} commanded ({np.nanmin(res.u):.4g} to {np.nanmax(res.u):.4g} V; "
                "the valve clips it)"
            )
            if col == 1 and left_range[i]:  # a wound-up run: its min-max envelope per bin
                for ax, sig, alpha in ((ax_y, res.y, 0.45), (ax_u, applied, 0.45),
                                       (ax_u, res.u, 0.2)):  # fmt: skip
                    tm, a_lo, a_hi, _ = minmax_bins(res.t, sig, ENVELOPE_S)
                    ax.fill_between(tm, a_lo, a_hi, color=st["color"], alpha=alpha, lw=0)
                continue
            ax_y.plot(res.t, res.y, lw=1.3, label=st["label"], **kw)
            ax_u.step(res.t, applied, where="post", lw=1.3, **kw)
            if left_range[i]:
                ax_u.step(res.t, res.u, where="post", color=st["color"], ls=":", lw=1.0, label=lab)
        ax_y.set_xlim(a, b)
        ax_u.set_xlabel("time (s)")
        ax_y.set_ylabel(_output_label(ref))
        ax_u.set_ylabel("valve voltage u (V)")
        ax_y.grid(True, alpha=0.3)
        ax_u.grid(True, alpha=0.3)
    span = hi - lo
    # left: the transient of the runs that stay in range; a run that leaves it is cut
    inside = [r for r, out in zip(results, left_range, strict=True) if not out] or results
    ys = np.concatenate([np.asarray(r.y)[(r.t >= t0) & (r.t <= t1)] for r in inside])
    pad = 0.1 * (float(ys.max()) - float(ys.min()) or 1.0)
    axes[0, 0].set_ylim(float(ys.min()) - pad, float(ys.max()) + pad)
    axes[1, 0].set_ylim(lo - 1.25 * span, hi + 1.5 * span)
    axes[1, 1].set_yscale("symlog", linthresh=max(abs(lo), abs(hi), 1.0))
    axes[0, 0].set_title(f"{t0:g}-{t1:g} s (traces beyond the axes are cut)")
    axes[0, 1].set_title(f"whole run (a wound-up run: min-max over each {ENVELOPE_S:g} s)")
    axes[1, 0].set_title("voltage reaching the plant (as the load), commanded (dotted)")
    axes[1, 1].set_title("the same, symmetric-log scale (pale: commanded, min-max)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    more = axes[1, 0].get_legend_handles_labels()
    fig.legend(handles + more[0], labels + more[1], loc="outside lower center", ncol=3,
               fontsize="small")  # fmt: skip
    fig.suptitle(title)
    return fig


#: Key of the PNG text chunk in which :func:`save_figure` stores what a figure shows.
FIGURE_METADATA_KEY = "pavedesign-figure"


def figure_texts(fig: Figure) -> dict[str, Any]:
    """What a figure says in words: per axes with data its title, x and y labels (those
    of a sharing axes where it has none) and legend labels, and the labels of the
    figure's own legends."""

    def legend(leg: Any) -> list[str]:
        return [tx.get_text() for tx in leg.get_texts()] if leg is not None else []

    def label(ax: Any, which: str) -> str:
        """The axis label, or that of an axes sharing the axis (drawn once per column)."""
        shared = getattr(ax, f"get_shared_{which}_axes")().get_siblings(ax)
        own = getattr(ax, f"get_{which}label")()
        return own or next((t for a in shared if (t := getattr(a, f"get_{which}label")())), "")

    axes = [
        {"title": ax.get_title(), "xlabel": label(ax, "x"), "ylabel": label(ax, "y"),
         "legend": legend(ax.get_legend())}
        for ax in fig.axes
        if ax.has_data()
    ]  # fmt: skip
    return {"suptitle": fig.get_suptitle(), "axes": axes,
            "legends": [t for leg in fig.legends for t in legend(leg)]}  # fmt: skip


def save_figure(fig: Figure, path: Any, *, dpi: int = 110) -> Any:
    """Save ``fig`` as a PNG with :func:`figure_texts` (JSON) in its text chunk
    :data:`FIGURE_METADATA_KEY`, so that a test can read the labels back; close it."""
    import json

    fig.savefig(path, dpi=dpi, metadata={FIGURE_METADATA_KEY: json.dumps(figure_texts(fig))})
    plt.close(fig)
    return path


def _loops(loops: LoopAnalysis | Sequence[LoopAnalysis]) -> list[LoopAnalysis]:
    return [loops] if hasattr(loops, "margins") else list(loops)  # type: ignore[list-item]


def _label(a: LoopAnalysis) -> str:
    return f"{a.controller} (dt = {a.dt:g} s)"


def plot_loop_bode(
    loops: LoopAnalysis | Sequence[LoopAnalysis],
    *,
    title: str = "Loop transfer L broken at the plant input",
    marks: Sequence[tuple[float, str]] = (),
) -> Figure:
    """Bode plot of one or more loops (:func:`pavedesign.analysis.loop`), margins marked.

    Each loop is drawn up to its Nyquist frequency; its gain crossover (phase margin)
    and phase crossover (gain margin) are marked with the margin's value.

    Parameters
    ----------
    loops
        One :class:`~pavedesign.analysis.LoopAnalysis` or several.
    title
        Figure title.
    marks
        ``(frequency in rad/s, label)`` drawn as vertical lines (e.g. the plant's modes).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (am, ap) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, layout="constrained")
    phases = []
    w_low = math.inf
    for i, a in enumerate(_loops(loops)):
        w = a.frequency_grid()
        w_low = min(w_low, float(w[0]))
        Lw = a.frequency_response(w)
        m = a.margins
        c = _style(a.controller, i)["color"]
        ph_all = np.degrees(np.unwrap(np.angle(Lw)))
        phases.append(ph_all)
        gm = (f"GM {m.gain_margin_db:.1f} dB @ " + (f"{m.w_gain_margin:.3g} rad/s"
              if m.w_gain_margin > 0 else f"0 rad/s (drawn at {w[0]:.0e})")
              if np.isfinite(m.gain_margin_db) else "GM inf")  # fmt: skip
        pm = (f"PM {m.phase_margin_deg:.1f} deg @ {m.w_phase_margin:.3g} rad/s"
              if np.isfinite(m.w_phase_margin) else "PM inf")  # fmt: skip
        am.semilogx(w, 20 * np.log10(np.abs(Lw)), lw=1.2, color=c,
                    label=f"{_label(a)}: {gm}; {pm}")  # fmt: skip
        ap.semilogx(w, ph_all, lw=1.2, color=c)
        if np.isfinite(m.w_phase_margin):
            pw = m.w_phase_margin
            am.plot([pw], [0.0], "o", color=c, ms=5)
            ap.plot([pw], [ph_all[int(np.argmin(np.abs(w - pw)))]], "o", color=c, ms=5)
        if np.isfinite(m.w_gain_margin) and np.isfinite(m.gain_margin_db):
            gw = max(m.w_gain_margin, w[0])
            am.plot([gw, gw], [0.0, -m.gain_margin_db], color=c, lw=2.0, alpha=0.7)
    am.plot([], [], "o", color="0.3", ms=5, label="phase margin: where |L| = 0 dB")
    am.plot([], [], color="0.3", lw=2.0, alpha=0.7,
            label="gain margin: stem from |L| up to 0 dB where arg L = -180 deg")  # fmt: skip
    for ax in (am, ap):
        for f, _text in marks:
            ax.axvline(f, color="0.6", lw=0.8, ls=":")
        ax.grid(True, which="both", alpha=0.3)
    for f, text in marks:
        am.annotate(text, (f, 0.02), xycoords=("data", "axes fraction"), fontsize=7,
                    rotation=90, va="bottom", ha="right", color="0.4")  # fmt: skip
    am.axhline(0.0, color="k", lw=0.8)
    ph = np.concatenate(phases) if phases else np.array([-180.0])
    lo, hi = float(np.min(ph)) - 30.0, float(np.max(ph)) + 30.0
    for k in range(int(np.floor((lo + 180.0) / 360.0)), int(np.ceil((hi + 180.0) / 360.0)) + 1):
        if lo <= -180.0 + 360.0 * k <= hi:
            ap.axhline(-180.0 + 360.0 * k, color="k", lw=0.6, ls="--")
    ap.set_ylim(lo, hi)
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("arg L (deg)")
    ap.set_xlabel(f"frequency (rad/s); a margin at 0 rad/s is drawn at {w_low:.0e} rad/s")
    fig.legend(*am.get_legend_handles_labels(), loc="outside lower center", fontsize=7, ncol=1)
    am.set_title(title)
    return fig


def plot_loop_nyquist(
    loops: LoopAnalysis | Sequence[LoopAnalysis],
    *,
    title: str = "Nyquist plot of L",
    radius: float = 3.0,
) -> Figure:
    """Nyquist plot with the unit circle and, per loop, the circle of radius ``1/Ms``
    about -1 that ``L`` touches at its sensitivity peak.

    Parameters
    ----------
    loops
        One :class:`~pavedesign.analysis.LoopAnalysis` or several.
    title
        Figure title.
    radius
        Half-width of the window around the origin (the lightly damped resonance sends
        ``L`` far out; the margins are read near -1).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(6, 6), layout="constrained")
    th = np.linspace(0.0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8, ls="--", label="unit circle")
    ax.plot([-1.0], [0.0], "k+", ms=10)
    for i, a in enumerate(_loops(loops)):
        w = a.frequency_grid()
        Lw = a.frequency_response(w)
        c = _style(a.controller, i)["color"]
        ax.plot(Lw.real, Lw.imag, lw=1.2, label=_label(a), color=c)
        ax.plot(Lw.real, -Lw.imag, lw=0.8, ls=":", color=c)
        r = 1.0 / a.margins.Ms
        ax.plot(-1.0 + r * np.cos(th), r * np.sin(th), color=c, lw=0.8,
                label=f"1/Ms = {r:.2f}")  # fmt: skip
    ax.set_xlim(-radius, radius)
    ax.set_ylim(-radius, radius)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title)
    return fig


def plot_sensitivities(
    loops: LoopAnalysis | Sequence[LoopAnalysis], *, title: str = "|S| and |T|"
) -> Figure:
    """Magnitudes of the sensitivity :math:`S = 1/(1 + L)` and the complementary
    sensitivity :math:`T = L/(1 + L)`, peaks Ms and Mt marked.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (a_s, a_t) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, layout="constrained")
    for i, a in enumerate(_loops(loops)):
        w = a.frequency_grid()
        m = a.margins
        c = _style(a.controller, i)["color"]
        a_s.semilogx(w, 20 * np.log10(np.abs(a.sensitivity(w))), lw=1.2, color=c,
                     label=f"{_label(a)}: Ms = {m.Ms:.2f}")  # fmt: skip
        a_t.semilogx(w, 20 * np.log10(np.abs(a.complementary_sensitivity(w))), lw=1.2, color=c,
                     label=f"{_label(a)}: Mt = {m.Mt:.2f}")  # fmt: skip
        a_s.plot([max(m.w_ms, w[0])], [20 * np.log10(m.Ms)], "o", color=c, ms=5)
        a_t.plot([max(m.w_mt, w[0])], [20 * np.log10(m.Mt)], "o", color=c, ms=5)
    for ax, name in ((a_s, "|S| (dB)"), (a_t, "|T| (dB)")):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylabel(name)
        ax.legend(fontsize=8)
    a_t.set_xlabel("frequency (rad/s)")
    a_s.set_title(title)
    return fig
