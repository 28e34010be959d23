"""The docs state only what the code gives (issue 19).

Every number quoted in the prose of ``docs/*.md`` and ``README.md`` is one of:

- a **named result**: written ``<!-- value: NAME -->1.03`` (the comment is invisible in the
  rendered page); ``tests/doc_values.py`` computes ``NAME`` from the package, and the test
  checks that the quoted text is the value correctly rounded to the digits it shows: for a
  quote with ``d`` decimals (mantissa decimals and exponent for ``1.2e-10``), ``|value -
  quote| <= 0.5 * 10**-d`` (relative 1e-9 slack for the binary representation);
- a **benchmark figure**: inside ``<!-- benchmark: COMMAND -->`` ... ``<!-- /benchmark -->``,
  where ``COMMAND`` names a script of ``benchmarks/`` that exists (timings are measured, not
  computed, and vary with the machine; the test never asserts on them);
- on the **allow-list** below (:data:`ALLOWED`): code literals and fenced code, references
  (equation, figure, table, section, issue numbers, ``Wang 2009``), versions, list numbering,
  settings written ``name = value`` (the inputs of what a sentence describes, not results),
  and a few given literals of the model checked against the code (:data:`GIVEN`).

Anything else in a file of :data:`STRICT` fails ``test_no_untied_number``.  Files not (yet)
in :data:`STRICT` still have every marker checked.  The computations behind the named
results are cheap (a few designs, short simulations and one second-order fit, about 15 s
in all).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
#: The files where every number must be tied; the others have their markers checked only.
STRICT = (
    "docs/dmpc.md",
    "docs/simulation.md",
    "README.md",
    "docs/estimation.md",
    "docs/codegen.md",
    "docs/tuning.md",
    "docs/mrac.md",
)

NUMBER = re.compile(r"(?<![\w.])[-−+]?\d+(?:[  ]\d{3})*(?:\.\d+)?(?:e[-+−]?\d+)?j?(?![\w]|\.\d)")
MARKER = re.compile(r"<!-- value: ([\w.\[\]-]+) -->\s*(" + NUMBER.pattern + ")")
BENCHMARK = re.compile(r"<!-- benchmark: (.+?) -->(.*?)<!-- /benchmark -->", re.S)

_NUM = r"\d+(?:\.\d+)*[a-z]?"
_REF_WORDS = (
    r"Eqs?\.|Figs?\.|Fig|Tables?|Sections?|ch\.|chapters?-?|issues?-?|[Nn]otebooks?|[Ss]tages?-?|"
    r"rule|[Tt]rials?|[Ff]indings?|[Ww]ang(?: \(?2009\)?,?)?"
    r"(?: Eq\.| Section| ch\.)?"
)
#: Allowed patterns (regex, reason); they are removed from the text before numbers are sought.
ALLOWED: tuple[tuple[str, str], ...] = (
    (r"```.*?```", "fenced code"),
    (r"`[^`]*`", "code literal"),
    (r"<!--.*?-->", "comment (markers are handled first)"),
    (r"\]\([^)]*\)", "link target"),
    (
        rf"(?:{_REF_WORDS})\s*(?:{_NUM}|[IVX]+(?:\.[A-Z])?)"
        rf"(?:\s*(?:[-–,]|and|to|or)\s*(?:{_NUM}|[IVX]+))*",
        "reference to an equation, figure, table, section, chapter, issue or trial",
    ),
    (r"\b(?:19|20)\d\d\b(?=\)|,|;| ch| Section| Eq)", "year of a reference"),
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


def parse_number(text: str) -> tuple[float, float]:
    """``(value, half unit of the last digit shown)`` of a quoted number."""
    t = text.replace("−", "-").removeprefix("+").replace(" ", "").replace(" ", "").removesuffix("j")
    mant, _, exp = t.partition("e")
    decimals = len(mant.partition(".")[2])
    e = int(exp) if exp else 0
    return float(t), 0.5 * 10.0 ** (e - decimals)


def markers(text: str) -> list[tuple[int, str, str]]:
    """``(line, name, quoted)`` of every value marker."""
    return [(text.count("\n", 0, m.start()) + 1, m[1], m[2]) for m in MARKER.finditer(text)]


def _blank(text: str, pattern: str, flags: int = re.S) -> str:
    """``text`` with every match of ``pattern`` replaced by spaces (line numbers kept)."""
    return re.sub(pattern, lambda m: re.sub(r"[^\n]", " ", m[0]), text, flags=flags)


def untied_numbers(text: str) -> list[tuple[int, str, str]]:
    """``(line, number, context)`` of every number not tied, benchmarked or allowed."""
    text = _blank(text, MARKER.pattern)
    text = _blank(text, BENCHMARK.pattern)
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


@pytest.fixture(scope="module")
def values():
    from doc_values import named_value

    return named_value


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_quoted_values_are_the_named_results(path, values):
    """Every ``<!-- value: NAME -->x`` quotes NAME rounded to the digits shown."""
    wrong = []
    for line, name, quoted in markers(path.read_text()):
        value = values(name)
        q, half = parse_number(quoted)
        if not (math.isfinite(value) and abs(value - q) <= half + 1e-9 * abs(value)):
            wrong.append(f"line {line}: {name} = {value!r}, quoted {quoted}")
    assert wrong == [], f"{_rel(path)} quotes numbers the code does not give: {wrong}"


@pytest.mark.parametrize("path", [ROOT / f for f in STRICT], ids=_rel)
def test_no_untied_number(path):
    """No number of a STRICT file stands outside a marker, a benchmark block or ALLOWED."""
    found = untied_numbers(path.read_text())
    assert found == [], (
        f"{_rel(path)}: numbers not tied to a named result of tests/doc_values.py "
        f"(write <!-- value: NAME -->x), nor in a benchmark block, nor allowed: "
        + "; ".join(f"line {n}: {num} ({ctx})" for n, num, ctx in found)
    )


@pytest.mark.parametrize("path", DOCS, ids=_rel)
def test_benchmark_blocks_name_an_existing_script(path):
    """A benchmark block names the command that measures its figures."""
    for m in BENCHMARK.finditer(path.read_text()):
        scripts = re.findall(r"benchmarks/[\w/]+\.py", m[1])
        assert scripts, f"{_rel(path)}: benchmark block without a benchmarks/*.py command: {m[1]}"
        for s in scripts:
            assert (ROOT / s).is_file(), f"{_rel(path)}: {s} does not exist"


def test_every_group_of_named_results_is_quoted():
    """The registry holds only what the docs quote: every group has a quoted value."""
    from doc_values import GROUPS

    quoted = {name for p in DOCS for _, name, _ in markers(p.read_text())}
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
        "The loop settles in 1.98 s (Eq. 40, Table II, issue 4, Wang 2009, osqp 1.1.3);\n"
        "with dt = 0.1 s and `K = 0.655`, <!-- value: x -->2.07 %, 0-24 V.\n"
        "<!-- benchmark: python benchmarks/bench_x.py -->58.6 µs<!-- /benchmark -->\n"
    )
    assert [(n, num) for n, num, _ in untied_numbers(sample)] == [(1, "1.98")]
    assert markers(sample) == [(2, "x", "2.07")]
    assert parse_number("1.2e-10") == (1.2e-10, pytest.approx(0.05e-10))
    assert parse_number("−14 528") == (-14528.0, 0.5)
