import math

import pytest

import pavedesign
from pavedesign.errors import ModelFileError, UnitDimensionError
from pavedesign.modelfile import read_model_file


def test_default_model_values_in_si():
    spec = read_model_file("apt_load_system")
    assert spec.params["K_l"] == pytest.approx(8.3e-13)
    assert spec.params["beta_e"] == pytest.approx(1.2e9)
    assert spec.params["Q_B"] == pytest.approx(3.6e-4)  # 0.36 L/s
    assert spec.params["n_cylinders"] == 2
    assert spec.valve_range == (0.0, 24.0)
    lo, hi = spec.load_range
    assert lo == pytest.approx(0.5 * 9806.65) and hi == pytest.approx(8 * 9806.65)
    assert spec.printed["K_l"] == (8.3e3, "m^3/MPa")
    assert {"K_l", "k_c1", "K_Q", "spool_input_sign"} <= set(spec.corrections)
    assert "dimensionally impossible" in spec.corrections["K_l"].reason


def test_as_printed_takes_printed_values_literally_in_si():
    spec = read_model_file("apt_load_system", as_printed=True)
    assert spec.params["K_l"] == pytest.approx(8.3e-3)  # 8.3e3 m^3/MPa in m^3/Pa
    assert spec.params["beta_e"] == pytest.approx(1.2e9)
    assert spec.units["K_Q"] == "m^2"


def test_model_loads_by_path(model_file):
    plant = pavedesign.load_model(model_file())
    assert plant.params["M"] == pytest.approx(1.63, rel=1e-15)  # kg in the file: factor 1


def test_unit_conversion_on_load(model_file):
    path = model_file(
        (
            r'(\[parameters\.beta_e\].*?)value = 1\.2e9\nunit = "Pa"',
            r'\1value = 1200.0\nunit = "MPa"',
        )
    )
    assert read_model_file(path).params["beta_e"] == pytest.approx(1.2e9)


def test_missing_field(model_file):
    path = model_file((r"(\[parameters\.k_s\].*?)value = 3\.7e2\n", r"\1"))
    with pytest.raises(ModelFileError, match=r"parameters\.k_s\.value.*missing"):
        read_model_file(path)


def test_missing_parameter(model_file):
    path = model_file((r"\[parameters\.B_s\].*?(\[parameters\.k_s\])", r"\1"))
    with pytest.raises(ModelFileError, match=r"parameters\.B_s.*missing"):
        read_model_file(path)


def test_unknown_key_suggests_the_right_one(model_file):
    path = model_file((r'(\[parameters\.M\].*?)unit = "kg"', r'\1unti = "kg"'))
    with pytest.raises(ModelFileError, match=r"unknown key 'unti'.*did you mean 'unit'"):
        read_model_file(path)


def test_unknown_parameter(model_file):
    path = model_file((r"\[parameters\.m\]", "[parameters.mass_spool]"))
    with pytest.raises(ModelFileError, match=r"parameters\.mass_spool.*unknown key"):
        read_model_file(path)


def test_non_numeric_value(model_file):
    path = model_file((r"(\[parameters\.M\].*?)value = 1\.63", r'\1value = "1.63 kg"'))
    msg = r"parameters\.M\.value.*expected a number.*'1\.63 kg'"
    with pytest.raises(ModelFileError, match=msg):
        read_model_file(path)


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_value(model_file, bad):
    path = model_file((r"(\[parameters\.k_e\].*?)value = 9\.74e2", rf"\1value = {bad}"))
    with pytest.raises(ModelFileError, match=r"parameters\.k_e\.value.*not finite"):
        read_model_file(path)


def test_wrong_dimension_of_unit(model_file):
    path = model_file((r'(\[parameters\.k_c1\].*?)unit = "m\^3/\(s\*Pa\)"', r'\1unit = "m^3/Pa"'))
    with pytest.raises(UnitDimensionError, match=r"parameters\.k_c1\.unit.*discharge coefficient"):
        read_model_file(path)


