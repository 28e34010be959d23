"""The vectorised linear simulator: ``R`` runs of a sampled linear loop at once.

:func:`simulate_loops` runs a discrete plant ``x(k+1) = A_d x(k) + B_d u(k) + E_d d(k)``,
``y = C_d x`` with a linear law in measurement form (:meth:`pavedesign.dmpc.DMPCDesign.law`,
:meth:`pavedesign.pid.PID.law`, :meth:`pavedesign.estimation.ObserverDesign.law`), each
run with its own law and, if wanted, its own plant; the valve clamp is the only
nonlinearity it knows.  :func:`simulate_batch` (the unconstrained DMPC of Eq. 39, one
gain per run), :func:`simulate_batch_scenario` (the same from plants and a scenario) and
:func:`simulate_pid_batch` (the linear PID loop) build on it.  They take plain arrays,
so that simulation does not depend on the controller classes; :func:`pavedesign.sim.run`
maps a controller to its law.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..checks import DEFAULT_VALVE_RANGE
from ..errors import SettingsError
from ..lti import StateSpace
from ..pid import PIDGains
from ..plant import Plant
from ..scenarios import LoopStart, Scenario
from .result import BatchResult

__all__ = [
    "discrete_models",
    "simulate_loops",
    "simulate_batch",
    "simulate_batch_scenario",
    "simulate_pid_batch",
    "stacked_starts",
]


def _as_batched(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` with a leading run axis (size 1 when shared)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        arr = arr[None]
    elif arr.ndim == len(shape) + 1 and arr.shape[1:] == shape:
        pass
    else:
        raise SettingsError(f"{name} has shape {arr.shape}, expected {shape} or (R, *{shape})")
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"{name} contains NaN or inf")
    return arr


def _squeeze_vector(value: object, n: int) -> np.ndarray:
    """Accept ``(n,)``, ``(n, 1)``, ``(1, n)`` and the same with a leading run axis."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim >= 2 and arr.shape[-2:] in ((n, 1), (1, n)):
        arr = arr.reshape(arr.shape[:-2] + (n,))
    return arr


