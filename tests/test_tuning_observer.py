"""Tuning the load-only output-feedback DMPC (issue 15, "Tuning"): ``pavedesign tune dmpc
--observer`` searches the Kalman filter's process-noise variance too and runs every trial
with the default transducer noise."""

from __future__ import annotations

import dataclasses

import optuna
import pytest
from optuna.trial import TrialState

from pavedesign.dmpc import ConstrainedDMPC, DMPCController, design_for_plant
from pavedesign.errors import SettingsError
from pavedesign.estimation import default_sensor_noise, design_kalman
from pavedesign.metrics import iae
from pavedesign.plant import load_model
from pavedesign.scenarios import step_scenario
from pavedesign.sim import simulate
from pavedesign.tuning import DMPCSpace, FloatRange, StudyConfig, make_evaluator
from pavedesign.tuning.spaces import ConstrainedDMPCObserverSpace, DMPCObserverSpace
from pavedesign.tuning.study import load_config, make_storage

DURATION_S = 20.0
#: One design point (Table II's Laguerre settings at dt = 0.1 s) and the default q.
POINT = {"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1, "process_noise": 1e-4}


def _independent_run(controller_of, seed: int = 0, noisy: bool = True):
    """The IAE of one run built from the public constructors, not from the evaluator."""
    plant = load_model()
    design = design_for_plant(plant, a=0.5, N=5, Np=120, r_w=1.0, dt=0.1)
    kd = design_kalman(plant, design, process_noise=POINT["process_noise"])
    res = simulate(
        plant, controller_of(design, kd), step_scenario(duration_s=DURATION_S),
        sensor_noise=default_sensor_noise(plant) if noisy else None, seed=seed,
    )  # fmt: skip
    return iae(res.t, res.y - res.r)


@pytest.mark.parametrize(
    ("controller", "make"),
    [
        ("dmpc", lambda design, kd: DMPCController(design, observer=kd)),
        (
            "dmpc_constrained",
            lambda design, kd: ConstrainedDMPC(
                design, 0.0, 24.0, window=10, backend="daqp", observer=kd
            ),
        ),
    ],
)
def test_observer_trial_iae_is_that_of_an_independent_noisy_run(controller, make):
    cfg = StudyConfig(controller, observer=True, duration_s=DURATION_S, window_s=5.0)
    point = dict(POINT, window=10) if controller == "dmpc_constrained" else POINT
    ev = make_evaluator(cfg).evaluate(point)
    ref = _independent_run(make)
    # the same constructors, design and noise draws: only the evaluator's cached ZOH model
    # against design_for_plant's own discretisation can differ, in the last bits
    assert ev.objectives["iae"] == pytest.approx(ref, rel=1e-9)
    # the noise is really there: a noise-free run (or another seed) gives another IAE, by
    # far more than the tolerance above
    assert abs(_independent_run(make, noisy=False) - ref) > 1e-4 * ref
    assert abs(_independent_run(make, seed=1) - ref) > 1e-4 * ref
    assert ev.feasible  # the default q keeps the nominal loop stable and tracking


def test_process_noise_changes_the_trial():
    """q is a real search dimension: a fast filter (1e-2) and a slow one (1e-6) give
    different runs of the same DMPC design."""
    ev = make_evaluator(StudyConfig("dmpc", observer=True, duration_s=DURATION_S, window_s=5.0))
    slow = ev.evaluate(dict(POINT, process_noise=1e-6)).objectives
    fast = ev.evaluate(dict(POINT, process_noise=1e-2)).objectives
    # with the same noise draws the faster filter passes more noise to the valve
    assert fast["tv"] > slow["tv"]
    assert fast["iae"] != pytest.approx(slow["iae"], rel=1e-3)


def test_cli_observer_study_stores_process_noise_and_refuses_a_mismatch(tmp_path, capsys):
    from pavedesign.cli import main

    url = f"sqlite:///{tmp_path / 'obs.db'}"
    args = ["tune", "dmpc", "--observer", "--trials", "3", "--storage", url,
            "--out", str(tmp_path / "out"), "--duration", "15", "--space", "dt=0.1",
            "--space", "Np=40:120:20", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    assert "ran 3 trials" in capsys.readouterr().out
    study = optuna.load_study(study_name="dmpc", storage=url)
    done = [t for t in study.trials if t.state == TrialState.COMPLETE]
    assert len(done) == 3
    cfg = load_config(make_storage(url), "dmpc")  # what --resume runs
    assert cfg.observer and isinstance(cfg.space, DMPCObserverSpace)
    q = DMPCObserverSpace().process_noise
    assert cfg.space.distributions()["process_noise"] == q.distribution()
    for t in done:  # Optuna drew every trial from the space's distributions
        assert t.distributions == cfg.space.distributions()
        assert q.low <= t.params["process_noise"] <= q.high
    assert len({t.params["process_noise"] for t in done}) == 3  # sampled, not fixed
    # the same study without --observer is refused, naming the field
    plain = [a for a in args if a != "--observer"]
    assert main(plain) == 2
    assert "observer: stored True, now False" in capsys.readouterr().err


def test_observer_is_stored_and_compared_with_the_study():
    cfg = StudyConfig("dmpc_constrained", observer=True, duration_s=DURATION_S, window_s=5.0)
    stored = cfg.to_dict()
    assert StudyConfig.from_dict(stored) == cfg
    assert isinstance(cfg.space, ConstrainedDMPCObserverSpace)
    plain = StudyConfig("dmpc_constrained", duration_s=DURATION_S, window_s=5.0)
    assert "observer: stored True, now False" in plain.mismatch(stored)
    # a study stored before the field existed ran full-state feedback
    old = {k: v for k, v in plain.to_dict().items() if k != "observer"}
    assert plain.mismatch(old) == []
    assert "observer: stored False, now True" in cfg.mismatch(old)


def test_bad_observer_settings_are_refused(tmp_path, capsys):
    from pavedesign.cli import main

    with pytest.raises(SettingsError, match="observer = True with controller = 'mrac'"):
        StudyConfig("mrac", observer=True)
    with pytest.raises(SettingsError, match="observer = 'yes' must be True or False"):
        StudyConfig("dmpc", observer="yes")  # type: ignore[arg-type]
    with pytest.raises(SettingsError, match="use DMPCObserverSpace"):
        StudyConfig("dmpc", space=DMPCSpace(), observer=True)
    with pytest.raises(SettingsError, match="process_noise = 0.0 must be"):
        DMPCObserverSpace(process_noise=FloatRange(0.0, 1e-2))
    cfg = StudyConfig("dmpc", observer=True)
    with pytest.raises(SettingsError, match="use DMPCSpace"):
        dataclasses.replace(cfg, observer=False)
    url = f"sqlite:///{tmp_path / 'bad.db'}"
    assert main(["tune", "pid", "--observer", "--trials", "1", "--storage", url]) == 2
    assert "only ['dmpc', 'dmpc_constrained'] have an observer" in capsys.readouterr().err
    assert main(["tune", "dmpc", "--observer", "--trials", "1", "--storage", url,
                 "--space", "process_noise=-1:1e-2"]) == 2  # fmt: skip
    assert "process_noise = -1.0 must be" in capsys.readouterr().err
    # without --observer there is no such parameter
    assert main(["tune", "dmpc", "--trials", "1", "--storage", url,
                 "--space", "process_noise=1e-4"]) == 2  # fmt: skip
    assert "unknown parameter 'process_noise'" in capsys.readouterr().err
