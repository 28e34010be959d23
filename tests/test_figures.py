"""Every figure that ``pavedesign reproduce`` writes says what it shows (issue 27).

Each PNG carries, in its text chunk ``FIGURE_METADATA_KEY``, the titles, axis labels and
legend labels of the figure (:func:`pavedesign.plots.save_figure`).  The test reads them
back from the files: every axis with data has a label with its unit, every legend label
is in plain words (no code identifier such as ``dmpc_observer``), and every file stays
under 300 KB.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from PIL import Image

from pavedesign.cli import main
from pavedesign.plots import (
    CONTROLLER_STYLE,
    FIGURE_METADATA_KEY,
    figure_texts,
    minmax_bins,
    plot_envelope,
)
from pavedesign.report import BEYOND_FIGURES, FIGURES

#: The largest figure file (bytes).
MAX_BYTES = 300_000
#: A code identifier in a label: two words of two or more letters joined by "_" (the
#: symbols of the paper, y_m, theta_1, k_c1, are one letter or carry a digit).
IDENTIFIER = re.compile(r"\b[a-z]{2,}_[a-z]{2,}[a-z_]*\b")
#: A unit in parentheses at the end of an axis label: "time (s)", "|L| (dB)".
UNIT = re.compile(r"\(([^()]*[A-Za-z%][^()]*)\)")


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    rc = main(["reproduce", "--out", str(out), "--monte-carlo", "4", "--no-progress"])
    assert rc == 0
    return out


def _texts(path):
    with Image.open(path) as im:
        return json.loads(im.text[FIGURE_METADATA_KEY])


@pytest.mark.parametrize("name", FIGURES + BEYOND_FIGURES)
def test_every_figure_is_labelled_in_plain_words_and_small(written, name):
    path = written / name
    assert path.stat().st_size < MAX_BYTES, f"{name}: {path.stat().st_size} bytes"
    texts = _texts(path)
    assert texts["axes"], name
    for ax in texts["axes"]:
        for key in ("xlabel", "ylabel"):
            assert UNIT.search(ax[key]), (name, key, ax[key])  # a unit with every axis
    labels = [lab for ax in texts["axes"] for lab in ax["legend"]] + texts["legends"]
    assert labels, f"{name} has no legend"
    for lab in labels:
        assert not IDENTIFIER.search(lab), (name, lab)


def test_the_check_can_fail():
    """The identifier rule catches a code name and passes the paper's symbols."""
    assert IDENTIFIER.search("dmpc_observer")
    for ok in ("MRAC: its reference model y_m", "theta_1 (V/t)", "k_c1", "set-point r"):
        assert not IDENTIFIER.search(ok), ok
    assert not UNIT.search("Re L") and UNIT.search("valve voltage u (V)")


def test_every_controller_has_one_colour_in_every_figure(written):
    """The colour of a controller comes from CONTROLLER_STYLE alone: the Monte Carlo
    envelope of the MRAC is drawn in the MRAC's colour (it was orange)."""
    import matplotlib.colors as mc

    t = np.linspace(0.0, 1.0, 11)
    fig = plot_envelope(t, np.ones((2, 11)), t, title="x", label="mrac")
    poly = fig.axes[0].collections[0]
    assert np.allclose(poly.get_facecolor()[0][:3], mc.to_rgb(CONTROLLER_STYLE["mrac"]["color"]))
    assert figure_texts(fig)["axes"][0]["legend"][1].startswith("MRAC")
    colours = [mc.to_hex(st["color"]) for k, st in CONTROLLER_STYLE.items()
               if not k.startswith("dmpc_fast")]  # fmt: skip
    assert len(colours) == len(set(colours))  # no two controllers share a colour


def test_fig06_shows_the_mrac_reference_model_and_the_dmpc_variants_apart(written):
    texts = _texts(written / "fig06_block.png")
    labels = texts["axes"][0]["legend"]
    assert "MRAC: its reference model y_m" in labels
    assert any("load only" in lab for lab in labels)  # the observer's plain words
    for k in ("dmpc_constrained", "dmpc_observer"):  # offset markers keep them apart
        assert CONTROLLER_STYLE[k]["marker"] and CONTROLLER_STYLE[k]["markevery"]
    offsets = {CONTROLLER_STYLE[k]["markevery"][0] for k in ("dmpc_constrained", "dmpc_observer")}
    assert len(offsets) == 2


def test_fig14_says_each_panel_has_its_own_time_range(written):
    texts = _texts(written / "fig14_monte_carlo.png")
    assert "OWN TIME RANGE" in texts["suptitle"]
    for ax in texts["axes"]:
        m = re.search(r"time ([\d.]+) to ([\d.]+) s: a [\d.]+ s window", ax["title"])
        assert m and float(m.group(1)) < float(m.group(2)), ax["title"]  # never before 0 s


def test_fig16_names_the_margins_and_where_a_dc_margin_is_drawn(written):
    texts = _texts(written / "fig16_loops.png")
    labels = texts["legends"]
    assert any("gain margin: stem" in lab for lab in labels)
    assert any("@ 0 rad/s (drawn at" in lab for lab in labels)  # the frozen MRAC's DC GM
    assert "drawn at" in texts["axes"][-1]["xlabel"]


def test_minmax_bins_keep_the_envelope_of_a_ringing():
    """Decimation keeps the extremes: a 19.7 rad/s sine keeps its +-1 in every bin."""
    t = np.arange(0.0, 10.0, 0.001)
    tm, lo, hi, mean = minmax_bins(t, np.sin(19.7 * t), 0.5)
    assert tm.size == 20
    # 1e-3: the 1 ms grid samples the crest of a 19.7 rad/s sine within 2e-4
    assert np.allclose(hi, 1.0, atol=1e-3) and np.allclose(lo, -1.0, atol=1e-3)
    assert np.all(np.abs(mean) < 0.2)


def test_the_stability_map_axes_carry_the_registry_units():
    from pavedesign.analysis import StabilityMap
    from pavedesign.audit import mrac_rate_units
    from pavedesign.tuning.plots import plot_stability_region

    g1, g2 = np.array([0.01, 0.1]), np.array([0.002, 0.02])
    z = np.zeros((2, 2))
    stable = np.array([[True, False], [False, False]])
    smap = StabilityMap(g1, g2, stable, z, z, z, 0.02, 10.0, "mrac", "step")
    fig = plot_stability_region(smap)
    ax = figure_texts(fig)["axes"][0]
    units = mrac_rate_units()
    assert ax["xlabel"] == f"gamma_2 ({units['gamma_2']}), Eq. 19"
    assert ax["ylabel"] == f"gamma_1 ({units['gamma_1']}), Eq. 18"
    assert "t^3" in ax["ylabel"]
