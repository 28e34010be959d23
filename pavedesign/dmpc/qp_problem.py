"""The constrained DMPC's QP as data, and the one interface every QP back end implements.

The design side (:func:`pavedesign.dmpc.constrained_design.design_constrained`, numpy, no
solver) produces a frozen :class:`ConstrainedQP`: the fixed Hessian ``P`` and constraint
matrix ``A`` and the affine maps from the step's parameter vector

.. math::
    p_1 = [x_e(k);\\ u(k-1);\\ r(k);\\ 1]

to the QP's data ``q = F_q p_1``, ``l = F_l p_1``, ``u = F_u p_1`` of

.. math::
    \\min_z\\ \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.}\\quad l \\le A z \\le u .

A back end (:class:`QPBackend`) is set up once with the :class:`ConstrainedQP` and then
solves one step from ``p_1`` alone, returning a frozen :class:`QPSolution`.  Absent bounds
are ``+-OSQP_INFTY`` (1e30, also DAQP's infinity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import SettingsError

__all__ = [
    "OSQP_INFTY",
    "ConstrainedQP",
    "QPBackend",
    "QPSolution",
    "QPStatus",
]


#: Bounds at or beyond this magnitude are absent (OSQP's ``OSQP_INFTY``).
OSQP_INFTY = 1e30


class QPStatus(IntEnum):
    """Outcome of one step's QP (the numeric code is recorded in telemetry).

    ``NOT_RUN`` (0) before the first step; ``SOLVED`` (1); ``SOLVED_INACCURATE`` (2, the
    solution is used); ``MAX_ITER`` (3); ``PRIMAL_INFEASIBLE`` (4); ``DUAL_INFEASIBLE``
    (5); ``TIME_LIMIT`` (6); ``NON_FINITE_INPUT`` (7, NaN/inf in the measurement or the
    reference, or a component beyond :data:`~pavedesign.dmpc.constrained.INPUT_LIMIT`:
    no QP is solved); ``SOLVER_ERROR`` (8, anything else, e.g. an exception
    in the solver or a non-finite solution).  With OSQP and polishing (the default),
    ``SOLVED`` means the KKT certificate of
    :class:`~pavedesign.dmpc.backends.osqp.QPSettings` passed and ``SOLVED_INACCURATE``
    that OSQP converged but the certificate did not pass.
    """

    NOT_RUN = 0
    SOLVED = 1
    SOLVED_INACCURATE = 2
    MAX_ITER = 3
    PRIMAL_INFEASIBLE = 4
    DUAL_INFEASIBLE = 5
    TIME_LIMIT = 6
    NON_FINITE_INPUT = 7
    SOLVER_ERROR = 8

    @property
    def usable(self) -> bool:
        """Whether the solution is applied (solved, or solved inaccurately)."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)


