"""Closed-loop runs of the constrained DMPC in compiled C.

The generated C step of :mod:`pavedesign.codegen.cdmpc`, built with ``runtime=True``: the
design's matrices (:func:`~pavedesign.codegen.cdmpc.runtime_data`) are run-time data, so
one build serves every design of the same shape (state size, ``N``, constraint window,
rate limits, fallback, valve range, measurement guard).  A whole run -- the plant's exact
ZOH step, the controller's step, the record -- loops in C (``pave_cdmpc_run.c.tmpl``).
:func:`run_compiled` gives the :class:`~pavedesign.sim.SimResult` of
:func:`pavedesign.sim.simulate` (``method="zoh"``, no noise; telemetry ``qp_status``,
``qp_skipped``, ``qp_stage``, ``fallback_used``, ``u_unconstrained``), equal on every
sample to the Python loop with an exact QP solver (``backend="daqp"``) to 1e-9 V; with
``substeps`` the C runs on the samples and the plant between them is recorded by
:func:`pavedesign.sim.record.expand_run`, as the Python loop records it.

Builds are keyed by the SHA-256 of everything their source depends on (the shape, the
templates and generator modules, the pavedesign and CasADi versions, the compiler and
:data:`~pavedesign.codegen.build.CFLAGS`) and cached under :func:`cache_dir`
(``$PAVEDESIGN_CACHE_DIR``, else ``$XDG_CACHE_HOME/pavedesign``, else
``~/.cache/pavedesign``); a process builds a shape at most once, and concurrent builds
of one key each build in a temporary directory and the first rename wins.

Without a C compiler, when the build fails or with ``PAVEDESIGN_NO_COMPILE=1``, the runs
go through the Python loop with the same results, logged once per process (logger
``pavedesign.sim.compiled``, WARNING); a controller the C does not cover (soft output
limits, ``skip_inactive=False``, several inputs, an observer, QP data beyond the C step's
limits) runs in Python silently.  The result's ``engine`` says which loop ran.  Inside a
run nothing raises: a bad sample holds the input, a failed QP takes the documented
fallback, and each sample's status is recorded as the Python loop records it.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..codegen.build import CFLAGS, compile_shared, find_compiler
from ..codegen.cdmpc import (
    QP_DATA_LIMIT,
    _check,
    _sizes,
    generate_cdmpc,
    qp_data_bound,
    runtime_data,
)
from ..codegen.source import guard_values, read_template, render
from ..dmpc.constrained import ConstrainedDMPC
from ..errors import CodegenError
from ..plant import Plant
from ..scenarios import LoopStart, Scenario
from ..version import __version__
from .python import simulate
from .record import expand_run
from .result import SimResult, frozen

__all__ = ["CompiledLoop", "build_count", "cache_dir", "compiled_loop", "run_compiled"]

log = logging.getLogger(__name__)

_TEMPLATES = ("pave_cdmpc.c.tmpl", "pave_cdmpc.h.tmpl", "pave_cdmpc_run.c.tmpl", "guard.h.tmpl",
              "guard.c.tmpl", "casadi_include.c.tmpl")  # fmt: skip
_GENERATOR_MODULES = ("codegen/cdmpc.py", "codegen/source.py", "codegen/plant.py",
                      "codegen/build.py", "sim/compiled.py")  # fmt: skip


class _Cache:
    """What one process keeps between runs: loaded builds, and the per-controller and
    per-plant data of the compiled loop, memoised on the objects' identity."""

    def __init__(self) -> None:
        self.loops: dict[str, CompiledLoop | None] = {}  # shape key -> build (None: failed)
        self.memo: dict[tuple, tuple[tuple, Any]] = {}  # (kind, ids...) -> (objects, value)
        self.compiler: str | CodegenError | None = None
        self.source_text: str | None = None
        self.builds = 0  # compilations in this process
        self.warned = False

    def get(self, kind: str, objs: tuple, compute: Callable[[], Any], extra: tuple = ()) -> Any:
        """``compute()`` memoised on the identity of ``objs`` and the values ``extra``.

        The objects are stored next to the value and compared with ``is``: an id is reused
        once its object is gone.  Beyond 256 entries the memo starts over.
        """
        key = (kind, *map(id, objs), *extra)
        hit = self.memo.get(key)
        if hit is not None and all(a is b for a, b in zip(hit[0], objs, strict=True)):
            return hit[1]
        value = compute()
        if len(self.memo) > 256:
            self.memo.clear()
        self.memo[key] = (objs, value)
        return value

    def warn_once(self, reason: str) -> None:
        """Log the first fallback of the process to the Python loop."""
        if not self.warned:
            self.warned = True
            log.warning(
                "constrained DMPC runs use the Python loop (pavedesign.sim.simulate), not "
                "the compiled one: %s; the results are the same",
                reason,
            )


