"""Parameter sets are complete, cited, in the FMU's units, and hover where they say; b and d
follow from propeller data by eqs. (17) and (21); malformed sets are refused by name."""

from __future__ import annotations

import math
import re
import shutil

import numpy as np
import pytest
from fmpy import read_model_description
from hypothesis import given
from hypothesis import strategies as st

import quadfmu
from quadfmu.model import parameters

SETS = parameters.available()


def test_the_paper_set_and_at_least_two_real_airframes_ship():
    assert "paper" in SETS
    assert {"os4", "crazyflie2"} <= set(SETS)


@pytest.mark.parametrize("name", SETS)
def test_every_set_has_every_vehicle_parameter_with_unit_origin_and_source(name, fmu_path):
    pset = quadfmu.load_parameter_set(name)
    md = read_model_description(str(fmu_path))
    units = {v.name: v.unit for v in md.modelVariables if v.causality == "parameter"}
    # Every parameter of the paper; the extensions beyond it (drag, rotor lag, ...) are
    # optional in a set, their defaults switching them off.
    assert set(parameters.vehicle_parameters()) <= set(pset.parameters)
    assert set(pset.parameters) <= set(units) - {"internal_step", "formulation"}
    for pname, p in pset.parameters.items():
        # The built FMU's unit, not just the table's; a count (cells) has none, "" in a set.
        assert p.unit == (units[pname] or ""), pname
        assert p.origin in parameters.ORIGINS
        assert math.isfinite(p.value)
    assert len(pset.source) > 40  # a citation, not a placeholder
    if name != "paper":
        # Literature sets say why each value is what it is.
        assert all(p.note for p in pset.parameters.values())
        assert any(p.origin == "measured" for p in pset.parameters.values())


@pytest.mark.parametrize("name", [n for n in SETS if n != "paper"])
def test_stored_hover_rpm_is_the_computed_one(name):
    pset = quadfmu.load_parameter_set(name)
    stored = pset.derived["hover_rpm"]
    assert stored.unit == "rpm"
    # The file rounds it to 0.1 rpm for the reader.
    assert abs(stored.value - pset.hover_rpm) < 0.05


def test_paper_set_hovers_at_table_1s_3760_rpm():
    # Issue 2's calibration condition m*g = 4*b*omega^2 at 3760 rpm, to rounding.
    assert abs(quadfmu.load_parameter_set("paper").hover_rpm - 3760.0) < 1e-9


@pytest.mark.parametrize("name", SETS)
def test_hover_rpm_holds_altitude(name):
    pset = quadfmu.load_parameter_set(name)
    result = quadfmu.simulate((pset.hover_rpm,) * 4, parameter_set=name, stop_time=2.0)
    # U1 = m*g to the rounding of hover_rpm (1e-16 relative): the drift is far below 1e-9 m.
    assert np.max(np.abs(result["Z"])) < 1e-9
    assert abs(result.final()["U1"] - pset.values()["m"] * pset.values()["g"]) < 1e-12


def test_os4_factors_agree_with_its_propeller_by_eqs_17_and_21():
    os4 = quadfmu.load_parameter_set("os4").values()
    # The notes quote C_T = 0.0152 and C_P = 0.00243 for rho = 1.293 kg/m3, r = 0.15 m;
    # three significant digits leave 0.3 % of slack.
    assert quadfmu.thrust_factor(0.0152, 1.293, 0.15) == pytest.approx(os4["b"], rel=3e-3)
    assert quadfmu.drag_factor(0.00243, 1.293, 0.15) == pytest.approx(os4["d"], rel=3e-3)


def test_crazyflie_factors_follow_from_forsters_fits_at_hover():
    cf = quadfmu.load_parameter_set("crazyflie2").values()
    thrust = cf["m"] * cf["g"] / 4
    a2, a1, a0 = 2.130295e-11, 1.032633e-6, 5.484560e-4  # T(c), N, c the motor command
    command = (-a1 + math.sqrt(a1 * a1 - 4 * a2 * (a0 - thrust))) / (2 * a2)
    omega = 0.04076521 * command + 380.8359  # rad/s
    torque = 0.005964552 * thrust + 1.563383e-5  # N.m
    # The file keeps 4 significant digits: 0.05 % relative.
    assert cf["b"] == pytest.approx(thrust / omega**2, rel=5e-4)
    assert cf["d"] == pytest.approx(torque / omega**2, rel=5e-4)


