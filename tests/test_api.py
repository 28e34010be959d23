"""The top level shows the pipeline; every module declares its public names."""

from __future__ import annotations

import importlib
import importlib.util
import json
import pkgutil
import subprocess
import sys

import pytest

import pavedesign

PIPELINE = {
    "load_model": "pavedesign.plant",
    "design_dmpc": "pavedesign.dmpc",
    "design_for_plant": "pavedesign.dmpc",
    "DMPCController": "pavedesign.dmpc",
    "ConstrainedDMPC": "pavedesign.dmpc",
    "MRAC": "pavedesign.mrac",
    "StateSpaceMRAC": "pavedesign.mrac",
    "PID": "pavedesign.pid",
    "default_controller": "pavedesign.defaults",
    "simulate": "pavedesign.sim",
    "SimResult": "pavedesign.sim",
    "step_scenario": "pavedesign.scenarios",
    "block_scenario": "pavedesign.scenarios",
    "disturbance_scenario": "pavedesign.scenarios",
    "wheel_pass_scenario": "pavedesign.scenarios",
    "paper_scenarios": "pavedesign.scenarios",
    "settling_time": "pavedesign.metrics",
}


def _all_modules() -> list[str]:
    names = ["pavedesign"]
    for info in pkgutil.walk_packages(pavedesign.__path__, "pavedesign."):
        names.append(info.name)
    return names


def test_import_pavedesign_imports_neither_matplotlib_nor_optuna():
    code = (
        "import sys, json, pavedesign\n"
        "before = [m for m in ('matplotlib', 'optuna') if m in sys.modules]\n"
        "for name in pavedesign.__all__: getattr(pavedesign, name)\n"
        "after = [m for m in ('matplotlib', 'optuna') if m in sys.modules]\n"
        "print(json.dumps([before, after]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    before, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert before == [] and after == []  # not even after touching every top-level name


def test_top_level_offers_the_pipeline():
    for name, module in PIPELINE.items():
        assert name in pavedesign.__all__
        assert getattr(pavedesign, name) is getattr(importlib.import_module(module), name), name
    assert pavedesign.metrics is importlib.import_module("pavedesign.metrics")
    # the function; its one home is pavedesign.sim (no pavedesign.simulate module)
    assert callable(pavedesign.simulate) and pavedesign.simulate.__name__ == "simulate"
    assert importlib.util.find_spec("pavedesign.simulate") is None
    assert importlib.util.find_spec("pavedesign.batch") is None
    assert importlib.util.find_spec("pavedesign.codegen.cdmpc_loop") is None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        pavedesign.nothing  # noqa: B018


def test_top_level_runs_a_design_end_to_end():
    import pavedesign as pd

    plant = pd.load_model()
    design = pd.design_for_plant(plant)
    run = pd.simulate(plant, pd.DMPCController(design), pd.step_scenario(duration_s=20.0))
    assert isinstance(run, pd.SimResult)
    ts = pd.settling_time(run.t, run.y)
    # the same number through the submodule (one implementation, the same call)
    assert ts == pd.metrics.settling_time(run.t, run.y)
    assert 0.0 < ts < 20.0


@pytest.mark.parametrize("name", _all_modules())
def test_every_module_defines_all_with_existing_names(name):
    module = importlib.import_module(name)
    names = getattr(module, "__all__", None)
    assert isinstance(names, list | tuple) and names, f"{name} has no __all__"
    missing = [n for n in names if not hasattr(module, n)]
    assert missing == [], f"{name}.__all__ names {missing} that do not exist"
    assert len(set(names)) == len(names), f"{name}.__all__ repeats a name"
