"""Design of the Laguerre DMPC: the paper's Eq. 31-39 after Wang (2009), ch. 3.

:func:`design_dmpc` turns a discrete plant ``(A_m, B_m, C_m)`` into a frozen
:class:`DMPCDesign` holding everything later stages need (the gain ``K``, its split
``Kx``/``Ky``, ``Omega``, ``Psi``, the Laguerre network, the closed loop);
:func:`design_for_plant` does the same from a :class:`pavedesign.plant.Plant`
(discretisation included).  :meth:`DMPCDesign.review` prints the checks a user
expects before putting the controller on the machine.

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

import math
import numbers
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TextIO

import numpy as np
import scipy.linalg

from ..checks import check_Np, check_r_w
from ..errors import DesignError
from ..laguerre import check_laguerre_parameters, laguerre_network
from .augmented import _augment, check_plant_matrices

if TYPE_CHECKING:  # pragma: no cover
    from ..plant import Plant

__all__ = [
    "DEFAULT_R_W",
    "DMPCDesign",
    "DesignReview",
    "StepResponse",
    "design_dmpc",
    "design_for_plant",
]

#: Default weight :math:`r_w` of the Laguerre coefficients for the plant with the load in
#: tonne-force and the valve voltage in volts (see ``docs/dmpc.md``): one volt of
#: increment costs as much as one tonne of error over one sample.  With a = 0.5, N = 5,
#: Np = 120, dt = 0.1 s the closed loop has spectral radius 0.940, is offset-free, and
#: the 0.5 t -> 4 t step peaks at 12.23 V (settling 1.3 s, overshoot 1.4 %).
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


@dataclass(frozen=True)
class StepResponse:
    """Response of the linear closed loop to a reference step (:meth:`DMPCDesign.step_response`).

    Attributes
    ----------
    t
        Sample times (s), or sample indices when the design has no ``dt``.
    r, y, u
        Reference, output and input at each sample, shapes ``(T,)`` for one
        output/input, ``(T, n)`` otherwise.
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class DesignReview:
    """The design checks of :meth:`DMPCDesign.checks`, as data.

    Attributes
    ----------
    omega_min_eigenvalue, omega_condition
        Smallest eigenvalue and 2-norm condition number of :math:`\\Omega`.
    omega_positive_definite
        Whether :math:`\\Omega \\succ 0` (always, for ``r_w > 0``).
    spectral_radius, stable
        :math:`\\max |\\lambda(A_e - B_e K)|` and whether it is ``< 1``.
    dc_gain, offset_free
        Closed-loop steady-state gain from ``r`` to ``y`` (the largest deviation from
        the identity for several outputs) and whether it equals one to ``1e-6``.
    r0, r1, u0
        The step examined and the voltage the plant is held at before it.
    u_peak, u_low
        Largest and smallest input of the unconstrained law over the step.
    valve_range, within_valve_range
        The valve's range (V) and whether ``[u_low, u_peak]`` lies inside it.
    settling_time, overshoot_pct
        2 % settling time (s) and overshoot (%) of the first output on the step.
    """

    omega_min_eigenvalue: float
    omega_condition: float
    omega_positive_definite: bool
    spectral_radius: float
    stable: bool
    dc_gain: float
    offset_free: bool
    r0: float
    r1: float
    u0: float
    u_peak: float
    u_low: float
    valve_range: tuple[float, float]
    within_valve_range: bool
    settling_time: float
    overshoot_pct: float

    @property
    def ok(self) -> bool:
        """All checks pass (PD Omega, stable, offset-free, inside the valve range)."""
        return (
            self.omega_positive_definite
            and self.stable
            and self.offset_free
            and self.within_valve_range
        )

    def __str__(self) -> str:
        def mark(flag: bool) -> str:
            return "ok  " if flag else "FAIL"

        lo, hi = self.valve_range
        lines = [
            "Laguerre DMPC design review",
            f"  [{mark(self.omega_positive_definite)}] Omega positive definite: "
            f"min eigenvalue {self.omega_min_eigenvalue:.4g}, condition {self.omega_condition:.4g}",
            f"  [{mark(self.stable)}] closed loop stable: spectral radius "
            f"{self.spectral_radius:.6f}",
            f"  [{mark(self.offset_free)}] offset-free: steady-state gain r -> y = "
            f"{self.dc_gain:.12g}",
            f"  [{mark(self.within_valve_range)}] step {self.r0:g} -> {self.r1:g}: unconstrained "
            f"u in [{self.u_low:.4g}, {self.u_peak:.4g}] V (from {self.u0:.4g} V), valve "
            f"[{lo:g}, {hi:g}] V",
            f"         settling (2 %) {self.settling_time:.3g} s, overshoot "
            f"{self.overshoot_pct:.3g} %",
        ]
        return "\n".join(lines)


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
        ``(u_min, u_max)`` of the actuator, used by :meth:`review` and by the
        controllers' clamps.
    y_offset
        Output of the plant in equilibrium at ``u = 0`` (the affine part of Eq. 6, e.g.
        -0.0144 t); used only to find the voltage before a step in :meth:`step_response`.
    output_name
        Name of the controlled output.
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
    valve_range: tuple[float, float] = (0.0, 24.0)
    y_offset: float = 0.0
    output_name: str = "y"
    _owner: np.ndarray = field(default=None, repr=False)  # input index of each coefficient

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
    def _closed_loop_xi(self) -> tuple[np.ndarray, np.ndarray]:
        """Closed loop in ``xi = [x_m(k); x_m(k-1); u(k-1)]`` with input ``r``."""
        n, m, q = self.n_x, self.n_u, self.n_y
        A, B, C = self.Ad, self.Bd, self.Cd
        Kx, Ky = self.Kx, self.Ky
        # u(k) = u(k-1) - Kx (x - x_prev) - Ky (C x - r)
        Gx = -(Kx + Ky @ C)
        Phi = np.zeros((2 * n + m, 2 * n + m))
        Phi[:n, :n] = A + B @ Gx
        Phi[:n, n : 2 * n] = B @ Kx
        Phi[:n, 2 * n :] = B
        Phi[n : 2 * n, :n] = np.eye(n)
        Phi[2 * n :, :n] = Gx
        Phi[2 * n :, n : 2 * n] = Kx
        Phi[2 * n :, 2 * n :] = np.eye(m)
        Gam = np.zeros((2 * n + m, q))
        Gam[:n] = B @ Ky
        Gam[2 * n :] = Ky
        return Phi, Gam

    def dc_gain(self) -> np.ndarray:
        """Closed-loop steady-state gain from the reference to the output.

        Computed from the closed loop in plant coordinates
        :math:`\\xi = [x_m(k); x_m(k-1); u(k-1)]` (independent of the augmented model):

        .. math:: G_{ry} = [C_m, 0, 0]\\,(I - \\Phi_{cl})^{-1} \\Gamma_{cl}.

        Returns
        -------
        numpy.ndarray
            ``(n_y, n_y)``; the identity for an offset-free design.
        """
        Phi, Gam = self._closed_loop_xi()
        xi = np.linalg.solve(np.eye(Phi.shape[0]) - Phi, Gam)
        return self.Cd @ xi[: self.n_x]

    def equilibrium_input(self, r: float | np.ndarray) -> np.ndarray:
        """Input holding the plant model in equilibrium at output ``r`` (least squares)."""
        G = self.Cd @ np.linalg.solve(np.eye(self.n_x) - self.Ad, self.Bd)
        target = np.atleast_1d(np.asarray(r, dtype=float)) - self.y_offset
        return np.linalg.lstsq(G, target, rcond=None)[0]

    def step_response(
        self,
        r0: float = 0.5,
        r1: float = 4.0,
        *,
        n_samples: int | None = None,
        u0: float | np.ndarray | None = None,
    ) -> StepResponse:
        """Unconstrained closed loop on the linear plant for a reference step at ``k = 0``.

        The plant starts in equilibrium at output ``r0`` with input ``u0`` (default
        :meth:`equilibrium_input`), the controller bumpless from it; the receding-horizon
        law :math:`\\Delta u(k) = -K_x \\Delta x_m(k) - K_y (y(k) - r_1)` is applied
        unclamped.

        Parameters
        ----------
        r0, r1
            Output before and after the step.
        n_samples
            Length (default ``max(10 Np, 200)``).
        u0
            Input before the step.
        """
        T = max(10 * self.Np, 200) if n_samples is None else int(n_samples)
        if T < 2:
            raise DesignError(f"n_samples = {n_samples} must be >= 2")
        u_prev = self.equilibrium_input(r0) if u0 is None else np.atleast_1d(u0).astype(float)
        x = np.linalg.solve(np.eye(self.n_x) - self.Ad, self.Bd @ u_prev)
        x_prev = x.copy()
        r = np.full(self.n_y, float(r1)) if np.ndim(r1) == 0 else np.asarray(r1, float)
        ys = np.empty((T, self.n_y))
        us = np.empty((T, self.n_u))
        for k in range(T):
            y = self.Cd @ x + self.y_offset
            u = u_prev - self.Kx @ (x - x_prev) - self.Ky @ (y - r)
            ys[k], us[k] = y, u
            x_prev, u_prev = x, u
            x = self.Ad @ x + self.Bd @ u
        t = np.arange(T) * (self.dt if self.dt is not None else 1.0)
        squeeze_y = ys[:, 0] if self.n_y == 1 else ys
        squeeze_u = us[:, 0] if self.n_u == 1 else us
        return StepResponse(t, np.broadcast_to(r, ys.shape).copy().squeeze(), squeeze_y, squeeze_u)

    # ------------------------------------------------------------------ review
    def checks(
        self,
        r0: float = 0.5,
        r1: float = 4.0,
        *,
        u0: float | None = None,
        n_samples: int | None = None,
    ) -> DesignReview:
        """The design checks as data (see :class:`DesignReview`).

        Parameters
        ----------
        r0, r1
            Reference step examined (default the paper's 0.5 t -> 4 t).
        u0
            Input before the step (default :meth:`equilibrium_input` of ``r0``).
        n_samples
            Length of the step simulation.
        """
        from ..metrics import overshoot_pct, settling_time

        w = np.linalg.eigvalsh(self.Omega)
        dc = self.dc_gain()
        dc_dev = float(np.max(np.abs(dc - np.eye(self.n_y))))
        dc_val = float(dc[0, 0]) if self.n_y == 1 else 1.0 + dc_dev
        resp = self.step_response(r0, r1, n_samples=n_samples, u0=u0)
        u = np.asarray(resp.u)
        y0 = np.asarray(resp.y) if self.n_y == 1 else np.asarray(resp.y)[:, 0]
        lo, hi = self.valve_range
        rho = self.spectral_radius
        u_start = float(np.ravel(self.equilibrium_input(r0) if u0 is None else u0)[0])
        finite = bool(np.all(np.isfinite(u)) and np.all(np.isfinite(y0)))
        try:
            ts = settling_time(resp.t, y0, y_final=float(r1), y_initial=float(r0))
            os_ = overshoot_pct(y0, y_final=float(r1), y_initial=float(r0))
        except Exception:  # an unstable or non-finite response has no settling time
            ts, os_ = math.inf, math.inf
        return DesignReview(
            omega_min_eigenvalue=float(w[0]),
            omega_condition=float(w[-1] / w[0]) if w[0] > 0 else math.inf,
            omega_positive_definite=bool(w[0] > 0),
            spectral_radius=rho,
            stable=bool(rho < 1.0),
            dc_gain=dc_val,
            offset_free=bool(dc_dev < 1e-6),
            r0=float(r0),
            r1=float(r1),
            u0=u_start,
            u_peak=float(np.max(u)) if finite else math.inf,
            u_low=float(np.min(u)) if finite else -math.inf,
            valve_range=(float(lo), float(hi)),
            within_valve_range=bool(finite and np.min(u) >= lo and np.max(u) <= hi),
            settling_time=float(ts),
            overshoot_pct=float(os_),
        )

    def review(
        self,
        r0: float = 0.5,
        r1: float = 4.0,
        *,
        u0: float | None = None,
        file: TextIO | None = None,
    ) -> DesignReview:
        """Print the design checks (Omega PD, stability, offset, peak voltage) and return them.

        Parameters
        ----------
        r0, r1
            Reference step examined (default 0.5 t -> 4 t).
        u0
            Input before the step.
        file
            Where to print (default ``sys.stdout``).

        Returns
        -------
        DesignReview
        """
        rev = self.checks(r0, r1, u0=u0)
        print(str(rev), file=sys.stdout if file is None else file)
        return rev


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
    valve_range: tuple[float, float] = (0.0, 24.0),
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
    Np = check_Np(Np)
    if dt is not None and not (
        isinstance(dt, numbers.Real) and math.isfinite(float(dt)) and float(dt) > 0
    ):
        raise DesignError(f"dt = {dt!r} must be a positive finite number of seconds or None")
    lo, hi = (float(v) for v in valve_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise DesignError(f"valve_range = {valve_range!r} must be finite with u_min < u_max")
    if not math.isfinite(float(y_offset)):
        raise DesignError(f"y_offset = {y_offset!r} must be finite")

    Ae, Be, Ce = _augment(A, B, C)
    n, q = A.shape[0], C.shape[0]
    ne = n + q
    A_l, L0, owner = _laguerre_bank(a_i, N_i)
    Nt = L0.size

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
    from ..lti import DiscretizationWarning

    if not (isinstance(dt, numbers.Real) and math.isfinite(float(dt)) and float(dt) > 0):
        raise DesignError(f"dt = {dt!r} must be a positive finite number of seconds")
    sys_c = plant.linearize(output)
    with warnings.catch_warnings():
        # Stiffness and the aliased 41 rad/s mode at dt = 0.1 s are known (docs/dmpc.md);
        # the ZOH model is exact for the sampled loop.
        warnings.simplefilter("ignore", DiscretizationWarning)
        sys_d = sys_c.discretize(float(dt))
    return design_dmpc(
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
