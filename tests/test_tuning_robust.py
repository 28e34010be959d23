"""Robust tuning (issue 16): ``--plants K`` Monte Carlo plants, ``--robust mean|worst``.

Every reference value is computed here independently: each plant of the set is built with
:func:`pavedesign.scenarios.perturbed_plants` and simulated on its own through the public
:func:`pavedesign.simulate.simulate` with the DMPC controller, and its IAE and TV taken
with :mod:`pavedesign.metrics`; the study's values must be their mean or their maximum.
"""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

from pavedesign.checks import check_choice
from pavedesign.cli import main
from pavedesign.dmpc import DMPCController, design_for_plant
from pavedesign.errors import SettingsError
from pavedesign.loop import Measurement
from pavedesign.metrics import iae, total_variation
from pavedesign.pid import PIDGains, max_sensitivity
from pavedesign.plant import load_model
from pavedesign.scenarios import perturbed_plants, step_scenario
from pavedesign.sim import simulate
from pavedesign.tuning import StudyConfig, make_evaluator

# Batch loop (pavedesign.sim.batch) against the per-sample loop of simulate(): the same
# arithmetic in another order, so the objectives agree to rounding; 1e-9 relative is the
# bound tests/test_tuning.py uses for the same comparison on the nominal plant.
REL = 1e-9

# Fast study: 15 s step runs at dt = 0.1 s (150 samples); r_w = 1 (Table II) keeps the
# command inside 0-24 V on every plant, so that simulate()'s clamp of the applied voltage
# never acts and the unclamped evaluation must equal it sample for sample.
DURATION_S = 15.0
CLI_SPACE = ["--space", "dt=0.1", "--space", "r_w=1.0", "--space", "a=0.3:0.7",
             "--space", "N=3:6", "--space", "Np=40:120:20"]  # fmt: skip


def _plant_set(k: int, spread: float = 0.1, seed: int = 0):
    nominal = load_model("apt_load_system")
    return [nominal, *perturbed_plants(nominal, k - 1, rel_spread=spread, seed=seed)]


def _per_plant(params: dict[str, float], plants) -> dict[str, np.ndarray]:
    """IAE, TV and the command of each plant, each simulated on its own."""
    design = design_for_plant(plants[0], **params)  # the design is made on the nominal plant
    scenario = step_scenario(duration_s=DURATION_S)
    out: dict[str, list] = {"iae": [], "tv": [], "u_min": [], "u_max": []}
    for p in plants:
        res = simulate(p, DMPCController(design), scenario)
        out["iae"].append(iae(res.t, res.y - res.r))
        out["tv"].append(total_variation(res.u))
        out["u_min"].append(float(res.u.min()))
        out["u_max"].append(float(res.u.max()))
    return {k: np.array(v) for k, v in out.items()}


def _tune(url: str, study: str, out, robust: str, *extra: str) -> int:
    return main(["tune", "dmpc", "--trials", "2", "--storage", url, "--study", study,
                 "--out", str(out), "--duration", str(DURATION_S), "--plants", "4",
                 "--robust", robust, *CLI_SPACE, "--no-progress", *extra])  # fmt: skip


