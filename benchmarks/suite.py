"""The benchmark tasks of issue 9, each returning table rows (used by ``run.py``).

Every comparison is measured in the same process, one after the other, so that the
machine's noise affects both sides alike; a ratio is ``peer time / pavedesign time``
(> 1: pavedesign is faster).  A ratio is printed only when the peer's answer agrees
with pavedesign's within the peer's tolerance; otherwise the row says the comparison
is void.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from peers import PeerMissingError, version_of
from peers.constrained import (
    ConstrainedProblem,
    CvxpyClassical,
    DoMPC,
    PyControlOCP,
    QpsolversCold,
)
from peers.simulation import dlsim_runs, forced_response_runs

import pavedesign
from pavedesign.defaults import CODEGEN_CLAMP, FAST_DMPC, default_controller, default_design
from pavedesign.dmpc import (
    DEFAULT_R_W,
    ConstrainedDMPC,
    DMPCController,
    classical_dmpc,
    design_dmpc,
    design_for_plant,
)
from pavedesign.loop import Measurement
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate
from pavedesign.sim.batch import simulate_batch

__all__ = [
    "Config",
    "Row",
    "ScalePoint",
    "task1_design",
    "task2_constrained",
    "task3_simulation",
    "task4_codegen",
    "task5_scale",
    "task6_constrained_runs",
]


#: Allowance for pavedesign's own answer in task 2 (V).  Its OSQP path applies a solution
#: only once the KKT residuals certify it (a second, tighter stage and polishing
#: otherwise; docs/dmpc.md), measured within about 1e-11 V of DAQP on the active steps;
#: 1e-5 V is a loose bound.  A peer agrees when its first input is within its own
#: tolerance plus this.
PD_TOL = 1e-5


# --------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Config:
    """Sizes of one benchmark run (``quick`` = the reduced set of ``--quick``)."""

    quick: bool = False

    @property
    def design_repeat(self) -> int:
        return 60 if self.quick else 400

    @property
    def pulse_Np(self) -> int:
        """Horizon of the pulse-basis (classical, Nc = Np) problem of task 2."""
        return 20 if self.quick else 120

    @property
    def pycontrol_Np(self) -> int:
        """Horizon of the pulse problem for python-control's optimal module.

        Its SLSQP with finite-difference gradients re-simulates the model for every
        coordinate: about 30 s for one step at Np = 30 on this machine, growing like
        Np^3, so Np = 120 (about half an hour per step) is out of reach of one run.
        """
        return 10 if self.quick else 30

    @property
    def step_repeat(self) -> int:
        """Closed-loop repetitions for pavedesign's per-step times."""
        return 10 if self.quick else 60

    @property
    def window_steps(self) -> range:
        """Samples timed in task 2: the 30 samples from the step (0.1 s at dt = 0.01 s)."""
        return range(10, 25) if self.quick else range(10, 40)

    @property
    def slow_steps(self) -> range:
        """Samples for do-mpc (IPOPT, tens of ms each)."""
        return range(10, 15) if self.quick else range(10, 40)

    @property
    def very_slow_steps(self) -> range:
        """Samples for python-control's optimal module (seconds to minutes each)."""
        return range(10, 11) if self.quick else range(10, 12)

    @property
    def sim_runs(self) -> tuple[int, int]:
        """(runs of the batch simulator, runs of each peer loop) in task 3."""
        return (200, 10) if self.quick else (2000, 100)

    @property
    def scale_Np(self) -> tuple[int, ...]:
        return (60, 120) if self.quick else (60, 120, 240, 480)

    @property
    def scale_N(self) -> tuple[int, ...]:
        return (3, 5) if self.quick else (3, 5, 10, 20)


@dataclass
class Row:
    """One line of the results table.

    ``ratio`` is ``peer / pavedesign`` in time (or pavedesign / peer in runs per
    second); ``None`` when there is no valid ratio (peer missing or answers differ).
    """

    task: str
    case: str
    pavedesign: str
    peer: str
    ratio: float | None
    check: str
    size: str
    versions: str
    goal: str = ""
    agree: bool | None = None
    ratio_active: float | None = None
    peer_key: str = ""  # distribution of the peer ("do-mpc", "control", "qpsolvers" ...)
    missing: bool = False
    data: dict = field(default_factory=dict)


def versions(*dists: str) -> str:
    """``name version`` of pavedesign and the given distributions."""
    return ", ".join(f"{d} {version_of(d)}" for d in ("pavedesign", *dists))


def fmt_time(s: float) -> str:
    """Seconds as µs / ms / s with three significant digits."""
    if not math.isfinite(s):
        return "n/a"
    if s < 1e-6:
        return f"{s * 1e9:.3g} ns"
    if s < 1e-3:
        return f"{s * 1e6:.3g} µs"
    if s < 1.0:
        return f"{s * 1e3:.3g} ms"
    return f"{s:.3g} s"


