"""pavedesign against its peers, side by side in one run (issue 9).

Usage::

    python benchmarks/run.py [--quick] [--output benchmarks/results.md]
                             [--plot benchmarks/scale.png] [--task N]

Writes a markdown table (task, pavedesign, peer, ratio, answer check, problem size,
versions, goal) to ``--output`` and prints it.  ``--task N`` reruns task N alone and
replaces only that task's rows and goals in the existing ``--output`` (the other tasks'
figures stay as they were measured; a line under the header says when task N was
rerun).  Tasks:

1. gain design: Laguerre DMPC (N = 5, Np = 120) vs classical DMPC (Nc = Np = 120);
2. constrained step: ConstrainedDMPC vs the same QP solved cold by qpsolvers (DAQP,
   OSQP), a cvxpy formulation of the classical constrained DMPC, do-mpc's MPC and
   python-control's optimal module, each on the same problem (see
   ``benchmarks/peers/constrained.py``), first inputs compared;
3. closed-loop simulation of 600 steps: the vectorised simulator vs scipy.signal.dlsim
   and control.forced_response in a Python loop (runs per second);
4. the generated C step vs the Python step (when the codegen package provides it);
5. scale: the figures of 1 and 2 against Np (60, 120, 240, 480) and N (3, 5, 10, 20),
   a table and a log-log plot;
6. constrained DMPC closed-loop runs per second: the compiled C loop of
   ``pavedesign.sim.compiled`` vs the per-sample Python loop
   (``bench_constrained_runs.py``, issue 16);
7. controller steps at the speed of the solvers: ``DMPCController.step`` and
   ``ConstrainedDMPC.step`` (OSQP, ``backend="daqp"``) against a cold ``daqp.solve``
   of the same QPs, with issue 14's targets (``bench_step_speed.py``).

``--quick`` uses reduced sizes (under a minute).  Peers are the optional ``bench``
extra (``pip install 'pavedesign[bench]'``); a missing peer gives a row that says so.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import re
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

# One BLAS thread: the machine is shared, and a multithreaded BLAS on two busy cores
# turns small dense products into noise; every library below then runs single-threaded.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

HERE = Path(__file__).resolve().parent
for _dir in (HERE, HERE.parent):  # the sibling scripts, and the checkout's tools/
    if str(_dir) not in sys.path:
        sys.path.insert(0, str(_dir))

import numpy as np  # noqa: E402
import suite  # noqa: E402
from suite import Config, Row, ScalePoint, fmt_time  # noqa: E402

import pavedesign  # noqa: E402

__all__ = ["main", "render", "rerun_task", "run", "splice_task"]

COLUMNS = (
    "task",
    "case",
    "pavedesign",
    "peer",
    "ratio",
    "ratio, active steps",
    "answer check",
    "problem size",
    "versions",
    "goal",
)


def _ratio(r: float | None, missing: bool, agree: bool | None) -> str:
    if missing:
        return "n/a (peer missing)"
    if r is None:
        return "void (answers differ)" if agree is False else "n/a"
    return f"{r:,.3g}x"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(rows: Sequence[Row]) -> str:
    """The results as a markdown table."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        ra = "" if r.ratio_active is None else f"{r.ratio_active:,.3g}x"
        cells = (r.task, r.case, r.pavedesign, r.peer, _ratio(r.ratio, r.missing, r.agree),
                 ra, r.check, r.size, r.versions, r.goal)  # fmt: skip
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def scale_tables(points: Sequence[ScalePoint]) -> str:
    """Task 5 as two markdown tables (design time; constrained step time)."""
    if not points:
        return "(not run)"
    Ns = list(points[0].design_laguerre)
    head = ["Np"] + [f"design_dmpc N = {N}" for N in Ns] + ["classical Nc = Np"]
    lines = ["Design time (median):", "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]  # fmt: skip
    for p in points:
        cells = [str(p.Np)] + [fmt_time(p.design_laguerre[N]) for N in Ns]
        cells.append(fmt_time(p.design_classical))
        lines.append("| " + " | ".join(cells) + " |")
    head = (
        ["Np"]
        + [f"Laguerre N = {N} all / active" for N in Ns]
        + ["pulse N = Np all / active", "DAQP cold (pulse)", "do-mpc (pulse)",
           "worst abs(du) / tol"]
    )  # fmt: skip
    lines += ["", "Constrained step, median per step over samples 10-24 (all steps / steps "
              "with an active limit):", "", "| " + " | ".join(head) + " |",
              "|" + "---|" * len(head)]  # fmt: skip

    def opt(v: float | None) -> str:
        return "missing" if v is None else fmt_time(v)

    for p in points:
        cells = [str(p.Np)]
        cells += [f"{fmt_time(p.step_laguerre[N])} / {fmt_time(p.step_laguerre_active[N])}"
                  for N in Ns]  # fmt: skip
        cells += [f"{fmt_time(p.step_pulse)} / {fmt_time(p.step_pulse_active)}",
                  opt(p.daqp_pulse), opt(p.dompc_pulse), f"{p.max_err:.2g}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_scale(points: Sequence[ScalePoint], path: Path) -> Path | None:
    """Log-log figure of task 5 (design time and step time against Np)."""
    if not points:
        return None
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    Np = np.array([p.Np for p in points])
    Ns = list(points[0].design_laguerre)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for N in Ns:
        ax1.loglog(Np, [p.design_laguerre[N] for p in points], "o-", label=f"Laguerre N = {N}")
    ax1.loglog(Np, [p.design_classical for p in points], "s--k", label="classical Nc = Np")
    ax1.set(xlabel="prediction horizon Np", ylabel="design time (s, median)",
            title="Gain design")  # fmt: skip
    for N in Ns:
        vals = np.array([p.step_laguerre_active[N] for p in points])
        if np.all(np.isnan(vals)):  # the limits never bind with this N: all-steps median
            ax2.loglog(
                Np,
                [p.step_laguerre[N] for p in points],
                "o:",
                label=f"pavedesign Laguerre N = {N} (limits never bind; all steps)",
            )
        else:
            ax2.loglog(Np, vals, "o-", label=f"pavedesign Laguerre N = {N} (active steps)")
    ax2.loglog(Np, [p.step_pulse_active for p in points], "s-k",
               label="pavedesign pulse N = Np (active steps)")  # fmt: skip
    for attr, style, label in (("daqp_pulse", "^--", "qpsolvers DAQP cold (pulse)"),
                               ("dompc_pulse", "v--", "do-mpc IPOPT (pulse)")):  # fmt: skip
        vals = [getattr(p, attr) for p in points]
        if all(v is not None for v in vals):
            ax2.loglog(Np, vals, style, label=label)
    ax2.set(xlabel="prediction horizon Np", ylabel="time per step (s, median)",
            title="Constrained step (dt = 0.01 s, 0-24 V)")  # fmt: skip
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_xticks(Np, [str(v) for v in Np])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _verdict(r: Row, need: float, strict: bool) -> str:
    """``met (...)`` / ``MISSED (...)`` for one peer row against a speed-up ``need``."""

    def ok(x: float) -> bool:
        return x > need if strict else x >= need

    n, na = r.data.get("n", 0), r.data.get("n_active", 0)
    parts = [f"over the {n} samples of the step response {'met' if ok(r.ratio) else 'MISSED'} "
             f"({r.ratio:,.3g}x)"]  # fmt: skip
    act, alt_act = r.ratio_active, r.data.get("ratio_alt_active")
    if act is not None:
        text = (f"on the {na} samples where a limit binds {'met' if ok(act) else 'MISSED'} "
                f"({act:,.3g}x) with the default OSQP back end")  # fmt: skip
        if alt_act is not None:
            text += (f", {'met' if ok(alt_act) else 'MISSED'} ({alt_act:,.3g}x) with "
                     "backend='qpsolvers:daqp'")  # fmt: skip
        parts.append(text)
    return "; ".join(parts)


def goals(rows: Sequence[Row]) -> list[str]:
    """The issue's goals, each with met / MISSED and the ratios behind it."""

    def find(pred) -> list[Row]:
        return [r for r in rows if pred(r)]

    out = []
    for key, peer, need in (("do-mpc", "do-mpc", 100.0), ("control", "python-control", 100.0)):
        for r in find(lambda r, key=key: r.task.startswith("2") and r.peer_key == key):
            head = f"constrained step >= {need:g}x faster than {peer} (case {r.case[0]}): "
            if r.missing or r.ratio is None:
                out.append(head + f"not measured ({r.peer})")
            else:
                out.append(head + _verdict(r, need, strict=False))
    for r in find(lambda r: r.task.startswith("2") and r.peer_key == "qpsolvers"):
        head = f"constrained step faster than {r.peer.split(':')[0]} (case {r.case[0]}): "
        if r.missing or r.ratio is None:
            out.append(head + f"not measured ({r.peer})")
        else:
            out.append(head + _verdict(r, 1.0, strict=True))
    for r in find(lambda r: r.task.startswith("3") and r.peer_key == "scipy"):
        if r.missing or r.ratio is None:
            out.append(f"simulation >= 10x faster than a dlsim loop: not measured ({r.peer})")
        else:
            out.append(f"simulation >= 10x faster than a dlsim loop: "
                       f"{'met' if r.ratio >= 10 else 'MISSED'} ({r.ratio:,.3g}x)")  # fmt: skip
    for r in find(lambda r: r.task.startswith("7") and r.goal):
        out.append(f"{r.case} (issue 14): {r.goal} ({r.pavedesign})")
    for r in find(lambda r: r.task.startswith("6")):
        head = "constrained 600-step runs >= 2,000 per second per process (compiled loop): "
        if r.missing:
            out.append(head + f"not measured ({r.peer})")
        else:
            out.append(head + f"{r.goal.split(': ', 1)[1]}; {r.pavedesign}, against {r.peer}")
    return out


EQUIVALENCE = """\
How the problems were made the same (a ratio is shown only when the answers agree):

- Task 1: the two designs are different parameterisations on purpose (5 Laguerre
  coefficients vs 120 pulses); that both are the same DMPC is checked by the Laguerre
  design with a = 0, N = Nc = 120, whose gain equals the classical one.
- Task 2, every peer: the plant's exact ZOH model at dt = 0.01 s (the CasADi plant of
  Eq. 6 is affine, so the ZOH model is exact), the cost
  J = sum_{m=1..Np} (y(k+m) - r)^2 + r_w sum (increments)^2 with r_w = 1e-3, the valve
  limits 0 <= u(k+i) <= 24 V, the reference held over the horizon, the state
  x(k) = [x_m(k) - x_m(k-1); y(k) - r(k)] and u(k-1) of pavedesign's closed loop at
  each sample.  The peers re-solve at the states of pavedesign's run and their first
  input u(k) is compared with pavedesign's.
- Case A (the paper's Laguerre parameterisation): only the identical QP can be
  compared - qpsolvers solves the controller's own QP (its P, A; q, l, u rebuilt
  from the state each sample), cold.
- Case B: with a = 0 and N = Np the Laguerre functions are the unit pulses, so
  pavedesign's QP is Wang's classical constrained DMPC with Nc = Np, window Np.  cvxpy
  states it as ||F x + Phi dU||^2 + r_w ||dU||^2 with u(k-1) + cumsum(dU) in the
  limits (F, Phi from pavedesign.dmpc.classical_dmpc; parameters for x and u(k-1)).
  do-mpc and python-control get the 7-state discrete model [dx_m (scaled); e; u_last]
  with input u: do-mpc lterm = mterm = e^2 (its k = 0 term is a constant), rterm r_w
  on u_k - u_{k-1} with u_{-1} = u(k-1), bounds on u over n_horizon = Np stages, IPOPT
  tol 1e-10; python-control Np + 1 time points, stage and terminal cost
  e^2 + r_w (u - u_last)^2 (the terminal input term pins the extra last input and
  changes nothing), input range constraints, SLSQP ftol 1e-12, warm started with the
  shifted previous solution.  No residual difference in the formulation; what remains
  is each solver's tolerance: the tol column is the peer's tolerance plus 1e-5 V for
  pavedesign's own OSQP answer (certified by its KKT residuals, docs/dmpc.md).
- pavedesign skips the solver when the unconstrained optimum is admissible (it then is
  the QP's optimum); the peers always solve.  Hence two ratios: over all samples of the
  step response, and over the samples where a limit binds (the solver runs).
- Task 3: the batch simulator runs the clamped incremental law; no run touched the
  clamp (counted), so each run is the linear closed loop that dlsim / forced_response
  simulate from xi = [x; x(k-1); u(k-1)] with inputs [r; 1].
- Timings: wall clock, garbage collector off while timing, median and p99 over the
  timed samples; the machine is shared (2 cores), so p99 carries other processes' noise.
"""


def render(rows: Sequence[Row], points: Sequence[ScalePoint], *, quick: bool, duration: float,
           plot: Path | None, notes: Sequence[str] = ()) -> str:  # fmt: skip
    """The whole ``results.md``."""
    mode = "--quick (reduced sizes)" if quick else "full"
    when = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    head = [
        "# pavedesign against peers (issue 9)",
        "",
        f"Generated by `python benchmarks/run.py{' --quick' if quick else ''}` ({mode}) on "
        f"{when}; {platform.platform()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, pavedesign {pavedesign.__version__}.",
        f"**Duration of this run: {duration:.1f} s.**",
        "",
        f"BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS', 'default')} (set by run.py).",
        "",
        "Ratio = peer time / pavedesign time (> 1: pavedesign faster); in task 3 the ratio "
        "of runs per second.  'active steps': only the samples where a limit was binding "
        "(pavedesign's solver was called).",
        "",
        table(rows),
        "",
        "## Goals",
        "",
        *[f"- {g}" for g in goals(rows)],
        "",
        "## Scale (task 5)",
        "",
        scale_tables(points),
        "",
    ]
    if plot is not None:
        head += [f"![scale]({plot.name})", ""]
    head += ["## Method", "", EQUIVALENCE]
    if notes:
        head += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    return "\n".join(head)


#: The tasks that give table rows, by number (task 5 is the scale section, not rows).
TASKS = {
    1: "task1_design",
    2: "task2_constrained",
    3: "task3_simulation",
    4: "task4_codegen",
    6: "task6_constrained_runs",
    7: "task7_step_speed",
}
#: How each task's lines in the Goals section begin or read (the texts of :func:`goals`).
GOAL_PATTERNS = {
    2: r"^- constrained step (?:>=|faster than)",
    3: r"^- simulation >= 10x",
    6: r"^- constrained 600-step runs",
    7: r"^- .* \(issue 14\): ",
}


def _task_of_row(line: str) -> int | None:
    """The task number of a line of the results table (``None`` for other lines)."""
    m = re.match(r"\| (\d+) ", line)
    return int(m[1]) if m else None


def splice_task(text: str, task: int, rows: Sequence[Row], *, note: str) -> str:
    """``text`` (a ``results.md``) with task ``task``'s table rows and goals replaced.

    The new rows take the place of the old ones (or follow the last row of a lower
    task); the goals of the task (:data:`GOAL_PATTERNS`) likewise in the Goals section;
    ``note`` replaces the previous rerun note of this task under the header.

    Raises
    ------
    ValueError
        When ``text`` has no results table or no Goals section.
    """
    lines = text.split("\n")
    head = next((i for i, ln in enumerate(lines) if ln.startswith("| task | case |")), None)
    if head is None or "## Goals" not in lines:
        raise ValueError("the file has no results table or Goals section; run all tasks first")
    body = table(rows).split("\n")[2:]  # without the header and the rule
    end = next(i for i in range(head + 2, len(lines)) if not lines[i].startswith("| "))
    keep = [ln for ln in lines[head + 2 : end] if _task_of_row(ln) != task]
    at = sum(1 for ln in keep if (_task_of_row(ln) or 0) < task)
    lines[head + 2 : end] = keep[:at] + body + keep[at:]
    g0 = lines.index("## Goals") + 2
    g1 = next((i for i in range(g0, len(lines)) if not lines[i].startswith("- ")), len(lines))
    pattern = GOAL_PATTERNS.get(task)
    goal_lines = lines[g0:g1]
    old = [j for j, ln in enumerate(goal_lines) if pattern and re.search(pattern, ln)]
    at = old[0] if old else len(goal_lines)  # where the task's goals were: kept before it
    kept = [ln for j, ln in enumerate(goal_lines) if j not in old]
    lines[g0:g1] = kept[:at] + [f"- {g}" for g in goals(rows)] + kept[at:]
    tag = f"**Task {task} rerun alone"
    lines = [ln for ln in lines if not ln.startswith(tag)]
    dur = next(i for i, ln in enumerate(lines) if ln.startswith("**Duration of this run"))
    lines.insert(dur + 1, f"{tag} {note}.**")
    return "\n".join(lines)


def rerun_task(task: int, *, quick: bool, output: Path, log=print) -> str:
    """Run task ``task`` alone and splice its rows into ``output`` (:func:`splice_task`).

    Raises
    ------
    SystemExit
        For a task without rows (5: the scale section), one this checkout lacks, or a
        missing ``output``.
    """
    if task not in TASKS:
        raise SystemExit(f"--task {task}: choose one of {sorted(TASKS)} (task 5 is the scale "
                         "section; rerun all tasks for it)")  # fmt: skip
    fn = getattr(suite, TASKS[task], None)
    if fn is None:
        raise SystemExit(f"--task {task}: {TASKS[task]} is not in this checkout")
    if not output.exists():
        raise SystemExit(f"--task {task}: {output} does not exist; run all tasks first")
    t0 = time.perf_counter()
    rows = fn(pavedesign.load_model(), Config(quick=quick))
    log(f"{fn.__name__}: {time.perf_counter() - t0:.1f} s")
    when = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    cmd = f"python benchmarks/run.py --task {task}{' --quick' if quick else ''}"
    note = f"by `{cmd}` on {when} ({time.perf_counter() - t0:.1f} s; load average {_load()})"
    return splice_task(output.read_text(encoding="utf-8"), task, rows, note=note)


def _load() -> str:
    """The 1-minute load average (``/proc/loadavg``), or ``n/a``."""
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except (OSError, IndexError):
        return "n/a"


def run(quick: bool = False, *, scale: bool = True, log=print) -> tuple[list[Row], list, list]:
    """Run the tasks; returns (rows, scale points, notes)."""
    cfg = Config(quick=quick)
    plant = pavedesign.load_model()
    rows: list[Row] = []
    notes: list[str] = []
    tasks = [suite.task1_design, suite.task2_constrained, suite.task3_simulation]
    task4 = getattr(suite, "task4_codegen", None)
    if task4 is not None:
        tasks.append(task4)
    else:
        notes.append("task 4 (generated C step) is not available in this checkout")
    tasks += [suite.task6_constrained_runs, suite.task7_step_speed]
    for task in tasks:
        t0 = time.perf_counter()
        rows += task(plant, cfg)
        log(f"{task.__name__}: {time.perf_counter() - t0:.1f} s")
    points = suite.task5_scale(plant, cfg, log) if scale else []
    return rows, points, notes


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="reduced sizes, under a minute")
    ap.add_argument("--output", type=Path, default=HERE / "results.md")
    ap.add_argument("--plot", type=Path, default=HERE / "scale.png")
    ap.add_argument("--task", type=int, help="rerun task N alone; replace its rows in --output")
    args = ap.parse_args(argv)
    if args.task is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            text = rerun_task(args.task, quick=args.quick, output=args.output,
                              log=lambda s: print(s, file=sys.stderr))  # fmt: skip
        args.output.write_text(text, encoding="utf-8")
        print(text)
        return 0
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # peers' import-time notices; not results
        rows, points, notes = run(args.quick, log=lambda s: print(s, file=sys.stderr))
        plot = plot_scale(points, args.plot)
    duration = time.perf_counter() - t0
    text = render(rows, points, quick=args.quick, duration=duration, plot=plot, notes=notes)
    args.output.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
