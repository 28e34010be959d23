"""The package's layers run one way: no import cycle, each stage imports only earlier ones."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pavedesign

ROOT = Path(pavedesign.__file__).parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """``module -> pavedesign modules it imports``: every import statement, those inside
    functions included, those under ``if TYPE_CHECKING:`` excluded."""
    paths = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        tree = ast.parse(path.read_text())
        typing_only = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)
        }
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        deps: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in typing_only or not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").startswith("pavedesign"):
                target = str(node.module)
            else:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                deps.add(sub if sub in paths else target)
        graph[name] = {d for d in deps if d in paths and d != name}
    return graph


def _reaches(graph: dict[str, set[str]], start: str) -> set[str]:
    seen: set[str] = set()
    todo = list(graph[start])
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    return seen


def test_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 50  # the whole package was read
    cycles = [m for m in graph if m in _reaches(graph, m)]
    assert cycles == []


def test_units_holds_only_the_registry_and_ends_the_modelfile_cycle():
    graph = import_graph()
    assert graph["pavedesign.units"] == set()
    import pavedesign.units as units

    assert units.__all__ == ["ureg"]
    assert "pavedesign.audit" not in _reaches(graph, "pavedesign.modelfile")
    from pavedesign.audit import TermAudit, audit_equations  # the audit's new home

    assert callable(audit_equations) and TermAudit.__module__ == "pavedesign.audit"


def test_no_module_shadows_python_control():
    assert importlib.util.find_spec("pavedesign.control") is None
    assert importlib.util.find_spec("pavedesign.loop") is not None
    spec = importlib.util.find_spec("control")  # python-control, a test dependency
    assert spec is not None and ROOT not in Path(str(spec.origin)).parents


def test_stages_import_only_earlier_stages():
    """Designs, controllers and simulation never import analysis, plotting or the outer
    layer; the MRAC stability map lives in the analysis layer."""
    graph = import_graph()
    outer = ("pavedesign.analysis", "pavedesign.review", "pavedesign.plots", "pavedesign.report")
    outer += ("pavedesign.tuning", "pavedesign.codegen", "pavedesign.cli")
    inner = [
        m
        for m in graph
        if m.split(".")[1:2]
        and m.split(".")[1]
        in {
            "errors",
            "units",
            "checks",
            "modelfile",
            "equations",
            "plant",
            "lti",
            "laguerre",
            "dmpc",
            "mrac",
            "pid",
            "defaults",
            "loop",
            "simulate",
            "batch",
            "scenarios",
            "metrics",
        }  # fmt: skip
    ]
    assert "pavedesign.dmpc.design" in inner and "pavedesign.mrac.controller" in inner
    bad = {m: sorted(d for d in _reaches(graph, m) if d.startswith(outer)) for m in inner}
    assert {m: d for m, d in bad.items() if d} == {}
    simulation = ("pavedesign.simulate", "pavedesign.batch", "pavedesign.scenarios")
    for m in [m for m in inner if m.startswith(("pavedesign.dmpc", "pavedesign.mrac"))]:
        assert not _reaches(graph, m) & set(simulation), m
    assert importlib.util.find_spec("pavedesign.mrac.stability") is None
    assert "pavedesign.simulate" in graph["pavedesign.analysis"]