def med_p99(t: np.ndarray) -> str:
    """``median (p99 ...)`` of per-call times."""
    t = np.asarray(t, float)
    return f"{fmt_time(float(np.median(t)))} (p99 {fmt_time(float(np.quantile(t, 0.99)))})"


@contextlib.contextmanager
def no_gc() -> Iterator[None]:
    """Garbage collection off while timing (it would land in random samples)."""
    was = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def time_calls(fn: Callable[[], object], repeat: int, warmup: int = 5) -> np.ndarray:
    """Wall-clock seconds of ``repeat`` calls of ``fn`` after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeat)
    with no_gc():
        for i in range(repeat):
            t0 = time.perf_counter()
            fn()
            out[i] = time.perf_counter() - t0
    return out


def time_interleaved(fns: Sequence[Callable[[], object]], repeat: int) -> list[np.ndarray]:
    """Time several functions call by call in turn, so that load changes hit all alike."""
    for fn in fns:
        for _ in range(5):
            fn()
    out = [np.empty(repeat) for _ in fns]
    with no_gc():
        for i in range(repeat):
            for fn, t in zip(fns, out, strict=True):
                t0 = time.perf_counter()
                fn()
                t[i] = time.perf_counter() - t0
    return out


def missing_row(task: str, case: str, pd_text: str, err: PeerMissingError, size: str) -> Row:
    """The row of a peer that is not installed."""
    return Row(task, case, pd_text, f"not installed: {err.pip_name}", None,
               f"skipped ({err})", size, versions(), missing=True)  # fmt: skip


def _discrete(plant, dt: float):
    return plant.linearize("load_t").discretize(dt, warn=False)


# --------------------------------------------------------------------------- task 1
def task1_design(plant, cfg: Config) -> list[Row]:
    """Gain design: Laguerre DMPC (a = 0.5, N = 5, Np = 120) vs classical DMPC Nc = Np = 120.

    The two designs parameterise the increments differently (5 Laguerre coefficients
    vs 120 pulses), so their gains differ by design; what is checked is that both
    implementations are the same DMPC: with ``a = 0``, ``N = Nc = 120`` the Laguerre
    design reproduces the classical gain.
    """
    sd = _discrete(plant, 0.1)
    A, B, C = sd.A, sd.B, sd.C
    r_w = DEFAULT_R_W
    d = design_dmpc(A, B, C, a=0.5, N=5, Np=120, r_w=r_w, dt=0.1)
    rep = cfg.design_repeat
    t_lag, t_cls = time_interleaved(
        [
            lambda: design_dmpc(A, B, C, a=0.5, N=5, Np=120, r_w=r_w, dt=0.1),
            lambda: classical_dmpc(d.Ae, d.Be, d.Ce, Nc=120, Np=120, r_w=r_w),
        ],
        rep,
    )
    k0 = design_dmpc(A, B, C, a=0.0, N=120, Np=120, r_w=r_w).K
    kc = classical_dmpc(d.Ae, d.Be, d.Ce, Nc=120, Np=120, r_w=r_w).K
    err = float(np.max(np.abs(k0 - kc)) / np.max(np.abs(kc)))
    ok = err < 1e-8
    return [
        Row(
            "1 gain design",
            "Laguerre design_dmpc (a = 0.5, N = 5) vs classical DMPC (Nc = Np = 120, "
            "pavedesign.dmpc.classical_dmpc)",
            med_p99(t_lag),
            f"classical Nc = 120: {med_p99(t_cls)}",
            float(np.median(t_cls) / np.median(t_lag)),
            f"a = 0, N = 120 Laguerre gain = classical gain: rel. error {err:.1e}"
            + ("" if ok else " MISMATCH"),
            "n_e = 6, Np = 120, dt = 0.1 s",
            versions("numpy", "scipy"),
            agree=ok,
            data={"laguerre": t_lag, "classical": t_cls},
        )
    ]


# --------------------------------------------------------------------------- task 2
@dataclass
class StepRecord:
    """A closed-loop run of pavedesign's controller: what every peer re-solves."""

    x: np.ndarray  # (T, n) measured states
    y: np.ndarray  # (T,)
    r: np.ndarray  # (T,)
    u: np.ndarray  # (T,) pavedesign's inputs
    u0: float  # voltage before the run
    x_e: np.ndarray  # (T, n + 1) augmented state [x(k) - x(k-1); y - r]
    u_prev: np.ndarray  # (T,)
    skipped: np.ndarray  # (T,) bool: unconstrained optimum admissible (no QP)
    times: np.ndarray  # (repeats, T) seconds per step() call


def constrained_problem(plant, *, a: float, N: int, Np: int, window: int, **kw):
    """The task-2 problem: dt = 0.01 s, r_w = 1e-3 (the design whose 0-24 V limits bind)."""
    d = design_for_plant(plant, a=a, N=N, Np=Np, **FAST_DMPC)
    c = ConstrainedDMPC(d, window=window, **kw)
    return ConstrainedProblem(d, c, np.asarray(plant.state_scale(), float))