CACHE = _Cache()


def build_count() -> int:
    """How many run-time libraries this process has compiled (a cached one is loaded)."""
    return CACHE.builds


def cache_dir() -> Path:
    """The directory of the cached builds (module docstring)."""
    root = os.environ.get("PAVEDESIGN_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "pavedesign") if xdg else str(Path.home() / ".cache" / "pavedesign")
    return Path(root) / "cdmpc_loop"


def _source_text() -> str:
    """The templates and the generator's own code: a change of either is a new key."""
    if CACHE.source_text is None:
        root = Path(__file__).resolve().parent.parent
        code = [(root / m).read_text(encoding="utf-8") for m in _GENERATOR_MODULES]
        CACHE.source_text = "\n".join([*(read_template(n) for n in _TEMPLATES), *code])
    return CACHE.source_text


def _compiler() -> str:
    """:func:`~pavedesign.codegen.build.find_compiler`, looked up once per process."""
    if CACHE.compiler is None:
        try:
            CACHE.compiler = find_compiler()
        except CodegenError as e:
            CACHE.compiler = e
    if isinstance(CACHE.compiler, CodegenError):
        raise CACHE.compiler
    return CACHE.compiler


def _shape_key(ctrl: ConstrainedDMPC, cc: str) -> str:
    """SHA-256 of everything the run-time source and its build depend on."""
    design = ctrl.design
    nz, nc = _sizes(ctrl)
    guard = guard_values("pave_cdmpc", ctrl.guard)
    parts = [
        __version__, str(ca.CasadiMeta.version()), cc, " ".join(CFLAGS),
        f"nx={design.n_x} N={design.N} nz={nz} nc={nc} window={ctrl.window}",
        f"u={ctrl.u_min[0]!r},{ctrl.u_max[0]!r} du={ctrl.du_min[0]!r},{ctrl.du_max[0]!r}",
        f"fallback={ctrl.fallback}", guard["GUARD_H"], guard["GUARD_C"],
        _source_text(),
    ]  # fmt: skip
    return hashlib.sha256("\n\x00".join(parts).encode()).hexdigest()[:24]


def _plant_args(plant: Plant, scenario: Scenario, dt: float, output: str) -> tuple:
    """The loop start and the C arguments of a plant's exact ZOH step (Eq. 6 at ``dt``):
    contiguous ``A_d, B_d, C_d, W = E_d d(k), r, x0``."""
    start = LoopStart.of(plant, scenario, dt, output=output)
    sd = plant.linearize(output).discretize(dt, warn=False)
    W = start.d @ sd.E.T
    arrays = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (sd.A, sd.B[:, 0], sd.C[0], W, start.r, start.x0)]  # fmt: skip
    return start, arrays


