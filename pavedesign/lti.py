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


def feedback(plant: StateSpace, law: StateSpace) -> StateSpace:
    """Closed loop of a discrete plant and a sampled linear control law.

    The law is written in *measurement form*: its input is what the controller reads
    each sample, ``w = [x_m; y; r; u_a]`` for a state-feedback law or ``[y; r; u_a]``
    for an output-feedback law, where :math:`u_a` is the input it applied (read back,
    after its clamp).  With law state :math:`z`,

    .. math::
        u(k) = C_c z(k) + D_c w(k), \\qquad z(k+1) = A_c z(k) + B_c w(k).

    While nothing clamps, :math:`u_a = u`, and with the plant
    :math:`x(k+1) = A x + B u + E d`, :math:`y = C x` the loop in :math:`\\xi = [x; z]`
    is

    .. math::
        \\xi(k+1) = A_{cl} \\xi(k) + B_{cl} r(k) + E_{cl} d(k), \\qquad
        \\begin{bmatrix} y \\\\ u \\end{bmatrix} = C_{cl} \\xi(k) + D_{cl} r(k).

    Parameters
    ----------
    plant
        Discrete plant (``dt`` set, ``D = 0``).
    law
        Discrete law in measurement form; its ``D`` must not depend on :math:`u_a`
        (no algebraic loop).

    Returns
    -------
    StateSpace
        States ``plant.state_names + law.state_names``, input ``r``, disturbances of
        the plant, outputs ``[y; u]``.

    Raises
    ------
    DesignError
        For a continuous model, a plant with feed-through, sizes that do not fit, or a
        law whose output depends on :math:`u_a`.
    """
    if plant.dt is None or law.dt is None:
        raise DesignError("feedback needs discrete models: discretize the plant (dt set)")
    if np.any(plant.D != 0.0):
        raise DesignError("the plant has feed-through D != 0; feedback takes y = C x")
    n, m, q, nz = plant.n_states, plant.n_inputs, plant.n_outputs, law.n_states
    n_w = law.n_inputs
    if law.n_outputs != m or n_w not in (n + 2 * q + m, 2 * q + m):
        raise DesignError(
            f"the law has {n_w} inputs and {law.n_outputs} outputs; for this plant it needs "
            f"{m} outputs and inputs [x_m ({n}); y ({q}); r ({q}); u_applied ({m})] or "
            "[y; r; u_applied]"
        )
    if np.any(law.D[:, n_w - m :] != 0.0):
        raise DesignError("the law's output depends on u_applied (an algebraic loop)")
    # w = Wx x + Wr r + [0; u]: the measurements, then the read-back input
    Wx = np.zeros((n_w, n))
    Wr = np.zeros((n_w, q))
    o = n if n_w == n + 2 * q + m else 0
    if o:
        Wx[:n] = np.eye(n)
    Wx[o : o + q] = plant.C
    Wr[o + q : o + 2 * q] = np.eye(q)
    Dm, Dua = law.D[:, : n_w - m], law.B[:, n_w - m :]
    # u = Cc z + Dm (Wx x + Wr r) =: Kx x + Kz z + Kr r
    Kx, Kz, Kr = Dm @ Wx[: n_w - m], law.C, Dm @ Wr[: n_w - m]
    Bm = law.B[:, : n_w - m]
    A = np.block(
        [
            [plant.A + plant.B @ Kx, plant.B @ Kz],
            [Bm @ Wx[: n_w - m] + Dua @ Kx, law.A + Dua @ Kz],
        ]
    )
    B = np.vstack([plant.B @ Kr, Bm @ Wr[: n_w - m] + Dua @ Kr])
    E = np.vstack([plant.E, np.zeros((nz, plant.E.shape[1]))])
    C = np.block([[plant.C, np.zeros((q, nz))], [Kx, Kz]])
    D = np.vstack([np.zeros((q, q)), Kr])

    def names(a: tuple[str, ...], b: tuple[str, ...]) -> tuple[str, ...]:
        return a + b if a and b else ()

    return StateSpace(
        A,
        B,
        E,
        C,
        D,
        plant.dt,
        names(plant.state_names, law.state_names),
        tuple(f"r[{i}]" for i in range(q)) if q > 1 else ("r",),
        plant.disturbance_names,
        names(plant.output_names, law.output_names),
    )


Rows = tuple[tuple[tuple[int, float], ...], ...]


def law_rows(law: StateSpace) -> tuple[Rows, Rows]:
    """The nonzero terms of a law in measurement form (see :func:`feedback`), row by row.

    Returns
    -------
    (u_rows, z_rows)
        For each output, the ``(column, coefficient)`` pairs of :math:`[C_c, D_c]` over
        :math:`v = [z; w]` without its :math:`u_a` part (:math:`D_c` does not use it);
        for each state, those of :math:`[A_c, B_c]` over the whole :math:`[z; w]`.
        :func:`apply_rows` evaluates them; a controller's ``step`` and its generated C
        code both do, so that they round alike.
    """
    nz, nw, m = law.n_states, law.n_inputs, law.n_outputs

    def rows(M: np.ndarray) -> Rows:
        return tuple(tuple((int(j), float(a)) for j, a in enumerate(row) if a != 0.0) for row in M)

    return rows(np.hstack([law.C, law.D])[:, : nz + nw - m]), rows(np.hstack([law.A, law.B]))


def apply_rows(rows: Rows, v: list) -> list:
    """:math:`M v` from :func:`law_rows`, term by term in column order.

    Works on floats and on CasADi symbols alike (the same sum in the same order);
    a coefficient of one adds the entry itself, a row without terms gives ``0.0``.
    """
    out = []
    for row in rows:
        s = None
        for j, a in row:
            t = v[j] if a == 1.0 else a * v[j]
            s = t if s is None else s + t
        out.append(0.0 if s is None else s)
    return out