def record_step(plant, problem: ConstrainedProblem, steps: int, repeats: int) -> StepRecord:
    """Run the 0.5 t -> 4 t step (at 0.1 s) in closed loop and time every ``step()``.

    The plant is the exact ZOH model; the first run records the trajectory, the
    repetitions replay the same measurements through a freshly reset controller
    (deterministic: the same inputs come out, checked).
    """
    c = problem.controller
    sd = _discrete(plant, 0.01)
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    xs, ys, rs, us, sk = [], [], [], [], []
    c.reset(Measurement(0.0, x, float(sd.C[0] @ x)), u0)
    for k in range(steps):
        r = 4.0 if k >= 10 else 0.5
        y = float(sd.C[0] @ x)
        u = c.step(x, y, r)
        xs.append(x)
        ys.append(y)
        rs.append(r)
        us.append(u)
        sk.append(bool(c.last_qp is not None and c.last_qp.skipped))
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ plant.nominal_disturbance
    X, Y, R, U = np.array(xs), np.array(ys), np.array(rs), np.array(us)
    times = np.empty((repeats, steps))
    with no_gc():
        _replay(c, X, Y, R, U, u0, times)
    Xp = np.vstack([X[:1], X[:-1]])
    x_e = np.column_stack([X - Xp, Y - R])
    u_prev = np.concatenate([[u0], U[:-1]])
    return StepRecord(X, Y, R, U, u0, x_e, u_prev, np.array(sk), times)


def _replay(c, X, Y, R, U, u0: float, times: np.ndarray) -> None:
    """Replay the recorded measurements ``times.shape[0]`` times, timing each step()."""
    for rep in range(times.shape[0]):
        c.reset(Measurement(0.0, X[0], Y[0]), u0)
        for k in range(times.shape[1]):
            t0 = time.perf_counter()
            u = c.step(X[k], Y[k], R[k])
            times[rep, k] = time.perf_counter() - t0
            if rep == 0 and abs(u - U[k]) > 1e-9:
                raise RuntimeError(f"replay of the closed loop differs at k = {k}")


def _peer_rows(
    task: str,
    case: str,
    rec: StepRecord,
    size: str,
    peers: Sequence[tuple[Callable[[], object], range, Sequence[str], str]],
    alt: StepRecord | None = None,
) -> list[Row]:
    """Time each peer on the recorded samples ``steps`` and compare its first inputs.

    ``alt`` is pavedesign with another back end (DAQP); the ratio against it is kept
    in ``Row.data["ratio_alt"]`` for the goals.
    """
    rows = []
    for make, steps, dists, goal in peers:
        idx = np.array(list(steps))
        pd_t = rec.times[:, idx].ravel()
        pd_text = med_p99(pd_t)
        try:
            peer = make()
        except PeerMissingError as e:
            rows.append(missing_row(task, case, pd_text, e, size))
            rows[-1].peer_key = dists[0]
            rows[-1].goal = f">= {goal}x: not measured" if goal else ""
            continue
        t, u = [], []
        with no_gc():
            for k in idx:
                t0 = time.perf_counter()
                u.append(peer.solve(rec.x_e[k], rec.u_prev[k]))
                t.append(time.perf_counter() - t0)
        t = np.array(t)
        act = ~rec.skipped[idx]
        ratio_act = (
            float(np.median(t[act]) / np.median(rec.times[:, idx[act]])) if act.any() else None
        )
        err = float(np.max(np.abs(np.array(u) - rec.u[idx])))
        tol = peer.tol + PD_TOL
        ok = bool(np.isfinite(err) and err <= tol)
        ratio = float(np.median(t) / np.median(pd_t)) if ok else None
        goal_text = ""
        if goal:
            need = float(goal)
            met = ratio is not None and ratio >= need
            goal_text = f">= {goal}x: {'met' if met else 'MISSED'}"
        active = int((~rec.skipped[idx]).sum())
        rows.append(
            Row(
                task,
                case,
                pd_text,
                f"{peer.name}: {med_p99(t)}",
                ratio,
                f"max |u - u_pd| = {err:.1e} V over {idx.size} steps ({active} with active "
                f"limits), tol {tol:.2g} V" + ("" if ok else ": ANSWERS DIFFER, ratio void"),
                size,
                versions(*dists),
                goal_text,
                agree=ok,
                ratio_active=ratio_act if ok else None,
                peer_key=dists[0],
                data={
                    "pd": pd_t,
                    "peer": t,
                    "err": err,
                    "ratio_alt": (
                        float(np.median(t) / np.median(alt.times[:, idx]))
                        if ok and alt is not None
                        else None
                    ),
                    "ratio_alt_active": (
                        float(np.median(t[act]) / np.median(alt.times[:, idx[act]]))
                        if ok and alt is not None and act.any()
                        else None
                    ),
                    "n": int(idx.size),
                    "n_active": int(act.sum()),
                },
            )
        )
    return rows


