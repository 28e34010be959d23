"""The constrained DMPC step (issue 9, task 2) formulated with each peer library.

pavedesign's :class:`~pavedesign.dmpc.ConstrainedDMPC` solves, every sample,

.. math::
    \\min_\\eta\\ \\eta^T\\Omega\\eta + 2\\eta^T\\Psi x(k)
    \\quad\\text{s.t.}\\quad u_{min} \\le u(k-1) + \\sum_{j \\le i} L(j)^T\\eta \\le u_{max},
    \\ i = 0 \\dots N_w - 1,

which is (Wang 2009, Eq. 3.13 and 3.20)

.. math::
    J = \\sum_{m=1}^{N_p} e(k+m)^2 + r_w \\lVert\\eta\\rVert^2, \\qquad e = y - r,

on the augmented model :math:`x = [\\Delta x_m;\\ e]`.  With the Laguerre pole
``a = 0`` and ``N = Np`` the basis is the pulse basis, :math:`\\Delta u(k+i) = \\eta_i`,
so the problem *is* Wang's classical constrained DMPC with ``Nc = Np`` (chapter 2)

.. math::
    J = \\sum_{m=1}^{N_p} e(k+m)^2 + r_w \\sum_{i=0}^{N_p-1} \\Delta u(k+i)^2,
    \\qquad u_{min} \\le u(k+i) \\le u_{max},\\ i = 0 \\dots N_p - 1

(window ``N_w = Np``).  Every peer below states *this* problem in its own terms:

* :class:`QpsolversCold` - the QP of the controller (its ``P``, ``A``; ``q``, ``l``,
  ``u`` rebuilt from the state) solved from scratch by :func:`qpsolvers.solve_qp`;
  valid for any ``a``, ``N``.
* :class:`CvxpyClassical` - the classical DMPC with ``Y = F x + Phi dU``
  (:func:`pavedesign.dmpc.classical_dmpc`) as a cvxpy problem with parameters for the
  state and ``u(k-1)`` (compiled once, re-solved with new parameter values).
* :class:`DoMPC` - do-mpc's MPC on a discrete CasADi model with state
  ``[dx, e, u_last]`` and input ``u``: ``lterm = mterm = e^2`` (the ``k = 0`` term is
  a constant), ``rterm`` ``r_w`` on ``u_k - u_{k-1}`` (``u_{-1}`` = ``mpc.u0``),
  bounds on ``u`` over the ``n_horizon = Np`` stages; IPOPT.
* :class:`PyControlOCP` - :class:`control.optimal.OptimalControlProblem` on the same
  7-state discrete model, ``Np + 1`` time points: the stage cost
  ``e_i^2 + r_w (u_i - u_{i-1})^2`` for ``i = 0 .. Np-1``, the terminal cost the same
  at ``i = Np`` (its input term pins the extra input ``u_Np`` to ``u_{Np-1}``, so it
  changes nothing), input range constraints at every point; SLSQP, warm started from
  the previous solution shifted by one sample.

do-mpc and python-control use the increment states in scaled units
(:math:`\\Delta\\tilde x = S^{-1}\\Delta x` with ``S = plant.state_scale()``, the
pressure is 1e7 Pa): an exact change of coordinates, so the optimum is the same.
Each peer returns the first input ``u(k)`` for a state ``x(k) = [dx; e]`` and
``u(k-1)``; :attr:`tol` is the agreement expected from its solver tolerance (V).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from pavedesign.dmpc import ConstrainedDMPC, DMPCDesign, classical_dmpc

from . import require

__all__ = [
    "ConstrainedProblem",
    "CvxpyClassical",
    "DoMPC",
    "PyControlOCP",
    "QpsolversCold",
    "scaled_increment_model",
]


@dataclass(frozen=True, eq=False)
class ConstrainedProblem:
    """The constrained step as pavedesign sets it up.

    Attributes
    ----------
    design
        The DMPC design (``a``, ``N``, ``Np``, ``r_w``, ``dt``, plant ZOH model).
    controller
        The :class:`~pavedesign.dmpc.ConstrainedDMPC` (input limits only).
    state_scale
        ``S`` (n,): typical magnitude of each plant state, for the peers' scaling.
    """

    design: DMPCDesign
    controller: ConstrainedDMPC
    state_scale: np.ndarray

    @property
    def u_min(self) -> float:
        """Lower valve limit (V)."""
        return float(self.controller.u_min[0])

    @property
    def u_max(self) -> float:
        """Upper valve limit (V)."""
        return float(self.controller.u_max[0])

    @property
    def pulse_basis(self) -> bool:
        """``a = 0`` and ``N = Np`` with window ``Np``: the classical DMPC (Nc = Np)."""
        d = self.design
        return d.a == 0.0 and d.N == d.Np and self.controller.window == d.Np


def scaled_increment_model(
    problem: ConstrainedProblem,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The 7-state model ``z = [dx~; e; u_last]``, input ``u``, used by do-mpc/python-control.

    Returns
    -------
    Az, Bz : numpy.ndarray
        .. math::
            \\Delta\\tilde x^+ = \\tilde A \\Delta\\tilde x + \\tilde B (u - u_{last}),\\quad
            e^+ = e + \\tilde C \\Delta\\tilde x^+,\\quad u_{last}^+ = u

        with :math:`\\tilde A = S^{-1}A_m S`, :math:`\\tilde B = S^{-1}B_m`,
        :math:`\\tilde C = C_m S`.
    At, Bt, Ct
        The scaled plant matrices.
    """
    d = problem.design
    S = np.asarray(problem.state_scale, float)
    n = d.n_x
    At = d.Ad * S[None, :] / S[:, None]
    Bt = d.Bd[:, 0] / S
    Ct = d.Cd[0] * S
    Az = np.zeros((n + 2, n + 2))
    Bz = np.zeros(n + 2)
    Az[:n, :n] = At
    Az[:n, n + 1] = -Bt
    Bz[:n] = Bt
    Az[n, :n] = Ct @ At
    Az[n, n] = 1.0
    Az[n, n + 1] = -Ct @ Bt
    Bz[n] = Ct @ Bt
    Bz[n + 1] = 1.0
    return Az, Bz, At, Ct


