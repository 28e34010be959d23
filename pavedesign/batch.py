"""Vectorised closed loop: many runs of a linear incremental state-feedback law at once.

The unconstrained Laguerre DMPC of the paper (Eq. 36-40, in Wang's augmented form)
is, at run time, the incremental law

.. math::
    \\Delta u(k) = -K \\begin{bmatrix} x(k) - x(k-1) \\\\ y(k) - r(k) \\end{bmatrix},
    \\qquad u(k) = \\mathrm{sat}_{[u_{min}, u_{max}]}\\left(u(k-1) + \\Delta u(k)\\right),

on the plant ``x(k+1) = A_d x(k) + B_d u(k) + E_d d(k)``, ``y = C_d x``.
:func:`simulate_batch` runs ``R`` such loops side by side in numpy, each with its own
gain ``K`` and, if wanted, its own plant (a Monte Carlo over perturbed parameters).
It takes plain arrays so that it does not depend on the controller classes; the
tuning studies and the Monte Carlo of the report use it.

``u(k-1)`` is the voltage that was applied (after the clamp), as a controller that
reads back its actuator would hold it; the clamp is optional (``u_min = u_max = None``
gives the paper's unconstrained law).  The loops start bumpless from ``x(-1) = x0``
and ``u(-1) = u0``, like :func:`pavedesign.simulate.simulate` resets a controller.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import SettingsError
from .lti import DiscretizationWarning, StateSpace
from .pid import PIDGains
from .plant import Plant
from .scenarios import Scenario

__all__ = [
    "BatchResult",
    "discrete_models",
    "simulate_batch",
    "simulate_batch_scenario",
    "simulate_pid_batch",
]


@dataclass(frozen=True)
class BatchResult:
    """Records of ``R`` closed-loop runs of ``T`` samples.

    Attributes
    ----------
    t
        Sampling instants (s), ``(T,)`` (``k * dt``; ``dt = 1`` if none was given).
    y
        Plant output, ``(R, T)``.
    u
        Applied input (after the clamp), ``(R, T)``.
    r
        Reference, ``(R, T)`` (broadcast view when it was shared).
    x
        States ``(R, T, n)`` if requested, else ``None``.
    n_clamped
        Samples per run at which the clamp changed ``u``, ``(R,)``.
    diverged
        Runs whose output became non-finite, ``(R,)``.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    r: np.ndarray
    x: np.ndarray | None
    n_clamped: np.ndarray
    diverged: np.ndarray

    @property
    def n_runs(self) -> int:
        """Number of runs ``R``."""
        return int(self.y.shape[0])

    @property
    def error(self) -> np.ndarray:
        """``y - r``, ``(R, T)``."""
        return self.y - self.r