def test_unparseable_unit(model_file):
    path = model_file((r'(\[parameters\.M\].*?)unit = "kg"', r'\1unit = "kilofoo"'))
    with pytest.raises(ModelFileError, match=r"parameters\.M\.unit.*cannot parse unit 'kilofoo'"):
        read_model_file(path)


@pytest.mark.parametrize(
    ("name", "old", "kind"),
    [
        ("M", "1.63", "mass"),
        ("A_2", "1.56e-3", "area"),
        ("k_s", "3.7e2", "stiffness"),
        ("beta_e", "1.2e9", "bulk modulus"),
    ],
)
@pytest.mark.parametrize("new", ["0.0", "-1.0"])
def test_non_positive_physical_parameter(model_file, name, old, kind, new):
    path = model_file((rf"(\[parameters\.{name}\].*?)value = {old}", rf"\1value = {new}"))
    msg = rf"parameters\.{name}\.value.*{kind} must be positive"
    with pytest.raises(ModelFileError, match=msg):
        read_model_file(path)


def test_negative_damping_rejected(model_file):
    path = model_file((r"(\[parameters\.B_c\].*?)value = 0\.45", r"\1value = -0.45"))
    with pytest.raises(ModelFileError, match=r"B_c = -0\.45.*cannot be negative"):
        read_model_file(path)


def test_fractional_cylinder_count(model_file):
    path = model_file((r"(\[parameters\.n_cylinders\].*?)value = 2", r"\1value = 1.5"))
    with pytest.raises(ModelFileError, match=r"n_cylinders = 1\.5 must be a whole number"):
        read_model_file(path)


def test_empty_input_range(model_file):
    path = model_file((r"(\[limits\.valve_voltage\].*?)max = 24\.0", r"\1max = 0.0"))
    with pytest.raises(ModelFileError, match=r"limits\.valve_voltage.*empty range"):
        read_model_file(path)


def test_bad_toml(model_file):
    path = model_file((r"value = 1\.63", "value = = 1.63"))
    with pytest.raises(ModelFileError, match="not valid TOML"):
        read_model_file(path)


def test_unknown_model_name_lists_available():
    with pytest.raises(ModelFileError, match=r"unknown model name 'apt_lod'.*apt_load_system"):
        read_model_file("apt_lod")


def test_missing_file(tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        read_model_file(tmp_path / "nope.toml")


def test_model_errors_are_value_errors():
    assert issubclass(ModelFileError, ValueError)
    assert math.isfinite(read_model_file("apt_load_system").params["k_v"])


# --------------------------------------------------------------------------- [ranges]
def test_ranges_read_in_si_with_the_pump_flow_as_reference():
    spec = read_model_file("apt_load_system")
    assert spec.ranges["spool_travel"] == pytest.approx((0.0, 3e-3))
    assert spec.ranges["pressure"] == pytest.approx((0.0, 35e6))
    assert spec.ranges["relief_flow"] == pytest.approx((0.0, 3.6e-4))  # 1 x Q_B
    assert read_model_file("apt_physical").ranges == spec.ranges  # the same machine


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (r'(\[ranges\.pressure\].*?)unit = "MPa"\n', r"\1", r"ranges\.pressure\.unit.*missing"),
        (r"(\[ranges\.pressure\].*?)min = 0\.0", r"\1min = 40.0",
         r"ranges\.pressure.*min = 40\.0 is above max = 35\.0 MPa; give min <= max"),
        (r"(\[ranges\.relief_flow\].*?)min = 0\.0", r"\1min = -0.5",
         r"ranges\.relief_flow\.min.*min = -0\.5.*cannot be negative"),
        (r"\[ranges\.pump_flow\]", "[ranges.pump_flux]",
         r"ranges\.pump_flux.*unknown key 'pump_flux'.*did you mean 'pump_flow'"),
        (r'(\[ranges\.leakage_flow\].*?)per = "Q_B"', r'\1per = "Q_X"',
         r"ranges\.leakage_flow\.per.*'Q_X' is not a parameter"),
        (r'(\[ranges\.pressure\].*?)unit = "MPa"', r'\1unit = "m"',
         r"ranges\.pressure\.unit.*dimension"),
    ],
)  # fmt: skip
def test_bad_ranges_table_gets_a_named_error(model_file, old, new, match):
    path = model_file((old, new))
    with pytest.raises(ModelFileError, match=match):
        read_model_file(path)


