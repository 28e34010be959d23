"""Closed-loop runs of the constrained DMPC at compiled speed (issue 16).

The generated C step of :mod:`pavedesign.codegen.cdmpc` (the same templates and CasADi
Functions as ``pavedesign codegen --controller dmpc --constrained``), built with
``runtime=True``: the design's matrices (:func:`~pavedesign.codegen.cdmpc.runtime_data`)
are run-time data instead of literals, so **one build serves every design of the same
shape** -- the state size, ``N`` (the QP's variables), the constraint window and the rate
limits (its rows), the fallback, the valve range and the measurement guard.  A whole run
-- the plant's exact ZOH step, the controller's step, the record -- loops in C
(``templates/pave_cdmpc_run.c.tmpl``): Python calls the library once per run.

:func:`simulate_constrained` (:func:`simulate_plants`: a plant set) is
:func:`pavedesign.simulate.simulate` for a
:class:`~pavedesign.dmpc.ConstrainedDMPC` (``method="zoh"``, no noise, one record per
sample): the same :class:`~pavedesign.simulate.SimResult` (the telemetry holds
``qp_status``, ``qp_skipped``, ``qp_stage``, ``fallback_used`` and ``u_unconstrained``),
equal on every sample to the Python loop with an exact QP solver
(``backend="qpsolvers:daqp"``) to about 3e-12 V (``tests/test_cdmpc_loop.py`` checks
1e-9 V).  The Python loop's default back end, OSQP (eps 1e-7, polished), is itself up to
about 1e-8 V from the exact optimum on some active samples, and 1e-12 V on the paper's
and the fast design's step.

**Where the builds live.**  A build is keyed by the SHA-256 of everything its source
depends on (the shape above, the templates and the generator's modules, the pavedesign
and CasADi versions, the compiler and :data:`~pavedesign.codegen.build.CFLAGS`) and
cached on disk in ``$PAVEDESIGN_CACHE_DIR``, else ``$XDG_CACHE_HOME/pavedesign``, else
``~/.cache/pavedesign``, under ``cdmpc_loop/<key>/``; a process builds a shape at
most once (generation and compilation take a few seconds), and later processes load the
cached library.  Several processes may build the same key at once: each builds in its
own temporary directory and the first to rename it into place wins.

**Fallback.**  Without a C compiler, when the build fails or when
``PAVEDESIGN_NO_COMPILE=1`` is set, every run goes through the Python loop
(:func:`pavedesign.simulate.simulate`), with the same results; the reason is logged once
per process (logger ``pavedesign.codegen.cdmpc_loop``, level WARNING).  A controller that
the generated C does not cover (soft output limits, ``skip_inactive=False``, several
inputs, QP data beyond the C step's limits) runs in Python silently.

Inside a run nothing raises: a bad sample holds the input, a failed QP takes the
controller's documented fallback, the actuator stays in the valve range and the status
of each sample is recorded (``qp_status``, the codes of
:class:`~pavedesign.dmpc.qp.QPStatus`, as the Python loop reports them).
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

from .. import __version__
from ..dmpc.constrained import ConstrainedDMPC
from ..errors import CodegenError
from ..plant import Plant
from ..scenarios import Scenario
from ..simulate import SimResult, ZOHLoop, simulate, zoh_loop
from .build import CFLAGS, compile_shared, find_compiler
from .cdmpc import (
    QP_DATA_LIMIT,
    _check,
    _sizes,
    generate_cdmpc,
    qp_data_bound,
    runtime_data,
)
from .source import guard_values, read_template, render

__all__ = [
    "CompiledLoop",
    "build_count",
    "cache_dir",
    "compiled_loop",
    "simulate_constrained",
    "simulate_plants",
]

log = logging.getLogger(__name__)

_TEMPLATES = ("pave_cdmpc.c.tmpl", "pave_cdmpc.h.tmpl", "pave_cdmpc_run.c.tmpl",
              "casadi_include.c.tmpl")  # fmt: skip
_GENERATOR_MODULES = ("cdmpc", "cdmpc_loop", "source", "plant", "build")
_LOOPS: dict[str, CompiledLoop | None] = {}  # key -> loaded build (None: the build failed)
_BUILDS = 0  # compilations in this process
_WARNED = False
_INPUTS: dict[tuple, tuple[tuple, ZOHLoop]] = {}  # (plant, scenario, dt, output)
_DATA: dict[tuple, tuple[tuple, np.ndarray]] = {}  # controller -> runtime_data

_COMPILER: list[str | CodegenError] = []  # find_compiler() of this process, once
_TEMPLATE_TEXT: list[str] = []
_BY_CTRL: dict[tuple, tuple[tuple, CompiledLoop | None]] = {}  # controller -> its build


def _cached(
    cache: dict[tuple, tuple[tuple, Any]],
    objs: tuple,
    compute: Callable[[], Any],
    extra: tuple = (),
    limit: int = 64,
) -> Any:
    """``compute()`` memoised on the identity of ``objs`` (and the values ``extra``).

    The objects themselves are stored next to the value and compared with ``is``: an id
    is reused once its object is gone.  Beyond ``limit`` entries the cache starts over.
    """
    key = (*map(id, objs), *extra)
    hit = cache.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], objs, strict=True)):
        return hit[1]
    value = compute()
    if len(cache) > limit:
        cache.clear()
    cache[key] = (objs, value)
    return value


def build_count() -> int:
    """How many run-time libraries this process has compiled (a cached one is loaded)."""
    return _BUILDS


def cache_dir() -> Path:
    """The directory of the cached builds (module docstring)."""
    root = os.environ.get("PAVEDESIGN_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "pavedesign") if xdg else str(Path.home() / ".cache" / "pavedesign")
    return Path(root) / "cdmpc_loop"


def _warn_once(reason: str) -> None:
    global _WARNED
    if not _WARNED:
        _WARNED = True
        log.warning(
            "constrained DMPC runs use the Python loop (pavedesign.simulate), not the "
            "compiled one: %s; the results are the same, about 100 times slower",
            reason,
        )


def _templates() -> str:
    """The templates and the generator's own code: a change of either is a new key."""
    if not _TEMPLATE_TEXT:
        here = Path(__file__).resolve().parent
        code = [(here / f"{m}.py").read_text(encoding="utf-8") for m in _GENERATOR_MODULES]
        _TEMPLATE_TEXT.append("\n".join([*(read_template(n) for n in _TEMPLATES), *code]))
    return _TEMPLATE_TEXT[0]