def _rows(path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as f:
        return [r for r in csv.DictReader(f) if r["state"] == "COMPLETE"]


def test_robust_objectives_are_the_mean_or_the_worst_of_the_plants_one_by_one(tmp_path, capsys):
    """A small study through the CLI, once per aggregation: every trial's objectives equal
    the mean (--robust mean) or the maximum (--robust worst) of the four plants' objectives
    simulated separately; the CSV and the summary say which; a stored study refuses the
    other aggregation."""
    url = f"sqlite:///{tmp_path / 'robust.db'}"
    plants = _plant_set(4)
    assert _tune(url, "mean", tmp_path / "mean", "mean") == 0
    assert "objectives: mean of 4 plants" in capsys.readouterr().out
    assert _tune(url, "worst", tmp_path / "worst", "worst") == 0
    text = capsys.readouterr().out
    assert "objectives: worst of 4 plants (nominal + 3 with Table I +-10 %" in text
    assert "constraints: every plant" in text
    for robust, reduce in (("mean", np.mean), ("worst", np.max)):
        rows = _rows(tmp_path / robust / "trials.csv")
        assert len(rows) == 2
        for row in rows:
            assert (row["robust"], row["n_plants"]) == (robust, "4")
            params = {k[6:]: float(v) for k, v in row.items() if k.startswith("param_")}
            params["N"], params["Np"] = int(params["N"]), int(params["Np"])
            params.update(dt=0.1, r_w=1.0)
            ref = _per_plant(params, plants)
            # the precondition of an exact comparison: no plant's command leaves 0-24 V
            assert ref["u_min"].min() > 0.0 and ref["u_max"].max() < 24.0
            # the plants differ, so mean and worst are different numbers
            assert np.ptp(ref["iae"]) > 1e-3 * ref["iae"].max()
            for name in ("iae", "tv"):
                assert float(row[name]) == pytest.approx(reduce(ref[name]), rel=REL)
                # both aggregations are kept as figures whichever is optimised
                assert float(row[f"info_{name}_mean"]) == pytest.approx(ref[name].mean(), rel=REL)
                assert float(row[f"info_{name}_worst"]) == pytest.approx(ref[name].max(), rel=REL)
    # the study run with --robust mean refuses --robust worst, naming the field and the fix
    assert _tune(url, "mean", tmp_path / "again", "worst") == 2
    err = capsys.readouterr().err
    assert "robust: stored 'mean', now 'worst'" in err and "--study NAME" in err
    assert not (tmp_path / "again").exists()


def _unclamped_commands(design, plant, scenario) -> np.ndarray:
    """The DMPC's command on the exact ZOH model of ``plant``, the valve **not** clamped
    (the paper's law, Eq. 39, as the tuning evaluates it), by a per-sample loop of the
    controller's public ``reset``/``step``."""
    dt = float(design.dt)
    sd = plant.linearize("load_t").discretize(dt, warn=False)
    t = np.arange(int(round(scenario.duration_s / dt)) + 1) * dt
    r, d_dev = scenario.signals(t)
    d = plant.nominal_disturbance + d_dev
    u = float(np.clip(plant.voltage_for_load(float(r[0])), 0.0, 24.0))
    x = plant.steady_state(u)
    ctrl = DMPCController(design)
    ctrl.reset(Measurement(0.0, x, float(sd.C[0] @ x)), u)
    out = np.empty(t.size)
    for k in range(t.size):
        out[k] = u = float(ctrl.step(x, float(sd.C[0] @ x), float(r[k])))
        x = sd.A @ x + sd.B[:, 0] * u + sd.E @ d[k]
    return out


def test_a_point_feasible_on_the_nominal_plant_but_not_on_a_perturbed_one_is_infeasible():
    """dt = 0.01 s, r_w = 0.03: on the nominal plant the command dips to 1.27 V after the
    step, on the second perturbed plant (seed 0) below 0 V.  Feasible on the nominal plant
    alone, the trial is infeasible on the set, with either aggregation, and its voltage
    constraint is the largest of the three plants' own."""
    params = {"a": 0.5, "N": 5, "Np": 120, "r_w": 0.03, "dt": 0.01}
    base = StudyConfig("dmpc", duration_s=DURATION_S, window_s=5.0)
    plants = _plant_set(3)
    assert make_evaluator(base).evaluate(params).feasible  # the nominal plant alone
    design = design_for_plant(plants[0], **params)
    scenario = step_scenario(duration_s=DURATION_S)
    excess = []
    for p in plants:
        u = _unclamped_commands(design, p, scenario)
        excess.append(max(u.max() - 24.0, 0.0 - u.min()) / 24.0)
    assert excess[0] < 0.0 < excess[2]  # inside 0-24 V on the nominal plant, not on plant 2
    # simulate() agrees on the nominal plant, where its clamp never acts
    ref = _per_plant(params, plants[:1])
    assert max(ref["u_max"][0] - 24.0, 0.0 - ref["u_min"][0]) / 24.0 == pytest.approx(
        excess[0], rel=REL
    )
    for robust in ("mean", "worst"):
        ev = make_evaluator(dataclasses.replace(base, n_plants=3, robust=robust)).evaluate(params)
        assert not ev.feasible and ev.constraints["instability"] < 0.0  # the voltage decides
        assert ev.constraints["voltage"] == pytest.approx(max(excess), rel=REL)


def test_pid_robustness_constraint_holds_on_every_plant():
    """The PID's M_s bound, like every other constraint, is taken on the worst plant."""
    gains = {"Kp": 0.0, "Ki": 0.525, "Kd": 0.0038, "Tf": 0.05, "dt": 0.01}
    cfg = StudyConfig("pid", duration_s=DURATION_S, window_s=5.0, n_plants=3)
    ev = make_evaluator(cfg)
    out = ev.evaluate(gains)
    g = PIDGains(gains["Kp"], gains["Ki"], gains["Kd"], Tf=gains["Tf"])
    ms = []
    for p in _plant_set(3):
        d = p.linearize("load_t").discretize(0.01, warn=False)
        ms.append(max_sensitivity(g, d.A, d.B[:, 0], d.C[0], 0.01))
    assert len(set(ms)) == 3  # the plants' M_s differ: the maximum is a real choice
    # the same function on the same matrices: equal but for the discretisation's rounding
    assert out.info["ms"] == pytest.approx(max(ms), rel=1e-12)
    assert out.constraints["robustness"] == pytest.approx((max(ms) - 1.4) / 1.4, rel=1e-9)


def test_robust_and_plants_bad_values_name_the_field_and_the_fix(tmp_path, capsys):
    with pytest.raises(SettingsError, match=r"robust = 'median'; choose one of \['mean', 'wor"):
        StudyConfig("dmpc", robust="median")
    with pytest.raises(SettingsError, match=r"n_plants = 0 must be an integer >= 1"):
        StudyConfig("dmpc", n_plants=0)
    with pytest.raises(SettingsError, match=r"kind = 3; choose one of \['a'\] \(letters\)"):
        check_choice("kind", 3, ("a",), what="letters")
    url = f"sqlite:///{tmp_path / 'bad.db'}"
    for flag, value, message in (
        ("--robust", "median", "argument --robust: invalid choice: 'median' (choose from "),
        ("--plants", "0", "argument --plants: must be a positive integer, got 0"),
    ):
        with pytest.raises(SystemExit) as exc:  # argparse: exit 2, as every bad argument
            main(["tune", "dmpc", "--trials", "1", "--storage", url, flag, value])
        assert exc.value.code == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "bad.db").exists()  # refused before anything ran


def test_robust_is_stored_and_compared_with_the_study():
    cfg = StudyConfig("dmpc", duration_s=DURATION_S, window_s=5.0, n_plants=3, robust="worst")
    stored = cfg.to_dict()
    assert stored["robust"] == "worst" and StudyConfig.from_dict(stored) == cfg
    assert cfg.mismatch(stored) == []
    mean = dataclasses.replace(cfg, robust="mean")
    assert mean.mismatch(stored) == ["robust: stored 'worst', now 'mean'"]
    # a study stored before the field existed ran the mean: it matches "mean" only
    old = {k: v for k, v in mean.to_dict().items() if k != "robust"}
    assert mean.mismatch(old) == [] and cfg.mismatch(old) == ["robust: stored 'mean', now 'worst'"]
    assert StudyConfig.from_dict(old).robust == "mean"