def test_unknown_structure_named(model_file):
    path = model_file((r"(\[meta\]\n)", r'\1structure = "quadratic"\n'))
    with pytest.raises(ModelFileError, match=r"meta\.structure.*'quadratic'.*physical"):
        read_model_file(path)


def test_structures_of_the_equations_and_the_model_files_agree():
    from pavedesign.equations import STRUCTURES
    from pavedesign.modelfile import STRUCTURE_RULES

    assert set(STRUCTURES) == set(STRUCTURE_RULES)


# ------------------------------------------------------ [plausible] (issue 28, item 9)
@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (r"(\[parameters\.beta_e\].*?)value = 1\.2e9", r"\1value = 1e300",
         r"parameters\.beta_e\.value.*beta_e = 1e\+300 Pa is outside its plausible range "
         r"100000000\.0 to 3000000000\.0 Pa \(Bulk modulus of a hydraulic fluid"),
        (r"(\[parameters\.M\].*?)value = 1\.63", r"\1value = 1e-300",
         r"parameters\.M\.value.*M = 1e-300 kg is outside its plausible range 0\.01 to 1000\.0"),
        (r"(\[limits\.valve_voltage\].*?)max = 24\.0", r"\1max = 1e12",
         r"limits\.valve_voltage\.max.*valve_voltage = 1000000000000\.0 V is outside"),
        (r"(\[parameters\.Q_B\].*?)value = 0\.36", r"\1value = 3.6e5",
         r"parameters\.Q_B\.value.*Q_B = 360000\.0 L/s is outside"),
    ],
)  # fmt: skip
def test_an_absurd_magnitude_is_refused_at_load(model_file, old, new, match):
    with pytest.raises(ModelFileError, match=match):
        read_model_file(model_file((old, new)))


def test_a_plausible_range_is_compared_in_si(model_file):
    path = model_file((r'(\[plausible\.beta_e\].*?)min = .*?unit = "Pa"',
                       r'\1min = 0.1\nmax = 3.0\nunit = "GPa"'))  # fmt: skip
    assert read_model_file(path).plausible["beta_e"] == pytest.approx((1e8, 3e9))
    path = model_file((r'(\[plausible\.beta_e\].*?)unit = "Pa"', r'\1unit = "m"'))
    with pytest.raises(UnitDimensionError, match=r"plausible\.beta_e\.unit"):
        read_model_file(path)


def test_every_parameter_and_limit_needs_a_plausible_range_with_a_reason(model_file):
    for name in ("apt_load_system", "apt_physical"):
        spec = read_model_file(name)
        assert set(spec.plausible) == {*spec.params, "valve_voltage", "load"}
        for k, v in spec.params.items():
            lo, hi = spec.plausible[k]
            assert lo <= v <= hi
    path = model_file((r"\[plausible\.k_v\].*?(\[plausible\.Q_B\])", r"\1"))
    with pytest.raises(ModelFileError, match=r"plausible\.k_v.*missing"):
        read_model_file(path)
    path = model_file((r'(\[plausible\.k_v\]\n)description = "[^"]*"\n', r"\1"))
    with pytest.raises(ModelFileError, match=r"plausible\.k_v\.description.*missing"):
        read_model_file(path)


def test_the_print_is_read_without_the_plausibility_check():
    # the printed K_l (8.3e-3 m^3/(s*Pa) in SI) is far outside its plausible range, and
    # as_printed exists to show its consequences
    spec = read_model_file("apt_load_system", as_printed=True)
    assert spec.params["K_l"] > spec.plausible["K_l"][1] * 1e7