class CompiledLoop:
    """A loaded run-time build: ``pave_cdmpc_run`` of ``pave_cdmpc_run.c``.

    Parameters
    ----------
    lib
        Path of the shared library.
    nx, nc
        State size and constraint rows the library was built for (checked).
    """

    def __init__(self, lib: Path, nx: int, nc: int) -> None:
        self.path = Path(lib)
        self.lib = ctypes.CDLL(str(self.path))
        for name, want in (("pave_cdmpc_run_nx", nx), ("pave_cdmpc_run_nc", nc)):
            f = getattr(self.lib, name)
            f.restype = ctypes.c_int
            if f() != want:
                raise CodegenError(f"{self.path}: {name}() = {f()}, expected {want}")
        self.nx, self.nc = nx, nc
        run = self.lib.pave_cdmpc_run
        vp, dbl = ctypes.c_void_p, ctypes.c_double
        run.argtypes = [vp, ctypes.c_int, vp, vp, vp, vp, vp, vp, dbl, dbl, dbl,
                        vp, vp, vp, vp, vp, vp, vp]  # fmt: skip
        run.restype = ctypes.c_int
        self._run = run

    def run(self, data: np.ndarray, start: LoopStart, arrays: list[np.ndarray]) -> dict:
        """One closed-loop run from ``start`` of the controller whose
        :func:`~pavedesign.codegen.cdmpc.runtime_data` is ``data``; ``arrays`` are the
        plant's C arguments (:func:`_plant_args`).

        Returns
        -------
        dict
            ``x`` ``(T, n)``, ``u``, ``y``, ``u_unc`` ``(T,)`` and the integer
            ``status``, ``skipped``, ``stage`` ``(T,)`` of every sample.
        """
        T = start.t.size
        Ad, W, r = arrays[0], arrays[3], arrays[4]
        if Ad.shape != (self.nx, self.nx) or W.shape != (T, self.nx) or r.shape != (T,):
            raise CodegenError(
                f"plant of {Ad.shape[0]} states, {W.shape} disturbance terms and {r.shape} "
                f"references; the build is for {self.nx} states and T = {T}"
            )
        data = np.ascontiguousarray(data, dtype=np.float64)
        x = np.empty((T, self.nx))
        u, y, u_unc = np.empty(T), np.empty(T), np.empty(T)
        ints = np.empty((3, T), dtype=np.intc)
        lo, hi = start.valve_range
        ptr = [a.ctypes.data for a in arrays]
        rc = self._run(data.ctypes.data, T - 1, *ptr, start.u0, lo, hi,
                       x.ctypes.data, u.ctypes.data, y.ctypes.data, u_unc.ctypes.data,
                       ints[0].ctypes.data, ints[1].ctypes.data, ints[2].ctypes.data)  # fmt: skip
        if rc != 0:
            raise CodegenError(f"pave_cdmpc_run returned {rc} (out of memory)")
        return {"x": x, "u": u, "y": y, "u_unc": u_unc, "status": ints[0],
                "skipped": ints[1], "stage": ints[2]}  # fmt: skip


def _build(ctrl: ConstrainedDMPC, key: str, cc: str) -> Path:
    """Generate and compile the run-time library of ``ctrl``'s shape into the cache."""
    final = cache_dir() / key
    lib = final / "libpave_cdmpc_run.so"
    if lib.is_file():
        return lib
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=final.parent))
    try:
        module = generate_cdmpc(ctrl, tmp, runtime=True)
        run_c = tmp / "pave_cdmpc_run.c"
        run_c.write_text(render("pave_cdmpc_run.c.tmpl", VERSION=__version__), encoding="utf-8")
        compile_shared([module.source, run_c], tmp / lib.name, include_dirs=[tmp], cc=cc)
        CACHE.builds += 1
        try:
            tmp.rename(final)
        except OSError:  # another process was first: use its build
            pass
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    if not lib.is_file():
        raise CodegenError(f"the build of {final} did not produce {lib.name}")
    return lib


def supported(ctrl: object) -> bool:
    """Whether the run-time C covers the controller (else: the Python loop, silently)."""
    if not isinstance(ctrl, ConstrainedDMPC):
        return False
    try:
        _check(ctrl)
    except CodegenError:
        return False
    return qp_data_bound(ctrl) <= 1e-6 * QP_DATA_LIMIT


def compiled_loop(ctrl: ConstrainedDMPC) -> CompiledLoop | None:
    """The loaded build for ``ctrl``'s shape, built once per process and key; ``None``
    when the Python loop must be used (no compiler, a failed build, an unsupported
    controller, ``PAVEDESIGN_NO_COMPILE=1``).  Never raises for those reasons; the first
    fallback of the process is logged."""
    found: CompiledLoop | None = CACHE.get("loop", (ctrl,), lambda: _find_loop(ctrl))
    return found


