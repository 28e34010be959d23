"""Design of the Laguerre DMPC: the paper's Eq. 31-39 after Wang (2009), ch. 3.

:func:`design_dmpc` turns a discrete plant ``(A_m, B_m, C_m)`` into a frozen
:class:`DMPCDesign` holding everything later stages need (the gain ``K``, its split
``Kx``/``Ky``, ``Omega``, ``Psi``, the Laguerre network, the closed loop);
:func:`design_for_plant` does the same from a :class:`pavedesign.plant.Plant`
(discretisation included).  The checks a user expects before putting the controller on
the machine live in :mod:`pavedesign.review` (``design_review(design)``), which
simulates, so the design stage stays free of the simulation layer.

Differences from the paper's print (Wang 2009 is followed; see ``docs/dmpc.md``):

- Eq. 31-33 predict with the augmented model :math:`(A_e, B_e, C_e)` of state
  :math:`[\\Delta x_m; y]` (:func:`pavedesign.dmpc.augmented.augmented_model`), not the
  plant itself; the state fed back is :math:`[x_m(k) - x_m(k-1);\\ y(k) - r(k)]`.
- Eq. 33/34: :math:`R_L` is the weight of the coefficient vector :math:`\\eta` (the
  print's ``n``), :math:`R_L = r_w I_N`, not "a matrix of reference signals" of size
  ``1 x Np``.  The reference enters through the error state ``y - r``.
- Eq. 37-38: :math:`Q = C_e^T C_e` on the augmented model.
- Eq. 39: :math:`\\Delta u(k) = -K_{mpc} x(k)` with
  :math:`K_{mpc} = L(0)^T \\Omega^{-1} \\Psi`; the print writes
  :math:`\\Delta U(k) = -K_{MPC}` without the state.
- Eq. 40 is the closed loop of the *augmented* model, :math:`A_e - B_e K_{mpc}`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from ..checks import (
    DEFAULT_VALVE_RANGE,
    check_finite,
    check_Np,
    check_r_w,
    check_sampling_time,
    check_valve_limits,
)
from ..errors import DesignError
from ..laguerre import check_laguerre_parameters, laguerre_network
from ..lti import StateSpace, feedback
from .augmented import _augment, check_plant_matrices

if TYPE_CHECKING:  # pragma: no cover
    from ..plant import Plant

__all__ = [
    "DEFAULT_R_W",
    "DMPCDesign",
    "design_dmpc",
    "design_for_plant",
    "dmpc_law",
]

#: Default weight :math:`r_w` of the Laguerre coefficients for the plant with the load in
#: tonne-force and the valve voltage in volts (see ``docs/dmpc.md``): one volt of
#: increment costs as much as one tonne of error over one sample.  With a = 0.5, N = 5,
#: Np = 120, dt = 0.1 s the closed loop has spectral radius 0.940, is offset-free, and
#: the 0.5 t -> 4 t step peaks at 12.23 V (2 % settling 1.98 s, overshoot 2.07 % on the
#: continuous load, :mod:`pavedesign.review`).
DEFAULT_R_W = 1.0


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


def _per_input(name: str, value: object, n_u: int) -> tuple[object, ...]:
    if isinstance(value, (str, bytes)):
        raise DesignError(f"{name} = {value!r} must be a number or one number per input")
    if isinstance(value, Sequence) or isinstance(value, np.ndarray):
        vals = tuple(np.asarray(value).ravel().tolist())
        if len(vals) != n_u:
            raise DesignError(
                f"{name} has {len(vals)} entries; give one number or one per input ({n_u})"
            )
        return vals
    return (value,) * n_u


@dataclass(frozen=True, eq=False)
class DMPCDesign:
    """A frozen Laguerre DMPC design (paper Eq. 28-40, Wang 2009 Section 3.3).

    Built by :func:`design_dmpc`; all arrays are read-only.  Notation: ``n`` plant
    states, ``n_y`` outputs, ``n_u`` inputs, ``n_e = n + n_y`` augmented states,
    ``N_total`` Laguerre coefficients (sum of ``N_i`` over the inputs).

    Attributes
    ----------
    Ad, Bd, Cd
        Discrete plant :math:`(A_m, B_m, C_m)`.
    Ae, Be, Ce
        Augmented model (Wang Eq. 1.4).
    A_l, L0
        Laguerre network: block-diagonal :math:`A_l` ``(N_total, N_total)`` and stacked
        :math:`L(0)` ``(N_total,)`` (Eq. 29-30), one block per input.
    L0_matrix
        ``(N_total, n_u)``: :math:`\\Delta u(k) = L_0^T \\eta`, column ``i`` holds input
        ``i``'s :math:`L_i(0)` in its block.
    Omega, Psi
        :math:`\\Omega` ``(N_total, N_total)`` and :math:`\\Psi` ``(N_total, n_e)`` of
        Eq. 37-38; the cost is :math:`J = \\eta^T\\Omega\\eta + 2\\eta^T\\Psi x(k) + c`.
    K_eta
        :math:`\\Omega^{-1}\\Psi`: the unconstrained optimum is
        :math:`\\eta^* = -K_\\eta x(k)` (Eq. 36).
    K, Kx, Ky
        :math:`K_{mpc} = L_0^T\\Omega^{-1}\\Psi` ``(n_u, n_e)`` (Eq. 39) and its split
        ``K = [Kx, Ky]``: :math:`\\Delta u(k) = -K_x \\Delta x_m(k) - K_y (y(k) - r(k))`.
    A_cl, eigenvalues
        :math:`A_e - B_e K` (Eq. 40, on the augmented model) and its eigenvalues.
    dt
        Sampling time (s) or ``None`` when not known.
    a_i, N_i, r_w_i
        Laguerre pole, number of functions and weight of each input.
    Np
        Prediction horizon (samples).
    valve_range
        ``(u_min, u_max)`` of the actuator, used by the review
        (:mod:`pavedesign.review`) and by the controllers' clamps.
    y_offset
        Output of the plant in equilibrium at ``u = 0`` (the affine part of Eq. 6, e.g.
        -0.0144 t); used only to find the voltage before a step
        (:func:`pavedesign.review.step_response`).
    output_name
        Name of the controlled output.
    continuous
        The continuous linear plant the design was discretised from
        (:func:`design_for_plant` records it; ``None`` for :func:`design_dmpc`).  The review
        propagates it between the samples to read the step on the metrics' grid
        (:mod:`pavedesign.review`).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Ae: np.ndarray
    Be: np.ndarray
    Ce: np.ndarray
    A_l: np.ndarray
    L0: np.ndarray
    L0_matrix: np.ndarray
    Omega: np.ndarray
    Psi: np.ndarray
    K_eta: np.ndarray
    K: np.ndarray
    Kx: np.ndarray
    Ky: np.ndarray
    A_cl: np.ndarray
    eigenvalues: np.ndarray
    dt: float | None
    a_i: tuple[float, ...]
    N_i: tuple[int, ...]
    r_w_i: tuple[float, ...]
    Np: int
    valve_range: tuple[float, float] = DEFAULT_VALVE_RANGE
    y_offset: float = 0.0
    output_name: str = "y"
    _owner: np.ndarray | None = field(default=None, repr=False)  # input of each coefficient
    continuous: StateSpace | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ sizes
    @property
    def n_x(self) -> int:
        """Number of plant states ``n``."""
        return self.Ad.shape[0]

    @property
    def n_u(self) -> int:
        """Number of inputs."""
        return self.Bd.shape[1]

    @property
    def n_y(self) -> int:
        """Number of outputs."""
        return self.Cd.shape[0]

    @property
    def n_e(self) -> int:
        """Number of augmented states ``n + n_y``."""
        return self.Ae.shape[0]

    @property
    def N_total(self) -> int:
        """Number of Laguerre coefficients (decision variables of the QP)."""
        return self.Omega.shape[0]

    def _common(self, name: str, values: tuple) -> float | int:
        if len(set(values)) != 1:
            raise DesignError(
                f"{name} differs between the inputs ({values}); read {name}_i for the "
                "per-input values"
            )
        return values[0]

    @property
    def a(self) -> float:
        """Laguerre pole (one value shared by all inputs; else see ``a_i``)."""
        return float(self._common("a", self.a_i))

    @property
    def N(self) -> int:
        """Number of Laguerre functions per input (shared; else see ``N_i``)."""
        return int(self._common("N", self.N_i))

    @property
    def r_w(self) -> float:
        """Weight of the Laguerre coefficients (shared; else see ``r_w_i``)."""
        return float(self._common("r_w", self.r_w_i))

    @property
    def spectral_radius(self) -> float:
        """:math:`\\max_i |\\lambda_i(A_e - B_e K)|`."""
        return float(np.max(np.abs(self.eigenvalues)))

    # ------------------------------------------------------------------ sequences
    def laguerre_matrices(self, n_samples: int) -> np.ndarray:
        """Input maps of the coefficients over the horizon.

        Returns
        -------
        numpy.ndarray
            ``(n_samples, n_u, N_total)``; entry ``i`` is :math:`L(i)^T` such that
            :math:`\\Delta u(k+i) = L(i)^T \\eta` (block diagonal over the inputs),
            computed with :math:`L(i+1) = A_l L(i)`.
        """
        n_samples = int(n_samples)
        if n_samples < 1:
            raise DesignError(f"n_samples = {n_samples} must be >= 1")
        seq = np.empty((n_samples, self.N_total))
        seq[0] = self.L0
        At = self.A_l.T
        for i in range(1, n_samples):
            np.dot(seq[i - 1], At, out=seq[i])
        out = np.zeros((n_samples, self.n_u, self.N_total))
        cols = np.arange(self.N_total)
        if self._owner is None:
            raise DesignError(
                "this DMPCDesign has no coefficient-to-input map (_owner); build it with "
                "design_dmpc() or design_for_plant()"
            )
        out[:, self._owner, cols] = seq
        return out

    def prediction_matrices(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Output predictions over ``m = 1 .. n_samples`` (Eq. 32 on the augmented model).

        Returns
        -------
        G, H : numpy.ndarray
            ``(n_samples, n_y, N_total)`` and ``(n_samples, n_y, n_e)`` with
            :math:`g_m = C_e \\phi(m)^T`, :math:`h_m = C_e A_e^m`, so that

            .. math:: e(k+m \\mid k) = h_m x(k) + g_m \\eta,

            where :math:`e = y - r` is the error state of :math:`x(k)`; computed with the
            recursions :math:`\\phi(m+1)^T = A_e \\phi(m)^T + B_e L(m)^T`,
            :math:`h_{m+1} = h_m A_e`.
        """
        n_samples = int(n_samples)
        if n_samples < 1:
            raise DesignError(f"n_samples = {n_samples} must be >= 1")
        Lm = self.laguerre_matrices(n_samples)
        G = np.empty((n_samples, self.n_y, self.N_total))
        H = np.empty((n_samples, self.n_y, self.n_e))
        phiT = np.zeros((self.n_e, self.N_total))
        h = np.array(self.Ce)
        for m in range(n_samples):
            phiT = self.Ae @ phiT + self.Be @ Lm[m]
            h = h @ self.Ae
            G[m] = self.Ce @ phiT
            H[m] = h
        return G, H

    # ------------------------------------------------------------------ closed loop
    def law(self) -> StateSpace:
        """The receding-horizon law (Eq. 39) as a discrete state space in measurement form.

        The one definition of the unconstrained law: :class:`DMPCController`, the
        generated C code, :meth:`closed_loop` and the vectorised loops of
        :mod:`pavedesign.batch` all take its matrices from :func:`dmpc_law`.

        Returns
        -------
        StateSpace
            State :math:`z = [x_m(k-1); u(k-1)]`, input
            :math:`w = [x_m(k); y(k); r(k); u_a(k)]`, output :math:`u(k)`, ``dt`` of
            the design (1 when ``None``); see :func:`dmpc_law`.
        """
        n, m, q = self.n_x, self.n_u, self.n_y
        A, B, C, D = dmpc_law(self.Kx, self.Ky)
        return StateSpace(
            A,
            B,
            np.zeros((n + m, 0)),
            C,
            D,
            1.0 if self.dt is None else self.dt,
            tuple(f"x_prev[{i}]" for i in range(n)) + tuple(f"u_prev[{i}]" for i in range(m)),
            tuple(f"x_m[{i}]" for i in range(n))
            + tuple(f"y[{i}]" for i in range(q))
            + tuple(f"r[{i}]" for i in range(q))
            + tuple(f"u_applied[{i}]" for i in range(m)),
            (),
            tuple(f"u[{i}]" for i in range(m)),
        )

    def plant_model(self) -> StateSpace:
        """The discrete plant :math:`(A_m, B_m, C_m)` the design was computed on."""
        n, m, q = self.n_x, self.n_u, self.n_y
        dt = 1.0 if self.dt is None else self.dt
        return StateSpace(self.Ad, self.Bd, np.zeros((n, 0)), self.Cd, np.zeros((q, m)), dt)

    def closed_loop(self) -> StateSpace:
        """The unclamped law on the design's plant: :func:`pavedesign.lti.feedback`.

        State :math:`\\xi = [x_m(k); x_m(k-1); u(k-1)]`, input :math:`r`, outputs
        :math:`[y; u]` with :math:`y = C_m x_m`: for the plant's affine output
        (:attr:`y_offset`) feed :math:`r - y_{offset}` and add it to ``y``.  Its
        eigenvalues are those of :math:`A_e - B_e K` (Eq. 40) and ``n`` more at zero: the
        augmented model is a reduction of this loop, :math:`[\\Delta x_m; y] = T \\xi`.
        """
        return feedback(self.plant_model(), self.law())

    def dc_gain(self) -> np.ndarray:
        """Closed-loop steady-state gain from the reference to the output.

        Computed from :meth:`closed_loop` (plant coordinates, independent of the
        augmented model): :math:`G_{ry} = C_y (I - A_{cl})^{-1} B_{cl}`.

        Returns
        -------
        numpy.ndarray
            ``(n_y, n_y)``; the identity for an offset-free design.
        """
        cl = self.closed_loop()
        xi = np.linalg.solve(np.eye(cl.n_states) - cl.A, cl.B)
        return cl.C[: self.n_y] @ xi

    def equilibrium_input(self, r: float | np.ndarray) -> np.ndarray:
        """Input holding the plant model in equilibrium at output ``r`` (least squares)."""
        G = self.Cd @ np.linalg.solve(np.eye(self.n_x) - self.Ad, self.Bd)
        target = np.atleast_1d(np.asarray(r, dtype=float)) - self.y_offset
        return np.linalg.lstsq(G, target, rcond=None)[0]


def dmpc_law(
    Kx: np.ndarray, Ky: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Matrices of the unconstrained Laguerre DMPC law (Eq. 39) in measurement form.

    .. math::
        u(k) = u(k-1) - K_x (x_m(k) - x_m(k-1)) - K_y (y(k) - r(k))
             = C_c z(k) + D_c w(k), \\qquad z(k+1) = A_c z(k) + B_c w(k),

    with :math:`z = [x_m(k-1); u(k-1)]` and :math:`w = [x_m(k); y(k); r(k); u_a(k)]`,
    :math:`u_a` the input applied (after the controller's clamp, if any):

    .. math::
        C_c = [K_x,\\ I], \\quad D_c = [-K_x,\\ -K_y,\\ K_y,\\ 0], \\quad A_c = 0,
        \\quad B_c = \\begin{bmatrix} I & 0 & 0 & 0 \\\\ 0 & 0 & 0 & I \\end{bmatrix}.

    Parameters
    ----------
    Kx, Ky
        Split gain :math:`K = [K_x, K_y]`, ``(..., n_u, n)`` and ``(..., n_u, n_y)``;
        leading axes (one gain per run) carry through to the results.

    Returns
    -------
    (A, B, C, D)
        ``(..., n + n_u, n + n_u)``, ``(..., n + n_u, n + 2 n_y + n_u)``,
        ``(..., n_u, n + n_u)``, ``(..., n_u, n + 2 n_y + n_u)``.
    """
    Kx = np.asarray(Kx, dtype=float)
    Ky = np.asarray(Ky, dtype=float)
    *lead, m, n = Kx.shape
    q = Ky.shape[-1]
    nz, nw = n + m, n + 2 * q + m
    A = np.zeros((*lead, nz, nz))
    B = np.zeros((*lead, nz, nw))
    B[..., :n, :n] = np.eye(n)
    B[..., n:, n + 2 * q :] = np.eye(m)
    C = np.zeros((*lead, m, nz))
    C[..., :n] = Kx
    C[..., n:] = np.eye(m)
    D = np.zeros((*lead, m, nw))
    D[..., :n] = -Kx
    D[..., n : n + q] = -Ky
    D[..., n + q : n + 2 * q] = Ky
    return A, B, C, D


def _laguerre_bank(
    a_i: tuple[float, ...], N_i: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Block-diagonal network of all inputs: ``(A_l, L0, owner)``."""
    if len(N_i) == 1:
        A_l, L0 = laguerre_network(a_i[0], N_i[0])
        return A_l, L0, np.zeros(N_i[0], dtype=int)
    blocks = [laguerre_network(a, N) for a, N in zip(a_i, N_i, strict=True)]
    A_l = scipy.linalg.block_diag(*[b[0] for b in blocks])
    L0 = np.concatenate([b[1] for b in blocks])
    owner = np.repeat(np.arange(len(N_i)), N_i)
    return A_l, L0, owner


def design_dmpc(
    Ad: object,
    Bd: object,
    Cd: object,
    *,
    a: float | Sequence[float],
    N: int | Sequence[int],
    Np: int,
    r_w: float | Sequence[float],
    dt: float | None = None,
    valve_range: tuple[float, float] = DEFAULT_VALVE_RANGE,
    y_offset: float = 0.0,
    output_name: str = "y",
) -> DMPCDesign:
    """Design the unconstrained Laguerre DMPC gain (Eq. 31-39; Wang 2009, Section 3.3).

    Parameters
    ----------
    Ad, Bd, Cd
        Discrete plant (ZOH model) :math:`x_m(k+1) = A_m x_m(k) + B_m u(k)`,
        :math:`y = C_m x_m`.
    a, N
        Laguerre pole ``0 <= a < 1`` and number of functions ``N >= 1``; one value
        for all inputs or one per input (Wang's MIMO form).
    Np
        Prediction horizon (samples).
    r_w
        Weight of the coefficients, :math:`R_L = r_w I_N` (> 0); one value or one per
        input.
    dt
        Sampling time of ``Ad`` (s), recorded for the controllers.
    valve_range
        Actuator range ``(u_min, u_max)`` recorded for reviews and clamps.
    y_offset
        Output at equilibrium with ``u = 0`` (affine term of the plant).
    output_name
        Name of the controlled output.

    Returns
    -------
    DMPCDesign

    Raises
    ------
    DesignError
        On invalid shapes, ``a`` outside ``[0, 1)``, ``N < 1``, ``Np < 1``,
        ``r_w <= 0`` or a non-finite entry.

    Notes
    -----
    With the augmented model :math:`(A_e, B_e, C_e)` and
    :math:`\\phi(m)^T = \\sum_{i=0}^{m-1} A_e^{m-i-1} B_e L(i)^T`, computed by the
    recursion

    .. math::
        \\phi(m+1)^T = A_e \\phi(m)^T + B_e L(m)^T, \\qquad L(m+1) = A_l L(m),

    the cost of Eq. 33 is :math:`J = \\eta^T\\Omega\\eta + 2\\eta^T\\Psi x(k) + c` with

    .. math::
        \\Omega = \\sum_{m=1}^{N_p} \\phi(m) Q \\phi(m)^T + R_L,\\quad
        \\Psi = \\sum_{m=1}^{N_p} \\phi(m) Q A_e^m,\\quad Q = C_e^T C_e,

    and :math:`\\Delta u(k) = -L(0)^T \\Omega^{-1}\\Psi\\, x(k) = -K_{mpc}\\, x(k)`.

    Implementation: because :math:`Q = C_e^T C_e` has rank ``n_y``,
    :math:`\\phi(m) Q \\phi(m)^T = g_m^T g_m` with :math:`g_m = C_e \\phi(m)^T` and
    :math:`\\phi(m) Q A_e^m = g_m^T h_m` with :math:`h_m = C_e A_e^m`; so
    :math:`\\Omega = G^T G + R_L` and :math:`\\Psi = G^T H` with the stacked rows
    :math:`g_m`, :math:`h_m`.  The three recursions (:math:`\\phi^T`, :math:`L`,
    :math:`h_m^T = A_e^T h_{m-1}^T`) are advanced together as one linear recursion
    :math:`z(m+1) = M z(m)` on :math:`z = [\\mathrm{vec}\\,\\phi^T; L; \\mathrm{vec}\\,h^T]`,
    one matrix-vector product per step (no matrix powers).
    """
    A, B, C = check_plant_matrices(Ad, Bd, Cd)
    n_u = B.shape[1]
    a_i, N_i, r_w_i = _check_tuning(a, N, r_w, n_u)
    Np = check_Np(Np)
    lo, hi = _check_recorded(dt, valve_range, y_offset)
    Ae, Be, Ce = _augment(A, B, C)
    n = A.shape[0]
    A_l, L0, owner = _laguerre_bank(a_i, N_i)
    G, H = _stacked_predictions(Ae, Be, Ce, A_l, L0, owner, Np, n)
    Omega, Psi, K_eta = _cost_and_gain(G, H, r_w_i, owner)
    Nt = L0.size
    L0_matrix = np.zeros((Nt, n_u))
    L0_matrix[np.arange(Nt), owner] = L0
    K = L0_matrix.T @ K_eta
    A_cl = Ae - Be @ K
    eig = np.linalg.eigvals(A_cl)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(eig))):
        raise DesignError("the gain K is not finite; check the plant matrices and r_w")
    return DMPCDesign(
        Ad=_readonly(A),
        Bd=_readonly(B),
        Cd=_readonly(C),
        Ae=_readonly(Ae),
        Be=_readonly(Be),
        Ce=_readonly(Ce),
        A_l=_readonly(A_l),
        L0=_readonly(L0),
        L0_matrix=_readonly(L0_matrix),
        Omega=_readonly(Omega),
        Psi=_readonly(Psi),
        K_eta=_readonly(K_eta),
        K=_readonly(K),
        Kx=_readonly(K[:, :n]),
        Ky=_readonly(K[:, n:]),
        A_cl=_readonly(A_cl),
        eigenvalues=_readonly(eig),
        dt=None if dt is None else float(dt),
        a_i=a_i,
        N_i=N_i,
        r_w_i=r_w_i,
        Np=Np,
        valve_range=(lo, hi),
        y_offset=float(y_offset),
        output_name=str(output_name),
        _owner=_readonly(owner),
    )


def _check_tuning(
    a: float | Sequence[float], N: int | Sequence[int], r_w: float | Sequence[float], n_u: int
) -> tuple[tuple[float, ...], tuple[int, ...], tuple[float, ...]]:
    """Check ``a``, ``N`` and ``r_w`` (one value, or one per input); one tuple each."""
    a_i = tuple(
        check_laguerre_parameters(v, 1, name=f"[{i}]" if n_u > 1 else "")[0]
        for i, v in enumerate(_per_input("a", a, n_u))
    )
    N_i = tuple(
        check_laguerre_parameters(0.0, v, name=f"[{i}]" if n_u > 1 else "")[1]
        for i, v in enumerate(_per_input("N", N, n_u))
    )
    r_w_i = tuple(
        check_r_w(v, f"r_w[{i}]" if n_u > 1 else "r_w")
        for i, v in enumerate(_per_input("r_w", r_w, n_u))
    )
    return a_i, N_i, r_w_i


def _check_recorded(
    dt: float | None, valve_range: tuple[float, float], y_offset: float
) -> tuple[float, float]:
    """Check the values a design only records (``dt``, valve range, offset); the range."""
    check_sampling_time(dt, optional=True)
    u_min, u_max = valve_range
    limits = check_valve_limits(u_min, u_max, name="valve_range", error=DesignError)
    check_finite("y_offset", y_offset)
    return limits


def _stacked_predictions(
    Ae: np.ndarray,
    Be: np.ndarray,
    Ce: np.ndarray,
    A_l: np.ndarray,
    L0: np.ndarray,
    owner: np.ndarray,
    Np: int,
    n: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The stacked rows ``G`` of :math:`g_m = C_e \\phi(m)^T` and ``H`` of :math:`h_m`."""
    ne, q, Nt = Ae.shape[0], Ce.shape[0], L0.size
    # One recursion z(m+1) = M z(m), z = [vec(phi^T) (Nt*ne); L (Nt); vec(h^T) (q*ne)].
    # vec(phi^T) stacks the columns of phi^T: block j is phi(m)^T[:, j].
    n_phi = Nt * ne
    dim = n_phi + Nt + q * ne
    M = np.zeros((dim, dim))
    for j in range(Nt):  # I_Nt (x) A_e
        M[j * ne : (j + 1) * ne, j * ne : (j + 1) * ne] = Ae
    S = M[:n_phi, n_phi : n_phi + Nt]  # B_e L(m)^T: column j of it is B_e[:, owner[j]] L_j
    for j in range(Nt):
        S[j * ne : (j + 1) * ne, j] = Be[:, owner[j]]
    M[n_phi : n_phi + Nt, n_phi : n_phi + Nt] = A_l
    for i in range(q):  # I_q (x) A_e^T
        o = n_phi + Nt + i * ne
        M[o : o + ne, o : o + ne] = Ae.T
    Z = np.empty((Np + 1, dim))
    Z[0, :n_phi] = 0.0
    Z[0, n_phi : n_phi + Nt] = L0
    Z[0, n_phi + Nt :] = Ce.ravel()  # h_0 = C_e
    for m in range(1, Np + 1):
        np.dot(M, Z[m - 1], out=Z[m])
    # g_m = C_e phi(m)^T: C_e = [0, I] picks the last q rows of phi(m)^T.
    PhiT = Z[1:, :n_phi].reshape(Np, Nt, ne)
    G = PhiT[:, :, n:].transpose(0, 2, 1).reshape(Np * q, Nt)
    H = Z[1:, n_phi + Nt :].reshape(Np * q, ne)
    return G, H


def _cost_and_gain(
    G: np.ndarray, H: np.ndarray, r_w_i: tuple[float, ...], owner: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:math:`\\Omega = G^T G + R_L`, :math:`\\Psi = G^T H` and :math:`\\Omega^{-1}\\Psi`."""
    Nt = G.shape[1]
    Omega = G.T @ G
    Omega[np.diag_indices(Nt)] += np.asarray(r_w_i)[owner]
    Psi = G.T @ H
    try:
        chol = np.linalg.cholesky(Omega)  # raises unless Omega is positive definite
    except np.linalg.LinAlgError as e:
        raise DesignError(
            "Omega is not (numerically) positive definite; increase r_w or check the plant "
            f"scaling ({e})"
        ) from e
    K_eta = scipy.linalg.cho_solve((chol, True), Psi, check_finite=False)
    return Omega, Psi, K_eta


def design_for_plant(
    plant: Plant,
    *,
    dt: float = 0.1,
    a: float = 0.5,
    N: int = 5,
    Np: int = 120,
    r_w: float = DEFAULT_R_W,
    output: str = "load_t",
) -> DMPCDesign:
    """Discretise the plant (exact ZOH) and design the Laguerre DMPC (paper's Table II).

    Parameters
    ----------
    plant
        The plant of :func:`pavedesign.plant.load_model`.
    dt
        Sampling time (s).  The paper gives none; ``Np = 120`` "equal to 10 times the
        stabilization time" is read as ``dt = 0.1 s`` (``Np dt = 12 s``); see
        ``docs/dmpc.md``.
    a, N, Np
        Laguerre pole, number of functions and prediction horizon (paper: 0.5, 5, 120).
    r_w
        Coefficient weight (the paper gives none; default :data:`DEFAULT_R_W`).
    output
        Controlled output (default the total load in tonne-force).

    Returns
    -------
    DMPCDesign
        With ``dt``, the plant's valve range and ``y_offset`` (output at 0 V) recorded.
    """
    if not (isinstance(dt, numbers.Real) and math.isfinite(float(dt)) and float(dt) > 0):
        raise DesignError(f"dt = {dt!r} must be a positive finite number of seconds")
    # Stiffness and the aliased 41 rad/s mode at dt = 0.1 s are known (docs/dmpc.md);
    # the ZOH model is exact for the sampled loop.
    sys_c = plant.linearize(output)
    sys_d = sys_c.discretize(float(dt), warn=False)
    design = design_dmpc(
        sys_d.A,
        sys_d.B,
        sys_d.C,
        a=a,
        N=N,
        Np=Np,
        r_w=r_w,
        dt=float(dt),
        valve_range=tuple(float(v) for v in plant.valve_range),
        y_offset=float(plant.static_load(0.0, output)),
        output_name=output,
    )
    return dataclasses.replace(design, continuous=sys_c)
