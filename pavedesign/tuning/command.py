"""``pavedesign tune dmpc|dmpc_constrained|mrac|pid --trials N [--storage URL] [--study NAME]
[--jobs K] [--observer]``: the arguments and the command (thin: it calls :func:`run_study` and
:func:`~pavedesign.tuning.outputs.write_outputs`).

``--trials N`` is the study's total target of complete trials, shared by every command
that joins the study (on this machine or others): the same command started on several
machines, or started again after a kill, runs only what is missing.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from typing import Any

from ..argtypes import (
    nonempty_name,
    nonnegative_float,
    nonnegative_int,
    positive_int,
    run_duration_s,
    trial_count,
)
from ..errors import PavedesignError, SettingsError
from .config import (
    CONTROLLERS,
    DEFAULT_GRACE_S,
    DEFAULT_HEARTBEAT_S,
    DEFAULT_STORAGE,
    OBJECTIVES,
    ROBUST,
    SAMPLERS,
    SCENARIOS,
    StudyConfig,
    space_class,
)

__all__ = ["add_tune_arguments", "tune_command"]


#: The options of the run (not stored with the study), then those of its output.
_RUN_OPTIONS: dict[str, dict[str, Any]] = {
    "--trials": dict(type=trial_count, default=None, help="the study's total target of "
        "complete trials, shared by every worker that joins it (on any machine): a command "
        "that finds it reached runs nothing, a larger N extends the study to N (required, "
        "except for a grid sweep, whose default is the grid size, and for --resume)"),
    "--storage": dict(default=DEFAULT_STORAGE, help="SQLAlchemy URL of the study storage; to "
        "share it between machines, postgresql+psycopg://user:pw@host/db (pip install "
        "'pavedesign[postgres]')"),
    "--study": dict(type=nonempty_name, default=None, help="study name (default: the "
        "controller's name)"),
    "--jobs": dict(type=positive_int, default=1, help="worker processes on this machine (at most "
        "its CPU count), each running Optuna's optimize on the storage until the study holds "
        "--trials complete trials; they stop with the command (Ctrl-C, SIGTERM, a killed parent)"),
    "--resume": dict(action="store_true", help="run with the settings stored with the study up "
        "to its stored target (the largest --trials so far); re-running the same command does "
        "the same with its own settings. A killed worker's trial is retried either way"),
    "--heartbeat-interval": dict(type=positive_int, default=DEFAULT_HEARTBEAT_S, metavar="S",
        help="seconds between two heartbeats of a running trial (Optuna's RDBStorage)"),
    "--grace-period": dict(type=positive_int, default=DEFAULT_GRACE_S, metavar="S", help="seconds "
        "without heartbeat after which a trial counts as killed: any worker fails it and "
        "retries its parameters"),
}  # fmt: skip
_OUTPUT_OPTIONS: dict[str, dict[str, Any]] = {
    "--out": dict(default=None, help="directory of trials.csv and the figures (default: "
        "tuning_<study>)"),
    "--map-points": dict(type=nonnegative_int, default=7, help="mrac: grid points per axis of "
        "the stable-region map (0: none)"),
    "--no-progress": dict(action="store_true", help="no progress bar"),
    "--json": dict(action="store_true", help="print the summary as JSON"),
}  # fmt: skip

#: The options that set a :class:`StudyConfig` field (``dest``, documented there), whose
#: default is the field's own; ``--space`` changes the search space.
_CONFIG_OPTIONS: dict[str, dict[str, Any]] = {
    "--objectives": dict(dest="objectives", help="comma-separated objectives to minimise, from "
        f"{list(OBJECTIVES)}"),
    "--sampler": dict(dest="sampler", choices=list(SAMPLERS), help="tpe and nsga2 handle the "
        "constraints; grid sweeps the space"),
    "--grid-points": dict(dest="grid_points", type=positive_int, help="values per range of a "
        "grid sweep"),
    "--space": dict(action="append", default=[], metavar="NAME=SPEC", help="change the search "
        "space: NAME=low:high[:log], NAME=low:high:step (integers), NAME=v1,v2,... or "
        "NAME=value (fixed); repeatable"),
    "--scenario": dict(dest="scenario", choices=list(SCENARIOS), help="evaluation scenario "
        "(step: the paper's 0.5 t -> 4 t step)"),
    "--duration": dict(dest="duration_s", type=run_duration_s, metavar="S", help="run length "
        "in s (default: the scenario's own)"),
    "--plants": dict(dest="n_plants", type=positive_int, metavar="K", help="evaluate every "
        "trial on K plants: the nominal one and K - 1 seeded Monte Carlo plants with each "
        "Table I parameter perturbed by up to +-SPREAD (the same plants for every trial); the "
        "objectives are aggregated over them as --robust says, the constraints must hold on "
        "every plant"),
    "--robust": dict(dest="robust", choices=list(ROBUST), help="objectives optimised over the "
        "--plants: their mean, or the worst plant's (largest) value; either way a trial is "
        "feasible only if every plant meets the constraints"),
    "--spread": dict(dest="rel_spread", type=nonnegative_float, metavar="SPREAD",
        help="relative perturbation of Table I for the extra plants"),
    "--plant-seed": dict(dest="plant_seed", type=nonnegative_int, help="seed of the perturbed "
        "plants"),
    "--observer": dict(dest="observer", action="store_true", help="dmpc, dmpc_constrained: tune "
        "the load-only output-feedback DMPC (a Kalman filter on the load): the space "
        "gains process_noise, the filter's process-noise variance q in V^2 (log-uniform by "
        "default), and every run has the default transducer noise, seeded with --plant-seed "
        "(the same for every trial); dmpc_constrained then runs the Python loop (the compiled "
        "loop is full-state only)"),
    "--seed": dict(dest="seed", type=nonnegative_int, help="sampler seed"),
}  # fmt: skip
_FIELDS = {f.name: f for f in dataclasses.fields(StudyConfig)}


def add_tune_arguments(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pavedesign tune`` to a (sub)parser; the study settings take
    the defaults of their :class:`StudyConfig` fields."""
    p.add_argument("controller", choices=list(CONTROLLERS), help="controller to tune")
    for flag, keywords in _RUN_OPTIONS.items():
        p.add_argument(flag, **keywords)
    group = p.add_argument_group("study settings (stored with the study, StudyConfig's fields)")
    for flag, keywords in _CONFIG_OPTIONS.items():
        if "dest" in keywords and keywords.get("action") != "store_true":
            default = _FIELDS[keywords["dest"]].default
            text = ",".join(default) if isinstance(default, tuple) else default  # objectives
            keywords = {"default": text, **keywords}
        group.add_argument(flag, **keywords)
    for flag, keywords in _OUTPUT_OPTIONS.items():
        p.add_argument(flag, **keywords)


