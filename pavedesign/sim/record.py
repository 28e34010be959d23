"""The record between the samples: a sampled run on the finer grid of ``dt / substeps``.

Every engine holds the applied input :math:`u_a(k)` and the disturbance :math:`d(k)`
over the sample (zero-order hold), so the plant between two samples follows from its
state at the sample by the exact ZOH model of Eq. 6 at :math:`h = dt / substeps`:

.. math::
    x(t_k + (j + 1) h) = A_h x(t_k + j h) + B_h u_a(k) + E_h d(k), \\quad
    j = 0, \\dots, substeps - 2, \\qquad y = C x

This is the record of :func:`pavedesign.sim.simulate` with ``substeps``: the state at
``t_k + j h`` for ``j = 0 .. substeps - 1``, the sample's input, disturbance and telemetry
held over its records, the reference evaluated at each record, one record at the last
sample.  The batch and compiled engines run on their samples and expand each run here
(:func:`expand_run`, :func:`expand_batch`), so :func:`pavedesign.sim.run` gives every
engine's run on one grid.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from ..checks import check_positive_int
from ..errors import SettingsError
from ..lti import StateSpace
from ..plant import Plant
from ..scenarios import Scenario
from .result import BatchResult, SimResult, frozen

__all__ = ["between_samples", "expand_batch", "expand_run", "hold_index"]


def hold_index(n_samples: int, substeps: int) -> np.ndarray:
    """The sample held at each record: ``min(i // substeps, n_samples - 1)`` for the
    ``(n_samples - 1) * substeps + 1`` records."""
    n = n_samples - 1
    return np.minimum(np.arange(n * substeps + 1) // substeps, n)


def between_samples(
    Ah: np.ndarray,
    Bh: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    substeps: int,
    *,
    Eh: np.ndarray | None = None,
    d: np.ndarray | None = None,
) -> np.ndarray:
    """The states of ``R`` sampled runs on the record grid (module docstring).

    Parameters
    ----------
    Ah, Bh
        The plants' exact ZOH model at ``h = dt / substeps``: ``(n, n)`` and ``(n,)``
        shared, or ``(R, n, n)`` and ``(R, n)``.
    x
        States at the samples, ``(R, T, n)``.
    u
        Applied inputs, ``(R, T)``, held over each sample.
    substeps
        Records per sample.
    Eh, d
        Disturbance matrix at ``h`` (``(n, nd)`` or ``(R, n, nd)``) and the disturbance
        ``(R, T, nd)`` held over each sample; both or neither.

    Returns
    -------
    numpy.ndarray
        ``(R, (T - 1) substeps + 1, n)``; every ``substeps``-th record is ``x``.
    """
    s = check_positive_int("substeps", substeps)
    x = np.asarray(x, dtype=float)
    R, T, n = x.shape
    A = np.broadcast_to(np.asarray(Ah, dtype=float), (R, n, n))
    B = np.broadcast_to(np.asarray(Bh, dtype=float), (R, n))
    held = np.asarray(u, dtype=float)[:, :-1, None] * B[:, None, :]  # B_h u_a(k)
    if (Eh is None) != (d is None):
        raise SettingsError("give both Eh and d (disturbance matrix and input), or neither")
    if Eh is not None and d is not None:
        E = np.broadcast_to(np.asarray(Eh, dtype=float), (R, n, np.shape(d)[-1]))
        held = held + np.einsum("rab,rkb->rka", E, np.asarray(d, dtype=float)[:, :-1])
    out = np.empty((R, T - 1, s, n))
    xj = x[:, :-1]
    out[:, :, 0] = xj
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(1, s):
            xj = np.einsum("rab,rkb->rka", A, xj) + held
            out[:, :, j] = xj
    return np.concatenate([out.reshape(R, (T - 1) * s, n), x[:, -1:]], axis=1)


#: The models at ``h`` of the plants seen, by ``(id, h, output)``, with the plant itself
#: (an id is reused once its object is gone); a Monte Carlo runs every controller on the
#: same plants.  Beyond 1024 entries it starts over.
_MODELS: dict[tuple[int, float, str], tuple[Plant, StateSpace]] = {}


def _fine_model(plant: Plant, h: float, output: str) -> StateSpace:
    """``plant``'s exact ZOH model at ``h`` (Eq. 6), once per process."""
    key = (id(plant), h, output)
    hit = _MODELS.get(key)
    if hit is not None and hit[0] is plant:
        return hit[1]
    if len(_MODELS) >= 1024:
        _MODELS.clear()
    model = plant.linearize(output).discretize(h, warn=False)
    _MODELS[key] = (plant, model)
    return model


def _fine_models(
    plants: Sequence[Plant], h: float, output: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``A_h, B_h, C, E_h`` of each plant, stacked (one model for a shared plant)."""
    unique = {id(p): p for p in plants}
    models = {i: _fine_model(p, h, output) for i, p in unique.items()}
    if len(models) == 1:
        (m,) = models.values()
        return m.A, m.B[:, 0], m.C[0], m.E
    ms = [models[id(p)] for p in plants]
    return (np.stack([m.A for m in ms]), np.stack([m.B[:, 0] for m in ms]),
            np.stack([m.C[0] for m in ms]), np.stack([m.E for m in ms]))  # fmt: skip


def _held(values: Mapping[str, np.ndarray], hold: np.ndarray) -> dict[str, np.ndarray]:
    return {k: frozen(np.asarray(v)[..., hold]) for k, v in values.items()}


def expand_batch(
    res: BatchResult,
    plants: Sequence[Plant],
    scenario: Scenario,
    d: np.ndarray,
    dt: float,
    substeps: int,
    *,
    output: str = "load_t",
) -> BatchResult:
    """``res`` (one output and input, states recorded) on the record grid of ``dt /
    substeps``: :func:`between_samples` on each run's plant with the disturbance ``d``
    ``(R, T, nd)`` the runs were simulated with; ``y = C x``, ``u`` and the telemetry
    held, ``r`` of the scenario on the record grid.  ``n_clamped`` still counts samples.
    With ``substeps = 1``: ``res``."""
    s = check_positive_int("substeps", substeps)
    if s == 1:
        return res
    if res.x is None:
        raise SettingsError("expand_batch needs the runs' states (record_states=True)")
    h = dt / s
    Ah, Bh, C, Eh = _fine_models(plants, h, output)
    X = between_samples(Ah, Bh, res.x, res.u, s, Eh=Eh, d=d)
    with np.errstate(over="ignore", invalid="ignore"):
        y = np.einsum("rtn,rn->rt", X, np.broadcast_to(C, (res.n_runs, C.shape[-1])))
    hold = hold_index(res.t.size, s)
    t = np.arange(hold.size) * h
    r = np.broadcast_to(scenario.signals(t)[0], y.shape)
    diverged = np.asarray(res.diverged) | ~np.all(np.isfinite(y), axis=1)
    return dataclasses.replace(
        res, t=t, y=y, u=np.asarray(res.u)[:, hold], r=r, x=X, diverged=diverged,
        telemetry=_held(res.telemetry, hold),
    )  # fmt: skip


def expand_run(res: SimResult, plant: Plant, scenario: Scenario, substeps: int) -> SimResult:
    """A run recorded on its samples (``res.substeps == 1``) on the record grid of ``dt /
    substeps``, as :func:`pavedesign.sim.simulate` with ``substeps`` records it
    (module docstring).  With ``substeps = 1``: ``res``."""
    s = check_positive_int("substeps", substeps)
    if s == 1:
        return res
    if res.substeps != 1:
        raise SettingsError(f"the run is already recorded with substeps = {res.substeps}")
    h = res.dt / s
    Ah, Bh, C, Eh = _fine_models([plant], h, res.output)
    ua = res.u if res.u_applied is None else res.u_applied
    X = between_samples(Ah, Bh, res.x[None], ua[None], s, Eh=Eh, d=res.d[None])[0]
    hold = hold_index(res.t.size, s)
    t = np.arange(hold.size) * h
    held = _held({"u": res.u, "d": res.d.T}, hold)
    return dataclasses.replace(
        res, t=frozen(t), r=frozen(scenario.signals(t)[0]), y=frozen(X @ C), x=frozen(X),
        u=held["u"], d=frozen(held["d"].T), telemetry=_held(res.telemetry, hold),
        u_applied=None if res.u_applied is None else frozen(res.u_applied[hold]),
        y_measured=None if res.y_measured is None else frozen(res.y_measured[hold]),
        substeps=s,
    )  # fmt: skip
