"""The docs state only what the code gives.

The docs are rendered from sources (``docs/src/*.md``, ``docs/src/README.md`` for the
README; ``python -m tools.render_docs``, checked by ``tests/test_docs_render.py``).  Every
number in the prose of a source is one of:

- a **named result**: a placeholder ``{{ NAME:SPEC }}`` that the renderer fills with the
  value of ``NAME`` from ``tools/doc_values.py`` (computed from the package), written with
  the format spec ``SPEC`` (``.2f``, ``.1e`` ...): the rendered number is the value rounded
  to the digits shown;
- a **benchmark figure**: inside ``<!-- benchmark: COMMAND -->`` ... ``<!-- /benchmark -->``,
  where ``COMMAND`` names a script of ``benchmarks/`` that exists (timings are measured, not
  computed, and vary with the machine; the test never asserts on them), or inside
  ``<!-- measured: COMMAND -->`` ... ``<!-- /measured -->`` for a figure measured by a shell
  command (the Quick start's install time), which the block states;
- on the **allow-list** below (:data:`ALLOWED`): code literals and fenced code, references
  (equation, figure, table, section numbers, ``Wang 2009``), versions, list numbering,
  settings written ``name = value`` (the inputs of what a sentence describes, not results),
  and a few given literals of the model checked against the code (:data:`GIVEN`).

Anything else in a source of :data:`STRICT` fails ``test_no_untied_number``.  The docs name
no issue numbers and no paths of one machine (``test_no_issue_numbers_nor_machine_paths``).
The computations behind the named results are cheap (a few designs, short simulations and
one second-order fit, about 15 s in all).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tools.render_docs import PLACEHOLDER, format_value, placeholders, sources

ROOT = Path(__file__).resolve().parents[1]
#: The sources of the docs (``docs/src/README.md`` is the README's).
DOCS = sources()
#: The sources where every number must be tied; the others have their placeholders checked.
STRICT = (
    "docs/src/dmpc.md",
    "docs/src/simulation.md",
    "docs/src/README.md",
    "docs/src/estimation.md",
    "docs/src/codegen.md",
    "docs/src/tuning.md",
    "docs/src/mrac.md",
)

NUMBER = re.compile(r"(?<![\w.])[-−+]?\d+(?:[  ]\d{3})*(?:\.\d+)?(?:e[-+−]?\d+)?j?(?![\w]|\.\d)")
BENCHMARK = re.compile(r"<!-- benchmark: (.+?) -->(.*?)<!-- /benchmark -->", re.S)
#: A figure measured by a shell command rather than a benchmark script (an install time).
MEASURED = re.compile(r"<!-- measured: (.+?) -->(.*?)<!-- /measured -->", re.S)

_NUM = r"\d+(?:\.\d+)*[a-z]?"
_REF_WORDS = (
    r"Eqs?\.|Figs?\.|Fig|Tables?|Sections?|ch\.|chapters?-?|[Nn]otebooks?|[Ss]tages?-?|"
    r"rule|[Tt]rials?|[Ff]indings?|[Ww]ang(?: \(?2009\)?,?)?"
    r"(?: Eq\.| Section| ch\.)?"
)
#: Allowed patterns (regex, reason); they are removed from the text before numbers are sought.
ALLOWED: tuple[tuple[str, str], ...] = (
    (r"```.*?```", "fenced code"),
    (r"`[^`]*`", "code literal"),
    (r"<!--.*?-->", "comment (benchmark blocks are handled first)"),
    (r"\]\([^)]*\)", "link target"),
    (
        rf"(?:{_REF_WORDS})\s*(?:{_NUM}|[IVX]+(?:\.[A-Z])?)"
        rf"(?:\s*(?:[-–,]|and|to|or)\s*(?:{_NUM}|[IVX]+))*",
        "reference to an equation, figure, table, section, chapter or trial",
    ),
    (r"\b(?:19|20)\d\d\b(?=\)|,|;| ch| Section| Eq)", "year of a reference"),
    (r"\b[\w-]+/[\w-]+#\d+\b", "reference to an issue of another project (owner/repo#N)"),
    (
        r"\b(?:osqp|qpsolvers|DAQP|numpy|scipy|casadi|CasADi|optuna|Optuna|Python|PostgreSQL|"
        r"psycopg version|gcc|GCC)"
        r" \d+(?:\.\d+)*\b",
        "version of a tool",
    ),
    (r"(?<![\w.])1/s\b", "unit 1/s"),
    (r"\bx86-64\b", "name of the architecture"),
    (r"\^\d+", "exponent of a unit or a power (m^3, a^2)"),
    (r"(?m)^\s*\d+\.\s", "list numbering"),
    (
        r"\b(?:dt|r_w|a|N|Np|Nc|window|y_window|seed|n|runs|max_iter|gamma_\d|t_s|rho|"
        r"exact_tol|eps_abs|eps_rel|eps_refine|scaling|alpha|y_max|polish_refine_iter|"
        r"check_termination|Tf|Tt|s|b|k|i|m|η|ρ|margin|penalty)\s*(?:=|<=|>=|<|>)\s*[-−]?\d[\w.+-]*",
        "setting written name = value: an input of what the sentence describes",
    ),
)
#: Literals of the model and the metrics that the prose uses as given, each checked here
#: against the code (test_given_literals_are_the_codes).
GIVEN: tuple[tuple[str, str], ...] = (
    (r"0\s*[-–]\s*24 V", "valve range 0-24 V (Plant.valve_range)"),
    (r"(?<![\d.])2 %(?= band| settling|\)|\s+of\s)", "settling band SETTLING_BAND = 0.02"),
    (r"(?<![\d.])(?:0|24) V\b", "a limit of the valve range (Plant.valve_range)"),
    (r"0\.5 t\s*(?:->|→)\s*4 t", "the paper's step 0.5 t -> 4 t (step_scenario defaults)"),
)


def _blank(text: str, pattern: str, flags: int = re.S) -> str:
    """``text`` with every match of ``pattern`` replaced by spaces (line numbers kept)."""
    return re.sub(pattern, lambda m: re.sub(r"[^\n]", " ", m[0]), text, flags=flags)


def untied_numbers(text: str) -> list[tuple[int, str, str]]:
    """``(line, number, context)`` of every number not tied, benchmarked or allowed."""
    text = _blank(text, PLACEHOLDER.pattern)
    text = _blank(text, BENCHMARK.pattern)
    text = _blank(text, MEASURED.pattern)
    for pattern, _ in ALLOWED + GIVEN:
        text = _blank(text, pattern)
    out = []
    for m in NUMBER.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        ctx = text[max(0, m.start() - 40) : m.end() + 25].replace("\n", " ")
        out.append((line, m[0], re.sub(r"\s+", " ", ctx).strip()))
    return out


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_placeholders_are_named_results(path):
    """Every ``{{ NAME:SPEC }}`` names a finite named result and a valid format spec."""
    from tools.doc_values import named_value

    wrong = []
    for line, name, spec in placeholders(path.read_text(encoding="utf-8")):
        try:
            format_value(name, named_value(name), spec)
        except (KeyError, ValueError) as e:
            wrong.append(f"line {line}: {e}")
    assert wrong == [], f"{_rel(path)} has placeholders the renderer cannot fill: {wrong}"


@pytest.mark.parametrize("path", [ROOT / f for f in STRICT], ids=_rel)
def test_no_untied_number(path):
    """No number of a STRICT source stands outside a placeholder, a benchmark block or ALLOWED."""
    found = untied_numbers(path.read_text(encoding="utf-8"))
    assert found == [], (
        f"{_rel(path)}: numbers not tied to a named result of tools/doc_values.py "
        f"(write {{{{ NAME:.2f }}}}), nor in a benchmark block, nor allowed: "
        + "; ".join(f"line {n}: {num} ({ctx})" for n, num, ctx in found)
    )


#: What a doc must not say: an issue number (the history is in benchmarks/results.md and
#: the issue tracker) or a path of one machine.
NOT_IN_DOCS = (
    (r"\bissues?\s*#?\d+", "issue number"),
    (r"(?<![\w/])#\d+\b", "issue or pull-request number of this project"),
    (r"/work/|/home/|/root/|/tmp/|\.venv|\bvenv/", "path of one machine"),
)


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_no_issue_numbers_nor_machine_paths(path):
    text = path.read_text(encoding="utf-8")
    found = [
        f"line {text.count(chr(10), 0, m.start()) + 1}: {m[0]!r} ({why})"
        for pattern, why in NOT_IN_DOCS
        for m in re.finditer(pattern, text, re.I)
    ]
    assert found == [], f"{_rel(path)}: {found}"


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_benchmark_blocks_name_an_existing_script(path):
    """A benchmark block names the command that measures its figures."""
    for m in BENCHMARK.finditer(path.read_text()):
        scripts = re.findall(r"benchmarks/[\w/]+\.py", m[1])
        assert scripts, f"{_rel(path)}: benchmark block without a benchmarks/*.py command: {m[1]}"
        for s in scripts:
            assert (ROOT / s).is_file(), f"{_rel(path)}: {s} does not exist"


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_measured_blocks_state_their_command(path):
    """A measured block states the shell command that measured its figures."""
    for m in MEASURED.finditer(path.read_text(encoding="utf-8")):
        assert re.search(r"[a-z]{2,} ", m[1]), f"{_rel(path)}: measured block without a command"


def test_every_group_of_named_results_is_quoted():
    """The registry holds only what the docs quote: every group has a quoted value."""
    from tools.doc_values import GROUPS

    quoted = {name for p in DOCS for _, name, _ in placeholders(p.read_text(encoding="utf-8"))}
    unused = [g for g in GROUPS if not any(q.startswith(g + ".") for q in quoted)]
    assert unused == []


def test_given_literals_are_the_codes():
    """The GIVEN literals of the prose equal the code's constants."""
    import inspect

    import pavedesign
    from pavedesign.metrics import SETTLING_BAND
    from pavedesign.scenarios import step_scenario

    plant = pavedesign.load_model()
    assert tuple(plant.valve_range) == (0.0, 24.0)
    assert SETTLING_BAND == 0.02
    sig = inspect.signature(step_scenario).parameters
    assert (sig["r0"].default, sig["r1"].default) == (0.5, 4.0)


def test_the_rules_catch_an_untied_number():
    """The extraction on a sample: what it refuses and what it lets through."""
    sample = (
        "The loop settles in 1.98 s (Eq. 40, Table II, Wang 2009, osqp 1.1.3);\n"
        "with dt = 0.1 s and `K = 0.655`, {{ x.y:.2f }} %, 0-24 V.\n"
        "<!-- benchmark: python benchmarks/bench_x.py -->58.6 µs<!-- /benchmark -->\n"
        "<!-- measured: time pip install . -->1 min<!-- /measured -->\n"
        "as issue 4 said\n"
    )
    assert [(n, num) for n, num, _ in untied_numbers(sample)] == [(1, "1.98"), (5, "4")]
    assert placeholders(sample) == [(2, "x.y", ".2f")]
