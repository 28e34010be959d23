"""Load compiled generated code into Python through :mod:`ctypes`.

Used by the tests and benchmarks to run the C next to the Python controllers,
and by users who want to check a build on their desktop before flashing it.
Each class takes the path of a shared library built with
:func:`pavedesign.codegen.build.compile_shared` from the module's wrapper source.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..errors import CodegenError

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
