"""Linear state-space models and their automatic discretisation.

A :class:`StateSpace` is frozen: ``dx/dt = A x + B u + E d``, ``y = C x + D u``
(continuous, ``dt is None``) or ``x(k+1) = A x(k) + B u(k) + E d(k)`` (discrete).
:meth:`StateSpace.discretize` computes the zero-order-hold model exactly, from the
matrix exponential of the augmented matrix ``[[A, B, E], [0, 0, 0]]``, so input and
disturbances are held over the sample.  It also reports what a designer must know
about the chosen sampling time (stiffness, lightly damped modes, aliasing).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .errors import DesignError

__all__ = [
    "DiscretizationDiagnostics",
    "DiscretizationWarning",
    "StateSpace",
    "discretization_diagnostics",
]


class DiscretizationWarning(UserWarning):
    """A property of the plant that matters at the chosen sampling time."""


def _matrix(name: str, value: object, shape: tuple[int, int]) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 1 and shape[1] == 1 and arr.shape == (shape[0],):
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise DesignError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} contains NaN or inf; every entry must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class StateSpace:
    """A linear time-invariant plant with an input and a disturbance channel.

    Attributes
    ----------
    A, B, E, C, D
        State, input, disturbance, output and feed-through matrices.
    dt
        Sampling time in seconds, or ``None`` for a continuous-time model.
    state_names, input_names, disturbance_names, output_names
        Signal names, in order.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    disturbance_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    output_units: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise DesignError(f"A must be square, got shape {A.shape}")
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float)
        m = 1 if B.ndim == 1 else B.shape[1]
        E = np.asarray(self.E, dtype=float)
        nd = 0 if E.size == 0 else (1 if E.ndim == 1 else E.shape[1])
        C = np.asarray(self.C, dtype=float)
        q = 1 if C.ndim == 1 else C.shape[0]
        object.__setattr__(self, "A", _matrix("A", A, (n, n)))
        object.__setattr__(self, "B", _matrix("B", B, (n, m)))
        object.__setattr__(self, "E", _matrix("E", E.reshape(n, nd), (n, nd)))
        object.__setattr__(self, "C", _matrix("C", C.reshape(q, n), (q, n)))
        object.__setattr__(self, "D", _matrix("D", np.asarray(self.D, float).reshape(q, m), (q, m)))
        if self.dt is not None and not (math.isfinite(self.dt) and self.dt > 0):
            raise DesignError(f"dt = {self.dt!r} must be a positive finite number of seconds")

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A (1/s for continuous, dimensionless for discrete models)."""
        return np.linalg.eigvals(self.A)

    def dc_gain(self) -> np.ndarray:
        """Steady-state gain from ``[u; d]`` to y, shape ``(n_outputs, n_inputs + n_dist)``."""
        BE = np.hstack([self.B, self.E])
        DE = np.hstack([self.D, np.zeros((self.n_outputs, self.E.shape[1]))])
        if self.dt is None:
            return -self.C @ np.linalg.solve(self.A, BE) + DE
        return self.C @ np.linalg.solve(np.eye(self.n_states) - self.A, BE) + DE

    def discretize(self, dt: float, method: str = "zoh", *, warn: bool = True) -> StateSpace:
        """Discretise the model with sampling time ``dt``.

        Parameters
        ----------
        dt
            Sampling time in seconds (> 0).
        method
            ``"zoh"``: exact for piecewise-constant input and disturbance, the
            sampling every controller of this package assumes.
        warn
            Emit a :class:`DiscretizationWarning` for each finding of
            :func:`discretization_diagnostics`.

        Returns
        -------
        StateSpace
            The discrete model with ``dt`` set.

        Notes
        -----
        Zero-order hold (the sampling the paper's Laguerre DMPC of Eq. 28-40 uses):

        .. math::
            \\exp\\left(\\begin{bmatrix} A & B & E \\\\ 0 & 0 & 0 \\end{bmatrix} \\Delta t\\right)
            = \\begin{bmatrix} A_d & B_d & E_d \\\\ 0 & I & 0 \\end{bmatrix}
        """
        if self.dt is not None:
            raise DesignError(
                f"model is already discrete (dt = {self.dt!r}); discretise the continuous one"
            )
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise DesignError(f"dt = {dt!r} must be a positive finite number of seconds")
        n, m, nd = self.n_states, self.n_inputs, self.E.shape[1]
        if method == "zoh":
            big = np.zeros((n + m + nd, n + m + nd))
            big[:n, :n] = self.A
            big[:n, n : n + m] = self.B
            big[:n, n + m :] = self.E
            phi = scipy.linalg.expm(big * dt)
            Ad, Bd, Ed = phi[:n, :n], phi[:n, n : n + m], phi[:n, n + m :]
            Cd, Dd = self.C, self.D
        else:
            raise DesignError(
                f"method = {method!r} is not supported; use 'zoh' (exact for a sampled "
                "controller with zero-order hold)"
            )
        if warn:
            for message in discretization_diagnostics(self, dt).warnings:
                warnings.warn(message, DiscretizationWarning, stacklevel=2)
        return StateSpace(
            Ad,
            Bd,
            Ed,
            Cd,
            Dd,
            dt,
            self.state_names,
            self.input_names,
            self.disturbance_names,
            self.output_names,
            self.output_units,
        )


@dataclass(frozen=True)
class DiscretizationDiagnostics:
    """What the sampling time ``dt`` means for the modes of a continuous plant.

    Attributes
    ----------
    dt
        The sampling time examined (s).
    eigenvalues
        Continuous-time eigenvalues (1/s).
    stiffness_ratio
        ``max |Re lambda| / min |Re lambda|``.
    lightly_damped
        ``(omega_n, zeta)`` of every oscillatory mode with damping ratio below 0.1.
    above_nyquist
        ``(omega_d, zeta)`` of every oscillatory mode whose damped frequency lies
        above the Nyquist frequency ``pi/dt``: it aliases in the sampled data.
    warnings
        Human-readable findings.
    """

    dt: float
    eigenvalues: np.ndarray
    stiffness_ratio: float
    lightly_damped: tuple[tuple[float, float], ...]
    above_nyquist: tuple[tuple[float, float], ...]
    warnings: tuple[str, ...]

    @property
    def nyquist(self) -> float:
        """Nyquist frequency ``pi/dt`` in rad/s."""
        return math.pi / self.dt


def discretization_diagnostics(
    sys: StateSpace,
    dt: float,
    *,
    stiffness_limit: float = 1e3,
    damping_limit: float = 0.1,
) -> DiscretizationDiagnostics:
    """Diagnose a sampling time for a continuous plant.

    Parameters
    ----------
    sys
        Continuous-time model.
    dt
        Candidate sampling time (s).
    stiffness_limit
        Stiffness ratio above which a warning is issued.
    damping_limit
        Damping ratio below which an oscillatory mode counts as lightly damped.

    Returns
    -------
    DiscretizationDiagnostics
    """
    lam = np.linalg.eigvals(sys.A)
    re = np.abs(lam.real)
    nonzero = re[re > 0]
    stiffness = float(nonzero.max() / nonzero.min()) if nonzero.size else 1.0
    light, alias = [], []
    for ev in lam:
        if ev.imag <= 0:
            continue
        wn = abs(ev)
        zeta = -ev.real / wn
        if zeta < damping_limit:
            light.append((float(wn), float(zeta)))
        if ev.imag > math.pi / dt:
            alias.append((float(ev.imag), float(zeta)))
    msgs = []
    if stiffness > stiffness_limit:
        msgs.append(
            f"stiff plant: stiffness ratio {stiffness:.3g} (fastest pole {-re.max():.4g} 1/s, "
            f"slowest {-nonzero.min():.4g} 1/s); use a stiff integrator (cvodes/idas) for "
            "nonlinear variants; the ZOH model is exact"
        )
    for wn, zeta in light:
        msgs.append(
            f"lightly damped mode: omega_n = {wn:.4g} rad/s, zeta = {zeta:.3g}; "
            "controllers designed on a reduced model may excite it"
        )
    for wd, _zeta in alias:
        msgs.append(
            f"mode above Nyquist: omega_d = {wd:.4g} rad/s > pi/dt = {math.pi / dt:.4g} rad/s "
            f"at dt = {dt:g} s; it aliases in the sampled signals; choose "
            f"dt < {math.pi / wd:.3g} s to resolve it"
        )
    return DiscretizationDiagnostics(dt, lam, stiffness, tuple(light), tuple(alias), tuple(msgs))