def _compiler() -> str:
    """:func:`~pavedesign.codegen.build.find_compiler`, looked up once per process."""
    if not _COMPILER:
        try:
            _COMPILER.append(find_compiler())
        except CodegenError as e:
            _COMPILER.append(e)
    found = _COMPILER[0]
    if isinstance(found, CodegenError):
        raise found
    return found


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
        _templates(),
    ]  # fmt: skip
    return hashlib.sha256("\n\x00".join(parts).encode()).hexdigest()[:24]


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
        self._plants: dict[int, tuple[ZOHLoop, tuple]] = {}  # id(loop) -> its C arguments

    def _plant_args(self, loop: ZOHLoop) -> tuple:
        """The C arguments of a loop's plant (contiguous copies, kept with the loop)."""
        hit = self._plants.get(id(loop))
        if hit is not None and hit[0] is loop:
            return hit[1]
        T = loop.t.size
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in
                  (loop.sd.A, loop.sd.B[:, 0], loop.sd.C[0], loop.W, loop.r, loop.x0)]  # fmt: skip
        Ad, W, r = arrays[0], arrays[3], arrays[4]
        if Ad.shape != (self.nx, self.nx) or W.shape != (T, self.nx) or r.shape != (T,):
            raise CodegenError(
                f"plant of {Ad.shape[0]} states, {W.shape} disturbance terms and {r.shape} "
                f"references; the build is for {self.nx} states and T = {T}"
            )
        args = (arrays, *(a.ctypes.data for a in arrays))
        if len(self._plants) > 256:
            self._plants.clear()
        self._plants[id(loop)] = (loop, args)
        return args

    def run(self, data: np.ndarray, loop: ZOHLoop) -> dict[str, np.ndarray]:
        """One closed-loop run of :class:`~pavedesign.simulate.ZOHLoop` ``loop`` with the
        controller whose :func:`~pavedesign.codegen.cdmpc.runtime_data` is ``data``.

        Returns
        -------
        dict
            ``x`` ``(T, n)``, ``u``, ``y``, ``u_unc`` ``(T,)`` and the integer
            ``status``, ``skipped``, ``stage`` ``(T,)`` of every sample.
        """
        T = loop.t.size
        _, Ad, Bd, C, W, r, x0 = self._plant_args(loop)
        data = np.ascontiguousarray(data, dtype=np.float64)
        x = np.empty((T, self.nx))
        u, y, u_unc = np.empty(T), np.empty(T), np.empty(T)
        ints = np.empty((3, T), dtype=np.intc)
        lo, hi = loop.valve_range
        rc = self._run(data.ctypes.data, T - 1, Ad, Bd, C, W, r, x0, float(loop.u0), lo, hi,
                       x.ctypes.data, u.ctypes.data, y.ctypes.data, u_unc.ctypes.data,
                       ints[0].ctypes.data, ints[1].ctypes.data, ints[2].ctypes.data)  # fmt: skip
        if rc != 0:
            raise CodegenError(f"pave_cdmpc_run returned {rc} (out of memory)")
        return {"x": x, "u": u, "y": y, "u_unc": u_unc, "status": ints[0],
                "skipped": ints[1], "stage": ints[2]}  # fmt: skip


def _build(ctrl: ConstrainedDMPC, key: str, cc: str) -> Path:
    """Generate and compile the run-time library of ``ctrl``'s shape into the cache."""
    global _BUILDS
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
        _BUILDS += 1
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