def _overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        if not sep or not name.strip() or not spec.strip():
            raise SettingsError(f"--space {item!r}: write NAME=SPEC, e.g. --space r_w=0.01:10:log")
        out[name.strip()] = spec.strip()
    return out


def config_from_args(args: argparse.Namespace) -> StudyConfig:
    """The :class:`StudyConfig` of the command line (the stored one with ``--resume``)."""
    from .study import load_config, make_storage

    if args.resume:
        config = load_config(make_storage(args.storage), args.study or args.controller)
        if config.controller != args.controller:
            raise SettingsError(
                f"study {args.study or args.controller!r} tunes {config.controller!r}, not "
                f"{args.controller!r}"
            )
        return config
    fields = {k["dest"]: getattr(args, k["dest"]) for k in _CONFIG_OPTIONS.values() if "dest" in k}
    fields["objectives"] = tuple(o.strip() for o in args.objectives.split(",") if o.strip())
    space = space_class(args.controller, args.observer)().with_overrides(_overrides(args.space))
    return StudyConfig(args.controller, space, **fields)


class _NothingToRunError(Exception):
    """The study already holds its target: the command ends at once, writing nothing."""

    def __init__(self, result: Any) -> None:
        super().__init__("nothing to run")
        self.result = result


def _json_summary(result: Any, **more: Any) -> str:
    """The run as one JSON object (``--json``); non-finite floats as ``null``."""
    import json

    from .study import masked_url

    fields = {"study": result.study.study_name, "storage": masked_url(result.storage),
              "trials_run": result.ran, "trials_done": result.n_done, "target": result.target,
              "reached_before": result.reached_before, **more}  # fmt: skip
    return json.dumps(fields, indent=2, default=str)