@dataclass(frozen=True)
class ConstrainedQP:
    """One sample's QP of the constrained DMPC as fixed matrices and affine maps.

    Built by :func:`~pavedesign.dmpc.constrained_design.design_constrained`; its arrays
    are read-only.  Besides the QP itself it holds the maps of the unconstrained law, from
    which the skip rule and the fallback of the controller are computed.

    Attributes
    ----------
    P
        ``(nz, nz)`` Hessian (symmetric positive definite): ``Omega`` of the Laguerre
        design, plus the slack weight when the output limit is soft.
    A
        ``(nc, nz)`` constraint matrix.
    q_map, l_map, u_map
        ``(nz, np1)``, ``(nc, np1)``, ``(nc, np1)``: ``q = q_map @ p1`` and likewise ``l``
        and ``u``, with ``p1 = [x_e; u_prev; r; 1]`` (:meth:`data`).
    z_free_map
        ``(nz, np1)``: the unconstrained optimum with zero slack,
        :math:`z^\\circ = [\\eta^*; 0]`, :math:`\\eta^* = -\\Omega^{-1}\\Psi x_e` (Eq. 36's
        coefficients): the QP's optimum whenever it meets every row
        (:attr:`margin_map`), and the cold start of the back ends.
    du_free_map
        ``(m, np1)``: the unconstrained increment :math:`L(0)^T\\eta^* = -K x_e`.
    du_of_z
        ``(m, nz)``: the applied increment of a solution,
        :math:`u(k) = u(k-1) + L(0)^T\\eta` (zero column for the slack).
    n_eta
        Number of Laguerre coefficients ``N_total`` (``nz - 1`` with a slack, else ``nz``).
    """

    P: np.ndarray
    A: np.ndarray
    q_map: np.ndarray
    l_map: np.ndarray
    u_map: np.ndarray
    z_free_map: np.ndarray
    du_free_map: np.ndarray
    du_of_z: np.ndarray
    n_eta: int

    def __post_init__(self) -> None:
        nz, nc, k = self.P.shape[0], self.A.shape[0], self.q_map.shape[1]
        m = self.du_of_z.shape[0]
        shapes = {
            "P": (nz, nz), "A": (nc, nz), "q_map": (nz, k), "l_map": (nc, k),
            "u_map": (nc, k), "z_free_map": (nz, k), "du_free_map": (m, k), "du_of_z": (m, nz),
        }  # fmt: skip
        for name, shape in shapes.items():
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape:
                raise SettingsError(
                    f"ConstrainedQP.{name} has shape {arr.shape}; expected {shape} "
                    f"(nz = {nz} variables, nc = {nc} rows, {k} parameters, {m} inputs)"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not 0 < self.n_eta <= nz:
            raise SettingsError(f"ConstrainedQP.n_eta = {self.n_eta!r} must be in 1..{nz}")

    @property
    def n_var(self) -> int:
        """Number of QP variables ``nz``."""
        return int(self.P.shape[0])

    @property
    def n_con(self) -> int:
        """Number of constraint rows ``nc``."""
        return int(self.A.shape[0])

    @property
    def n_param(self) -> int:
        """Length of ``p1`` (the state, the previous input, the reference and a 1)."""
        return int(self.q_map.shape[1])

    @property
    def n_input(self) -> int:
        """Number of inputs ``m``."""
        return int(self.du_of_z.shape[0])

    @property
    def soft(self) -> bool:
        """Whether the QP has the slack of soft output limits (variable ``n_eta``)."""
        return self.n_var > self.n_eta

    @cached_property
    def margin_map(self) -> np.ndarray:
        """``(2 nc, np1)``: the margins :math:`[A z^\\circ - l;\\ u - A z^\\circ]` of the
        unconstrained optimum; :math:`z^\\circ` is the QP's optimum iff all are >= 0."""
        Nt = self.n_eta
        C = self.A[:, :Nt] @ self.z_free_map[:Nt]
        out = np.ascontiguousarray(np.vstack([C - self.l_map, self.u_map - C]))
        out.setflags(write=False)
        return out

    @cached_property
    def free_map(self) -> np.ndarray:
        """``(2 nc + m, np1)``: :attr:`margin_map` over :attr:`du_free_map`, the unconstrained
        optimum's margins and increment from one product."""
        out = np.vstack([self.margin_map, self.du_free_map])
        out.setflags(write=False)
        return out

    def data(self, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, l, u)`` of the step with parameters ``p1``."""
        return self.q_map @ p1, self.l_map @ p1, self.u_map @ p1


@dataclass(frozen=True)
class QPSolution:
    r"""Result of one QP solve, as qpsolvers' ``Solution``: back ends fill in the fields,
    the certificate is computed here (:meth:`is_optimal`, :attr:`certified`).

    Attributes
    ----------
    found
        A solution usable by the controller was returned (``status.usable``).
    status
        Mapped status (:class:`QPStatus`).
    x
        Primal solution ``z`` (``None`` when none was returned).
    y
        Duals of the rows ``l <= A z <= u`` (OSQP's signs; ``None`` when not returned).
    primal_residual, dual_residual
        ``max`` norms of the primal and dual KKT residuals (``nan`` when not computed):
        :meth:`kkt` in the QP's coordinates, or the solver's own (OSQP: of its
        preconditioned QP).
    iterations
        Solver iterations (0 when not reported).
    tol
        :math:`\epsilon_{kkt}` of the back end's certificate (``nan``: the back end
        certifies nothing).
    q_norm
        :math:`\|q\|_\infty` in the coordinates of the residuals (the scale of the
        relative test of :meth:`is_optimal`).
    """

    found: bool
    status: QPStatus
    x: np.ndarray | None
    y: np.ndarray | None = None
    primal_residual: float = math.nan
    dual_residual: float = math.nan
    iterations: int = 0
    tol: float = math.nan
    q_norm: float = 0.0

    def is_optimal(self, eps: float) -> bool:
        """The KKT certificate: both residuals at most ``eps``, or at most
        ``eps * (1 + q_norm)`` (stationarity, feasibility, complementarity and the signs
        of the multipliers then hold to that tolerance).  ``False`` for ``nan``."""
        pr, dr = self.primal_residual, self.dual_residual
        if pr <= eps and dr <= eps:
            return True
        eps *= 1.0 + self.q_norm
        return pr <= eps and dr <= eps

    @property
    def certified(self) -> bool:
        """The solution passed the back end's certificate, :meth:`is_optimal` at
        :attr:`tol`."""
        return self.found and self.is_optimal(self.tol)

    @staticmethod
    def kkt(
        qp: ConstrainedQP, p1: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> tuple[float, float, float]:
        r"""``(primal, dual, q_norm)`` of ``(x, y)`` for the step with parameters ``p1``.

        .. math::
            r_p = \max(0, \max(A x - u), \max(l - A x)), \qquad
            r_d = \|P x + q + A^T y\|_\infty .
        """
        q, lo, hi = qp.data(p1)
        Ax = qp.A @ x
        pr = max(0.0, float(np.max(Ax - hi, initial=0.0)), float(np.max(lo - Ax, initial=0.0)))
        dr = float(np.max(np.abs(qp.P @ x + q + qp.A.T @ y)))
        return pr, dr, float(np.max(np.abs(q)))


@runtime_checkable
class QPBackend(Protocol):
    """What :class:`~pavedesign.dmpc.constrained.ConstrainedDMPC` needs of a QP solver."""

    name: str

    def setup(self, qp: ConstrainedQP) -> None:
        """Build the workspace for the fixed ``P`` and ``A`` (and precompute the maps)."""

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step with parameters ``p1``; never raises.

        ``cold = True``: forget the previous solution and any internal adaptation, so that
        the result depends only on ``p1``.  ``cold = False``: warm start from the previous
        solution when the solver can."""
