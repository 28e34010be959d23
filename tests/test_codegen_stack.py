"""Worst-case stack of the generated C (issue 20: the constrained step fits 8 kB).

:func:`pavedesign.codegen.stack.measure_stack` sums GCC's frames (``-fstack-usage``)
along the deepest path of its call graph (``-fcallgraph-info=su``).  The graph walk is
checked on a hand-written graph, the frames against GCC's ``.su`` file, and the
generated header against the measurement.
"""

from __future__ import annotations

import re
import subprocess

import pytest
from conftest import CDMPC_VARIANT_KW  # tests/ is on sys.path under pytest

from pavedesign.codegen.build import CFLAGS
from pavedesign.codegen.stack import measure_stack, parse_callgraph, worst_path
from pavedesign.errors import CodegenError

STACK_BUDGET = 8 * 1024
"""Issue 20: the constrained step's worst-case stack is 8 kB or less (an RTOS task)."""

GRAPH = """graph: { title: "x.c"
node: { title: "step" label: "step\\nx.c:1:1\\n100 bytes (static)\\n0 dynamic objects" }
node: { title: "x.c:a" label: "a\\nx.c:2:1\\n40 bytes (static)" }
node: { title: "x.c:b" label: "b\\nx.c:3:1\\n16 bytes (dynamic,bounded)" }
node: { title: "x.c:c" label: "c\\nx.c:4:1\\n30 bytes (static)" }
node: { title: "sqrt" label: "sqrt\\n<built-in>" shape : ellipse }
edge: { sourcename: "step" targetname: "x.c:a" label: "x.c:1:5" }
edge: { sourcename: "step" targetname: "x.c:b" label: "x.c:1:6" }
edge: { sourcename: "x.c:b" targetname: "x.c:c" label: "x.c:3:5" }
edge: { sourcename: "x.c:a" targetname: "sqrt" label: "x.c:2:5" }
}
"""


def test_worst_path_of_a_known_graph():
    """step -> b -> c (100 + 16 + 30) is deeper than step -> a -> sqrt (100 + 40 + 0)."""
    frames, calls = parse_callgraph(GRAPH)
    assert frames == {"step": 100, "a": 40, "b": 16, "c": 30}
    total, path, external = worst_path(frames, calls, "step")
    assert (total, path, external) == (146, ("step", "b", "c"), ("sqrt",))


def test_unbounded_stack_is_an_error():
    with pytest.raises(CodegenError, match="dynamic"):
        parse_callgraph(GRAPH.replace("(dynamic,bounded)", "(dynamic)"))
    frames, calls = parse_callgraph(GRAPH + 'edge: { sourcename: "x.c:c" targetname: "step" }')
    with pytest.raises(CodegenError, match="recursive"):
        worst_path(frames, calls, "step")
    with pytest.raises(CodegenError, match="not a function"):
        worst_path(frames, calls, "missing")


def _su_frames(source, c_compiler, tmp_path) -> dict[str, int]:
    """Frames from GCC's own ``.su`` file (``file:line:col:name  bytes  kind``)."""
    obj = tmp_path / "w.o"
    cmd = [c_compiler, *CFLAGS, "-fstack-usage", f"-I{source.parent}", "-c", str(source)]
    subprocess.run([*cmd, "-o", str(obj)], check=True, capture_output=True)
    out = {}
    for line in (tmp_path / "w.su").read_text().splitlines():
        where, size, _ = line.split("\t")
        out[where.rsplit(":", 1)[-1]] = int(size)
    return out


@pytest.mark.parametrize("variant", sorted(CDMPC_VARIANT_KW))
def test_constrained_step_fits_8_kB(variant, generated_variant, c_compiler, tmp_path):
    """pave_cdmpc_step's deepest path (qrqp included) stays within 8 kB; the frames are
    GCC's ``.su`` values, and the header states exactly the measured number."""
    res = generated_variant(variant)
    module = res.controller.module
    use = measure_stack(module.source, "pave_cdmpc_step", cc=c_compiler)
    assert use.bytes <= STACK_BUDGET, (use.bytes, use.path)
    su = _su_frames(module.source, c_compiler, tmp_path)
    assert use.path[0] == "pave_cdmpc_step" and len(use.path) >= 2  # the solvers are calls
    path = [re.sub(r"\.\d+", "", f) for f in use.path]  # .su drops the clone numbers
    assert all(f in su for f in path), (path, sorted(su))  # no library call on the path
    assert use.bytes == sum(su[f] for f in path)
    header = module.header.read_text()
    stated = re.search(r"Worst-case stack of pave_cdmpc_step: (\d+) bytes", header)
    assert stated is not None and int(stated.group(1)) == use.bytes
