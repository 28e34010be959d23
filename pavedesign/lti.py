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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from .errors import DesignError

__all__ = [
    "DiscretizationDiagnostics",
    "DiscretizationWarning",
    "Margins",
    "StateSpace",
    "discretization_diagnostics",
    "feedback",
    "frequency_grid",
    "frequency_response",
    "loop_transfer",
    "margins",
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


def _measurement_map(
    plant: StateSpace, law: StateSpace, n_ref: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``w = Wx x + Wr r + [0; u_a]``: what a law in measurement form reads of the plant."""
    n, m, q = plant.n_states, plant.n_inputs, plant.n_outputs
    qr = q if n_ref is None else n_ref
    n_w = law.n_inputs
    Wx = np.zeros((n_w, n))
    Wr = np.zeros((n_w, qr))
    o = n if n_w == n + q + qr + m else 0
    if o:
        Wx[:n] = np.eye(n)
    Wx[o : o + q] = plant.C
    Wr[o + q : o + q + qr] = np.eye(qr)
    return Wx, Wr


def _check_loop(plant: StateSpace, law: StateSpace, n_ref: int | None = None) -> None:
    if plant.dt is None or law.dt is None:
        raise DesignError("feedback needs discrete models: discretize the plant (dt set)")
    if np.any(plant.D != 0.0):
        raise DesignError("the plant has feed-through D != 0; feedback takes y = C x")
    n, m, q = plant.n_states, plant.n_inputs, plant.n_outputs
    qr = q if n_ref is None else n_ref
    n_w = law.n_inputs
    if law.n_outputs != m or n_w not in (n + q + qr + m, q + qr + m):
        raise DesignError(
            f"the law has {n_w} inputs and {law.n_outputs} outputs; for this plant it needs "
            f"{m} outputs and inputs [x_m ({n}); y ({q}); r ({qr}); u_applied ({m})] or "
            "[y; r; u_applied]"
        )
    if np.any(law.D[:, n_w - m :] != 0.0):
        raise DesignError("the law's output depends on u_applied (an algebraic loop)")


def loop_transfer(plant: StateSpace, law: StateSpace, *, n_ref: int | None = None) -> StateSpace:
    """The loop of :func:`feedback` broken at the plant input: :math:`L(z)`.

    The signal cut is the plant input :math:`u_p`.  The law keeps its own output as
    :math:`u_a` (its read-back of the applied input is on the controller's side of the
    cut, as it is while nothing clamps), reads the plant with :math:`r = 0`, and

    .. math::
        u(z) = -L(z)\\, u_p(z), \\qquad L(z) = -K(z) G(z),

    with :math:`G` the plant from input to measurements and :math:`K` the law from
    measurements to output.  Closing :math:`u_p = u` gives back the loop of
    :func:`feedback`: the eigenvalues of :math:`A_L - B_L C_L` are those of its
    :math:`A_{cl}`, and :math:`S = 1/(1 + L)`, :math:`T = L/(1 + L)`.

    Parameters
    ----------
    plant, law
        As for :func:`feedback` (one input).
    n_ref
        Number of references, as for :func:`feedback`.

    Returns
    -------
    StateSpace
        States ``[x; z]``, input the plant input, output :math:`L u_p` (one each), ``dt``
        of the plant.

    Raises
    ------
    DesignError
        As :func:`feedback`, or for a plant with more than one input.
    """
    _check_loop(plant, law, n_ref)
    if plant.n_inputs != 1:
        raise DesignError(
            f"loop_transfer breaks a single loop; the plant has {plant.n_inputs} inputs"
        )
    n, m, nz = plant.n_states, plant.n_inputs, law.n_states
    n_w = law.n_inputs
    Wx, _ = _measurement_map(plant, law, n_ref)
    Dm, Dua = law.D[:, : n_w - m], law.B[:, n_w - m :]
    Bm = law.B[:, : n_w - m]
    # the law with u_a = its own output: z+ = (Ac + Dua Cc) z + (Bm + Dua Dm) w_m
    Kx = Dm @ Wx[: n_w - m]
    A = np.block(
        [
            [plant.A, np.zeros((n, nz))],
            [Bm @ Wx[: n_w - m] + Dua @ Kx, law.A + Dua @ law.C],
        ]
    )
    B = np.vstack([plant.B, np.zeros((nz, m))])
    C = -np.hstack([Kx, law.C])
    return StateSpace(
        A,
        B,
        np.zeros((n + nz, 0)),
        C,
        np.zeros((m, m)),
        plant.dt,
        plant.state_names + law.state_names if plant.state_names and law.state_names else (),
        ("u_plant",),
        (),
        ("L",),
    )


def frequency_response(sys: StateSpace, w: np.ndarray) -> np.ndarray:
    """:math:`C (z I - A)^{-1} B + D` at :math:`z = e^{j \\omega \\Delta t}` (discrete) or
    :math:`s = j\\omega` (continuous), shape ``(len(w), n_outputs, n_inputs)``."""
    w = np.asarray(w, dtype=float).reshape(-1)
    s = np.exp(1j * w * sys.dt) if sys.dt is not None else 1j * w
    n = sys.n_states
    M = s[:, None, None] * np.eye(n) - sys.A
    X = np.linalg.solve(M, np.broadcast_to(sys.B.astype(complex), (w.size, *sys.B.shape)))
    return sys.C @ X + sys.D


def frequency_grid(Ad: np.ndarray, dt: float, n_log: int = 3000) -> np.ndarray:
    """Frequencies (rad/s) up to Nyquist, refined around the discrete poles of ``Ad``."""
    lam = np.linalg.eigvals(Ad)
    parts = [np.logspace(-3, np.log10(math.pi / dt), n_log)]
    for lv in lam:
        wd = abs(np.angle(lv)) / dt
        if wd > 0:
            parts.append(wd + np.linspace(-1.0, 1.0, 801))
    w = np.unique(np.concatenate(parts))
    return w[(w > 0) & (w < math.pi / dt)]


def feedback(plant: StateSpace, law: StateSpace, *, n_ref: int | None = None) -> StateSpace:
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
    n_ref
        Number of references (default: one per plant output).  An observer-based law
        measures more signals than it controls: the plant's outputs are the measured
        signals ``y`` and ``r`` has ``n_ref`` entries
        (:meth:`pavedesign.estimation.ObserverDesign.closed_loop`).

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
    _check_loop(plant, law, n_ref)
    m, q, nz = plant.n_inputs, plant.n_outputs, law.n_states
    qr = q if n_ref is None else n_ref
    n_w = law.n_inputs
    Wx, Wr = _measurement_map(plant, law, n_ref)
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
    D = np.vstack([np.zeros((q, qr)), Kr])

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
        tuple(f"r[{i}]" for i in range(qr)) if qr > 1 else ("r",),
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


@dataclass(frozen=True)
class Margins:
    """Stability margins of a sampled loop :math:`L(e^{j\\omega\\Delta t})`, read on
    :math:`0 < \\omega < \\pi/\\Delta t`.

    Where a loop crosses the unit circle or the negative real axis more than once, the
    margin reported is the one nearest to instability, as python-control's
    ``stability_margins`` reports it: the gain margin whose :math:`|\\log GM|` is least,
    the phase margin whose :math:`|PM|` is least.

    Attributes
    ----------
    gain_margin_db
        :math:`-20\\log_{10}|L|` at the phase crossover (dB); ``inf`` when ``L`` never
        crosses the negative real axis.  Negative: the loop is stable only because the
        gain is high enough there (conditionally stable).
    phase_margin_deg
        :math:`180^\\circ + \\arg L` at the gain crossover (deg); ``inf`` without a
        crossover (``|L| < 1`` everywhere: no delay can destabilise the loop).
    delay_margin_s
        Smallest :math:`PM_i / \\omega_{c,i}` over the gain crossovers (s): the extra
        delay that brings the loop to instability; ``inf`` without a crossover.
    disk_margin
        Balanced disk margin :math:`\\alpha = 1/\\max_\\omega |S - T|/2`
        (Seiler, Packard and Gahinet, 2020).
    disk_gain_margin_db, disk_phase_margin_deg
        The simultaneous gain and phase variation the disk allows:
        :math:`20\\log_{10}\\frac{2 + \\alpha}{2 - \\alpha}` (``inf`` for
        :math:`\\alpha \\ge 2`) and :math:`2\\arctan(\\alpha/2)`.
    Ms, Mt
        Peaks of :math:`|S| = |1/(1 + L)|` and :math:`|T| = |L/(1 + L)|`;
        :math:`1/M_s` is the least distance of :math:`L` to -1.
    w_ms, w_mt
        Frequencies of the peaks (rad/s).
    w_gain_margin, w_phase_margin
        Phase crossover of the gain margin and gain crossover of the phase margin
        (rad/s; ``nan`` when there is none).
    gain_crossovers, phase_crossovers
        Every frequency with :math:`|L| = 1`, and every one where :math:`L` crosses the
        negative real axis (rad/s).
    nyquist
        :math:`\\pi/\\Delta t` (rad/s), the upper end of the band searched.
    """

    gain_margin_db: float
    phase_margin_deg: float
    delay_margin_s: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    Ms: float
    Mt: float
    w_ms: float
    w_mt: float
    w_gain_margin: float
    w_phase_margin: float
    gain_crossovers: tuple[float, ...]
    phase_crossovers: tuple[float, ...]
    nyquist: float

    def as_dict(self) -> dict[str, float]:
        """The scalar margins by name (for tables)."""
        return {
            k: float(v)
            for k, v in self.__dict__.items()
            if k not in ("gain_crossovers", "phase_crossovers")
        }

    def summary(self) -> str:
        """One line: GM, PM, delay margin, disk margin, Ms and Mt."""
        return (
            f"GM {self.gain_margin_db:.2f} dB at {self.w_gain_margin:.3g} rad/s, "
            f"PM {self.phase_margin_deg:.1f} deg at {self.w_phase_margin:.3g} rad/s, "
            f"delay margin {self.delay_margin_s:.3g} s, disk margin {self.disk_margin:.3f} "
            f"(+/-{self.disk_gain_margin_db:.2f} dB, +/-{self.disk_phase_margin_deg:.1f} deg), "
            f"Ms {self.Ms:.3f} at {self.w_ms:.3g} rad/s, Mt {self.Mt:.3f}"
        )


def _siso(L: StateSpace, w: np.ndarray) -> np.ndarray:
    return frequency_response(L, w)[:, 0, 0]


def _roots(f: Callable[[float], float], w: np.ndarray, v: np.ndarray) -> list[float]:
    """Zeros of ``f`` bracketed by sign changes of its samples ``v`` on ``w``."""
    out = []
    for i in np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0):
        out.append(float(scipy.optimize.brentq(f, w[i], w[i + 1], xtol=1e-12)))
    return out


def _peak(f: Callable[[float], float], w: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Maximum of ``f`` refined around the largest sample ``v`` on ``w``."""
    i = int(np.argmax(v))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if hi > lo:
        res = scipy.optimize.minimize_scalar(
            lambda x: -f(x), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
        )
        if -res.fun > v[i]:
            return float(res.x), float(-res.fun)
    return float(w[i]), float(v[i])


def margins(L: StateSpace, w: np.ndarray | None = None) -> Margins:
    """Stability margins of a discrete SISO loop transfer ``L`` (negative feedback).

    Parameters
    ----------
    L
        Discrete loop transfer (``dt`` set), one input and one output, closed as
        ``u = -L u``: :math:`S = 1/(1 + L)`.
    w
        Frequencies (rad/s, below :math:`\\pi/\\Delta t`) on which crossings and peaks
        are bracketed before they are refined; default
        :func:`pavedesign.lti.frequency_grid` of ``L.A`` (dense around every mode).

    Returns
    -------
    Margins

    Raises
    ------
    DesignError
        For a continuous or multivariable ``L``, or a grid outside the Nyquist band.

    Notes
    -----
    .. math::
        GM = \\frac{1}{|L(e^{j\\omega_{pc}\\Delta t})|},\\quad
        PM = 180^\\circ + \\arg L(e^{j\\omega_{gc}\\Delta t}),\\quad
        \\tau_m = \\frac{PM}{\\omega_{gc}},\\quad
        M_s = \\max_\\omega \\frac{1}{|1 + L|},\\quad
        \\alpha = \\frac{1}{\\max_\\omega |\\tfrac12 (S - T)|}
    """
    if L.dt is None or L.n_inputs != 1 or L.n_outputs != 1:
        raise DesignError(
            f"L has dt = {L.dt!r}, {L.n_inputs} inputs, {L.n_outputs} outputs; margins "
            "need a discrete single loop (pavedesign.lti.loop_transfer)"
        )
    dt = float(L.dt)
    nyq = math.pi / dt
    w = frequency_grid(L.A, dt) if w is None else np.unique(np.asarray(w, dtype=float))
    if w.size < 2 or w[0] <= 0 or w[-1] >= nyq:
        raise DesignError(
            f"w spans [{w[0]:.4g}, {w[-1]:.4g}] rad/s; give at least two frequencies in "
            f"(0, pi/dt = {nyq:.4g}) rad/s"
        )

    def Lw(x: float) -> complex:
        return complex(_siso(L, np.array([x]))[0])

    Lv = _siso(L, w)
    # the ends of the band, where L is real: omega = 0 (unless L has a pole at z = 1,
    # an integrator) and the Nyquist frequency
    poles = np.linalg.eigvals(L.A) if L.n_states else np.zeros(0)
    ends = [
        (x, float(_siso(L, np.array([x]))[0].real))
        for x, z in ((0.0, 1.0), (nyq, -1.0))
        if not np.any(np.abs(poles - z) < 1e-9)
    ]
    # gain crossovers |L| = 1 and the phase there
    gc = _roots(lambda x: abs(Lw(x)) - 1.0, w, np.abs(Lv) - 1.0)
    pms = [math.degrees(float(np.remainder(np.angle(Lw(x)), 2 * math.pi))) - 180.0 for x in gc]
    # phase crossovers: Im L = 0 with Re L < 0
    pc = [x for x in _roots(lambda x: Lw(x).imag, w, Lv.imag) if Lw(x).real < 0]
    pc = sorted(pc + [x for x, v in ends if v < 0])
    gms = [1.0 / abs(Lw(x)) if 0 < x < nyq else 1.0 / abs(dict(ends)[x]) for x in pc]
    if gms:
        k = int(np.argmin(np.abs(np.log(gms))))
        gm_db, w_gm = 20.0 * math.log10(gms[k]), pc[k]
    else:
        gm_db, w_gm = math.inf, math.nan
    if pms:
        k = int(np.argmin(np.abs(pms)))
        pm, w_pm = pms[k], gc[k]
        delay = min(math.radians(p % 360.0) / x for p, x in zip(pms, gc, strict=True))
    else:
        pm, w_pm, delay = math.inf, math.nan, math.inf
    we = np.concatenate([[x for x, _ in ends if x == 0.0], w, [x for x, _ in ends if x > 0]])
    Le = np.concatenate([[v for x, v in ends if x == 0.0], Lv, [v for x, v in ends if x > 0]])
    w_ms, Ms = _peak(lambda x: 1.0 / abs(1.0 + Lw(x)), we, 1.0 / np.abs(1.0 + Le))
    w_mt, Mt = _peak(lambda x: abs(Lw(x) / (1.0 + Lw(x))), we, np.abs(Le / (1.0 + Le)))
    _, half = _peak(
        lambda x: abs((1.0 - Lw(x)) / (1.0 + Lw(x))) / 2.0, we, np.abs((1 - Le) / (1 + Le)) / 2
    )
    alpha = 1.0 / half
    dgm = 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)) if alpha < 2.0 else math.inf
    dpm = math.degrees(2.0 * math.atan(alpha / 2.0))
    return Margins(
        gm_db, pm, delay, alpha, dgm, dpm, Ms, Mt, w_ms, w_mt, w_gm, w_pm,
        tuple(gc), tuple(pc), nyq,
    )  # fmt: skip
