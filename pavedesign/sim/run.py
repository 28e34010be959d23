"""The one entry point of closed-loop simulation: :func:`run` chooses the engine."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal, overload

import numpy as np

from ..checks import check_positive_int
from ..errors import SettingsError
from ..plant import Plant, load_model
from ..scenarios import Scenario
from .batch import (
    discrete_models,
    simulate_batch_scenario,
    simulate_loops,
    simulate_pid_batch,
    stacked_starts,
)
from .python import simulate
from .record import expand_batch
from .result import BatchResult, SimResult, stack_runs

__all__ = ["ENGINES", "run"]

#: The names ``run`` takes for ``engine``.
ENGINES = ("auto", "python", "batch", "compiled")


@overload
def run(
    controller_or_factory: Any,
    scenario: Scenario,
    *,
    plants: Plant | None = None,
    engine: Literal["auto", "python", "compiled"] = "auto",
    output: str = "load_t",
    substeps: int = 1,
    **options: Any,
) -> SimResult: ...


@overload
def run(
    controller_or_factory: Any,
    scenario: Scenario,
    *,
    plants: Sequence[Plant],
    engine: str = "auto",
    output: str = "load_t",
    substeps: int = 1,
    **options: Any,
) -> BatchResult: ...


@overload
def run(
    controller_or_factory: Any,
    scenario: Scenario,
    *,
    plants: Plant | Sequence[Plant] | None = None,
    engine: str = "auto",
    output: str = "load_t",
    substeps: int = 1,
    **options: Any,
) -> SimResult | BatchResult: ...


def run(
    controller_or_factory: Any,
    scenario: Scenario,
    *,
    plants: Plant | Sequence[Plant] | None = None,
    engine: str = "auto",
    output: str = "load_t",
    substeps: int = 1,
    **options: Any,
) -> SimResult | BatchResult:
    """Run ``scenario`` in closed loop (paper Fig. 4) on one plant or many.

    The engines:

    - ``"python"``: :func:`pavedesign.sim.simulate`, the per-sample loop, any controller
      and every option (noise, the integrator ...);
    - ``"compiled"``: the constrained DMPC's loop in C (:mod:`pavedesign.sim.compiled`)
      for a :class:`~pavedesign.dmpc.ConstrainedDMPC`; where the C does not cover the
      controller or no compiler is present, the Python loop (the result says so);
    - ``"batch"``: the vectorised linear simulator (:mod:`pavedesign.sim.batch`) on all
      plants at once, with the controller's linear law: the gain law of Eq. 39 of a
      :class:`~pavedesign.dmpc.DMPCController` (its clamp as the controller's) or of a
      :class:`~pavedesign.dmpc.ConstrainedDMPC` (unclamped: its QP is inactive while
      ``u`` stays in the valve range), the observer-based DMPC's law with its clamp, the
      linear :class:`~pavedesign.pid.PID` loop (unclamped, no disturbance).
      ``BatchResult.exact`` marks the runs equal to the controller's own loop.

    Every engine records its runs on the same grid: the samples, or with ``substeps``
    the plant between them every ``dt / substeps`` (exact ZOH, the held input and
    disturbance: :mod:`pavedesign.sim.record`), as :func:`~pavedesign.sim.simulate`
    records it; ``substeps`` does not choose the engine.

    ``engine="auto"`` chooses:

    1. with ``options``: ``"python"``;
    2. one plant: ``"compiled"`` for a ConstrainedDMPC that the C covers, else ``"python"``;
    3. many plants and a controller with a linear law: ``"batch"``, and the runs that are
       not exact again on the one-plant engine of rule 2;
    4. else ``"python"`` on each plant.

    Parameters
    ----------
    controller_or_factory
        A controller (``dt``, ``reset``, ``step``: :mod:`pavedesign.loop`; reset at the
        start of each run) or a ``() -> controller`` called for each run.
    scenario
        Reference and disturbances (:mod:`pavedesign.scenarios`).
    plants
        One plant (default :func:`pavedesign.plant.load_model`) or a sequence of plants.
    engine
        One of :data:`ENGINES`.
    output
        Controlled output.
    substeps
        Records per controller sample, every engine (1: the samples;
        :func:`pavedesign.metrics.record_substeps` gives the metrics' grid).
    **options
        Options of :func:`pavedesign.sim.simulate` (``noise_std``, ``seed``, ``method``,
        ``u0``, ``x0``, ``sensor_noise``): the Python loop only.

    Returns
    -------
    SimResult or BatchResult
        A :class:`SimResult` for one plant (a one-run :class:`BatchResult` with
        ``engine="batch"``), a :class:`BatchResult` for a sequence; ``engine`` says which
        engine ran (``BatchResult.engines``: per run).

    Raises
    ------
    SettingsError
        For an unknown ``engine``, or one that does not apply to the controller or the
        options (the message names the field).
    """
    factory = _factory(controller_or_factory)
    one = plants is None or isinstance(plants, Plant)
    if plants is None or isinstance(plants, Plant):
        seq = [load_model() if plants is None else plants]
    else:
        seq = list(plants)
    if not seq:
        raise SettingsError("plants is empty; give at least one Plant")
    substeps = check_positive_int("substeps", substeps)
    ctrl = factory()
    chosen = _choose(ctrl, engine, one, options)
    if chosen == "batch":
        res = _batch(ctrl, seq, scenario, output, substeps)
        if engine == "auto":
            res = _rerun_inexact(res, factory, scenario, seq, output, substeps)
        return res
    given = [ctrl]
    make = lambda: given.pop() if given else factory()  # noqa: E731  # the first run: ctrl
    if chosen == "compiled":
        from .compiled import run_compiled

        results = run_compiled(seq, make, scenario, output=output, substeps=substeps)
    else:
        results = [simulate(p, make(), scenario, output=output, substeps=substeps, **options)
                   for p in seq]  # fmt: skip
    return results[0] if one else stack_runs(results)


def _factory(obj: Any) -> Callable[[], Any]:
    if hasattr(obj, "step") and hasattr(obj, "dt"):
        return lambda: obj
    if callable(obj):
        return obj
    raise SettingsError(
        f"controller_or_factory = {obj!r} is neither a controller (dt, reset, step) nor a "
        "() -> controller factory"
    )


def _choose(ctrl: Any, engine: str, one: bool, options: dict) -> str:
    """The engine of a run by the rules of :func:`run`."""
    from ..dmpc import ConstrainedDMPC
    from .compiled import supported

    if engine not in ENGINES:
        raise SettingsError(f"engine = {engine!r}; choose one of {list(ENGINES)}")
    if engine in ("batch", "compiled") and options:
        raise SettingsError(
            f"engine = {engine!r} takes no options of simulate ({sorted(options)}); use "
            "engine='python'"
        )
    if engine == "compiled" and not isinstance(ctrl, ConstrainedDMPC):
        raise SettingsError(
            f"engine = 'compiled' runs a ConstrainedDMPC, not a {type(ctrl).__name__}; use "
            "engine='python' or 'auto'"
        )
    if engine == "batch" and _law_kind(ctrl) is None:
        raise SettingsError(
            f"engine = 'batch' needs a controller with a linear law (DMPCController, "
            f"ConstrainedDMPC without observer, PID), not a {type(ctrl).__name__}; use "
            "engine='python' or 'auto'"
        )
    if engine != "auto":
        return engine
    if options:
        return "python"
    if not one and _law_kind(ctrl) is not None:
        return "batch"
    return "compiled" if supported(ctrl) else "python"


def _law_kind(ctrl: Any) -> str | None:
    """Which linear law the batch runs for ``ctrl`` (``None``: none)."""
    from ..dmpc import ConstrainedDMPC, DMPCController
    from ..pid import PID

    observer = getattr(ctrl, "observer", None) is not None
    if isinstance(ctrl, DMPCController):
        return "observer" if observer else "dmpc"
    if isinstance(ctrl, ConstrainedDMPC) and not observer:
        return "constrained"
    return "pid" if isinstance(ctrl, PID) else None


def _batch(
    ctrl: Any, plants: list[Plant], scenario: Scenario, output: str, substeps: int
) -> BatchResult:
    """The linear batch of the controller's law on every plant, ``exact`` and ``engines``
    set, recorded with ``substeps`` (:func:`run`)."""
    kind, dt = _law_kind(ctrl), float(ctrl.dt)
    r, u0, x0, d = stacked_starts(plants, scenario, dt, output)
    lo, hi = plants[0].valve_range
    if kind == "pid":
        Ad, Bd, Cd, _ = discrete_models(plants, dt, output)
        y0 = np.einsum("rn,rn->r", Cd, x0)
        res = simulate_pid_batch(Ad, Bd, Cd, ctrl.gains, r, dt=dt, u0=u0, y0=y0, b=ctrl.b,
                                 u_min=lo, u_max=hi, x0=x0 if substeps > 1 else None)  # fmt: skip
        nominal = np.stack([p.nominal_disturbance for p in plants])[:, None, :]
        exact = (res.n_clamped == 0) & bool(np.all(d == nominal))
        d = np.broadcast_to(nominal, d.shape)  # the linear PID loop's disturbance
    elif kind == "observer":
        res = _observer_batch(ctrl, plants, r, u0, x0, d, output)
        exact = (res.n_clamped == 0) | bool(ctrl.clamp)
    else:
        clamp = kind == "dmpc" and bool(ctrl.clamp)
        res = simulate_batch_scenario(plants, ctrl.design.K[0], scenario, dt, output=output,
                                      clamp=clamp, record_states=True)  # fmt: skip
        if kind == "constrained":  # its QP is inactive while u stays inside its limits
            lo, hi = ctrl.u_min[0], ctrl.u_max[0]
            limits = ctrl.constraints
            if not (np.all(np.isinf(ctrl.du_min)) and np.all(np.isinf(ctrl.du_max))
                    and getattr(limits, "y_min", None) is None
                    and getattr(limits, "y_max", None) is None):  # fmt: skip
                lo, hi = np.inf, -np.inf  # rate or output limits: never the linear law
        exact = np.all((res.u >= lo) & (res.u <= hi), axis=1)
    res = BatchResult(
        res.t, res.y, res.u, res.r, res.x, res.n_clamped, res.diverged,
        engines=("batch",) * res.n_runs, exact=np.asarray(exact & ~res.diverged, dtype=bool),
    )  # fmt: skip
    return expand_batch(res, plants, scenario, d, dt, substeps, output=output)


def _observer_batch(
    ctrl: Any, plants: list[Plant], r: np.ndarray, u0: np.ndarray, x0: np.ndarray,
    d: np.ndarray, output: str,
) -> BatchResult:  # fmt: skip
    """The observer-based DMPC's law (:meth:`~pavedesign.estimation.ObserverDesign.law`,
    state :math:`[\\bar\\chi; u(k-1)]`, input :math:`[z; r; u_a]`) on each plant's
    measured signals ``z = C_s x`` (exact), starting at rest as the controller's reset:
    :math:`\\bar\\chi = [0; C_s x_0]`, :math:`u(k-1) = u_0`; ``y`` is the controlled output."""
    law, measured = ctrl.observer.law(), tuple(ctrl.observer.measured)
    ns, dt = len(measured), float(law.dt)
    models = [p.linearize(measured + (output,)).discretize(dt, warn=False) for p in plants]
    Ad, Bd, C, Ed = (np.stack([getattr(m, k) for m in models]) for k in "ABCE")
    n = Ad.shape[-1]
    z0 = np.zeros((len(plants), law.n_states))
    z0[:, n : n + ns] = np.einsum("rsn,rn->rs", C[:, :ns], x0)
    z0[:, -1] = u0
    lo, hi = plants[0].valve_range
    res = simulate_loops(
        (Ad, Bd, C[:, :ns], Ed), law, r, x0=x0, z0=z0, d=d, u_min=lo, u_max=hi,
        clamp=bool(ctrl.clamp), dt=dt, record_states=True,
    )  # fmt: skip
    assert res.x is not None  # record_states
    y = np.einsum("rtn,rn->rt", res.x, C[:, ns])
    diverged = res.diverged | ~np.all(np.isfinite(y), axis=1)
    return BatchResult(res.t, y, res.u, res.r, res.x, res.n_clamped, diverged)


def _rerun_inexact(
    res: BatchResult,
    factory: Callable[[], Any],
    scenario: Scenario,
    plants: list[Plant],
    output: str,
    substeps: int,
) -> BatchResult:
    """``res`` with its runs that are not exact replaced by the one-plant engine's."""
    idx = np.nonzero(~np.asarray(res.exact))[0]
    if not idx.size:
        return res
    again = stack_runs([run(factory, scenario, plants=plants[i], output=output,
                            substeps=substeps) for i in idx])  # fmt: skip

    def put(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.array(a)
        out[idx] = b
        return out

    engines = np.array(res.engines, dtype=object)
    engines[idx] = again.engines
    x = None if res.x is None else put(res.x, again.x)  # type: ignore[arg-type]
    return BatchResult(res.t, put(res.y, again.y), put(res.u, again.u), res.r, x,
                       put(res.n_clamped, again.n_clamped), put(res.diverged, again.diverged),
                       engines=tuple(engines), exact=np.ones(res.n_runs, dtype=bool))  # fmt: skip