def _as_batched(name: str, value: object, shape: tuple[int, ...], R: int | None) -> np.ndarray:
    """Return ``value`` with a leading run axis (size 1 when shared)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == shape:
        arr = arr[None]
    elif arr.ndim == len(shape) + 1 and arr.shape[1:] == shape:
        pass
    else:
        raise SettingsError(f"{name} has shape {arr.shape}, expected {shape} or (R, *{shape})")
    if R is not None and arr.shape[0] not in (1, R):
        raise SettingsError(f"{name} holds {arr.shape[0]} runs, but other inputs hold {R}")
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"{name} contains NaN or inf")
    return arr


def _squeeze_vector(value: object, n: int) -> np.ndarray:
    """Accept ``(n,)``, ``(n, 1)``, ``(1, n)`` and the same with a leading run axis."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim >= 2 and arr.shape[-2:] in ((n, 1), (1, n)):
        arr = arr.reshape(arr.shape[:-2] + (n,))
    return arr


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
    """Run ``R`` incremental state-feedback loops at once (unconstrained DMPC, Eq. 39-40).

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
    Ad_b = np.asarray(Ad, dtype=float)
    if Ad_b.ndim not in (2, 3) or Ad_b.shape[-1] != Ad_b.shape[-2]:
        raise SettingsError(f"Ad has shape {Ad_b.shape}; expected (n, n) or (R, n, n)")
    n = Ad_b.shape[-1]
    Ad_b = _as_batched("Ad", Ad_b, (n, n), None)
    Bd_b = _as_batched("Bd", _squeeze_vector(Bd, n), (n,), None)
    Cd_b = _as_batched("Cd", _squeeze_vector(Cd, n), (n,), None)
    K_arr = np.asarray(K, dtype=float)
    if K_arr.ndim == 2 and K_arr.shape == (1, n + 1):
        K_arr = K_arr[0]
    K_b = _as_batched("K", K_arr, (n + 1,), None)
    r_arr = np.asarray(r, dtype=float)
    if r_arr.ndim not in (1, 2) or r_arr.shape[-1] < 1:
        raise SettingsError(f"r has shape {r_arr.shape}; expected (T,) or (R, T)")
    T = r_arr.shape[-1]
    r_b = _as_batched("r", r_arr, (T,), None)
    x0_b = _as_batched("x0", x0, (n,), None)
    u0_b = np.asarray(u0, dtype=float).reshape(-1)
    if not np.all(np.isfinite(u0_b)):
        raise SettingsError("u0 contains NaN or inf")

    sizes = {a.shape[0] for a in (Ad_b, Bd_b, Cd_b, K_b, r_b, x0_b)} | {u0_b.size}
    sizes.discard(1)
    if len(sizes) > 1:
        raise SettingsError(f"inputs disagree on the number of runs: {sorted(sizes)}")
    R = sizes.pop() if sizes else 1

    w_shared: np.ndarray | None = None
    w_batched: tuple[np.ndarray, np.ndarray] | None = None
    if (Ed is None) != (d is None):
        raise SettingsError("give both Ed and d (disturbance matrix and input), or neither")
    if Ed is not None and d is not None:
        d_arr = np.asarray(d, dtype=float)
        if d_arr.ndim not in (2, 3) or d_arr.shape[-2] != T:
            raise SettingsError(
                f"d has shape {d_arr.shape}; expected (T, nd) or (R, T, nd) with T = {T}"
            )
        nd = d_arr.shape[-1]
        d_b = _as_batched("d", d_arr, (T, nd), R)
        Ed_b = _as_batched("Ed", Ed, (n, nd), R)
        if Ed_b.shape[0] == 1 and d_b.shape[0] == 1:
            w_shared = d_b[0] @ Ed_b[0].T  # (T, n)
        else:
            w_batched = (
                np.broadcast_to(Ed_b, (R, n, nd)),
                np.broadcast_to(d_b, (R, T, nd)),
            )

    lo = -math.inf if u_min is None else float(u_min)
    hi = math.inf if u_max is None else float(u_max)
    if not lo < hi:
        raise SettingsError(f"u_min = {u_min!r} must be below u_max = {u_max!r}")
    clamp = u_min is not None or u_max is not None

    # Runs along the last (contiguous) axis.  Z = [x(k); x(k-1)] of shape (2n, R) and
    # u(k) = u(k-1) + H^T Z + K_y r(k) with H = [-(K_x + K_y C), K_x] per run.
    Kx = K_b[:, :n]
    Ky = np.broadcast_to(K_b[:, n], (R,)).copy()
    G = -(Kx + K_b[:, n : n + 1] * Cd_b)  # (R or 1, n)
    H = np.empty((2 * n, R))
    H[:n] = np.broadcast_to(G, (R, n)).T
    H[n:] = np.broadcast_to(Kx, (R, n)).T
    shared_plant = Ad_b.shape[0] == 1 and Bd_b.shape[0] == 1 and Cd_b.shape[0] == 1
    A0, B0, C0 = Ad_b[0], Bd_b[0][:, None], Cd_b[0]
    AdR = np.broadcast_to(Ad_b, (R, n, n))
    BdT = np.ascontiguousarray(np.broadcast_to(Bd_b, (R, n)).T)  # (n, R)
    CdT = np.ascontiguousarray(np.broadcast_to(Cd_b, (R, n)).T)  # (n, R)
    r_rows = np.broadcast_to(r_b, (R, T))
    rT = np.ascontiguousarray(r_rows.T)  # (T, R)

    Z = np.empty((2 * n, R))
    Z[:n] = np.broadcast_to(x0_b, (R, n)).T
    Z[n:] = Z[:n]
    u_prev = np.broadcast_to(u0_b, (R,)).astype(float).copy()
    Y = np.empty((T, R))
    U = np.empty((T, R))
    Xs = np.empty((T, n, R)) if record_states else None
    tmp = np.empty((2 * n, R))
    tmp_n = np.empty((n, R))
    u = np.empty(R)
    n_clamped = np.zeros(R, dtype=np.int64)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(T):
            X = Z[:n]
            if shared_plant:
                np.dot(C0, X, out=Y[k])
            else:
                np.multiply(CdT, X, out=tmp_n)
                np.add.reduce(tmp_n, axis=0, out=Y[k])
            if Xs is not None:
                Xs[k] = X
            np.multiply(H, Z, out=tmp)
            np.add.reduce(tmp, axis=0, out=u)
            u += u_prev
            u += Ky * rT[k]
            if clamp:
                np.clip(u, lo, hi, out=U[k])
                n_clamped += U[k] != u
            else:
                U[k] = u
            Z[n:] = X
            if shared_plant:
                Xn = A0 @ X
                Xn += B0 * U[k]
            else:
                Xn = np.einsum("rij,jr->ir", AdR, X)
                Xn += BdT * U[k]
            if w_shared is not None:
                Xn += w_shared[k][:, None]
            elif w_batched is not None:
                Xn += np.einsum("rij,rj->ir", w_batched[0], w_batched[1][:, k])
            Z[:n] = Xn
            u_prev = U[k]
    # (R, T) views of the time-major buffers: no copy
    Y, U = Y.T, U.T
    if Xs is not None:
        Xs = Xs.transpose(2, 0, 1)
    t = np.arange(T) * (1.0 if dt is None else float(dt))
    diverged = ~np.all(np.isfinite(Y), axis=1)
    return BatchResult(t, Y, U, r_rows, Xs, n_clamped, diverged)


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
    models: list[StateSpace] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        for p in seq:
            models.append(p.linearize(output).discretize(dt))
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
    ``r(0)`` (clipped to its valve range), like :func:`pavedesign.simulate.simulate`.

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
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise SettingsError(f"dt = {dt!r} must be a positive number of seconds")
    seq = [plants] if isinstance(plants, Plant) else list(plants)
    Ad, Bd, Cd, Ed = discrete_models(seq, dt, output)
    n_steps = int(round(scenario.duration_s / dt))
    t = np.arange(n_steps + 1) * dt
    r, d_dev = scenario.signals(t)
    lo, hi = seq[0].valve_range
    u0 = np.array([float(np.clip(p.voltage_for_load(float(r[0]), output), lo, hi)) for p in seq])
    nominal = np.stack([p.nominal_disturbance for p in seq])  # each plant's own Q_B
    d_tot = nominal[:, None, :] + d_dev[None]  # (R, T, nd)
    x0 = np.stack([p.steady_state(u, dk[0]) for p, u, dk in zip(seq, u0, d_tot, strict=True)])
    if len(seq) == 1:
        Ad, Bd, Cd, Ed = Ad[0], Bd[0], Cd[0], Ed[0]
        x0, u0, d_tot = x0[0], u0[0], d_tot[0]
    return simulate_batch(
        Ad,
        Bd,
        Cd,
        K,
        r,
        x0=x0,
        u0=u0,
        Ed=Ed,
        d=d_tot,
        u_min=lo if clamp else None,
        u_max=hi if clamp else None,
        dt=dt,
        record_states=record_states,
    )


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
    u_min: float = 0.0,
    u_max: float = 24.0,
) -> BatchResult:
    """Many runs of the linear PID loop of :func:`pavedesign.pid.pid_loop` at once.

    Each run starts in the equilibrium of its plant at ``u0`` (output ``y0``) and is
    simulated in deviation variables ``s = (x - x_0, I - u_0, D, y(k-1) - y_0)``:

    .. math::
        s(k+1) = \\Phi_{cl} s(k) + N_r (r(k) - y_0), \\qquad
        u(k) = u_0 + \\ell^T s(k) + K_p b\\,(r(k) - y_0)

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

    Returns
    -------
    BatchResult
        ``x`` is ``None``.
    """
    from .pid import pid_loop

    if not isinstance(gains, PIDGains):
        raise SettingsError(f"gains = {gains!r} must be a PIDGains")
    Ad_b = np.asarray(Ad, float)
    Ad_b = Ad_b[None] if Ad_b.ndim == 2 else Ad_b
    n = Ad_b.shape[-1]
    Bd_b = _as_batched("Bd", _squeeze_vector(Bd, n), (n,), None)
    Cd_b = _as_batched("Cd", _squeeze_vector(Cd, n), (n,), None)
    r = np.asarray(r, float).reshape(-1)
    R = max(Ad_b.shape[0], Bd_b.shape[0], Cd_b.shape[0], np.size(u0), np.size(y0))
    u0_b = np.broadcast_to(np.asarray(u0, float), (R,))
    y0_b = np.broadcast_to(np.asarray(y0, float), (R,))
    Ad_b = np.broadcast_to(Ad_b, (R, n, n))
    Bd_b = np.broadcast_to(Bd_b, (R, n))
    Cd_b = np.broadcast_to(Cd_b, (R, n))
    M = np.stack([pid_loop(gains, Ad_b[i], Bd_b[i], Cd_b[i], dt) for i in range(R)])
    a = gains.Tf / (gains.Tf + dt)
    bd = gains.Kd / (gains.Tf + dt)
    ell = np.zeros((R, n + 3))
    ell[:, :n] = -(gains.Kp + bd) * Cd_b
    ell[:, n], ell[:, n + 1], ell[:, n + 2] = 1.0, a, bd
    Nr = np.zeros((R, n + 3))
    Nr[:, :n] = Bd_b * gains.Kp * b
    Nr[:, n] = gains.Ki * dt
    T = r.size
    S = np.zeros((R, n + 3))
    Y = np.empty((R, T))
    U = np.empty((R, T))
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(T):
            rd = r[k] - y0_b
            Y[:, k] = y0_b + np.einsum("rn,rn->r", Cd_b, S[:, :n])
            U[:, k] = u0_b + np.einsum("rn,rn->r", ell, S) + gains.Kp * b * rd
            S = np.einsum("rij,rj->ri", M, S) + Nr * rd[:, None]
    n_clamped = np.count_nonzero((U < u_min) | (U > u_max), axis=1)
    diverged = ~np.all(np.isfinite(Y), axis=1)
    return BatchResult(
        np.arange(T) * dt, Y, U, np.broadcast_to(r, (R, T)), None, n_clamped, diverged
    )