class _Product:
    """``M v`` for a matrix shared by all runs or one per run, ``v`` of shape ``(cols, R)``.

    Chosen once, the fastest of: a shared 0/1 selection (each row copies one entry of
    ``v``, as the DMPC's state update) as slice copies; a shared column as a broadcast
    product; a shared matrix as one BLAS product; one matrix per run, stored
    ``(rows, cols, R)``, as an ``einsum`` over the contiguous run axis.
    """

    def __init__(self, M: np.ndarray) -> None:
        M = np.asarray(M, dtype=float)
        if M.ndim == 3 and np.all(M == M[:1]):
            M = M[0]
        #: (destination start, source start, length) of the runs of a selection
        self.slices: list[tuple[int, int, int]] | None = None
        self.select: np.ndarray | None = None
        if M.ndim == 2:
            unit = (np.count_nonzero(M, axis=1) == 1) & (np.max(M, axis=1) == 1.0)
            if M.shape[0] and np.all(unit):
                self.select = np.argmax(M, axis=1)
                self.slices = []
                for i, j in enumerate(self.select.tolist()):
                    if self.slices and j == self.slices[-1][1] + self.slices[-1][2]:
                        a, b, c = self.slices[-1]
                        self.slices[-1] = (a, b, c + 1)
                    else:
                        self.slices.append((i, j, 1))
            self.M = np.ascontiguousarray(M)
        else:
            self.M = np.ascontiguousarray(M.transpose(1, 2, 0))  # (rows, cols, R)

    def __call__(self, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        if self.slices is not None:
            for i, j, c in self.slices:
                out[i : i + c] = v[j : j + c]
        elif self.M.ndim == 3:
            np.einsum("ijr,jr->ir", self.M, v, out=out)
        elif self.M.shape[1] == 1:
            np.multiply(self.M, v, out=out)
        else:
            np.dot(self.M, v, out=out)
        return out


def _per_run(name: str, value: object, ndim: int) -> np.ndarray:
    """A matrix with a leading run axis (size 1 when shared); finite."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == ndim:
        arr = arr[None]
    if arr.ndim != ndim + 1:
        raise SettingsError(
            f"{name} has shape {arr.shape}; expected {ndim} axes, or {ndim + 1} with runs first"
        )
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"{name} contains NaN or inf")
    return arr


_Model = StateSpace | Sequence[np.ndarray | None]
"""A loop's plant or law: a :class:`StateSpace` or its matrices."""


def _matrices(model: _Model, name: str) -> list:
    """``[A, B, C, D]`` of a law or ``[A, B, C, E]`` of a plant, each with a run axis."""
    mats: list[np.ndarray | None]
    if isinstance(model, StateSpace):
        mats = [model.A, model.B, model.C, model.D if name == "law" else model.E]
    else:
        mats = list(model)
    return [None if M is None else _per_run(f"{name}[{i}]", M, 2) for i, M in enumerate(mats)]


def simulate_loops(
    plant: StateSpace | Sequence[np.ndarray | None],
    law: StateSpace | Sequence[np.ndarray | None],
    r: np.ndarray,
    *,
    x0: np.ndarray,
    z0: np.ndarray,
    d: np.ndarray | None = None,
    y_offset: float | np.ndarray = 0.0,
    u_min: float | None = None,
    u_max: float | None = None,
    clamp: bool = True,
    dt: float | None = None,
    record_states: bool = False,
) -> BatchResult:
    """The vectorised linear simulator: ``R`` sampled loops of a plant and a linear law.

    The plant and the law of :func:`pavedesign.lti.feedback`, one pair per run or shared
    (the law in measurement form, :meth:`pavedesign.dmpc.DMPCDesign.law`,
    :meth:`pavedesign.pid.PID.law`):

    .. math::
        y(k) = C x(k) + y_0, \\quad u(k) = C_c z(k) + D_c w(k), \\quad
        u_a(k) = \\mathrm{sat}_{[u_{min}, u_{max}]} u(k),

        z(k+1) = A_c z(k) + B_c w(k), \\quad x(k+1) = A x(k) + B u_a(k) + E d(k),

    with :math:`w = [x; y; r; u_a]` (state feedback) or :math:`[y; r; u_a]`.  Unclamped
    it is the closed loop of :func:`~pavedesign.lti.feedback` sample by sample.

    Parameters
    ----------
    plant
        A discrete :class:`~pavedesign.lti.StateSpace`, or ``(A, B, C, E)`` with an
        optional leading run axis each (``E`` may be ``None`` without ``d``).
    law
        A :class:`~pavedesign.lti.StateSpace`, or ``(A_c, B_c, C_c, D_c)``, each with an
        optional leading run axis.
    r
        Reference: ``(T,)`` or ``(R, T)`` for one output, ``(q, T)`` or ``(R, q, T)``.
    x0, z0
        Initial plant and law states, ``(n,)``/``(nz,)`` or one per run.
    d
        Disturbance input ``(T, nd)`` or ``(R, T, nd)`` held over each sample.
    y_offset
        Constant added to ``C x`` (the affine part of the plant), scalar or ``(R,)``.
    u_min, u_max, clamp
        Valve range; with ``clamp`` the input is clipped to it, else only counted.
    dt
        Sampling time of the time axis.
    record_states
        Also return the plant states.

    Returns
    -------
    BatchResult
        ``y``, ``u``, ``r`` of shape ``(R, T)`` for one output and input, else
        ``(R, q, T)`` and ``(R, m, T)``; ``n_clamped`` counts the samples with ``u``
        outside the range.

    Raises
    ------
    SettingsError
        On inconsistent shapes, non-finite inputs or ``u_min >= u_max``.
    """
    L = _check_loops(plant, law, r, x0, z0, d, y_offset)
    lo = -math.inf if u_min is None else float(u_min)
    hi = math.inf if u_max is None else float(u_max)
    if not lo < hi:
        raise SettingsError(f"u_min = {u_min!r} must be below u_max = {u_max!r}")
    clip = clamp and (u_min is not None or u_max is not None)
    count = u_min is not None or u_max is not None
    Y, U, rT, Xs, n_out = _run_loops(L, lo, hi, clip, count, record_states)
    return _loop_result(Y, U, rT, Xs, n_out, dt)


@dataclass(frozen=True)
class _Loops:
    """The checked inputs of :func:`simulate_loops`, each with its run axis."""

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Ed: np.ndarray | None
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    r: np.ndarray  # (R or 1, q, T)
    x0: np.ndarray
    z0: np.ndarray
    y_offset: np.ndarray  # (1,) or (R,)
    d: np.ndarray | None  # (R or 1, T, nd)
    R: int
    fb_state: bool


def _check_loops(
    plant: _Model,
    law: _Model,
    r: np.ndarray,
    x0: np.ndarray,
    z0: np.ndarray,
    d: np.ndarray | None,
    y_offset: float | np.ndarray,
) -> _Loops:
    """Check the shapes of :func:`simulate_loops`' inputs and agree on the runs ``R``."""
    Ad, Bd, Cd, Ed = _matrices(plant, "plant")
    Ac, Bc, Cc, Dc = _matrices(law, "law")
    n, m, q, nz = Ad.shape[-1], Bd.shape[-1], Cd.shape[-2], Ac.shape[-1]
    nw = Bc.shape[-1]
    if Bd.shape[-2] != n or Cd.shape[-1] != n or nw not in (n + 2 * q + m, 2 * q + m):
        raise SettingsError(
            f"plant (n = {n}, m = {m}, q = {q}) and law inputs ({nw}) do not fit: the law "
            "takes [x_m; y; r; u_applied] or [y; r; u_applied]"
        )
    if Cc.shape[-2:] != (m, nz) or Dc.shape[-2:] != (m, nw) or Bc.shape[-2] != nz:
        raise SettingsError(f"law matrices do not fit: C_c {Cc.shape}, D_c {Dc.shape}")
    r_arr = np.asarray(r, dtype=float)
    if q == 1 and r_arr.ndim in (1, 2):
        r_arr = r_arr[..., None, :]
    if r_arr.ndim == 2:
        r_arr = r_arr[None]
    if r_arr.ndim != 3 or r_arr.shape[1] != q or r_arr.shape[2] < 1:
        raise SettingsError(f"r has shape {np.shape(r)}; expected (T,) or (R, T) (one output)")
    T = r_arr.shape[-1]
    if not np.all(np.isfinite(r_arr)):
        raise SettingsError("r contains NaN or inf")
    x0_b = _as_batched("x0", x0, (n,))
    z0_b = _as_batched("z0", z0, (nz,))
    yo = np.asarray(y_offset, dtype=float).reshape(-1)
    mats = (Ad, Bd, Cd, Ac, Bc, Cc, Dc, r_arr, x0_b, z0_b)
    sizes = {a.shape[0] for a in mats} | {yo.size}
    d_b = None
    if d is not None:
        if Ed is None:
            raise SettingsError("give both Ed and d (disturbance matrix and input), or neither")
        d_arr = np.asarray(d, dtype=float)
        if d_arr.ndim not in (2, 3) or d_arr.shape[-2] != T:
            raise SettingsError(
                f"d has shape {d_arr.shape}; expected (T, nd) or (R, T, nd) with T = {T}"
            )
        d_b = _as_batched("d", d_arr, (T, d_arr.shape[-1]))
        sizes |= {d_b.shape[0], Ed.shape[0]}
    sizes.discard(1)
    if len(sizes) > 1:
        raise SettingsError(f"inputs disagree on the number of runs: {sorted(sizes)}")
    R = sizes.pop() if sizes else 1
    fb_state = nw == n + 2 * q + m
    return _Loops(Ad, Bd, Cd, Ed, Ac, Bc, Cc, Dc, r_arr, x0_b, z0_b, yo, d_b, R, fb_state)


def _run_loops(
    L: _Loops, lo: float, hi: float, clip: bool, count: bool, record_states: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """Step all runs sample by sample; time-major ``Y, U, r, X`` and clamp counts."""
    Ad, Bd, Cd, Ed, Ac, Bc, Cc, Dc = L.Ad, L.Bd, L.Cd, L.Ed, L.Ac, L.Bc, L.Cc, L.Dc
    n, m, q, nz = Ad.shape[-1], Bd.shape[-1], Cd.shape[-2], Ac.shape[-1]
    nw, R, T, fb_state, d_b = Bc.shape[-1], L.R, L.r.shape[-1], L.fb_state, L.d
    # Runs along the last (contiguous) axis.  Q = [z; x (state feedback); y; r; u_a].
    o = nz + (n if fb_state else 0)
    nq = nz + nw
    Q = np.zeros((nq, R))
    Q[:nz] = np.broadcast_to(L.z0, (R, nz)).T
    X = np.array(np.broadcast_to(L.x0, (R, n)).T, order="C")
    law_u = _Product(np.concatenate([Cc, Dc[..., : nw - m]], axis=-1))  # D_c(u_a) = 0
    law_z = _Product(np.concatenate([Ac, Bc], axis=-1))
    # a selection that reads no z can write z in place
    z_in_place = law_z.select is not None and int(np.min(law_z.select)) >= nz
    plant_x, plant_u, plant_y = _Product(Ad), _Product(Bd), _Product(Cd)
    W: np.ndarray | None = None  # E d(k) of a shared plant and disturbance, (T, n, 1)
    Wb: tuple[np.ndarray, np.ndarray] | None = None  # else (E (R, n, nd), d (R, T, nd))
    if d_b is not None and Ed is not None:
        if Ed.shape[0] == 1 and d_b.shape[0] == 1:
            W = (d_b[0] @ Ed[0].T)[:, :, None]
        else:
            nd = d_b.shape[-1]
            Wb = (np.broadcast_to(Ed, (R, n, nd)), np.broadcast_to(d_b, (R, T, nd)))
    yo = L.y_offset
    y_off = yo[None, :] if yo.size > 1 else float(yo[0])
    rT = np.ascontiguousarray(np.broadcast_to(L.r, (R, q, T)).transpose(2, 1, 0))
    Y = np.empty((T, q, R))
    U = np.empty((T, m, R))
    Xs = np.empty((T, n, R)) if record_states else None
    z_new = np.empty((nz, R))
    x_new = np.empty((n, R))
    bu = np.empty((n, R))
    u = np.empty((m, R))
    Qu, Qz, Qua = Q[: nq - m], Q[:nz], Q[nq - m :]
    n_out = np.zeros((m, R), dtype=np.int64)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(T):
            plant_y(X, Y[k])
            if isinstance(y_off, np.ndarray) or y_off:
                Y[k] += y_off
            if Xs is not None:
                Xs[k] = X
            if fb_state:
                Q[nz:o] = X
            Q[o : o + q] = Y[k]
            Q[o + q : o + 2 * q] = rT[k]
            law_u(Qu, u)
            if clip:
                np.clip(u, lo, hi, out=U[k])
                n_out += U[k] != u
            else:
                U[k] = u
                if count:
                    n_out += (u < lo) | (u > hi)
            Qua[...] = U[k]
            if z_in_place:
                law_z(Q, Qz)
            else:
                Qz[...] = law_z(Q, z_new)
            plant_x(X, x_new)
            x_new += plant_u(U[k], bu)
            if W is not None:
                x_new += W[k]
            elif Wb is not None:
                x_new += np.einsum("rij,rj->ir", Wb[0], Wb[1][:, k])
            X, x_new = x_new, X
    return Y, U, rT, Xs, n_out


def _loop_result(
    Y: np.ndarray,
    U: np.ndarray,
    rT: np.ndarray,
    Xs: np.ndarray | None,
    n_out: np.ndarray,
    dt: float | None,
) -> BatchResult:
    """Assemble the :class:`BatchResult` from the time-major buffers (views, no copy)."""
    T, q, R = Y.shape
    m = U.shape[1]
    n_runs = np.max(n_out, axis=0)
    # (R, T) views of the time-major buffers: no copy
    Y, U, rR = Y.transpose(2, 1, 0), U.transpose(2, 1, 0), rT.transpose(2, 1, 0)
    if q == 1 and m == 1:
        Y, U, rR = Y[:, 0], U[:, 0], rR[:, 0]
    if Xs is not None:
        Xs = Xs.transpose(2, 0, 1)
    t = np.arange(T) * (1.0 if dt is None else float(dt))
    diverged = ~np.all(np.isfinite(Y.reshape(R, -1)), axis=1)
    return BatchResult(t, Y, U, rR, Xs, n_runs, diverged)


def simulate_batch(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray,
    K: np.ndarray,
    r: np.ndarray,
    *,
    x0: np.ndarray,
    u0: float | np.ndarray,
    Ed: np.ndarray | None = None,
    d: np.ndarray | None = None,
    u_min: float | None = None,
    u_max: float | None = None,
    dt: float | None = None,
    record_states: bool = False,
) -> BatchResult:
    """Run ``R`` unconstrained DMPC loops at once (Eq. 39-40): :func:`simulate_loops` with
    the law of :func:`pavedesign.dmpc.design.dmpc_law` for each gain.

    .. math::
        u(k) = \\mathrm{sat}\\left(u(k-1) - K_x (x(k) - x(k-1)) - K_y (C_d x(k) - r(k))\\right)

        x(k+1) = A_d x(k) + B_d u(k) + E_d d(k)

    Parameters
    ----------
    Ad, Bd, Cd
        Discrete plant, shared ``(n, n)``, ``(n,)`` or ``(n, 1)``, ``(n,)`` or ``(1, n)``,
        or one per run with a leading axis ``R``.
    K
        Gains ``[K_x, K_y]``: ``(n + 1,)`` / ``(1, n + 1)`` shared or ``(R, n + 1)``.
    r
        Reference, ``(T,)`` shared or ``(R, T)``; ``T`` is the number of samples.
    x0, u0
        Initial state ``(n,)`` or ``(R, n)`` and input (scalar or ``(R,)``); the loops
        start with ``x(-1) = x0`` and ``u(-1) = u0``.
    Ed, d
        Disturbance matrix ``(n, nd)`` or ``(R, n, nd)`` and the total disturbance input
        ``(T, nd)`` or ``(R, T, nd)``, held over each sample; both or neither.
    u_min, u_max
        Optional clamp of ``u`` (the valve's 0-24 V).
    dt
        Sampling time for the time axis of the result.
    record_states
        Also return the states ``(R, T, n)`` (memory: ``8 R T n`` bytes).

    Returns
    -------
    BatchResult

    Raises
    ------
    SettingsError
        On inconsistent shapes, non-finite inputs or ``u_min >= u_max``.
    """
    from ..dmpc.design import dmpc_law

    Ad_b = np.asarray(Ad, dtype=float)
    if Ad_b.ndim not in (2, 3) or Ad_b.shape[-1] != Ad_b.shape[-2]:
        raise SettingsError(f"Ad has shape {Ad_b.shape}; expected (n, n) or (R, n, n)")
    n = Ad_b.shape[-1]
    Bd_b = _as_batched("Bd", _squeeze_vector(Bd, n), (n,))[:, :, None]
    Cd_b = _as_batched("Cd", _squeeze_vector(Cd, n), (n,))[:, None, :]
    K_arr = np.asarray(K, dtype=float)
    if K_arr.ndim == 2 and K_arr.shape == (1, n + 1):
        K_arr = K_arr[0]
    K_b = _as_batched("K", K_arr, (n + 1,))
    x0_b = _as_batched("x0", x0, (n,))
    u0_b = np.asarray(u0, dtype=float).reshape(-1)
    if not np.all(np.isfinite(u0_b)):
        raise SettingsError("u0 contains NaN or inf")
    if (Ed is None) != (d is None):
        raise SettingsError("give both Ed and d (disturbance matrix and input), or neither")
    R = max(x0_b.shape[0], u0_b.size)
    z0 = np.concatenate(
        [np.broadcast_to(x0_b, (R, n)), np.broadcast_to(u0_b, (R,))[:, None]], axis=1
    )
    law = dmpc_law(K_b[:, None, :n], K_b[:, None, n:])
    return simulate_loops(
        (Ad_b, Bd_b, Cd_b, Ed),
        law,
        r,
        x0=x0_b,
        z0=z0 if R > 1 else z0[0],
        d=d,
        u_min=u_min,
        u_max=u_max,
        dt=dt,
        record_states=record_states,
    )


def discrete_models(
    plants: Plant | Sequence[Plant], dt: float, output: str = "load_t"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stack the exact ZOH models of one or more plants for :func:`simulate_batch`.

    Returns
    -------
    (Ad, Bd, Cd, Ed)
        Shapes ``(R, n, n)``, ``(R, n)``, ``(R, n)``, ``(R, n, nd)``.
    """
    seq = [plants] if isinstance(plants, Plant) else list(plants)
    if not seq:
        raise SettingsError("plants is empty; give at least one Plant")
    models = [p.linearize(output).discretize(dt, warn=False) for p in seq]
    return (
        np.stack([m.A for m in models]),
        np.stack([m.B[:, 0] for m in models]),
        np.stack([m.C[0] for m in models]),
        np.stack([m.E for m in models]),
    )


def simulate_batch_scenario(
    plants: Plant | Sequence[Plant],
    K: np.ndarray,
    scenario: Scenario,
    dt: float,
    *,
    output: str = "load_t",
    clamp: bool = True,
    record_states: bool = False,
) -> BatchResult:
    """Run a scenario for many gains and/or many plants with :func:`simulate_batch`.

    Each plant starts in its own equilibrium at the voltage whose static load is
    ``r(0)`` (clipped to its valve range), like :func:`pavedesign.sim.simulate`.

    Parameters
    ----------
    plants
        One plant (shared by all runs) or one per run.
    K
        ``(n + 1,)`` shared or ``(R, n + 1)`` gains of the incremental law.
    scenario
        Reference and disturbance deviation; the disturbance is applied through ``E_d``.
    dt
        Sampling time (s).
    output
        Controlled output.
    clamp
        Clamp ``u`` to the valve range of the (first) plant.
    record_states
        Also keep the states.
    """
    seq = [plants] if isinstance(plants, Plant) else list(plants)
    r, u0, x0, d = stacked_starts(seq, scenario, dt, output)
    Ad, Bd, Cd, Ed = discrete_models(seq, dt, output)
    if len(seq) == 1:  # a shared plant: the fast path of simulate_loops
        Ad, Bd, Cd, Ed, x0, u0, d = Ad[0], Bd[0], Cd[0], Ed[0], x0[0], u0[0], d[0]
    lo, hi = seq[0].valve_range
    return simulate_batch(
        Ad, Bd, Cd, K, r, x0=x0, u0=u0, Ed=Ed, d=d, u_min=lo if clamp else None,
        u_max=hi if clamp else None, dt=dt, record_states=record_states,
    )  # fmt: skip


def stacked_starts(
    plants: Sequence[Plant], scenario: Scenario, dt: float, output: str = "load_t"
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The :class:`~pavedesign.scenarios.LoopStart` of each plant, stacked: the shared
    reference ``(T,)``, ``u0`` ``(R,)``, ``x0`` ``(R, n)`` and the disturbance ``(R, T, nd)``
    (each plant's own nominal ``Q_B``)."""
    if not plants:
        raise SettingsError("plants is empty; give at least one Plant")
    starts = [LoopStart.of(p, scenario, dt, output=output) for p in plants]
    u0 = np.array([s.u0 for s in starts])
    return starts[0].r, u0, np.stack([s.x0 for s in starts]), np.stack([s.d for s in starts])


def simulate_pid_batch(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cd: np.ndarray,
    gains: PIDGains,
    r: np.ndarray,
    *,
    dt: float,
    u0: float | np.ndarray,
    y0: float | np.ndarray,
    b: float = 1.0,
    u_min: float = DEFAULT_VALVE_RANGE[0],
    u_max: float = DEFAULT_VALVE_RANGE[1],
    x0: np.ndarray | None = None,
) -> BatchResult:
    """Many runs of the linear PID loop of :func:`pavedesign.pid.pid_loop` at once.

    Each run starts in the equilibrium of its plant at ``u0`` (output ``y0``), where the
    law of :func:`pavedesign.pid.pid_law` is at rest, and is simulated by
    :func:`simulate_loops` in deviation variables from it (plant state ``x - x_0``, law
    state ``(I - I_0, D, y(k-1) - y_0)``, reference ``r - y_0``); its closed loop is
    :meth:`pavedesign.pid.PID.closed_loop`.

    This is exactly :class:`pavedesign.pid.PID` on the plant while ``u`` stays inside
    ``[u_min, u_max]`` (the anti-windup term is then zero); ``n_clamped`` counts the
    samples at which it did not, where the result is only the linear loop's.

    Parameters
    ----------
    Ad, Bd, Cd
        Discrete plants at ``dt``: ``(R, n, n)``, ``(R, n)``, ``(R, n)`` (or shared).
    gains
        PID gains.
    r
        Reference ``(T,)``.
    dt
        PID sampling time (s).
    u0, y0
        Equilibrium input and output of each run (scalars or ``(R,)``).
    b
        Set-point weight of the proportional term.
    u_min, u_max
        Valve range, for the saturation count.
    x0
        The equilibrium state of each run at ``u0`` (``(n,)`` or ``(R, n)``): given, the
        states are recorded, ``x0`` plus the deviation.

    Returns
    -------
    BatchResult
        ``x`` is ``None`` without ``x0``.
    """
    from ..pid import pid_law

    if not isinstance(gains, PIDGains):
        raise SettingsError(f"gains = {gains!r} must be a PIDGains")
    Ad_b = np.asarray(Ad, float)
    n = Ad_b.shape[-1]
    Bd_b = _as_batched("Bd", _squeeze_vector(Bd, n), (n,))[:, :, None]
    Cd_b = _as_batched("Cd", _squeeze_vector(Cd, n), (n,))[:, None, :]
    r = np.asarray(r, float).reshape(-1)
    u0_b = np.asarray(u0, float).reshape(-1)
    y0_b = np.asarray(y0, float).reshape(-1)
    # Deviation variables from the equilibrium (u0, y0), where the PID's law is at rest.
    res = simulate_loops(
        (Ad_b, Bd_b, Cd_b, None),
        pid_law(gains, dt, b=b),
        r[None, :] - y0_b[:, None],
        x0=np.zeros(n),
        z0=np.zeros(3),
        clamp=False,
        dt=dt,
        record_states=x0 is not None,
    )
    X = None
    if x0 is not None and res.x is not None:
        X = res.x + _as_batched("x0", x0, (n,))[:, None, :]
    Y = res.y + y0_b[:, None]
    U = res.u + u0_b[:, None]
    R = Y.shape[0]
    n_clamped = np.count_nonzero((U < u_min) | (U > u_max), axis=1)
    return BatchResult(res.t, Y, U, np.broadcast_to(r, (R, r.size)), X, n_clamped, res.diverged)
