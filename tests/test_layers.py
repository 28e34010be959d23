"""The package's layers run one way: no import cycle, each stage imports only earlier ones."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pavedesign

ROOT = Path(pavedesign.__file__).parent


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(package: list[str], level: int, module: str | None) -> str:
    """The absolute name of an import of ``module`` at ``level`` dots from ``package``."""
    if not level:
        return str(module)
    base = package[: len(package) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def dynamic_imports(tree: ast.AST, package: list[str]) -> set[str]:
    """Modules named by ``importlib.import_module("...")``/``import_module`` and
    ``__import__("...")`` calls with a constant name (relative names resolved from
    ``package``, as ``import_module(".x", __package__)`` does)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and node.args):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
        arg = node.args[0]
        if name not in ("import_module", "__import__") or not isinstance(arg, ast.Constant):
            continue
        text = str(arg.value)
        level = len(text) - len(text.lstrip("."))
        found.add(_resolve(package, level, text[level:] or None))
    return found


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """``module -> pavedesign modules it imports``: every import statement, those inside
    functions included, those under ``if TYPE_CHECKING:`` excluded, and the constant
    names of ``importlib.import_module`` and ``__import__`` calls."""
    paths = {_module_name(p, root): p for p in root.rglob("*.py")}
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
        deps = {m for m in dynamic_imports(tree, package) if m.startswith("pavedesign")}
        for node in ast.walk(tree):
            if id(node) in typing_only or not isinstance(node, ast.ImportFrom):
                continue
            if not node.level and not (node.module or "").startswith("pavedesign"):
                continue
            target = _resolve(package, node.level, node.module)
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


INNER = {"errors", "units", "checks", "modelfile", "equations", "plant", "lti", "laguerre",
         "dmpc", "mrac", "pid", "estimation", "defaults", "loop", "scenarios",
         "metrics"}  # fmt: skip
OUTER = ("pavedesign.analysis", "pavedesign.review", "pavedesign.plots", "pavedesign.report",
         "pavedesign.tuning", "pavedesign.cli")  # fmt: skip


def _stage(graph: dict[str, set[str]], names: set[str]) -> list[str]:
    return [m for m in graph if m.split(".")[1:2] and m.split(".")[1] in names]


def test_stages_import_only_earlier_stages():
    """Designs, controllers and scenarios never import simulation, code generation,
    analysis, plotting or the outer layer; simulation (sim/) may use codegen's C writers
    but nothing after it; the MRAC stability map lives in the analysis layer."""
    graph = import_graph()
    inner = _stage(graph, INNER)
    assert "pavedesign.dmpc.design" in inner and "pavedesign.mrac.controller" in inner
    later = (*OUTER, "pavedesign.codegen", "pavedesign.sim")
    bad = {m: sorted(d for d in _reaches(graph, m) if d.startswith(later)) for m in inner}
    assert {m: d for m, d in bad.items() if d} == {}
    sim = _stage(graph, {"sim"})
    assert {"pavedesign.sim.python", "pavedesign.sim.batch", "pavedesign.sim.compiled"} <= set(sim)
    bad = {m: sorted(d for d in _reaches(graph, m) if d.startswith(OUTER)) for m in sim}
    assert {m: d for m, d in bad.items() if d} == {}
    for m in [m for m in inner if m.startswith(("pavedesign.dmpc", "pavedesign.mrac"))]:
        assert not _reaches(graph, m) & {"pavedesign.scenarios"}, m
    assert importlib.util.find_spec("pavedesign.mrac.stability") is None
    assert "pavedesign.sim" in graph["pavedesign.analysis"]


def test_codegen_writes_c_and_never_imports_sim():
    graph = import_graph()
    codegen = _stage(graph, {"codegen"})
    assert "pavedesign.codegen.cdmpc" in codegen
    bad = {
        m: sorted(d for d in _reaches(graph, m) if d.startswith("pavedesign.sim")) for m in codegen
    }
    assert {m: d for m, d in bad.items() if d} == {}
    assert "pavedesign.codegen.cdmpc" in _reaches(graph, "pavedesign.sim.compiled")


def test_the_graph_sees_importlib_imports(tmp_path):
    """A synthetic package whose only cycle runs through ``importlib.import_module`` (a
    relative name, as ``dmpc/qp.py`` did) and ``__import__``: the graph sees both edges and
    the cycle, and ignores names it cannot know (a variable, an f-string)."""
    pkg = tmp_path / "pavedesign"
    (pkg / "dmpc").mkdir(parents=True)
    (pkg / "__init__.py").write_text("import importlib\nmod = importlib.import_module(name)\n")
    (pkg / "dmpc" / "__init__.py").write_text("")
    (pkg / "dmpc" / "qp.py").write_text(
        "import importlib\n"
        "def make():\n"
        "    return importlib.import_module('.daqp_backend', __package__)\n"
        "def other(name):\n"
        "    return importlib.import_module(f'.{name}', __package__)\n"
    )
    (pkg / "dmpc" / "daqp_backend.py").write_text("from .qp import make\n")
    (pkg / "lti.py").write_text(
        "from importlib import import_module\nimport_module('pavedesign.dmpc')\n"
    )
    (pkg / "plant.py").write_text("x = __import__('pavedesign.lti')\n")
    graph = import_graph(pkg)
    assert graph["pavedesign.dmpc.qp"] == {"pavedesign.dmpc.daqp_backend"}
    assert graph["pavedesign.dmpc.daqp_backend"] == {"pavedesign.dmpc.qp"}
    assert graph["pavedesign.lti"] == {"pavedesign.dmpc"}
    assert graph["pavedesign.plant"] == {"pavedesign.lti"}
    assert graph["pavedesign"] == set()
    assert "pavedesign.dmpc.qp" in _reaches(graph, "pavedesign.dmpc.qp")