def _supported(ctrl: object) -> bool:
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
    found: CompiledLoop | None = _cached(_BY_CTRL, (ctrl,), lambda: _find_loop(ctrl))
    return found


def _find_loop(ctrl: ConstrainedDMPC) -> CompiledLoop | None:
    if not _supported(ctrl):
        return None
    if os.environ.get("PAVEDESIGN_NO_COMPILE", "") not in ("", "0"):
        _warn_once("PAVEDESIGN_NO_COMPILE is set")
        return None
    try:
        cc = _compiler()
    except CodegenError as e:
        _warn_once(str(e).splitlines()[0])
        return None
    key = _shape_key(ctrl, cc)
    if key not in _LOOPS:
        nz, nc = _sizes(ctrl)
        try:
            _LOOPS[key] = CompiledLoop(_build(ctrl, key, cc), ctrl.design.n_x, nc)
        except (CodegenError, OSError) as e:
            _LOOPS[key] = None
            _warn_once(f"the build failed ({str(e).splitlines()[0]})")
    return _LOOPS[key]


def _loop_inputs(plant: Plant, dt: float, scenario: Scenario, output: str) -> ZOHLoop:
    """:func:`~pavedesign.simulate.zoh_loop`, cached for the same plant and scenario
    objects (a tuning study runs one plant set and one scenario at a few ``dt``)."""
    loop: ZOHLoop = _cached(
        _INPUTS,
        (plant, scenario),
        lambda: zoh_loop(plant, dt, scenario, output=output),
        extra=(float(dt), output),
        limit=256,
    )
    return loop


def _data(ctrl: ConstrainedDMPC) -> np.ndarray:
    d: np.ndarray = _cached(_DATA, (ctrl,), lambda: runtime_data(ctrl))
    return d


def _result(rec: dict[str, np.ndarray], loop: ZOHLoop, ctrl: ConstrainedDMPC,
            scenario: Scenario, output: str) -> SimResult:  # fmt: skip
    status = rec["status"].astype(float)
    tele = {
        "qp_status": status,
        "qp_skipped": rec["skipped"].astype(float),
        "qp_stage": rec["stage"].astype(float),
        "fallback_used": (status >= 3).astype(float),
        "u_unconstrained": rec["u_unc"],
    }
    for v in tele.values():
        v.setflags(write=False)
    frozen = {}
    for name in ("x", "u", "y"):
        a = rec[name]
        a.setflags(write=False)
        frozen[name] = a
    return SimResult(
        t=loop.t, r=loop.r, y=frozen["y"], u=frozen["u"], x=frozen["x"], d=loop.d,
        telemetry=tele, controller=str(getattr(ctrl, "name", "dmpc_constrained")),
        scenario=scenario.name, dt=float(ctrl.dt), output=output, u_applied=frozen["u"],
        y_measured=frozen["y"], substeps=1, valve_range=loop.valve_range,
    )  # fmt: skip


def simulate_plants(
    plants: Sequence[Plant],
    factory: Callable[[], Any],
    scenario: Scenario,
    *,
    output: str = "load_t",
) -> list[SimResult]:
    """One closed-loop run per plant of the controller ``factory()`` (paper Fig. 4): a
    :class:`~pavedesign.dmpc.ConstrainedDMPC` (Wang 2009 Section 3.6) through the
    compiled loop when possible (module docstring), anything else through
    :func:`pavedesign.simulate.simulate`.

    Parameters
    ----------
    plants
        The plants (:func:`pavedesign.plant.load_model`, Monte Carlo plants).
    factory
        ``() -> controller``; called once for the compiled path, once per plant for the
        Python loop (which changes a controller's counters).
    scenario, output
        As :func:`pavedesign.simulate.simulate`.

    Returns
    -------
    list of SimResult
        As ``[simulate(p, factory(), scenario, output=output) for p in plants]``, with
        the telemetry of the module docstring on the compiled path.
    """
    ctrl = factory()
    loop_c = compiled_loop(ctrl) if isinstance(ctrl, ConstrainedDMPC) else None
    if loop_c is None:
        out = []
        for i, p in enumerate(plants):
            out.append(simulate(p, ctrl if i == 0 else factory(), scenario, output=output))
        return out
    data = _data(ctrl)
    results = []
    for p in plants:
        loop = _loop_inputs(p, float(ctrl.dt), scenario, output)
        results.append(_result(loop_c.run(data, loop), loop, ctrl, scenario, output))
    return results


def simulate_constrained(
    plant: Plant, controller: ConstrainedDMPC, scenario: Scenario, *, output: str = "load_t"
) -> SimResult:
    """One run of :func:`simulate_plants` (``controller`` used as is): the compiled
    loop for a supported :class:`~pavedesign.dmpc.ConstrainedDMPC`, else
    :func:`pavedesign.simulate.simulate`."""
    return simulate_plants([plant], lambda: controller, scenario, output=output)[0]
