"""The loop analysis of ``pavedesign reproduce``: margins of every linear default loop,
``fig16_loops.png`` and the margins section of ``report.md``.

A section of its own (function :func:`loops_section`), so that the report's writer only
appends it.  Every number of its text is read from :func:`pavedesign.analysis.loop` and
:func:`pavedesign.lti.discretization_diagnostics` of the run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..analysis import LoopAnalysis, loop
from ..defaults import default_controller
from ..lti import discretization_diagnostics
from ..plant import Plant

__all__ = [
    "LOOPS",
    "LOOPS_FIGURE",
    "loop_analyses",
    "loops_section",
    "plant_modes",
    "write_loops_figure",
]

#: The figure of the loops (Bode of every linear default loop, margins marked).
LOOPS_FIGURE = "fig16_loops.png"
#: ``(controller, dt)`` of the loops analysed: the defaults (``dt = None``) and each at the
#: other sampling time of the study (the DMPC redesigned at it; the PID's and MRAC's gains
#: kept).  ``dmpc_constrained`` is the ``dmpc`` loop while no constraint is active.
LOOPS: tuple[tuple[str, float | None], ...] = (
    ("pid", None),
    ("mrac", None),
    ("dmpc", None),
    ("pid", 0.1),
    ("mrac", 0.01),
    ("dmpc", 0.01),
)


def loop_analyses(plant: Plant) -> dict[tuple[str, float | None], LoopAnalysis]:
    """:func:`pavedesign.analysis.loop` of each of :data:`LOOPS` on ``plant`` (the MRAC
    frozen at its final parameters of the paper's step)."""
    return {(n, dt): loop(plant, default_controller(n, plant, dt=dt)) for n, dt in LOOPS}


def plant_modes(plant: Plant) -> list[tuple[float, float]]:
    """``(omega_n, zeta)`` of the plant's lightly damped modes, slowest first."""
    d = discretization_diagnostics(plant.linearize("load_t"), 1.0)
    return sorted(d.lightly_damped)


def write_loops_figure(loops: dict[tuple[str, float | None], LoopAnalysis], plant: Plant,
                       out: Path) -> Path:  # fmt: skip
    """Write :data:`LOOPS_FIGURE`: the Bode plot of the default loops with the plant's
    lightly damped modes marked."""
    from ..plots import plot_loop_bode, save_figure

    marks = [(wn, f"mode {wn:.1f} rad/s, zeta {z:.2g}") for wn, z in plant_modes(plant)]
    fig = plot_loop_bode(
        [a for (n, dt), a in loops.items() if dt is None],
        title="Default loops broken at the plant input (margins marked)",
        marks=marks,
    )
    return save_figure(fig, out / LOOPS_FIGURE)


def _fmt(v: float, spec: str, unit: str = "") -> str:
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if math.isnan(v):
        return "-"
    return f"{v:{spec}}{unit}"


def _alias(w: float, dt: float) -> float:
    """Frequency at which a mode of ``w`` rad/s appears in signals sampled every ``dt``."""
    ws = 2 * math.pi / dt
    return abs(w - ws * round(w / ws))


def _mode_effects(a: LoopAnalysis, modes: list[tuple[float, float]]) -> str:
    m = a.margins
    parts = []
    for wn, _z in modes:
        wa = _alias(wn, a.dt)
        band = wa + np.linspace(-0.5, 0.5, 2001)  # the peak of the resonance (width zeta w)
        band = band[(band > 0) & (band < m.nyquist)]
        mag = 20 * math.log10(float(np.max(np.abs(a.frequency_response(band)))))
        seen = f"{wn:.1f} rad/s" if wa == wn or abs(wa - wn) < 1e-9 else (
            f"{wn:.1f} rad/s (above Nyquist {m.nyquist:.1f} rad/s: folded to {wa:.1f} rad/s)"
        )  # fmt: skip
        parts.append(f"|L| peaks at {mag:+.1f} dB at {seen}")
    near = [wn for wn, _ in modes if abs(_alias(wn, a.dt) - m.w_ms) < 1.5]
    peak = (
        f"its sensitivity peak Ms = {m.Ms:.2f} ({m.w_ms:.3g} rad/s) is set by the "
        f"{near[0]:.1f} rad/s mode"
        if near
        else f"its sensitivity peak Ms = {m.Ms:.2f} is at {m.w_ms:.3g} rad/s, away from the modes"
    )
    return "; ".join(parts) + f"; {peak}"


def _positive_dc(loops: dict[tuple[str, float | None], LoopAnalysis]) -> str:
    """A sentence per loop that is positive feedback at DC (``L(1)`` real and negative)."""
    out = []
    for (_n, dt), a in loops.items():
        l0 = complex(a.frequency_response(np.array([1e-9]))[0])
        if not (l0.real < 0 and abs(l0.imag) <= 1e-3 * abs(l0.real)):  # no DC gain below 0
            continue
        m = a.margins
        out.append(
            f"- `{a.controller}`{'' if dt is None else ' (non-default dt)'}: L at 0 rad/s is "
            f"{l0.real:.3g}, a positive feedback at DC"
            + (f" ({a.frozen}: the frozen law raises u as the load rises)" if a.frozen else "")
            + f".  Its gain margin @ 0 rad/s, {m.gain_margin_db:.1f} dB, is the factor "
            "1/|L(0)| by which that positive DC feedback could grow before the loop runs "
            "away; fig16 draws it at the left end of its frequency axis.  These are the "
            "margins of the loop frozen at the end of the step, not of the adaptive loop."
        )
    return "\n".join(out)


def loops_section(loops: dict[tuple[str, float | None], LoopAnalysis], plant: Plant) -> str:
    """The margins section of ``report.md``: a table of every loop of :data:`LOOPS` and
    a sentence per default loop on what the plant's lightly damped modes do to it."""
    rows = []
    for (_n, dt), a in loops.items():
        m = a.margins
        rows.append(
            "| "
            + " | ".join(
                [
                    f"{a.controller}{'' if dt is None else ' (non-default dt)'}",
                    f"{a.dt:g}",
                    _fmt(m.gain_margin_db, ".2f") + f" @ {_fmt(m.w_gain_margin, '.3g')}",
                    _fmt(m.phase_margin_deg, ".1f") + f" @ {_fmt(m.w_phase_margin, '.3g')}",
                    _fmt(m.delay_margin_s, ".3g"),
                    _fmt(m.disk_margin, ".3f"),
                    _fmt(m.Ms, ".3f") + f" @ {_fmt(m.w_ms, '.3g')}",
                    _fmt(m.Mt, ".3f"),
                    a.frozen or "-",
                ]
            )
            + " |"
        )
    header = (
        "| loop | dt (s) | GM (dB) @ rad/s | PM (deg) @ rad/s | delay margin (s) | disk "
        "margin | Ms @ rad/s | Mt | frozen |\n|---|---|---|---|---|---|---|---|---|"
    )
    modes = plant_modes(plant)
    modes_txt = ", ".join(f"{wn:.1f} rad/s (zeta = {z:.2g})" for wn, z in modes)
    effects = "\n".join(
        f"- `{a.controller}` (dt = {a.dt:g} s): {_mode_effects(a, modes)}."
        for (_n, dt), a in loops.items()
        if dt is None
    )
    return f"""### Loop margins (fig16_loops.png)

Each linear loop broken at the plant input, L = -K G on the exact ZOH of the full plant
(`pavedesign.analysis.loop`); margins on 0 < omega < pi/dt, the one nearest to
instability where L crosses more than once (as python-control's `stability_margins`).
The MRAC is frozen at its parameters at the end of the paper's step; the constrained
DMPC is the `dmpc` loop while no constraint is active.

{header}
{chr(10).join(rows)}

{_positive_dc(loops)}

The plant's lightly damped modes are {modes_txt}.  What they do to each default loop:

{effects}

![Loops](fig16_loops.png)
"""
