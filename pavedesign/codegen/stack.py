"""Worst-case stack of generated C, measured by the compiler.

GCC >= 10 writes, with ``-fstack-usage -fcallgraph-info=su``, the call graph of a
translation unit (``.ci``, VCG), each function labelled with its own frame.
:func:`measure_stack` compiles a wrapper with those flags and the strict
:data:`~pavedesign.codegen.build.CFLAGS`; :func:`worst_path` sums the frames along the
deepest path from an entry point.  Callees outside the unit (libm) count 0 bytes and are
listed in :attr:`StackUsage.external`; a dynamic frame or a recursion is an error.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import CodegenError
from .build import CFLAGS, find_compiler, format_command

__all__ = ["StackUsage", "measure_stack", "parse_callgraph", "worst_path"]

STACK_FLAGS: tuple[str, ...] = ("-fstack-usage", "-fcallgraph-info=su")
"""GCC flags that write the frame sizes (``.su``) and the call graph with them (``.ci``)."""

_NODE = re.compile(r'node:\s*\{\s*title:\s*"([^"]+)"\s*label:\s*"([^"]*)"')
_EDGE = re.compile(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"')
_FRAME = re.compile(r"(\d+) bytes \(([a-z,]+)\)")


@dataclass(frozen=True)
class StackUsage:
    """The worst-case stack of one entry point.

    Attributes
    ----------
    entry
        The function measured.
    bytes
        Sum of the frames along :attr:`path` (the deepest call path).
    path
        The functions of the deepest path, from ``entry``.
    frames
        Frame size of every function of the translation unit with one, in bytes.
    external
        Callees reachable from ``entry`` without a frame in the graph (library
        functions), counted as 0 bytes.
    compiler
        ``gcc -dumpmachine`` and ``-dumpfullversion`` of the compiler that measured it.
    """

    entry: str
    bytes: int
    path: tuple[str, ...]
    frames: Mapping[str, int]
    external: tuple[str, ...]
    compiler: str


def _name(title: str) -> str:
    """A node's function name: GCC titles a static function ``file.c:name``."""
    return title.rsplit(":", 1)[-1]


def parse_callgraph(text: str) -> tuple[dict[str, int], dict[str, list[str]]]:
    """Frames and calls of a GCC ``.ci`` call graph (``-fcallgraph-info=su``).

    Returns
    -------
    frames
        Function -> its frame in bytes (functions defined in the translation unit).
    calls
        Function -> the functions it calls.

    Raises
    ------
    CodegenError
        When a frame has an unbounded dynamic size (a variable-length array or
        ``alloca``).  ``dynamic,bounded`` frames (stack realignment) count with their bound.
    """
    frames: dict[str, int] = {}
    for title, label in _NODE.findall(text):
        name = _name(title)
        m = _FRAME.search(label)
        if m is None:
            continue  # an external function: no frame known
        if m.group(2) not in ("static", "dynamic,bounded"):  # bounded: the number is a bound
            raise CodegenError(
                f"{name} has a stack frame of {m.group(2)} size ({m.group(1)} bytes known); "
                "generated code must not use variable-length arrays or alloca"
            )
        frames[name] = int(m.group(1))
    calls: dict[str, list[str]] = {}
    for src, dst in _EDGE.findall(text):
        calls.setdefault(_name(src), []).append(_name(dst))
    return frames, calls


def worst_path(
    frames: Mapping[str, int], calls: Mapping[str, Sequence[str]], entry: str
) -> tuple[int, tuple[str, ...], tuple[str, ...]]:
    """``(bytes, path, external)``: the deepest call path from ``entry``.

    Raises
    ------
    CodegenError
        When ``entry`` has no frame in the graph or a call is recursive.
    """
    if entry not in frames:
        raise CodegenError(
            f"{entry!r} is not a function of the measured translation unit "
            f"(found: {', '.join(sorted(frames)) or 'none'})"
        )
    best: dict[str, tuple[int, tuple[str, ...]]] = {}
    external: set[str] = set()

    def visit(name: str, active: tuple[str, ...]) -> tuple[int, tuple[str, ...]]:
        if name in active:
            raise CodegenError(f"recursive call {' -> '.join((*active, name))}: stack unbounded")
        if name in best:
            return best[name]
        if name not in frames:
            external.add(name)
            return 0, (name,)
        deepest: tuple[int, tuple[str, ...]] = (0, ())
        for callee in calls.get(name, ()):
            sub = visit(callee, (*active, name))
            if sub[0] > deepest[0]:
                deepest = sub
        best[name] = (frames[name] + deepest[0], (name, *deepest[1]))
        return best[name]

    total, path = visit(entry, ())
    return total, path, tuple(sorted(external))


def measure_stack(
    source: str | Path,
    entry: str,
    *,
    include_dirs: Sequence[str | Path] = (),
    cc: str | None = None,
    extra_flags: Sequence[str] = (),
    object_path: str | Path | None = None,
) -> StackUsage:
    """Compile ``source`` (to an object only) and measure the worst-case stack of ``entry``.

    Parameters
    ----------
    source
        A generated wrapper (``pave_cdmpc.c``; it includes its CasADi file).
    entry
        The function to measure (``pave_cdmpc_step``).
    include_dirs
        Extra ``-I`` directories (default: the directory of ``source``).
    cc
        A GCC 10 or newer (``arm-none-eabi-gcc`` for a Cortex-M; default as
        :func:`~pavedesign.codegen.build.find_compiler`).
    extra_flags
        Flags after :data:`~pavedesign.codegen.build.CFLAGS` (target, ``-D...``).
    object_path
        Where to keep the object file (default: a temporary file, removed).

    Raises
    ------
    CodegenError
        When the compiler is missing, does not know ``-fcallgraph-info`` (GCC < 10,
        clang), fails, or the stack is unbounded.
    """
    src = Path(source)
    compiler = find_compiler(cc)
    dirs = [*include_dirs] or [src.parent]
    with tempfile.TemporaryDirectory(prefix="pave_stack_") as tmp:
        obj = Path(tmp) / (src.stem + ".o")
        kept = Path(object_path) if object_path is not None else None
        cmd = [compiler, *CFLAGS, *extra_flags, *STACK_FLAGS, *[f"-I{d}" for d in dirs]]
        cmd += ["-c", str(src), "-o", str(obj)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            machine, version = (
                subprocess.run([compiler, flag], capture_output=True, text=True).stdout.strip()
                for flag in ("-dumpmachine", "-dumpfullversion")
            )
        except OSError as e:
            raise CodegenError(f"could not run the C compiler {compiler!r}: {e}") from e
        if proc.returncode != 0:
            raise CodegenError(
                f"the stack measurement needs GCC >= 10 (-fcallgraph-info); it failed "
                f"(exit {proc.returncode}):\n  {format_command(cmd)}\n"
                f"{(proc.stdout + proc.stderr).strip()}"
            )
        graphs = sorted(Path(tmp).glob("*.ci"))
        if not graphs:
            raise CodegenError(f"{compiler} wrote no call graph (.ci) for {src.name}")
        frames, calls = parse_callgraph(graphs[0].read_text(encoding="utf-8"))
        if kept is not None:
            shutil.copyfile(obj, kept)
    total, path, external = worst_path(frames, calls, entry)
    return StackUsage(entry, total, path, frames, external, f"{machine} gcc {version}")
