"""The records of closed-loop runs: one run (:class:`SimResult`) or many (:class:`BatchResult`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import DEFAULT_VALVE_RANGE

__all__ = ["BatchResult", "SimResult"]


def frozen(a: Any) -> np.ndarray:
    """A read-only float copy of ``a``."""
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class SimResult:
    """The record of one closed-loop run.  Arrays are read-only.

    Attributes
    ----------
    t
        Time (s), shape ``(T,)``: the sampling instants, or the finer grid of
        ``dt/substeps`` when the run was recorded between samples.
    r
        Reference (output unit), ``(T,)``.
    y
        True plant output (total load in tonne-force by default), ``(T,)``.
    u
        Valve voltage commanded by the controller (V), ``(T,)``, held over the sample.
    x
        Plant state ``(x, v_x, y, v_y, p)`` in SI, ``(T, 5)``.
    d
        Disturbance input applied, ``(Q_B [m^3/s], F_d [N])``, nominal plus the
        scenario's deviation, ``(T, 2)``.
    telemetry
        Controller telemetry by name, each ``(T,)`` (NaN where a step did not report it).
    controller, scenario
        Names of the controller and of the scenario.
    dt
        Controller sampling time (s).
    output
        Name of the controlled output.
    u_applied
        Voltage that reached the plant (V): ``u`` clipped to the valve range, a
        non-finite command replaced by the previous voltage.
    y_measured
        Output as the controller measured it (with noise), ``(T,)``.
    substeps
        Plant records per controller sample.
    valve_range
        The plant's valve range (V).
    engine
        The engine that ran it: ``"python"`` (the per-sample loop) or ``"compiled"``.
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x: np.ndarray
    d: np.ndarray
    telemetry: dict[str, np.ndarray]
    controller: str
    scenario: str
    dt: float
    output: str = "load_t"
    u_applied: np.ndarray | None = None
    y_measured: np.ndarray | None = None
    substeps: int = 1
    valve_range: tuple[float, float] = field(default=DEFAULT_VALVE_RANGE)
    engine: str = "python"

    @property
    def y_model(self) -> np.ndarray | None:
        """The reference-model output ``y_m`` (telemetry ``"y_m"``), or ``None``."""
        return self.telemetry.get("y_m")

    @property
    def error(self) -> np.ndarray:
        """Tracking error against the set-point, ``y - r``."""
        return self.y - self.r

    @property
    def n_samples(self) -> int:
        """Number of recorded points ``T``."""
        return int(self.t.size)


@dataclass(frozen=True)
class BatchResult:
    """Records of ``R`` closed-loop runs of ``T`` samples.

    Attributes
    ----------
    t
        Time (s), ``(T,)``: the sampling instants ``k * dt`` (``dt = 1`` if none was
        given), or the record grid of ``dt / substeps`` (:func:`pavedesign.sim.run`).
    y
        Plant output, ``(R, T)``.
    u
        Input: the applied one of the linear batch (after the clamp), the commanded one
        of a per-sample run (:attr:`SimResult.u`), ``(R, T)``.
    r
        Reference, ``(R, T)`` (broadcast view when it was shared).
    x
        States ``(R, T, n)`` if recorded, else ``None``.
    n_clamped
        Samples per run at which the valve range changed (or would have changed) ``u``,
        ``(R,)``.
    diverged
        Runs whose output became non-finite, ``(R,)``.
    telemetry
        Controller telemetry by name, each ``(R, T)``: the per-sample runs' (empty for the
        linear batch).
    engines
        The engine of each run (``"batch"``, ``"compiled"``, ``"python"``; empty when the
        linear simulator was called directly).
    exact
        Per run, whether it is the controller's own closed loop: always for the per-sample
        engines; for the linear batch, where its linear law equals the controller
        (:func:`pavedesign.sim.run`).  ``None`` when not known.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r: np.ndarray
    x: np.ndarray | None
    n_clamped: np.ndarray
    diverged: np.ndarray
    telemetry: dict[str, np.ndarray] = field(default_factory=dict)
    engines: tuple[str, ...] = ()
    exact: np.ndarray | None = None

    @property
    def n_runs(self) -> int:
        """Number of runs ``R``."""
        return int(self.y.shape[0])

    @property
    def error(self) -> np.ndarray:
        """``y - r``, ``(R, T)``."""
        return self.y - self.r

    @property
    def engine(self) -> str:
        """The engine of the runs, ``"+"``-joined when they differ (``"batch+python"``)."""
        return "+".join(dict.fromkeys(sorted(self.engines)))


def stack_runs(results: Sequence[SimResult]) -> BatchResult:
    """The :class:`BatchResult` of per-sample runs on one time grid (``n_clamped``
    counts their samples, as the linear batch's)."""
    stack = lambda get: frozen(np.stack([get(res) for res in results]))  # noqa: E731
    keys = sorted({k for res in results for k in res.telemetry})
    nan = np.full(results[0].t.size, np.nan)
    y, u = stack(lambda s: s.y), stack(lambda s: s.u)
    ua = stack(lambda s: s.u if s.u_applied is None else s.u_applied)
    return BatchResult(
        t=results[0].t, y=y, u=u, r=stack(lambda s: s.r), x=stack(lambda s: s.x),
        n_clamped=np.count_nonzero((ua != u)[:, :: results[0].substeps], axis=1),
        diverged=~np.all(np.isfinite(y), axis=1),
        telemetry={k: stack(lambda s, k=k: s.telemetry.get(k, nan)) for k in keys},
        engines=tuple(res.engine for res in results), exact=np.ones(len(results), dtype=bool),
    )  # fmt: skip
