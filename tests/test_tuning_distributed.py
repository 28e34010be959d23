"""Tuning on a real PostgreSQL server by several workers, as on several machines.

The server is the throw-away one of tests/pg.py (the ``postgres`` fixture of conftest.py).
Every worker but one is the real command line, ``pavedesign tune ...`` in its own
process and working directory (a machine of its own); the one that is SIGKILLed in the
middle of a trial runs the same configuration (parsed from the same command line) through
the Python API with a test-only evaluator that sleeps 2 s after each evaluation, so that
the kill lands inside a trial whatever the speed of the evaluation.  The same kill against
SQLite: tests/test_tuning.py::test_killed_worker_resumes_without_losing_a_trial.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import optuna
from optuna.trial import TrialState
from pg import PG_BIN
from workers import (
    SLOW_EVALUATOR,
    assert_killed_trial_retried_once,
    assert_surplus_reported,
    kill_inside_a_trial,
)

from pavedesign.tuning.results import count_text
from pavedesign.tuning.study import make_storage

DOCS = Path(__file__).resolve().parent.parent / "docs" / "tuning.md"

# A fast constrained study: 12 s runs at dt = 0.1 s (120 steps, the QP every sample).
FAST = ("--duration", "12", "--space", "dt=0.1", "--space", "Np=40:120:20",
        "--heartbeat-interval", "1", "--grace-period", "3", "--no-progress",
        "--map-points", "0")  # fmt: skip
SEARCHED = {"a", "N", "Np", "r_w"}  # what a fully sampled trial has (dt, window fixed)

SLOW_WORKER = (
    SLOW_EVALUATOR
    + """
import sys
from pavedesign.cli import build_parser
from pavedesign.tuning import make_evaluator, run_study
from pavedesign.tuning.command import config_from_args

args = build_parser().parse_args(sys.argv[1:])  # the command line of the other workers
config = config_from_args(args)
run_study(config, args.trials, storage=args.storage, study_name=args.study, progress=False,
          evaluator=Slow(make_evaluator(config), 2.0),
          heartbeat_interval=args.heartbeat_interval, grace_period=args.grace_period)
