"""The package reads as the reference implementation: a scan of its source (ast) for the
constructs that trade readability for nanoseconds.

Each check is a function of a source tree, :func:`scan` runs them all; the tests run it
on the package, or on ``$PAVEDESIGN_STYLE_ROOT`` when set (to show that a check fails on
another tree: ``PAVEDESIGN_STYLE_ROOT=/other/pavedesign pytest tests/test_reference_style.py``).
"""

from __future__ import annotations

import ast
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import pavedesign

ROOT = Path(os.environ.get("PAVEDESIGN_STYLE_ROOT", Path(pavedesign.__file__).parent))
#: Most private attributes (distinct ``self._name`` assigned) one class may hold.
MAX_PRIVATE = 25
#: Modules whose members a module-level alias copies (``_isfinite = math.isfinite``).
ALIASED_MODULES = {"math", "np", "numpy", "operator"}
ENUM_BASES = {"Enum", "IntEnum", "StrEnum", "Flag", "IntFlag"}
#: Methods that write into a mapping (``obj.__dict__.update(...)``).
WRITERS = {"update", "setdefault", "pop", "popitem", "clear", "__setitem__"}
#: Private names of other libraries that are their public spelling: ctypes names the
#: pointer type of its annotations only ``ctypes._Pointer``.
FOREIGN_PRIVATE_OK = {"_Pointer"}
#: Where ``object.__setattr__`` sets a frozen dataclass's fields: its construction.
CONSTRUCTORS = {"__init__", "__post_init__"}

Finding = str
Tree = list[tuple[str, ast.Module]]


def parse(root: Path) -> Tree:
    """``(relative path, module ast)`` of every ``.py`` file under ``root``."""
    return [
        (str(p.relative_to(root)), ast.parse(p.read_text("utf-8"), str(p)))
        for p in sorted(root.rglob("*.py"))
    ]


def _where(path: str, node: ast.AST) -> str:
    return f"{path}:{getattr(node, 'lineno', 0)}"


def _functions(tree: ast.AST) -> Iterator[ast.FunctionDef | ast.AsyncFunctionDef]:
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def _self_targets(fn: ast.AST, attr_filter: Callable[[str], bool]) -> Iterator[ast.Attribute]:
    """``self.<name>`` assignment targets inside ``fn`` whose name passes the filter."""
    for node in ast.walk(fn):
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, ast.AnnAssign | ast.AugAssign):
            targets = [node.target]
        while targets:
            t = targets.pop()
            if isinstance(t, ast.Tuple | ast.List):
                targets.extend(t.elts)
            elif (
                isinstance(t, ast.Attribute)
                and isinstance(t.value, ast.Name)
                and t.value.id == "self"
                and attr_filter(t.attr)
            ):
                yield t


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def enum_copies(tree: Tree) -> list[Finding]:
    """Module-level ``NAME = EnumClass.MEMBER`` and ``NAME = math.fn``-style aliases."""
    enums = {
        node.name
        for _, mod in tree
        for node in ast.walk(mod)
        if isinstance(node, ast.ClassDef)
        and any(isinstance(b, ast.Name) and b.id in ENUM_BASES for b in node.bases)
    }
    out = []
    for path, mod in tree:
        for node in mod.body:
            if not isinstance(node, ast.Assign | ast.AnnAssign) or node.value is None:
                continue
            v = node.value
            if isinstance(v, ast.Attribute) and isinstance(v.value, ast.Name):
                if v.value.id in enums or v.value.id in ALIASED_MODULES:
                    out.append(f"{_where(path, node)} copies {v.value.id}.{v.attr}")
    return out


def eval_exec(tree: Tree) -> list[Finding]:
    """Calls of ``eval`` and ``exec``."""
    return [
        f"{_where(path, node)} calls {node.func.id}"
        for path, mod in tree
        for node in ast.walk(mod)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id in ("eval", "exec")
    ]


def frozen_writes(tree: Tree) -> list[Finding]:
    """Writes through ``__dict__`` (stores, ``.update``, aliases) anywhere, and
    ``object.__setattr__`` outside a constructor (``__init__``, ``__post_init__``)."""
    out = []
    for path, mod in tree:
        for node in ast.walk(mod):
            if isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Store):
                v = node.value
                if isinstance(v, ast.Attribute) and v.attr == "__dict__":
                    out.append(f"{_where(path, node)} stores into __dict__")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                v = node.func.value
                if (
                    isinstance(v, ast.Attribute)
                    and v.attr == "__dict__"
                    and (node.func.attr in WRITERS)
                ):
                    out.append(f"{_where(path, node)} calls __dict__.{node.func.attr}")
            elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute):
                if node.value.attr == "__dict__":
                    out.append(f"{_where(path, node)} aliases __dict__")
        for fn in _functions(mod):
            if fn.name in CONSTRUCTORS:
                continue
            for node in ast.walk(fn):
                if (
                    isinstance(node, ast.Attribute)
                    and node.attr == "__setattr__"
                    and isinstance(node.value, ast.Name)
                    and node.value.id == "object"
                    and not _inside_constructor(fn, node)
                ):
                    out.append(f"{_where(path, node)} object.__setattr__ in {fn.name}")
    return sorted(set(out))