def _find_loop(ctrl: ConstrainedDMPC) -> CompiledLoop | None:
    if not supported(ctrl):
        return None
    if os.environ.get("PAVEDESIGN_NO_COMPILE", "") not in ("", "0"):
        CACHE.warn_once("PAVEDESIGN_NO_COMPILE is set")
        return None
    try:
        cc = _compiler()
    except CodegenError as e:
        CACHE.warn_once(str(e).splitlines()[0])
        return None
    key = _shape_key(ctrl, cc)
    if key not in CACHE.loops:
        nz, nc = _sizes(ctrl)
        try:
            CACHE.loops[key] = CompiledLoop(_build(ctrl, key, cc), ctrl.design.n_x, nc)
        except (CodegenError, OSError) as e:
            CACHE.loops[key] = None
            CACHE.warn_once(f"the build failed ({str(e).splitlines()[0]})")
    return CACHE.loops[key]


def _result(rec: dict, start: LoopStart, ctrl: ConstrainedDMPC, scenario: Scenario,
            output: str) -> SimResult:  # fmt: skip
    status = rec["status"].astype(float)
    tele = {
        "qp_status": status,
        "qp_skipped": rec["skipped"].astype(float),
        "qp_stage": rec["stage"].astype(float),
        "fallback_used": (status >= 3).astype(float),
        "u_unconstrained": rec["u_unc"],
    }
    u = frozen(rec["u"])
    y = frozen(rec["y"])
    return SimResult(
        t=start.t, r=start.r, y=y, u=u, x=frozen(rec["x"]), d=start.d,
        telemetry={k: frozen(v) for k, v in tele.items()},
        controller=str(getattr(ctrl, "name", "dmpc_constrained")), scenario=scenario.name,
        dt=float(ctrl.dt), output=output, u_applied=u, y_measured=y, substeps=1,
        valve_range=start.valve_range, engine="compiled",
    )  # fmt: skip


def run_compiled(
    plants: Sequence[Plant],
    factory: Callable[[], Any],
    scenario: Scenario,
    *,
    output: str = "load_t",
    substeps: int = 1,
) -> list[SimResult]:
    """One closed-loop run per plant of the :class:`~pavedesign.dmpc.ConstrainedDMPC`
    ``factory()`` (Wang 2009 Section 3.6): through the compiled loop when possible (module
    docstring), else through :func:`pavedesign.sim.simulate`.

    Parameters
    ----------
    plants
        The plants (:func:`pavedesign.plant.load_model`, Monte Carlo plants).
    factory
        ``() -> controller``; called once for the compiled loop, once per plant for the
        Python loop (which changes a controller's counters).
    scenario, output, substeps
        As :func:`pavedesign.sim.simulate`; the compiled loop runs on the samples and its
        record is expanded to ``dt / substeps`` (:func:`pavedesign.sim.record.expand_run`).

    Returns
    -------
    list of SimResult
        As ``[simulate(p, factory(), scenario, output=output, substeps=substeps) for p in
        plants]``, with the telemetry of the module docstring from the compiled loop.
    """
    ctrl = factory()
    loop_c = compiled_loop(ctrl) if isinstance(ctrl, ConstrainedDMPC) else None
    if loop_c is None:
        return [simulate(p, ctrl if i == 0 else factory(), scenario, output=output,
                         substeps=substeps) for i, p in enumerate(plants)]  # fmt: skip
    data = CACHE.get("data", (ctrl,), lambda: runtime_data(ctrl))
    results = []
    dt = float(ctrl.dt)
    for p in plants:
        args = lambda p=p: _plant_args(p, scenario, dt, output)  # noqa: E731
        start, arrays = CACHE.get("plant", (p, scenario), args, extra=(dt, output))
        res = _result(loop_c.run(data, start, arrays), start, ctrl, scenario, output)
        results.append(expand_run(res, p, scenario, substeps))
    return results
