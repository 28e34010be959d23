"""Matplotlib figures.  Imported only by the report, the CLI and the notebooks."""

from __future__ import annotations

import matplotlib
import numpy as np

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .openloop import OpenLoopResponse  # noqa: E402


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
    ax.plot(resp.t, resp.y, label=f"model, step {resp.v0:g} -> {resp.v1:g} V")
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
    ax.set_ylabel(
        f"total load ({resp.unit})"
        if resp.output.startswith("load")
        else f"{resp.output} ({resp.unit})"
    )
    ax.set_title("Open-loop step response (paper Fig. 3)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    return fig


# --------------------------------------------------------------------------- closed loop
#: Colours and labels of the controllers, the same in every figure.
CONTROLLER_STYLE: dict[str, dict[str, str]] = {
    "pid": {"color": "C0", "label": "PID (baseline)"},
    "mrac": {"color": "C2", "label": "MRAC"},
    "dmpc": {"color": "C1", "label": "DMPC (unconstrained)"},
    "dmpc_constrained": {"color": "C3", "label": "DMPC (constrained, OSQP)", "ls": "--"},
}


def _style(name: str, i: int) -> dict[str, str]:
    st = {"ls": "-"}
    st.update(CONTROLLER_STYLE.get(name, {"color": f"C{4 + i % 6}", "label": name}))
    return st


def _output_label(result) -> str:
    if result.output == "load_t":
        return "total load (t)"
    units = {"pressure": "Pa", "force": "N", "load_kN": "kN"}
    return f"{result.output} ({units.get(result.output, '')})"


def plot_responses(results, *, title: str, show_model: bool = False) -> Figure:
    """Output of several closed-loop runs of one scenario with its set-point (Fig. 5, 6, 9).

    Parameters
    ----------
    results
        :class:`pavedesign.simulate.SimResult` of the same scenario.
    title
        Figure title.
    show_model
        Also draw each run's reference-model output ``y_m`` where it has one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = list(results)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ref = results[0]
    ax.plot(ref.t, ref.r, color="k", ls="--", lw=1.2, label="set-point r")
    for i, res in enumerate(results):
        st = _style(res.controller, i)
        ax.plot(res.t, res.y, color=st["color"], ls=st["ls"], lw=1.4, label=st["label"])
        if show_model and res.y_model is not None:
            ax.plot(res.t, res.y_model, color=st["color"], ls=":", label=f"{st['label']}: y_m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(_output_label(ref))
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_controls(results, *, title: str) -> Figure:
    """Valve voltage of several runs with the valve's 0-24 V range shaded (Fig. 7, 8).

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = list(results)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    lo, hi = results[0].valve_range
    ax.axhspan(lo, hi, color="C2", alpha=0.08, zorder=0, label=f"valve range {lo:g}-{hi:g} V")
    for v in (lo, hi):
        ax.axhline(v, color="C3", lw=1.0, ls=":", zorder=1)
    for i, res in enumerate(results):
        st = _style(res.controller, i)
        ax.step(
            res.t, res.u, where="post", color=st["color"], ls=st["ls"], lw=1.2, label=st["label"]
        )
    u_all = np.concatenate([np.asarray(r.u)[np.isfinite(r.u)] for r in results])
    ax.set_ylim(min(lo, float(u_all.min())) - 1.0, max(hi, float(u_all.max())) + 1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("valve voltage u (V)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_errors(results, *, title: str, against: str = "setpoint") -> Figure:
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
        st = _style(res.controller, i)
        if against == "model":
            if res.y_model is None:
                continue
            e, lab = res.y - res.y_model, f"{st['label']}: y - y_m"
        else:
            e, lab = res.y - res.r, f"{st['label']}: y - r"
        ax.plot(res.t, e, color=st["color"], ls=st["ls"], lw=1.2, label=lab)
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
    title, ylabel, label
        Texts of the figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    Y = np.asarray(Y, dtype=float)
    ok = np.all(np.isfinite(Y), axis=1)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ax.plot(t, r, color="k", ls="--", lw=1.2, label="set-point r")
    if ok.any():
        Yo = Y[ok]
        ax.fill_between(t, Yo.min(0), Yo.max(0), color="C1", alpha=0.25, label=f"{label} min-max")
        ax.plot(t, np.median(Yo, 0), color="C1", lw=1.5, label=f"{label} median")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} ({int(ok.sum())} of {Y.shape[0]} runs finite)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig
