"""Load compiled generated code into Python through :mod:`ctypes`.

Used by the tests and benchmarks to run the C next to the Python controllers,
and by users who want to check a build on their desktop before flashing it.
Each class takes the path of a shared library built with
:func:`pavedesign.codegen.build.compile_shared` from the module's wrapper source.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CodegenError

__all__ = ["CDmpc", "CDmpcObs", "CMrac", "CPid", "CPlant", "Guard", "load_library"]


_D = ctypes.c_double
_PD = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_PD)


def _vec(v: object, n: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(np.asarray(v, dtype=float).reshape(-1))
    if a.shape != (n,):
        raise CodegenError(f"{name} has shape {a.shape}; the generated code expects ({n},)")
    return a


def load_library(path: str | Path) -> ctypes.CDLL:
    """Open a shared library of generated code.

    Raises
    ------
    CodegenError
        When the file cannot be loaded.
    """
    try:
        return ctypes.CDLL(str(Path(path).resolve()))
    except OSError as e:
        raise CodegenError(f"cannot load the generated library {path}: {e}") from e


class CPlant:
    """``pave_plant_step`` / ``pave_plant_output`` of a compiled ``pave_plant.c``.

    Parameters
    ----------
    lib
        A library (path or loaded) that contains ``pave_plant.c``.
    nx, nd
        State and disturbance counts of the generated model.
    """

    def __init__(self, lib: str | Path | ctypes.CDLL, nx: int = 5, nd: int = 2) -> None:
        self.lib = lib if isinstance(lib, ctypes.CDLL) else load_library(lib)
        self.nx, self.nd = nx, nd
        self.lib.pave_plant_step.argtypes = [_PD, _D, _PD, _PD]
        self.lib.pave_plant_step.restype = None
        self.lib.pave_plant_output.argtypes = [_PD]
        self.lib.pave_plant_output.restype = _D

    def step(self, x: np.ndarray, u: float, d: np.ndarray) -> np.ndarray:
        """``x_next = Ad x + Bd u + Ed d`` computed by the C code."""
        xa, da = _vec(x, self.nx, "x"), _vec(d, self.nd, "d")
        out = np.empty(self.nx)
        self.lib.pave_plant_step(_ptr(xa), float(u), _ptr(da), _ptr(out))
        return out

    def output(self, x: np.ndarray) -> float:
        """``y = C x`` computed by the C code."""
        return float(self.lib.pave_plant_output(_ptr(_vec(x, self.nx, "x"))))


class Guard(ctypes.Structure):
    """The ``<prefix>_guard`` member of every generated state."""

    _fields_ = [
        ("y_last", ctypes.c_double),
        ("has_y_last", ctypes.c_int),
        ("bad_run", ctypes.c_int),
        ("bad_samples", ctypes.c_int),
        ("fault", ctypes.c_int),
        ("r_limited", ctypes.c_int),
    ]


def _guard_telemetry(g: Guard) -> dict[str, float]:
    return {
        "bad_samples": float(g.bad_samples),
        "sensor_fault": float(g.fault),
        "r_limited": float(g.r_limited),
    }


def _bind(lib: ctypes.CDLL, name: str, args: list[Any], restype: Any) -> Any:
    """The library function ``name`` with its argument and result types set."""
    fn = getattr(lib, name)
    fn.argtypes, fn.restype = args, restype
    return fn


def _nan_vector_or(v: object | None, n: int, name: str) -> np.ndarray | None:
    if v is None:
        return None
    a = np.ascontiguousarray(np.asarray(v, dtype=float).reshape(-1))
    if a.shape != (n,):
        raise CodegenError(f"{name} has shape {a.shape}; the generated code expects ({n},)")
    return a


class CDmpc:
    """``pave_dmpc_init`` / ``pave_dmpc_step`` of a compiled ``pave_dmpc.c``.

    Holds one ``pave_dmpc_state`` (as a ctypes structure) like the C caller would.

    Parameters
    ----------
    lib
        A library (path or loaded) that contains ``pave_dmpc.c``.
    nx
        ``PAVE_DMPC_NX``.
    nc
        ``PAVE_CDMPC_NC`` (constrained DMPC only; 10 for the default window).
    prefix
        Symbol prefix (``"pave_dmpc"``; ``"pave_cdmpc"`` for the constrained one, whose
        state also has ``status``, ``skipped`` and ``stage``).
    """

    def __init__(
        self, lib: str | Path | ctypes.CDLL, nx: int = 5, prefix: str = "pave_dmpc", nc: int = 10
    ) -> None:
        self.lib = lib if isinstance(lib, ctypes.CDLL) else load_library(lib)
        self.nx = nx

        fields: list[tuple[str, Any]] = [
            ("xm_prev", ctypes.c_double * nx),
            ("u_prev", ctypes.c_double),
        ]
        if prefix == "pave_cdmpc":
            fields += [
                ("status", ctypes.c_int),
                ("skipped", ctypes.c_int),
                ("stage", ctypes.c_int),
                ("lam_prev", ctypes.c_double * nc),
            ]
        fields.append(("guard", Guard))

        if prefix == "pave_cdmpc":
            # The solvers' work arrays (pave_cdmpc_work, scratch): opaque, of its size.
            work_size = _bind(self.lib, "pave_cdmpc_work_size", [], ctypes.c_int)()
            fields.append(("work", ctypes.c_longlong * (work_size // 8)))

        class State(ctypes.Structure):
            _fields_ = fields

        self.State = State
        self.state = State()
        if prefix == "pave_cdmpc":
            size = _bind(self.lib, "pave_cdmpc_state_size", [], ctypes.c_int)()
            if size != ctypes.sizeof(State):
                raise CodegenError(
                    f"pave_cdmpc_state has {size} bytes in the library but {ctypes.sizeof(State)}"
                    f" with nc = {nc}; pass nc = PAVE_CDMPC_NC of the generated header"
                )
        self._init = _bind(self.lib, f"{prefix}_init", [ctypes.POINTER(State), _PD, _D], None)
        self._step = _bind(self.lib, f"{prefix}_step", [ctypes.POINTER(State), _PD, _D, _D], _D)

    def init(self, xm0: np.ndarray | None, u0: float) -> None:
        """``pave_dmpc_init(&s, xm0, u0)`` (``None`` passes ``NULL``)."""
        a = _nan_vector_or(xm0, self.nx, "xm0")
        self._init(ctypes.byref(self.state), None if a is None else _ptr(a), float(u0))

    def step(self, xm: np.ndarray | None, y: float, r: float) -> float:
        """``pave_dmpc_step(&s, xm, y, r)`` (``None`` passes ``NULL``)."""
        a = _nan_vector_or(xm, self.nx, "xm")
        return float(
            self._step(ctypes.byref(self.state), None if a is None else _ptr(a), float(y), float(r))
        )

    def guard(self) -> dict[str, float]:
        """``s.guard`` as the Python guard's telemetry."""
        return _guard_telemetry(self.state.guard)

    @property
    def xm_prev(self) -> np.ndarray:
        """``s.xm_prev`` (NaN entries: no previous state)."""
        return np.array(self.state.xm_prev[:], dtype=float)

    @property
    def u_prev(self) -> float:
        """``s.u_prev``."""
        return float(self.state.u_prev)


class _OutputFeedback:
    """Common part of the output-feedback controllers (``init(y0, u0)``, ``step(y, r)``)."""

    prefix = ""
    fields: list[tuple[str, Any]] = []  # (name, ctypes type) of the C state struct

    def __init__(self, lib: str | Path | ctypes.CDLL) -> None:
        self.lib = lib if isinstance(lib, ctypes.CDLL) else load_library(lib)

        class State(ctypes.Structure):
            _fields_ = self.fields

        self.State = State
        self.state = State()
        self._init = _bind(self.lib, f"{self.prefix}_init", [ctypes.POINTER(State), _D, _D], None)
        self._step = _bind(self.lib, f"{self.prefix}_step", [ctypes.POINTER(State), _D, _D], _D)

    def init(self, y0: float, u0: float) -> None:
        """``<prefix>_init(&s, y0, u0)`` (NaN ``y0``: no measurement)."""
        self._init(ctypes.byref(self.state), float(y0), float(u0))

    def step(self, y: float, r: float) -> float:
        """``<prefix>_step(&s, y, r)``."""
        return float(self._step(ctypes.byref(self.state), float(y), float(r)))

    def guard(self) -> dict[str, float]:
        """``s.guard`` as the Python guard's telemetry (``bad_samples``, ``sensor_fault``,
        ``r_limited``)."""
        return _guard_telemetry(self.state.guard)


class CPid(_OutputFeedback):
    """``pave_pid_init`` / ``pave_pid_step`` of a compiled ``pave_pid.c``."""

    prefix = "pave_pid"
    fields = [
        ("I", ctypes.c_double),
        ("D", ctypes.c_double),
        ("y_prev", ctypes.c_double),
        ("u", ctypes.c_double),
        ("guard", Guard),
    ]


class CMrac(_OutputFeedback):
    """``pave_mrac_init`` / ``pave_mrac_step`` of a compiled ``pave_mrac.c``."""

    prefix = "pave_mrac"
    fields = [
        ("u0", ctypes.c_double),
        ("y0", ctypes.c_double),
        ("x_m", ctypes.c_double * 2),
        ("theta", ctypes.c_double * 3),
        ("g_prev", ctypes.c_double * 3),
        ("r_prev", ctypes.c_double),
        ("u", ctypes.c_double),
        ("has_y0", ctypes.c_int),
        ("has_g_prev", ctypes.c_int),
        ("has_r_prev", ctypes.c_int),
        ("guard", Guard),
    ]


class CDmpcObs:
    """``pave_dmpc_obs_init`` / ``pave_dmpc_obs_step`` of a compiled ``pave_dmpc_obs.c``.

    Holds one ``pave_dmpc_obs_state`` (its leading fields as a ctypes structure, the
    constrained step's ``qp`` member opaque) like the C caller would.

    Parameters
    ----------
    lib
        A library (path or loaded) that contains ``pave_dmpc_obs.c``.
    nx, ny
        ``PAVE_DMPC_OBS_NX`` and ``PAVE_DMPC_OBS_NY``.
    """

    def __init__(self, lib: str | Path | ctypes.CDLL, nx: int = 5, ny: int = 1) -> None:
        self.lib = lib if isinstance(lib, ctypes.CDLL) else load_library(lib)
        self.nx, self.ny, self.no = nx, ny, nx + ny
        fields: list[tuple[str, Any]] = [
            ("chi_bar", ctypes.c_double * self.no),
            ("chi_hat", ctypes.c_double * self.no),
            ("u_prev", ctypes.c_double),
            ("skipped", ctypes.c_int),
            ("measurement_ok", ctypes.c_int),
            ("guard", Guard),
        ]

        class Head(ctypes.Structure):
            _fields_ = fields

        size = int(_bind(self.lib, "pave_dmpc_obs_state_size", [], ctypes.c_int)())
        rest = size - ctypes.sizeof(Head)
        if rest < 0 or rest % 8:
            raise CodegenError(
                f"pave_dmpc_obs_state has {size} bytes in the library, its leading fields "
                f"{ctypes.sizeof(Head)} with nx = {nx}, ny = {ny}; pass PAVE_DMPC_OBS_NX/NY"
            )
        if rest:
            fields = [*fields, ("qp", ctypes.c_longlong * (rest // 8))]

        class State(ctypes.Structure):
            _fields_ = fields

        self.State = State
        self.state = State()
        self._init = _bind(self.lib, "pave_dmpc_obs_init", [ctypes.POINTER(State), _PD, _D], None)
        self._step = _bind(self.lib, "pave_dmpc_obs_step", [ctypes.POINTER(State), _PD, _D], _D)

    def init(self, y0: object | None, u0: float) -> None:
        """``pave_dmpc_obs_init(&s, y0, u0)`` (``None`` passes ``NULL``)."""
        a = _nan_vector_or(y0, self.ny, "y0")
        self._init(ctypes.byref(self.state), None if a is None else _ptr(a), float(u0))

    def step(self, y: object | None, r: float) -> float:
        """``pave_dmpc_obs_step(&s, y, r)`` (``None`` passes ``NULL``)."""
        a = _nan_vector_or(y, self.ny, "y")
        return float(self._step(ctypes.byref(self.state), None if a is None else _ptr(a), float(r)))

    def guard(self) -> dict[str, float]:
        """``s.guard`` as the Python guard's telemetry."""
        return _guard_telemetry(self.state.guard)

    @property
    def chi_bar(self) -> np.ndarray:
        """``s.chi_bar``, the prediction."""
        return np.array(self.state.chi_bar[:], dtype=float)

    @property
    def chi_hat(self) -> np.ndarray:
        """``s.chi_hat``, the last estimate."""
        return np.array(self.state.chi_hat[:], dtype=float)

    @property
    def u_prev(self) -> float:
        """``s.u_prev``."""
        return float(self.state.u_prev)
