"""The calibrated "paper" parameter set against hover, the paper's fits and its file format."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from quadfmu.model import paper
from quadfmu.model import reference as ref
from quadfmu.report import calibration

PAPER_SET = ref.Parameters.from_toml(calibration.PARAMETER_SET_PATH)


@pytest.fixture(scope="module")
def runs():
    """The four Table 1 cases with the stored set, as the calibration simulates them."""
    return {case: calibration.simulate_case(case, PAPER_SET) for case in paper.CASES}


def test_paper_set_hovers_exactly_at_3760_rpm():
    omega = ref.omega_from_rpm(paper.HOVER_RPM)
    P = PAPER_SET
    assert P.b == P.m * P.g / (4 * omega**2)  # exact: b is stored with all 17 digits
    # U1 − m·g is a rounding error of U1 ≈ 9.81 N at most: a few ulp (~2e-15 N each).
    assert abs(calibration.hover_residual(P)) <= 4 * math.ulp(P.m * P.g)


def test_hover_case_holds_pose(runs):
    # Net force zero to rounding (see test_reference's hover test): 1e-9 over 5 s.
    for name in ("X", "Y", "Z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"):
        np.testing.assert_allclose(runs[1][name], 0.0, rtol=0, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("figure", sorted(paper.FITS))
def test_paper_set_meets_every_published_fit_within_its_tolerance(runs, figure):
    fit = paper.FITS[figure]
    run = runs[fit.case]
    inside = paper.in_window(fit, run["time"])
    # The windows hold 301 (angles) or 201 (positions) communication points.
    assert (
        inside.sum() == round((fit.window[1] - fit.window[0]) / calibration.COMMUNICATION_STEP) + 1
    )
    residual = paper.relative_difference(fit, run["time"][inside], run[fit.variable][inside])
    assert np.max(np.abs(residual)) <= fit.tolerance  # the tolerances are the project's, paper.py


def test_table1_cases_move_the_vehicle_the_way_the_paper_describes(runs):
    end = -1
    # Case 2: U2 > 0 rolls positively and moves along −Y_B (eq. 18 and text).
    assert runs[2]["phi"][end] > 0 and runs[2]["Y"][end] < 0
    # Case 3: U3 > 0 pitches positively and moves along +X_B (eq. 19 and text).
    assert runs[3]["theta"][end] > 0 and runs[3]["X"][end] > 0
    # Case 4: U4 > 0 yaws positively, without roll or pitch.
    assert runs[4]["psi"][end] > 0
    assert runs[4]["phi"][end] == 0.0 and runs[4]["theta"][end] == 0.0
    # Tilting spills vertical thrust: the vehicle sinks in cases 2 and 3 (Fig. 6).
    assert runs[2]["Z"][end] < 0 and runs[3]["Z"][end] < 0


def test_stored_ratios_minimise_the_fit_residuals():
    # The stored Ixx and d are the least-squares optimum rounded to 4 digits
    # (at most 0.05 % off); moving either ratio by 1 % must make the fit worse.
    def objective(P, figures):
        return calibration.objective(
            calibration.fit_residuals(calibration.simulate_cases(P, figures), figures)
        )

    roll_pitch, yaw = (8, 9, 11, 12), (14,)
    for figures, name in ((roll_pitch, "Ixx"), (yaw, "d")):
        best = objective(PAPER_SET, figures)
        for factor in (0.99, 1.01):
            changed = {name: getattr(PAPER_SET, name) * factor}
            if name == "Ixx":
                changed["Iyy"] = changed["Ixx"]
            assert objective(replace(PAPER_SET, **changed), figures) > best, (name, factor)


def test_rotor_inertia_has_no_effect_on_the_table1_cases():
    # In cases 2 and 3 Ω = 0; in case 4 p = q = 0: the gyroscopic torque
    # (−Jtp·q·Ω, Jtp·p·Ω, 0) vanishes identically, so the runs agree bit for bit.
    no_rotor = replace(PAPER_SET, Jtp=0.0)
    for case in (2, 3, 4):
        a = ref.simulate(paper.CASES[case], PAPER_SET, stop_time=1.0, step=0.01)
        b = ref.simulate(paper.CASES[case], no_rotor, stop_time=1.0, step=0.01)
        for name in ref.OUTPUT_NAMES:
            assert np.array_equal(a[name], b[name]), (case, name)


def test_parameter_file_keeps_its_format_with_a_unit_origin_and_note_per_value():
    with open(calibration.PARAMETER_SET_PATH, "rb") as stream:
        table = tomllib.load(stream)
    assert table["name"] == "paper"
    assert table["title"] and table["source"]
    assert list(table["parameters"]) == list(ref.PARAMETER_UNITS)
    for name, entry in table["parameters"].items():
        assert set(entry) == {"value", "unit", "origin", "note"}, name
        assert entry["unit"] == ref.PARAMETER_UNITS[name], name
        assert entry["origin"] in {"chosen", "calibrated", "derived", "guessed"}, name
        assert entry["note"].strip(), name
    origins = {name: entry["origin"] for name, entry in table["parameters"].items()}
    assert origins["b"] == "derived" and origins["Jtp"] == "guessed"
    assert origins["Ixx"] == origins["d"] == "calibrated"


def test_izz_is_the_planar_frame_sum_of_ixx_and_iyy():
    assert PAPER_SET.Ixx == PAPER_SET.Iyy
    assert PAPER_SET.Izz == PAPER_SET.Ixx + PAPER_SET.Iyy  # exact: doubling is exact


def test_parameter_set_text_reads_back_and_is_written_atomically(tmp_path):
    result = calibration.Calibration(
        guesses={},
        k_optimal=PAPER_SET.b * PAPER_SET.l / PAPER_SET.Ixx,
        kappa_optimal=PAPER_SET.d / PAPER_SET.Izz,
        evaluations=0,
        parameters=PAPER_SET,
        runs={},
        implied_g={},
    )
    text = calibration.parameter_set_text(result)
    target = tmp_path / "paper.toml"
    target.write_text("old contents")
    calibration.write_text_atomically(target, text)
    assert ref.Parameters.from_toml(target) == PAPER_SET
    assert [p.name for p in tmp_path.iterdir()] == ["paper.toml"]  # no temporary file left
    # The stored file is exactly what the script writes for these values.
    assert calibration.PARAMETER_SET_PATH.read_text(encoding="utf-8") == text


def test_small_angle_guesses_follow_from_the_printed_t_squared_coefficients():
    guesses = calibration.small_angle_ratios()
    c = (math.pi / 30) ** 2
    # φ = ½·k·c·(3761² − 3759²)·t² rad = 1.2373·t² deg; ψ likewise with 2·(3761² − 3759²).
    expected_k = 2 * math.radians(1.2373) / (c * (3761**2 - 3759**2))
    expected_kappa = 2 * math.radians(0.2211) / (c * 2 * (3761**2 - 3759**2))
    assert guesses["k (Fig. 8)"] == pytest.approx(
        expected_k, rel=1e-9
    )  # ω² rounding, as in controls
    assert guesses["kappa (Fig. 14)"] == pytest.approx(expected_kappa, rel=1e-9)
    k = PAPER_SET.b * PAPER_SET.l / PAPER_SET.Ixx
    # The single-fit guesses differ by 2.3 %; the least-squares k, pulled by
    # all four roll and pitch fits, stays within 3 % of each.
    assert k == pytest.approx(guesses["k (Fig. 8)"], rel=0.03)
    assert k == pytest.approx(guesses["k (Fig. 11)"], rel=0.03)