def task2_constrained(plant, cfg: Config) -> list[Row]:
    """Constrained step, 0-24 V, same plant, limits, horizon and weights for everyone.

    Case A, the paper's parameterisation (a = 0.5, N = 5, Np = 120, window 10): the
    same QP solved cold by qpsolvers.  Case B, the pulse basis (a = 0, N = Np,
    window Np) = Wang's classical constrained DMPC with Nc = Np: qpsolvers, cvxpy,
    do-mpc and python-control's optimal module all solve that problem.  Besides the
    peers, each case has pavedesign's own variants (solver called on every step; the
    DAQP back end) against the default (OSQP, inactive QPs skipped).
    """
    rows: list[Row] = []
    steps = max(cfg.window_steps.stop, cfg.slow_steps.stop, cfg.very_slow_steps.stop)
    win = cfg.window_steps
    task = "2 constrained step"
    Np = cfg.pulse_Np
    cases = {
        "A": (
            dict(a=0.5, N=5, Np=120, window=10),
            "A: Laguerre a = 0.5, N = 5 (paper), window 10",
            "5 vars, 10 input rows, Np = 120, dt = 0.01 s, r_w = 1e-3",
            cfg.step_repeat,
        ),
        "B": (
            dict(a=0.0, N=Np, Np=Np, window=Np),
            f"B: pulse basis a = 0, N = Np = {Np} (= classical DMPC, Nc = Np), window Np",
            f"{Np} vars, {Np} input rows, Np = {Np}, dt = 0.01 s, r_w = 1e-3",
            max(5, cfg.step_repeat // 2),
        ),
    }
    Npc = cfg.pycontrol_Np
    cases["C"] = (
        dict(a=0.0, N=Npc, Np=Npc, window=Npc),
        f"C: pulse basis as B with Np = {Npc} (python-control's reach)",
        f"{Npc} vars, {Npc} input rows, Np = {Npc}, dt = 0.01 s, r_w = 1e-3",
        max(5, cfg.step_repeat // 2),
    )
    for key, (kw, case, size, reps) in cases.items():
        p = constrained_problem(plant, **kw)
        rec = record_step(plant, p, steps, reps)
        rec_daqp = record_step(
            plant, constrained_problem(plant, **kw, backend="qpsolvers:daqp"), steps, reps
        )
        peers = []
        if key in "AB":
            peers += [
                (lambda p=p: QpsolversCold(p, "daqp"), win, ("qpsolvers", "daqp"), "1"),
                (lambda p=p: QpsolversCold(p, "osqp"), win, ("qpsolvers", "osqp"), "1"),
            ]
        if key == "B":
            peers += [
                (lambda p=p: CvxpyClassical(p, "OSQP"), win, ("cvxpy", "osqp"), ""),
                (lambda p=p: CvxpyClassical(p, "CLARABEL"), win, ("cvxpy", "clarabel"), ""),
                (lambda p=p: DoMPC(p), cfg.slow_steps, ("do-mpc", "casadi"), "100"),
            ]
        if key == "C":
            peers += [
                (lambda p=p: PyControlOCP(p), cfg.very_slow_steps, ("control", "scipy"), "100"),
            ]
        rows += _peer_rows(task, case, rec, size, peers, alt=rec_daqp)
        if key == "C":
            continue
        rec_v = record_step(
            plant, constrained_problem(plant, **kw, skip_inactive=False), steps, reps
        )
        rows.append(_self_row(case, rec, rec_v, "pavedesign, OSQP called every step "
                              "(skip_inactive=False)", win, size, ("osqp",)))  # fmt: skip
        rows.append(_self_row(case, rec, rec_daqp, "pavedesign, backend='qpsolvers:daqp'",
                              win, size, ("qpsolvers", "daqp")))  # fmt: skip
    return rows


def _self_row(
    case: str,
    rec: StepRecord,
    rec_v: StepRecord,
    label: str,
    steps: range,
    size: str,
    dists: Sequence[str],
) -> Row:
    """pavedesign's default controller against one of its own variants."""
    idx = np.array(list(steps))
    t_def = rec.times[:, idx].ravel()
    t_v = rec_v.times[:, idx].ravel()
    act = ~rec.skipped[idx]
    err = float(np.max(np.abs(rec.u[idx] - rec_v.u[idx])))
    ok = err <= PD_TOL
    ratio_act = (
        float(np.median(rec_v.times[:, idx[act]]) / np.median(rec.times[:, idx[act]]))
        if act.any()
        else None
    )
    return Row(
        "2 constrained step",
        case,
        med_p99(t_def),
        f"{label}: {med_p99(t_v)}",
        float(np.median(t_v) / np.median(t_def)) if ok else None,
        f"max |u - u_pd| = {err:.1e} V over {idx.size} steps, tol {PD_TOL:g} V"
        + ("" if ok else ": ANSWERS DIFFER, ratio void"),
        size,
        versions(*dists),
        agree=ok,
        ratio_active=ratio_act if ok else None,
    )


# --------------------------------------------------------------------------- task 3
def task3_simulation(plant, cfg: Config) -> list[Row]:
    """600-step closed loops: the batch simulator vs dlsim / forced_response loops.

    Paper design (a = 0.5, N = 5, Np = 120, dt = 0.1 s, r_w = 1), 0.5 t -> 4 t step at
    1 s, each run with its own gain (the paper's gain scaled by 0.5-1.5, a tuning
    sweep), valve clamp on but never active (checked), so every run is the linear
    closed loop that dlsim and forced_response simulate.
    """
    dt = 0.1
    design = default_design(plant)
    sd = _discrete(plant, dt)
    K0 = np.hstack([np.asarray(design.Kx)[0], np.asarray(design.Ky)[0]])
    sc = step_scenario(duration_s=59.9)
    T = 600
    t = np.arange(T) * dt
    r, d_dev = sc.signals(t)
    u0 = plant.voltage_for_load(float(r[0]))
    x0 = plant.steady_state(u0)
    d = plant.nominal_disturbance + d_dev
    w = sd.E @ plant.nominal_disturbance
    A, B, C = sd.A, sd.B[:, 0], sd.C[0]
    R_batch, R_peer = cfg.sim_runs
    Ks = K0[None, :] * np.linspace(0.5, 1.5, R_batch)[:, None]

    def batch():
        return simulate_batch(A, B, C, Ks, r, x0=x0, u0=u0, Ed=sd.E, d=d, u_min=0.0,
                              u_max=24.0, dt=dt)  # fmt: skip

    res = batch()
    t_batch = time_calls(batch, 3 if cfg.quick else 5, warmup=1)
    rps = R_batch / float(np.median(t_batch))
    clamped = int(res.n_clamped.sum())
    pick = np.linspace(0, R_batch - 1, R_peer).astype(int)
    Kp = Ks[pick]
    size = f"{T} steps, n = 5, {R_batch} batch runs / {R_peer} peer runs"
    rows = []
    pd_text = f"simulate_batch: {rps:,.0f} runs/s"
    peers = [
        ("scipy.signal.dlsim loop", dlsim_runs, ("scipy",), "10"),
        ("control.forced_response loop", forced_response_runs, ("control",), ""),
    ]
    for name, fn, dists, goal in peers:
        try:
            t0 = time.perf_counter()
            y = fn(A, B, C, w, Kp, r, x0, u0, dt)
            el = time.perf_counter() - t0
        except PeerMissingError as e:
            rows.append(missing_row("3 simulation", "600-step closed loop", pd_text, e, size))
            rows[-1].peer_key = dists[0]
            continue
        err = float(np.max(np.abs(y - res.y[pick])))
        ok = err <= 1e-9 and clamped == 0
        peer_rps = R_peer / el
        ratio = rps / peer_rps if ok else None
        goal_text = ""
        if goal:
            goal_text = f">= {goal}x: " + ("met" if ratio and ratio >= float(goal) else "MISSED")
        rows.append(
            Row(
                "3 simulation",
                "600-step closed loop, runs per second",
                pd_text,
                f"{name}: {peer_rps:,.1f} runs/s",
                ratio,
                f"max |y - y_pd| = {err:.1e} t over {R_peer} runs, {clamped} clamped samples"
                + ("" if ok else ": ANSWERS DIFFER, ratio void"),
                size,
                versions("numpy", *dists),
                goal_text,
                agree=ok,
                peer_key=dists[0],
            )  # fmt: skip
        )
    # the general per-sample simulator, one run at a time (context, nominal gain)
    n_single = 3 if cfg.quick else 20
    t0 = time.perf_counter()
    for _ in range(n_single):
        sim = simulate(plant, DMPCController(design, clamp=True), sc)
    single = n_single / (time.perf_counter() - t0)
    nominal = simulate_batch(A, B, C, K0, r, x0=x0, u0=u0, Ed=sd.E, d=d, u_min=0.0,
                             u_max=24.0, dt=dt)  # fmt: skip
    err_nom = float(np.max(np.abs(sim.y[:T] - nominal.y[0])))
    rows.append(
        Row(
            "3 simulation",
            "600-step closed loop, runs per second",
            pd_text,
            f"pavedesign.simulate (per-sample loop, DMPCController): {single:,.1f} runs/s",
            rps / single,
            f"max |y - y_batch| = {err_nom:.1e} t (nominal gain)",
            size,
            versions("numpy"),
            agree=err_nom <= 1e-9,
        )  # fmt: skip
    )
    return rows


# --------------------------------------------------------------------------- task 5
@dataclass
class ScalePoint:
    """Median times (s) at one horizon ``Np`` (task 5); dicts are keyed by ``N``."""

    Np: int
    design_laguerre: dict[int, float]
    design_classical: float
    step_laguerre: dict[int, float]
    step_laguerre_active: dict[int, float]
    step_pulse: float
    step_pulse_active: float
    daqp_pulse: float | None
    dompc_pulse: float | None
    max_err: float


def task5_scale(plant, cfg: Config, log: Callable[[str], None] = print) -> list[ScalePoint]:
    """How the figures of tasks 1 and 2 grow with ``Np`` and ``N``.

    For each ``Np``: the design time of the Laguerre DMPC for each ``N`` and of the
    classical DMPC (Nc = Np) (dt = 0.1 s); the per-step time of the constrained step
    (task 2 setting, samples 10-24, all and constraint-active steps) for the Laguerre
    controller with each ``N`` and for the pulse basis (N = Np), with cold DAQP and
    do-mpc on the pulse problem (samples 10-14) as the peers.
    """
    sd = _discrete(plant, 0.1)
    A, B, C = sd.A, sd.B, sd.C
    r_w = DEFAULT_R_W
    steps = range(10, 25)
    idx = np.array(list(steps))
    reps = 2 if cfg.quick else 4
    out = []
    for Np in cfg.scale_Np:
        rep = max(10, cfg.design_repeat // (Np // 60))
        d_lag = {}
        for N in cfg.scale_N:
            t = time_calls(lambda N=N, Np=Np: design_dmpc(A, B, C, a=0.5, N=N, Np=Np, r_w=r_w,
                                                          dt=0.1), rep)  # fmt: skip
            d_lag[N] = float(np.median(t))
        d0 = design_dmpc(A, B, C, a=0.5, N=5, Np=Np, r_w=r_w)
        Ae, Be, Ce = d0.Ae, d0.Be, d0.Ce
        t = time_calls(lambda Np=Np, Ae=Ae, Be=Be, Ce=Ce: classical_dmpc(Ae, Be, Ce, Nc=Np, Np=Np,
                                                                         r_w=r_w),
                       max(5, rep // 4))  # fmt: skip
        d_cls = float(np.median(t))
        s_lag, s_lag_act = {}, {}
        for N in cfg.scale_N:
            p = constrained_problem(plant, a=0.5, N=N, Np=Np, window=10)
            rec = record_step(plant, p, steps.stop, reps * 3)
            act = ~rec.skipped[idx]
            s_lag[N] = float(np.median(rec.times[:, idx]))
            s_lag_act[N] = float(np.median(rec.times[:, idx[act]])) if act.any() else math.nan
        p = constrained_problem(plant, a=0.0, N=Np, Np=Np, window=Np)
        rec = record_step(plant, p, steps.stop, reps)
        act = ~rec.skipped[idx]
        s_pulse = float(np.median(rec.times[:, idx]))
        s_pulse_act = float(np.median(rec.times[:, idx[act]])) if act.any() else math.nan
        errs = [0.0]
        t_daqp = t_dompc = None
        for make, ks in ((lambda p=p: QpsolversCold(p, "daqp"), idx),
                         (lambda p=p: DoMPC(p), idx[:5])):  # fmt: skip
            try:
                peer = make()
            except PeerMissingError as e:
                log(f"scale Np = {Np}: {e}")
                continue
            ts = []
            with no_gc():
                for k in ks:
                    t0 = time.perf_counter()
                    u = peer.solve(rec.x_e[k], rec.u_prev[k])
                    ts.append(time.perf_counter() - t0)
                    errs.append(abs(u - rec.u[k]) / (peer.tol + PD_TOL))
            if isinstance(peer, QpsolversCold):
                t_daqp = float(np.median(ts))
            else:
                t_dompc = float(np.median(ts))
        out.append(ScalePoint(Np, d_lag, d_cls, s_lag, s_lag_act, s_pulse, s_pulse_act,
                              t_daqp, t_dompc, float(max(errs))))  # fmt: skip
        log(f"scale Np = {Np} done")
    return out


# --------------------------------------------------------------------------- task 4
def task4_codegen(plant, cfg: Config) -> list[Row]:
    """The generated C DMPC step (``pave_dmpc``) against the Python step.

    Paper design (dt = 0.1 s), valve clamp on: :class:`DMPCController` ``(clamp=True)``
    and the C module of :func:`pavedesign.codegen.dmpc.generate_dmpc` built with the
    project's flags, fed the same 600 measurements of a closed-loop step.  The C step
    is timed twice: called from Python through ctypes
    (:class:`pavedesign.codegen.ctypes_api.CDmpc`) and in a C loop (the bench harness
    ``tools/templates/bench_main.c.tmpl``; its checksum over one pass must equal the sum
    of the Python inputs).
    """
    import subprocess
    import tempfile
    from pathlib import Path

    try:
        from pavedesign.codegen.build import compile_executable, compile_shared
        from pavedesign.codegen.ctypes_api import CDmpc
        from pavedesign.codegen.dmpc import dmpc_binding, generate_dmpc
        from pavedesign.codegen.source import c_array, c_double
        from pavedesign.errors import CodegenError
        from tools.cmain import render_main
    except ImportError as e:  # an older checkout without the codegen DMPC
        return [Row("4 C step", "generated C DMPC step vs Python step", "n/a",
                    f"not available: {e}", None, "skipped", "", versions(),
                    missing=True)]  # fmt: skip
    design = default_design(plant)
    ctrl = default_controller("dmpc", plant, clamp=CODEGEN_CLAMP)
    sim = simulate(plant, ctrl, step_scenario(duration_s=59.9))
    X, Y, R, U = sim.x, sim.y, sim.r, sim.u
    T = U.size
    u0 = float(np.clip(plant.voltage_for_load(float(R[0])), *plant.valve_range))
    size = f"{T} steps, n = 5, dt = 0.1 s (paper design, clamp 0-24 V)"
    case = "generated C DMPC step (pave_dmpc) vs DMPCController(clamp=True).step"
    reps = 20 if cfg.quick else 200

    def replay_py() -> np.ndarray:
        out = np.empty(T)
        ctrl.reset(Measurement(0.0, X[0], Y[0]), u0)
        for k in range(T):
            out[k] = ctrl.step(X[k], Y[k], R[k])
        return out

    u_py = replay_py()
    t_py = np.empty((reps, T))
    with no_gc():
        for rep in range(reps):
            ctrl.reset(Measurement(0.0, X[0], Y[0]), u0)
            for k in range(T):
                t0 = time.perf_counter()
                ctrl.step(X[k], Y[k], R[k])
                t_py[rep, k] = time.perf_counter() - t0
    py_text = med_p99(t_py.ravel())
    rows = []
    with tempfile.TemporaryDirectory(prefix="pave_bench_") as tmp:
        out = Path(tmp)
        try:
            module = generate_dmpc(ctrl, out)
            lib = compile_shared([module.source], out / "libpave_dmpc.so", include_dirs=[out])
        except CodegenError as e:
            return [Row("4 C step", case, py_text, f"C build failed: {e}", None, "skipped",
                        size, versions(), missing=True)]  # fmt: skip
        c = CDmpc(lib, nx=design.n_x)
        t_c = np.empty((reps, T))
        u_c = np.empty(T)
        with no_gc():
            for rep in range(reps):
                c.init(X[0], u0)
                for k in range(T):
                    t0 = time.perf_counter()
                    u = c.step(X[k], Y[k], R[k])
                    t_c[rep, k] = time.perf_counter() - t0
                    if rep == 0:
                        u_c[k] = u
        err = float(np.max(np.abs(u_c - u_py)))
        ok = err <= 1e-12
        rows.append(
            Row(
                "4 C step",
                case,
                py_text,
                f"C step via ctypes (CDmpc): {med_p99(t_c.ravel())}",
                float(np.median(t_py) / np.median(t_c)) if ok else None,
                f"max |u_C - u_py| = {err:.1e} V over {T} steps"
                + ("" if ok else ": ANSWERS DIFFER, ratio void"),
                size,
                versions("casadi"),
                agree=ok,
            )  # fmt: skip
        )
        # the C loop of the bench harness: measurements [x (5), y] cycled, ns per step
        binding = dmpc_binding(module)
        meas = np.column_stack([X, Y])
        bench = out / "bench_main.c"
        bench.write_text(
            render_main(
                "bench_main.c.tmpl",
                VERSION=pavedesign.__version__,
                REAL="double",
                STEP_NAME=f"{module.name}_step",
                CONTROLLER_HEADER=binding.header,
                N_INPUTS=T,
                N_MEAS=meas.shape[1],
                MEASUREMENTS="{" + ",\n".join(c_array(m) for m in meas) + "}",
                REFERENCES=c_array(R),
                N_STEPS=T,
                STATE_TYPE=binding.state_type,
                INIT_CALL=binding.init_call("meas[0]", "meas[0][5]", c_double(u0)),
                STEP_CALL=binding.step_call("m", "m[5]", "r"),
            ),
            encoding="utf-8",
        )
        try:
            exe = compile_executable([bench, module.source], out / "bench", include_dirs=[out])
        except CodegenError as e:
            rows.append(Row("4 C step", case, py_text, f"C bench harness failed: {e}", None,
                            "skipped", size, versions(), missing=True))  # fmt: skip
            return rows

        def run_bench(n: int) -> dict[str, float]:
            res = subprocess.run([str(exe), str(n)], capture_output=True, text=True, check=True)
            return {k: float(v) for k, v in (ln.split() for ln in res.stdout.splitlines())}

        one = run_bench(T)
        err_sum = abs(one["checksum"] - float(np.sum(u_py)))
        ok = err_sum <= 1e-9 * max(1.0, float(np.sum(np.abs(u_py))))
        n_loop = 200_000 if cfg.quick else 2_000_000
        ns = [run_bench(n_loop)["ns_per_step"] for _ in range(3)]
        t_loop = float(np.median(ns)) * 1e-9
        rows.append(
            Row(
                "4 C step",
                case,
                py_text,
                f"C step in a C loop (bench_main.c, {n_loop:,} steps, median of 3): "
                f"{fmt_time(t_loop)}",
                float(np.median(t_py) / t_loop) if ok else None,
                f"checksum over one pass = sum of Python inputs (diff {err_sum:.1e} V)"
                + ("" if ok else ": ANSWERS DIFFER, ratio void"),
                size,
                versions("casadi"),
                agree=ok,
            )  # fmt: skip
        )
    return rows


# --------------------------------------------------------------------------- task 6
def task6_constrained_runs(plant, cfg: Config) -> list[Row]:
    """Constrained DMPC closed-loop runs per second, compiled against Python (issue 16).

    The figures of ``bench_constrained_runs.py`` (its :func:`measure`, without the
    tuning trials): 600-step runs of the fast design through the compiled C loop
    (:mod:`pavedesign.sim.compiled`) and through :func:`pavedesign.sim.simulate`
    in the same run; the target is 2,000 runs/s per process.
    """
    from bench_constrained_runs import measure

    m = measure(0.5 if cfg.quick else 3.0, trials=False)
    case = "600-step ConstrainedDMPC runs (fast design), runs per second"
    size = "600 steps, n = 5, dt = 0.01 s, r_w = 1e-3, window 10"
    if not m:
        return [Row("6 constrained runs", case, "n/a", "no compiled loop (no C compiler)",
                    None, "skipped", size, versions(), missing=True)]  # fmt: skip
    ok = m["max_du_V"] <= 1e-7  # OSQP's accuracy (eps 1e-7) on the Python side
    goal = "met" if m["compiled_wall"] >= 2000 else "MISSED"
    goal_cpu = "met" if m["compiled_cpu"] >= 2000 else "MISSED"
    return [
        Row(
            "6 constrained runs",
            case,
            f"compiled C loop (sim.compiled): {m['compiled_wall']:,.0f} runs/s "
            f"({m['compiled_cpu']:,.0f} per CPU-second)",
            f"pavedesign.simulate (per-sample Python loop, OSQP): {m['python_wall']:,.1f} "
            f"runs/s ({m['python_cpu']:,.1f} per CPU-second)",
            m["compiled_wall"] / m["python_wall"] if ok else None,
            f"max |u_C - u_py| = {m['max_du_V']:.1e} V over {m['samples']:.0f} samples "
            f"({m['active']:.0f} with the QP solved)" + ("" if ok else ": ANSWERS DIFFER"),
            size,
            versions("casadi", "osqp"),
            goal=f">= 2,000 runs/s: {goal} (wall), {goal_cpu} (CPU time)",
            agree=ok,
        )
    ]


# --------------------------------------------------------------------------- task 7
def task7_step_speed(plant, cfg: Config) -> list[Row]:
    """Controller steps at the speed of the solvers (issue 14).

    The figures of ``bench_step_speed.py`` (its :func:`measure`): ``DMPCController.step``
    against one ``numpy.dot``, and ``ConstrainedDMPC.step`` (all samples; samples where a
    limit binds, OSQP and ``backend="daqp"``) and ``DaqpBackend.solve`` against a cold
    ``daqp.solve`` of the same QPs, each answer checked (against the law by
    ``apply_rows``, or a cold DAQP solve to :data:`bench_step_speed.U_TOL`).
    """
    from bench_step_speed import LABELS, U_TOL, check_text, measure, verdict

    rows: list[Row] = []
    for design, res in measure(cfg.quick).items():
        dt = "0.1 s, r_w = 1 (paper)" if design == "paper" else "0.01 s, r_w = 1e-3 (fast)"
        size = f"5 vars, 10 input rows, Np = 120, dt = {dt}, 0-24 V"
        for name in ("unconstrained", "all_osqp", "all_daqp", "binding_osqp", "binding_daqp",
                     "backend_alone", "osqp_alone"):  # fmt: skip
            case = f"{design}: {LABELS[name].strip()}"
            base = "numpy_dot" if name == "unconstrained" else "daqp_solve"
            if name not in res:
                rows.append(Row("7 step speed", case, "n/a", "ConstrainedDMPC(backend='daqp') "
                                "not in this checkout", None, "skipped", size, versions(),
                                missing=True))  # fmt: skip
                continue
            t, b = res[name], res[base]
            tol = 0.0 if name == "unconstrained" else U_TOL  # the same sums: bit for bit
            ok = bool(np.isnan(t.max_du) or t.max_du <= tol)
            peer = LABELS[base].strip().removeprefix("baseline: ")
            rows.append(
                Row(
                    "7 step speed",
                    case,
                    f"{t.median_us:.3g} µs (p99 {t.p99_us:.3g} µs)",
                    f"{peer}: {b.median_us:.3g} µs (p99 {b.p99_us:.3g} µs)",
                    b.median_us / t.median_us if ok else None,
                    (check_text(name, t) or "all samples (checked on the binding ones)")
                    + ("" if ok else ": ANSWERS DIFFER"),
                    size,
                    versions("daqp", "osqp"),
                    goal=verdict(name, t),
                    agree=ok,
                    data={"err": t.max_du} if not np.isnan(t.max_du) else {},
                )
            )
    return rows
