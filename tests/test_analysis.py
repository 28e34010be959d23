"""Stable region of the MRAC over (gamma_1, gamma_2), by simulation of the full plant."""

from __future__ import annotations

import numpy as np
import pytest

from pavedesign.analysis import stability_map
from pavedesign.errors import SettingsError
from pavedesign.mrac import StateSpaceMRAC


@pytest.fixture(scope="module")
def smap(plant):
    return stability_map(plant, [0.01, 0.05, 5.0], [0.002, 0.01, 1.0], dt=0.1)


def test_map_shape_and_classification(smap):
    assert smap.stable.shape == (3, 3) and smap.tracking_error.shape == (3, 3)
    assert smap.controller == "mrac" and smap.scenario == "step"
    # Defaults (0.05, 0.01) and the slow gains track; Table II (5, 1) does not.
    assert smap.is_stable(0.05, 0.01)
    assert smap.stable[1, 1] and smap.tracking_error[1, 1] < 1e-3
    assert not smap.is_stable(5.0, 1.0)
    assert smap.tracking_error[2, 2] > 1.0 and smap.saturated_fraction[2, 2] > 0.5
    # Large gamma_1 fails for every gamma_2; the projection bounds theta regardless.
    assert not smap.stable[2].any()
    assert np.all(smap.theta_peak <= 10.0 + 1e-12)
    assert np.array_equal(smap.stable, (smap.tracking_error <= 0.02) & smap.stable)


def test_map_with_a_custom_controller(plant):
    m = stability_map(
        plant,
        [0.005],
        [0.0005],
        make_controller=lambda a, b: StateSpaceMRAC(gamma_x=(a, b), gamma_r=a),
    )
    assert m.controller == "mrac_ss" and m.stable[0, 0]


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"gamma_1": []}, "gamma_1"),
        ({"gamma_2": [0.0]}, "gamma_2"),
        ({"tol": 1.5}, "tol"),
        ({"window_s": 100.0}, "window_s"),
    ],
)
def test_map_rejects_bad_settings(plant, kwargs, field):
    args = {"gamma_1": [0.05], "gamma_2": [0.01]} | kwargs
    with pytest.raises(SettingsError, match=field):
        stability_map(plant, **args)