def _interrupted(e: Any) -> int:
    """Report a study stopped by SIGINT or SIGTERM: its summary so far and one line."""
    from .results import format_summary
    from .study import count_done, stored_target

    if e.study is not None:
        with contextlib.suppress(PavedesignError):  # a study without pavedesign's settings
            print(format_summary(e.study))
        done = f"{count_done(e.study)} of {stored_target(e.study)} trials done; "
    else:
        done = ""
    print(f"pavedesign tune: interrupted by {e.signal}: {done}the running trials were marked "
          "FAIL; run the same command again to continue", file=sys.stderr)  # fmt: skip
    return int(e.exit_code)


def tune_command(args: argparse.Namespace) -> int:
    """Run ``pavedesign tune``; print the summary and the files written.

    The output directory is checked before the study starts, and removed again (when this
    command created it) if the study fails.  When the study already holds its target, the
    command prints one line saying so and writes nothing (exit 0).
    """
    from ..outdir import output_dir
    from .outputs import write_outputs
    from .results import count_text, format_summary, summary_rows
    from .study import StudyInterrupted, run_study

    config = config_from_args(args)
    n_trials = args.trials
    if n_trials is None and not args.resume:
        if config.sampler != "grid":
            raise SettingsError(
                "--trials is missing: give --trials N, the study's total target (or --resume "
                "to run to the stored target)"
            )
        n_trials = config.search_space.grid_size(config.grid_points)
    out_arg = args.out or f"tuning_{args.study or config.controller}"
    try:
        with output_dir(out_arg, field="--out") as out:
            result = run_study(config, n_trials, storage=args.storage, study_name=args.study,
                               jobs=args.jobs, resume=args.resume, progress=not args.no_progress,
                               heartbeat_interval=args.heartbeat_interval,
                               grace_period=args.grace_period)  # fmt: skip
            if result.reached_before:  # leave no new, empty directory behind
                raise _NothingToRunError(result)
            files, skipped = write_outputs(result.study, out, map_points=args.map_points)
    except StudyInterrupted as e:
        return _interrupted(e)
    except _NothingToRunError as e:
        done = e.result
        print(
            _json_summary(done)
            if args.json
            else (
                f"study {done.study.study_name!r} already has {done.n_done} complete trials "
                f"(target {done.target}): nothing to run; give a larger --trials to extend it"
            )
        )
        return 0
    for key, why in skipped.items():
        print(f"no {key} figure: {why}", file=sys.stderr)
    if args.json:
        front = [{k: (None if isinstance(v, float) and v != v else v) for k, v in row.items()}
                 for row in summary_rows(result.study, 10)]  # fmt: skip
        print(
            _json_summary(
                result,
                n_plants=config.n_plants,
                robust=config.robust,
                retried=[list(p) for p in result.retried],
                count=count_text(result.study, result.target),
                elapsed_s=round(result.elapsed_s, 3),
                out=str(out),
                files={k: str(v) for k, v in files.items()},
                pareto_front=front,
            )
        )
        return 0
    for interrupted, retry in result.retried:
        print(f"trial {interrupted} was interrupted (its worker died); trial {retry} re-ran it")
    print(
        f"ran {result.ran} trials in {result.elapsed_s:.1f} s "
        f"({result.n_done} of {result.target} done"
        f"{'' if result.complete else '; the grid is exhausted'})"
    )
    print(format_summary(result.study))
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    return 0