def _inside_constructor(fn: ast.AST, target: ast.AST) -> bool:
    """Whether ``target`` lies in a constructor nested inside ``fn``."""
    return any(
        inner.name in CONSTRUCTORS and any(n is target for n in ast.walk(inner))
        for inner in _functions(fn)
        if inner is not fn
    )


def foreign_private(tree: Tree) -> list[Finding]:
    """``x._name`` (and ``getattr(x, "_name")``) of a private name the package never
    defines: a private attribute of another library."""
    own: set[str] = set()
    for _, mod in tree:
        for node in ast.walk(mod):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                own.add(node.name)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                own.add(node.attr)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                own.add(node.id)
            elif isinstance(node, ast.alias):
                own.add(node.asname or node.name.split(".")[-1])
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                own.add(node.target.id)
    out = []
    for path, mod in tree:
        for node in ast.walk(mod):
            name = None
            if isinstance(node, ast.Attribute) and _is_private(node.attr):
                name = node.attr
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr", "setattr")
                and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant)
                and isinstance(node.args[1].value, str)
                and _is_private(node.args[1].value)
            ):
                name = node.args[1].value
            if name is not None and name not in own and name not in FOREIGN_PRIVATE_OK:
                out.append(f"{_where(path, node)} reads the foreign private {name}")
    return out


def rebound_methods(tree: Tree) -> list[Finding]:
    """``self.<method> = ...``: a method re-bound per instance (``self.step = ...``)."""
    out = []
    for path, mod in tree:
        for cls in ast.walk(mod):
            if not isinstance(cls, ast.ClassDef):
                continue
            methods = {
                n.name for n in cls.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
            }
            for fn in cls.body:
                if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                    for t in _self_targets(fn, lambda a, m=methods: a in m or a == "step"):
                        out.append(f"{_where(path, t)} re-binds self.{t.attr}")
    return out


def private_attributes(tree: Tree) -> dict[str, int]:
    """``{path:Class: number of distinct self._name assigned in its methods}``."""
    counts = {}
    for path, mod in tree:
        for cls in ast.walk(mod):
            if not isinstance(cls, ast.ClassDef):
                continue
            names = {
                t.attr
                for fn in cls.body
                if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef)
                for t in _self_targets(fn, _is_private)
            }
            counts[f"{path}:{cls.name}"] = len(names)
    return counts


def too_many_private(tree: Tree) -> list[Finding]:
    """Classes with more than :data:`MAX_PRIVATE` private attributes."""
    return [
        f"{name} has {n} private attributes (at most {MAX_PRIVATE})"
        for name, n in private_attributes(tree).items()
        if n > MAX_PRIVATE
    ]


CHECKS = {
    "enum_copies": enum_copies,
    "eval_exec": eval_exec,
    "frozen_writes": frozen_writes,
    "foreign_private": foreign_private,
    "rebound_methods": rebound_methods,
    "too_many_private": too_many_private,
}


def scan(root: Path | str = ROOT) -> dict[str, list[Finding]]:
    """Every check's findings on the source tree under ``root``."""
    tree = parse(Path(root))
    return {name: check(tree) for name, check in CHECKS.items()}


@pytest.fixture(scope="module")
def tree() -> Tree:
    return parse(ROOT)


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_no_construct_of_speed_over_clarity(tree, name):
    findings = CHECKS[name](tree)
    assert not findings, "\n".join(findings)


def test_the_checks_catch_what_they_name():
    """Each check fails on a small source that has its construct (and passes on the
    plain version of it)."""
    bad = {
        "enum_copies": "from enum import IntEnum\nclass S(IntEnum):\n    A = 1\n_A = S.A\n",
        "eval_exec": "f = eval('lambda v: v')\n",
        "frozen_writes": "class Q:\n    def __init__(self):\n        self.__dict__['x'] = 1\n",
        "foreign_private": "import osqp\nws = osqp.OSQP()._solver\n",
        "rebound_methods": (
            "class C:\n    def __init__(self):\n        self.step = self._fast\n"
            "    def step(self):\n        pass\n    def _fast(self):\n        pass\n"
        ),
        "too_many_private": "class C:\n    def __init__(self):\n"
        + "".join(f"        self._a{i} = {i}\n" for i in range(MAX_PRIVATE + 1)),
    }
    good = (
        "class C:\n    def __init__(self):\n        self._a = 1\n"
        "    def step(self):\n        pass\n"
    )
    for name, src in bad.items():
        assert CHECKS[name]([("bad.py", ast.parse(src))]), name
        assert not CHECKS[name]([("good.py", ast.parse(good))]), name
