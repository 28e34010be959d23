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
    "USABLE",
    "ConstrainedQP",
    "QPBackend",
    "QPSolution",
    "QPStatus",
    "SharedDataBackend",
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
    ``SOLVED`` means the KKT certificate of :class:`~pavedesign.dmpc.qp.QPSettings` passed and
    ``SOLVED_INACCURATE`` that OSQP converged but the certificate did not pass.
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
        """Whether the solution is applied (solved, or solved inaccurately: :data:`USABLE`)."""
        return self in USABLE


#: The statuses whose solution is applied (:attr:`QPStatus.usable`); ``status in USABLE``
#: is the controller's hot-path form of the same test (a tuple: identity, no enum hash).
USABLE = (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)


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

    def data(self, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, l, u)`` of the step with parameters ``p1``."""
        return self.q_map @ p1, self.l_map @ p1, self.u_map @ p1


@dataclass(frozen=True, init=False)
class QPSolution:
    """Result of one QP solve (the fields of qpsolvers' ``Solution`` that a step needs).

    Attributes
    ----------
    found
        A solution usable by the controller was returned (``status.usable``).
    status
        Mapped status (:class:`QPStatus`).
    x
        Primal solution ``z`` (``None`` when none was returned).
    y
        Duals of the rows ``l <= A z <= u`` (``None`` when not returned).
    primal_residual, dual_residual
        ``max`` norms of the primal and dual KKT residuals (``nan`` when not computed).
    certified
        The solution passed the back end's KKT certificate.
    iterations
        Solver iterations (0 when not reported).
    """

    found: bool
    status: QPStatus
    x: np.ndarray | None
    y: np.ndarray | None = None
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    certified: bool = False
    iterations: int = 0

    def __init__(
        self,
        found: bool,
        status: QPStatus,
        x: np.ndarray | None,
        y: np.ndarray | None = None,
        primal_residual: float = math.nan,
        dual_residual: float = math.nan,
        certified: bool = False,
        iterations: int = 0,
    ) -> None:
        # The dataclass's own frozen __init__ sets the eight fields one object.__setattr__
        # at a time (1.5 us); eight stores into the instance dict take 0.3 us, on every
        # active step of the controller.  Still frozen: assignment raises
        # FrozenInstanceError.
        d = self.__dict__
        d["found"] = found
        d["status"] = status
        d["x"] = x
        d["y"] = y
        d["primal_residual"] = primal_residual
        d["dual_residual"] = dual_residual
        d["certified"] = certified
        d["iterations"] = iterations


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


@runtime_checkable
class SharedDataBackend(QPBackend, Protocol):
    """A :class:`QPBackend` whose data the controller computes inside its own product.

    The controller stacks ``data_map`` (``data_map @ p1``: all the data of one solve) into
    its one product of the sample, hands the back end the slice where that product lands
    (``use_data_buffer``) and calls ``solve_data`` instead of ``solve(p1)``, which saves
    the back end's own product on every active sample
    (:class:`~pavedesign.dmpc.osqp_backend.OSQPBackend` is one).
    """

    @property
    def data_map(self) -> np.ndarray:
        """The matrix whose product with ``p1`` is the data of :meth:`solve_data`."""

    def use_data_buffer(self, buf: np.ndarray) -> None:
        """Read ``data_map @ p1`` from ``buf`` from now on."""

    def solve_data(self, *, cold: bool = False) -> QPSolution:
        """:meth:`QPBackend.solve` with ``data_map @ p1`` already in the buffer; never
        raises."""
