"""Matplotlib figures.  Imported only by the report, the CLI and the notebooks."""

from __future__ import annotations

import matplotlib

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