"""
)


def tune(*args: str) -> list[str]:
    """``pavedesign tune ARGS`` as a command line (the module, in this interpreter)."""
    return [sys.executable, "-m", "pavedesign.cli", "tune", *args]


def machine(tmp_path: Path, name: str) -> Path:
    """A working directory of its own, as the command would have on another machine."""
    d = tmp_path / name
    d.mkdir()
    return d


def finish(proc: subprocess.Popen, timeout: float = 300) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def test_cli_workers_on_postgres_survive_a_kill_and_extend(postgres, tmp_path):
    url = postgres.createdb("pavedesign_kill")
    n, study_name = 8, "cdmpc"
    command = ["dmpc_constrained", "--trials", str(n), "--storage", url, "--study", study_name,
               *FAST]  # fmt: skip
    script = tmp_path / "slow_worker.py"
    script.write_text(textwrap.dedent(SLOW_WORKER), encoding="utf-8")
    popen = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    # three workers start at once: two command lines and the one to be killed
    a = subprocess.Popen(tune(*command), cwd=machine(tmp_path, "a"), **popen)
    b = subprocess.Popen(tune(*command), cwd=machine(tmp_path, "b"), **popen)
    k = subprocess.Popen([sys.executable, str(script), "tune", *command],
                         cwd=machine(tmp_path, "k"), **popen)  # fmt: skip
    storage = make_storage(url, heartbeat_interval=None)
    procs = [a, b, k]
    try:
        running = kill_inside_a_trial(k, script, storage, study_name)  # mid-trial
        assert running is not None, ("the slow worker never ran a trial", finish(k))
        killed = optuna.load_study(study_name=study_name, storage=storage).trials[running.number]
        assert killed.state == TrialState.RUNNING  # left running by the kill
        # a fourth worker joins with the same command once the killed trial's heartbeat is
        # older than the grace period (3 s; its last beat was before the kill): the first
        # trial started from then on, by any worker, fails it and runs its retry
        time.sleep(3.5)
        d = subprocess.Popen(tune(*command), cwd=machine(tmp_path, "d"), **popen)
        procs.append(d)
        results = {name: finish(p) for name, p in zip("abd", (a, b, d), strict=True)}
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    ran = {}
    for name, (code, out, err) in results.items():
        assert code == 0, (name, out, err)
        assert "Traceback" not in err
        # each worker either ran trials or found the target reached and said so at once
        m = re.search(rf"ran (\d+) trials in .* \((\d+) of {n} done\)", out)
        already = re.fullmatch(rf"study {study_name!r} already has (\d+) complete trials "
                               rf"\(target {n}\): nothing to run; give a larger --trials to "
                               r"extend it", out.strip())  # fmt: skip
        assert m or already, (name, out)
        ran[name] = int(m.group(1)) if m else 0
        assert n <= int((m or already).group(2 if m else 1)) <= n + 3  # 4 workers: n + 3
    study = optuna.load_study(study_name=study_name, storage=storage)
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    # the study's complete trials: n to n + 3 (four workers), each counted once, by the
    # worker that ran it ("ran N trials" is the worker's own count, the killed one's too)
    assert n <= len(complete) <= n + 3
    by_k = sum(t.user_attrs["worker"].endswith(f":{k.pid}") for t in complete)
    assert sum(ran.values()) + by_k == len(complete), (ran, by_k)
    assert_surplus_reported(study, n)
    workers = {t.user_attrs["worker"] for t in complete}
    assert len(workers) >= 2  # several processes shared the study
    first_count = count_text(study, n)
    retries = [t for t in study.trials if t.system_attrs.get("failed_trial") == running.number]
    print(  # the figures of the report (pytest -s)
        f"\npostgres kill test: {len(study.trials)} trials, "
        f"{len(complete)} complete ({first_count}), killed trial "
        f"{running.number}, retried by {[t.number for t in retries]}, "
        f"states {''.join(t.state.name[0] for t in study.trials)}, "
        f"workers {len(workers)}, trial seconds "
        f"{[round(t.duration.total_seconds(), 1) for t in study.trials if t.duration]}"
    )

    # the same command with a larger --trials extends the same study to the new total; the
    # killed trial's retry, if no worker ran it above, runs first (its heartbeat is stale)
    total = len(complete) + 3
    more = command.copy()
    more[more.index("--trials") + 1] = str(total)
    code, out, err = finish(subprocess.Popen(tune(*more), cwd=tmp_path / "a", **popen))
    assert code == 0, (out, err)
    assert "ran 3 trials" in out and f"({total} of {total} done)" in out
    study = optuna.load_study(study_name=study_name, storage=storage)
    assert study.user_attrs["target_trials"] == total
    assert_killed_trial_retried_once(study, running.number, total, workers=1)
    assert count_text(study) in out  # the summary's count line


def _recipe() -> str:
    """The several-machine recipe of docs/tuning.md (the bash block after its marker)."""
    text = DOCS.read_text(encoding="utf-8")
    m = re.search(r"<!-- recipe: several machines -->\s*```bash\n(.*?)```", text, re.S)
    assert m, "docs/tuning.md lost its several-machine recipe"
    return m.group(1)


def test_docs_recipe_for_several_machines_runs_as_written(postgres, tmp_path):
    """The recipe's commands, on one machine: the database host is the test server (its
    address and port replace DBHOST:5432), two "machines" run the tune command at once
    with --trials 3 instead of the recipe's 200, and the progress command lists them."""
    lines = [ln.strip() for ln in _recipe().splitlines()]
    commands = [ln for ln in lines if ln and not ln.startswith("#")]
    host = f"{postgres.host} -p {postgres.port}"
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(PG_BIN), str(Path(sys.executable).parent), env["PATH"]])
    env["PGPASSWORD"] = "ignored-by-the-trust-auth-of-the-test-server"

    def as_here(cmd: str) -> str:
        cmd = cmd.replace("-h DBHOST", f"-h {host}").replace(
            "DBHOST:5432", f"{postgres.host}:{postgres.port}"
        )
        return cmd.replace("pavedesign tune", f"{sys.executable} -m pavedesign.cli tune")

    setup = [c for c in commands if c.split()[0] in ("createuser", "createdb")]
    assert len(setup) == 2, commands
    for cmd in setup:  # on the database host, once
        res = subprocess.run(["bash", "-c", as_here(cmd)], env=env, capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        assert res.returncode == 0, (cmd, res.stderr)
    (install,) = [c for c in commands if c.startswith("pip install")]
    assert install == 'pip install "pavedesign[postgres]"'  # the extra of pyproject.toml
    (export,) = [c for c in commands if c.startswith("export ")]
    name, _, value = export[len("export ") :].partition("=")
    env[name] = as_here(value.strip('"'))
    (tune_line,) = [c for c in commands if c.startswith("pavedesign tune")]
    assert "--trials 200" in tune_line and f'"${name}"' in tune_line
    small = as_here(tune_line.replace("--trials 200", "--trials 3")) + " --no-progress"
    machines = [
        subprocess.Popen(["bash", "-c", small], cwd=machine(tmp_path, m), env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for m in ("m1", "m2")
    ]  # fmt: skip
    for p in machines:
        code, out, err = finish(p)
        assert code == 0, (out, err)
    (watch,) = [c for c in commands if c.startswith("optuna ")]
    res = subprocess.run(["bash", "-c", as_here(watch)], env=env, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    study_name = re.search(r"--study (\S+)", tune_line).group(1)
    study = optuna.load_study(study_name=study_name, storage=env[name])
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    assert 3 <= len(complete) <= 4  # two machines: the target, or one beyond it
    assert len(study.trials) == len(complete)  # nothing lost or left running
    assert res.stdout.count("COMPLETE") == len(complete), res.stdout  # a row per trial
    assert_surplus_reported(study, 3)


SECRET = "Pw-S3cret-42"  # the trust authentication of the test server accepts any password


def test_the_storage_password_is_never_printed(postgres, tmp_path):
    """A URL with a password: the --json summary, the study-mismatch message, the "no such
    study" message and a connection failure show it masked (``***``), never in clear."""
    url = postgres.createdb("pavedesign_secret")
    url = url.replace(f"://{postgres.user}@", f"://{postgres.user}:{SECRET}@")
    fast = ("--duration", "12", "--space", "dt=0.1", "--no-progress", "--map-points", "0")
    refused = f"postgresql+psycopg://tuner:{SECRET}@127.0.0.1:1/db"
    runs = {
        "json": tune("dmpc", "--storage", url, "--study", "s", "--trials", "1", "--json", *fast),
        "mismatch": tune("dmpc", "--storage", url, "--study", "s", "--trials", "2", "--sampler",
                         "random", *fast),
        "no such study": tune("dmpc", "--storage", url, "--study", "nosuch", "--resume", *fast),
        "refused": tune("dmpc", "--storage", refused, "--trials", "1", *fast),
    }  # fmt: skip
    out = {}
    for name, cmd in runs.items():
        res = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        out[name] = res
        assert SECRET not in res.stdout + res.stderr, (name, res.stdout, res.stderr)
        assert "Traceback" not in res.stderr, (name, res.stderr)
    assert out["json"].returncode == 0, out["json"].stderr
    assert json.loads(out["json"].stdout)["storage"] == url.replace(SECRET, "***")
    for name in ("mismatch", "no such study", "refused"):
        assert out[name].returncode == 2 and "***@" in out[name].stderr, (name, out[name].stderr)
    assert "Check the host, port, user and password" in out["refused"].stderr