def _z0(problem: ConstrainedProblem, x_e: np.ndarray, u_prev: float) -> np.ndarray:
    """``[dx / S; e; u(k-1)]`` from the augmented state ``[dx; e]``."""
    n = problem.design.n_x
    z = np.empty(n + 2)
    z[:n] = x_e[:n] / problem.state_scale
    z[n] = x_e[n]
    z[n + 1] = u_prev
    return z


class QpsolversCold:
    """The controller's QP solved cold each sample with :func:`qpsolvers.solve_qp`.

    ``G = [A; -A]``, ``h = [u_max - u(k-1); -(u_min - u(k-1))]`` (tiled over the
    window), ``q = Psi x(k)``; no initial values, a fresh solver each call.

    Parameters
    ----------
    problem
        The constrained step.
    solver
        ``"daqp"`` or ``"osqp"`` (OSQP with eps 1e-9 and polishing).
    """

    def __init__(self, problem: ConstrainedProblem, solver: str) -> None:
        qpsolvers = require("qpsolvers")
        if solver not in qpsolvers.available_solvers:
            from . import PeerMissingError

            raise PeerMissingError(solver, solver)
        self._solve_qp = qpsolvers.solve_qp
        self.solver = solver
        self.name = f"qpsolvers {solver} (cold)"
        c = problem.controller
        d = problem.design
        if c.P.shape[0] != d.N_total:
            raise ValueError("QpsolversCold handles the input-constrained QP only (no slack)")
        self.P = np.array(c.P)
        self.G = np.vstack([c.A, -c.A])
        self.Psi = np.array(d.Psi)
        self.L0 = np.array(d.L0_matrix[:, 0])
        w = c.A.shape[0]
        self.hi = np.full(w, problem.u_max)
        self.lo = np.full(w, problem.u_min)
        if solver == "osqp":  # sparse matrices, as qpsolvers asks for OSQP
            import scipy.sparse as sp

            self.P, self.G = sp.csc_matrix(self.P), sp.csc_matrix(self.G)
        # OSQP: tight tolerances; no polishing (it prints to stdout when nothing is active)
        self.options = (
            {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": False, "max_iter": 200000}
            if solver == "osqp"
            else {}
        )
        self.tol = 1e-6 if solver == "daqp" else 1e-4

    def solve(self, x_e: np.ndarray, u_prev: float) -> float:
        """First input ``u(k)`` (V)."""
        q = self.Psi @ x_e
        h = np.concatenate([self.hi - u_prev, u_prev - self.lo])
        z = self._solve_qp(self.P, q, self.G, h, solver=self.solver, **self.options)
        if z is None:
            return float("nan")
        return float(u_prev + self.L0 @ z)


class CvxpyClassical:
    """Wang's classical constrained DMPC (Nc = Np) in cvxpy, with parameters.

    .. math::
        \\min_{\\Delta U}\\ \\lVert F x + \\Phi\\Delta U\\rVert^2 + r_w\\lVert\\Delta U\\rVert^2
        \\quad\\text{s.t.}\\quad u_{min} \\le u(k-1) + T\\Delta U \\le u_{max}

    with ``T`` the lower-triangular matrix of ones (cumulative sum).  ``x`` and
    ``u(k-1)`` are :class:`cvxpy.Parameter` objects: the problem is canonicalised once
    (DPP) and re-solved with new values, warm started.

    Parameters
    ----------
    problem
        A pulse-basis problem (``a = 0``, ``N = Np``, window ``Np``).
    solver
        ``"OSQP"`` (eps 1e-9, polish) or ``"CLARABEL"``.
    """

    def __init__(self, problem: ConstrainedProblem, solver: str = "OSQP") -> None:
        cp = require("cvxpy")
        if solver not in cp.installed_solvers():
            from . import PeerMissingError

            raise PeerMissingError(f"cvxpy solver {solver}", solver.lower())
        d = problem.design
        Np = d.Np
        cl = classical_dmpc(d.Ae, d.Be, d.Ce, Nc=Np, Np=Np, r_w=d.r_w)
        self.x = cp.Parameter(d.n_e)
        self.u_prev = cp.Parameter()
        self.dU = cp.Variable(Np)
        T = np.tril(np.ones((Np, Np)))
        u_seq = self.u_prev + T @ self.dU
        cost = cp.sum_squares(cl.F @ self.x + cl.Phi @ self.dU) + d.r_w * cp.sum_squares(self.dU)
        self.prob = cp.Problem(cp.Minimize(cost), [u_seq >= problem.u_min, u_seq <= problem.u_max])
        self.solver = solver
        self.name = f"cvxpy {solver.lower()} (classical DMPC)"
        self.options = (
            {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": False, "max_iter": 200000}
            if solver == "OSQP"
            else {}
        )
        self.tol = 1e-4 if solver == "OSQP" else 1e-5

    def solve(self, x_e: np.ndarray, u_prev: float) -> float:
        """First input ``u(k)`` (V)."""
        self.x.value = x_e
        self.u_prev.value = float(u_prev)
        self.prob.solve(solver=self.solver, warm_start=True, **self.options)
        if self.dU.value is None:
            return float("nan")
        return float(u_prev + self.dU.value[0])


class DoMPC:
    """do-mpc's :class:`do_mpc.controller.MPC` on the discrete CasADi model (IPOPT).

    Parameters
    ----------
    problem
        A pulse-basis problem.
    tol
        IPOPT's ``tol`` (default 1e-10).
    """

    def __init__(self, problem: ConstrainedProblem, tol: float = 1e-10) -> None:
        import casadi as ca

        with warnings.catch_warnings():  # optional features (ONNX, opcua, torch) absent
            warnings.simplefilter("ignore")
            do_mpc = require("do_mpc", "do-mpc")

        d = problem.design
        n = d.n_x
        _, _, At, Ct = scaled_increment_model(problem)
        Bt = d.Bd[:, 0] / problem.state_scale
        model = do_mpc.model.Model("discrete", "SX")
        dx = model.set_variable("_x", "dx", (n, 1))
        e = model.set_variable("_x", "e")
        ul = model.set_variable("_x", "ul")
        u = model.set_variable("_u", "u")
        dx_next = ca.mtimes(ca.DM(At), dx) + ca.DM(Bt) * (u - ul)
        model.set_rhs("dx", dx_next)
        model.set_rhs("e", e + ca.mtimes(ca.DM(Ct).T, dx_next))
        model.set_rhs("ul", u)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = d.Np
        mpc.settings.t_step = float(d.dt)
        mpc.settings.n_robust = 0
        mpc.settings.store_full_solution = False
        mpc.settings.supress_ipopt_output()
        mpc.settings.nlpsol_opts["ipopt.tol"] = tol
        mpc.set_objective(lterm=e**2, mterm=e**2)
        mpc.set_rterm(u=d.r_w)
        mpc.bounds["lower", "_u", "u"] = problem.u_min
        mpc.bounds["upper", "_u", "u"] = problem.u_max
        with warnings.catch_warnings():  # casadi's numpy-mode notice inside do-mpc
            warnings.simplefilter("ignore", FutureWarning)
            mpc.setup()
        self.mpc = mpc
        self.problem = problem
        self._started = False
        self.name = "do-mpc (IPOPT)"
        self.tol = 1e-5

    def solve(self, x_e: np.ndarray, u_prev: float) -> float:
        """First input ``u(k)`` (V); warm started from the previous solve."""
        z = _z0(self.problem, x_e, u_prev)
        self.mpc.x0 = z
        self.mpc.u0 = np.array([u_prev])
        if not self._started:
            self.mpc.set_initial_guess()
            self._started = True
        u = self.mpc.make_step(z.reshape(-1, 1))
        return float(np.asarray(u).ravel()[0])


class PyControlOCP:
    """python-control's :class:`control.optimal.OptimalControlProblem` (shooting, SLSQP).

    Parameters
    ----------
    problem
        A pulse-basis problem.
    ftol
        SLSQP's ``ftol`` (default 1e-12; the gradients are finite differences).
    """

    def __init__(self, problem: ConstrainedProblem, ftol: float = 1e-12) -> None:
        ct = require("control")
        opt = require("control.optimal", "control")
        d = problem.design
        n = d.n_x
        Az, Bz, _, _ = scaled_increment_model(problem)
        sys = ct.ss(Az, Bz.reshape(-1, 1), np.eye(n + 2), np.zeros((n + 2, 1)), float(d.dt))
        r_w = float(d.r_w)

        def cost(z: np.ndarray, u: np.ndarray) -> float:
            du = u[0] - z[n + 1]
            return float(z[n] * z[n] + r_w * du * du)

        self.Np = d.Np
        timepts = np.arange(d.Np + 1) * float(d.dt)
        self.ocp = opt.OptimalControlProblem(
            sys,
            timepts,
            cost,
            [opt.input_range_constraint(sys, [problem.u_min], [problem.u_max])],
            terminal_cost=cost,
            minimize_method="SLSQP",
            minimize_options={"ftol": ftol, "maxiter": 1000},
        )
        self.problem = problem
        self._guess: np.ndarray | None = None
        self.name = "python-control optimal (SLSQP)"
        self.tol = 2e-3

    def solve(self, x_e: np.ndarray, u_prev: float) -> float:
        """First input ``u(k)`` (V); initial guess: the last solution shifted by one."""
        z = _z0(self.problem, x_e, u_prev)
        guess = (
            np.full(self.Np + 1, u_prev)
            if self._guess is None
            else np.concatenate([self._guess[1:], self._guess[-1:]])
        ).reshape(1, -1)
        res = self.ocp.compute_trajectory(z, initial_guess=guess, print_summary=False)
        inputs = np.asarray(res.inputs, float).reshape(-1)
        self._guess = inputs.copy()
        return float(inputs[0])