def test_thrust_and_drag_factors_are_eqs_17_and_21():
    C_T, C_P, rho, r = 0.012, 0.0011, 1.225, 0.127
    area = math.pi * r**2
    # The same product in another order: equal to an ulp or two.
    assert quadfmu.thrust_factor(C_T, rho, r) == pytest.approx(C_T * rho * area * r**2,
                                                               rel=1e-15)
    assert quadfmu.drag_factor(C_P, rho, r) == pytest.approx(C_P * rho * area * r**3,
                                                             rel=1e-15)
    with pytest.raises(quadfmu.ParameterValueError, match="radius"):
        quadfmu.thrust_factor(C_T, rho, 0.0)


@given(
    C_T=st.floats(0.01, 0.2), C_P=st.floats(0.005, 0.1), rho=st.floats(0.9, 1.3),
    radius=st.floats(0.01, 0.5), omega=st.floats(10.0, 5000.0),
)
def test_propeller_table_coefficients_convert_to_the_papers(C_T, C_P, rho, radius, omega):
    # Propeller tables: T = C_T' rho n^2 D^4 and P = C_P' rho n^3 D^5, n in rev/s.
    n, D = omega / (2 * math.pi), 2 * radius
    C_T_rotor, C_P_rotor = quadfmu.rotor_coefficients(C_T, C_P)
    thrust = quadfmu.thrust_factor(C_T_rotor, rho, radius) * omega**2
    torque = quadfmu.drag_factor(C_P_rotor, rho, radius) * omega**2
    # Two routes through a few multiplications each: equal to a few ulps.
    assert thrust == pytest.approx(C_T * rho * n**2 * D**4, rel=1e-12)
    assert torque == pytest.approx(C_P * rho * n**3 * D**5 / omega, rel=1e-12)


def test_unknown_set_name_suggests_the_closest():
    with pytest.raises(quadfmu.UnknownNameError, match="did you mean 'crazyflie2'"):
        quadfmu.load_parameter_set("crazyflie")


def test_a_set_given_by_path_runs(tmp_path):
    path = tmp_path / "my_os4.toml"
    text = (parameters.PARAMETER_SET_DIR / "os4.toml").read_text()
    path.write_text(text.replace('name = "os4"', 'name = "my_os4"'))
    result = quadfmu.simulate((1946.0,) * 4, parameter_set=path, stop_time=0.1)
    assert result.parameter_set == "my_os4" and result.parameters["m"] == 0.53


def _edit(text: str, pattern: str, replacement: str) -> str:
    edited, count = re.subn(pattern, replacement, text, count=1, flags=re.MULTILINE)
    assert count == 1, pattern
    return edited


MALFORMED = [
    (r"^Jtp .*$", "", "missing parameter\\(s\\) Jtp"),
    (r'unit = "kg",', 'unit = "g",', "m has unit 'g'; the FMU expects 'kg'"),
    (r'origin = "measured", note = "total mass', 'origin = "known", note = "total mass',
     "origin 'known' is not one of"),
    (r"value = 0.53,", 'value = "0.53",', "is not a number"),
    (r"value = 0.53,", "value = -0.53,", "m = -0.53 kg must be > 0"),
    (r'^name = "os4"', 'name = "os5"', "differs from the file name"),
    (r"^\[parameters\]", "[parameters]\ninternal_step = { value = 1e-3, unit = \"s\", "
     "origin = \"chosen\" }", "simulation setting"),
    (r"^\[parameters\]", "[parameters]\nIxy = { value = 0.0, unit = \"kg.m2\", "
     "origin = \"guessed\" }", "unknown parameter 'Ixy'"),
    (r"^\[parameters\]", "vehicle = \"OS4\"\n[parameters]", "unknown key 'vehicle'"),
    (r"^\[parameters\]", "[parameters", "not valid TOML"),
]


@pytest.mark.parametrize(("pattern", "replacement", "message"), MALFORMED,
                         ids=[m for *_, m in MALFORMED])
def test_malformed_set_is_refused_by_name(tmp_path, pattern, replacement, message):
    path = tmp_path / "os4.toml"
    shutil.copy(parameters.PARAMETER_SET_DIR / "os4.toml", path)
    path.write_text(_edit(path.read_text(), pattern, replacement))
    with pytest.raises(quadfmu.ParameterSetError, match=message):
        quadfmu.load_parameter_set(path)
