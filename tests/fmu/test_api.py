"""quadfmu.simulate and its Result, as a Python user calls them: every form of rotor-speed
input, the metadata a result carries, the CSV round trip, and every error the API names."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv as fmpy_read_csv
from fmpy.util import write_csv as fmpy_write_csv

import quadfmu
from quadfmu.fmu import inputs, simulation
from quadfmu.model.paper import CASES, HOVER_RPM

STOP, STEP = 5.0, 0.01
CASE2 = CASES[2]


@pytest.fixture(scope="module")
def case2():
    return quadfmu.simulate(CASE2, stop_time=STOP, step=STEP)


def _assert_same_run(a, b):
    """Two results of the same FMU run: the same time grid and the same numbers, bit for
    bit (the FMU is deterministic and both runs make the same fmi2 calls)."""
    np.testing.assert_array_equal(a.time, b.time)
    assert a.names == b.names
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


# ---- constant speeds and the result's metadata -----------------------------------------


def test_hover_rpm_holds_pose_for_five_seconds():
    result = quadfmu.simulate((HOVER_RPM,) * 4, stop_time=STOP)
    # Issue 2's hover criterion: the paper set hovers exactly at 3760 rpm, so the pose
    # moves only by rounding, far below 1e-9 m and 1e-9 rad.
    for name in ("X", "Y", "Z", "phi", "theta", "psi"):
        assert np.max(np.abs(result[name])) < 1e-9, name


def test_result_carries_units_parameters_and_fmu_identity(case2, fmu_path):
    md = read_model_description(str(fmu_path))
    assert case2.fmu.guid == md.guid
    assert case2.fmu.path == str(fmu_path.resolve())
    assert case2.units["n1"] == "rpm" and case2.units["phi"] == "rad"
    assert case2.units["U1"] == "N" and case2.units["U4"] == "N.m" and case2.units["qw"] == ""
    paper = quadfmu.load_parameter_set("paper").values()
    assert {k: case2.parameters[k] for k in paper} == paper
    assert case2.parameters["formulation"] == 1 and case2.settings["formulation"] == "body"
    assert case2.parameter_set is None  # the FMU's own defaults
    assert case2.names[:4] == inputs.INPUT_NAMES
    assert set(case2.names[4:]) == set(simulation.output_names())


def test_time_is_start_plus_k_times_step(case2):
    # t_k = k*h exactly, never accumulated: compare bit for bit with numpy's k*h.
    np.testing.assert_array_equal(case2.time, np.arange(501) * STEP)


def test_result_gives_variables_by_item_and_attribute(case2):
    assert case2.Y is case2["Y"]
    assert case2["time"] is case2.time
    assert len(case2) == 501 and "phi" in case2 and "nope" not in case2
    final = case2.final()
    assert final["time"] == STOP and final["n2"] == 3759.0
    assert case2.at(2.0)["phi"] == case2["phi"][200]
    with pytest.raises(quadfmu.UnknownNameError, match="did you mean 'phi'"):
        case2["phii"]


def test_outputs_option_records_only_the_named_outputs():
    result = quadfmu.simulate(CASE2, stop_time=0.1, outputs=["phi", "Z"])
    assert result.names == ("n1", "n2", "n3", "n4", "Z", "phi")  # the FMU's order


def test_parameter_set_and_overrides_reach_the_fmu():
    result = quadfmu.simulate((1946.0,) * 4, stop_time=0.5, parameter_set="os4",
                              parameters={"m": 0.6, "internal_step": 5e-4})
    assert result.parameter_set == "os4"
    assert result.parameters["l"] == 0.232 and result.parameters["m"] == 0.6
    assert result.parameters["internal_step"] == 5e-4
    # 1946 rpm carries 0.53 kg, not 0.6 kg: the heavier vehicle sinks at g*(1 - 0.53/0.6)
    # = 1.14 m/s2, 0.14 m in 0.5 s; 0.1 m is well clear of both 0 and that.
    assert result.final()["Z"] < -0.1


def test_initial_pose_is_applied():
    result = quadfmu.simulate((HOVER_RPM,) * 4, stop_time=1.0,
                              initial={"Z": 10.0, "psi": 0.5, "Xdot": 1.0})
    assert result["Z"][0] == 10.0 and result["psi"][0] == 0.5
    # Level hover with an initial velocity: X grows at 1 m/s, Z and psi stay (rounding).
    assert abs(result.final()["X"] - 1.0) < 1e-9
    assert abs(result.final()["Z"] - 10.0) < 1e-9
    assert result.settings["initial"] == {"Z": 10.0, "psi": 0.5, "Xdot": 1.0}


def test_body_and_hybrid_formulations_agree():
    body = quadfmu.simulate(CASES[3], formulation="body")
    hybrid = quadfmu.simulate(CASES[3], formulation="hybrid")
    assert hybrid.settings["formulation"] == "hybrid" and hybrid.parameters["formulation"] == 2
    # The same ODE written in two frames, both by RK4 at 1 ms: they differ by truncation
    # error, far below 1e-6 m over the 5 s the paper shows.
    for name in ("X", "Y", "Z", "theta"):
        assert np.max(np.abs(body[name] - hybrid[name])) < 1e-6, name


# ---- the other forms of rotor-speed input ------------------------------------------------


def test_callable_controller_matches_constant_rpm_bit_for_bit(case2):
    _assert_same_run(quadfmu.simulate(lambda t, outputs: CASE2, stop_time=STOP), case2)


def test_callable_is_called_at_every_communication_point_with_the_outputs():
    calls = []

    def controller(t, outputs):
        calls.append((t, dict(outputs)))
        return CASE2

    result = quadfmu.simulate(controller, stop_time=0.1)
    assert [t for t, _ in calls] == list(result.time[:-1])
    assert set(calls[0][1]) == set(simulation.output_names())
    assert calls[5][1]["phi"] == result["phi"][5]


def test_callable_closes_an_altitude_loop_in_a_few_lines():
    P = quadfmu.load_parameter_set("paper").values()

    def altitude_hold(t, y, target=1.0, kp=4.0, kd=4.0):
        thrust = P["m"] * (P["g"] + kp * (target - y["Z"]) - kd * y["Zdot"])
        n = math.sqrt(max(thrust, 0.0) / (4 * P["b"])) * 30 / math.pi
        return (n, n, n, n)

    result = quadfmu.simulate(altitude_hold, stop_time=8.0)
    # Critically damped at 2 rad/s: after 8 s the error is about 1 m * 17 * e^-16.
    assert abs(result.final()["Z"] - 1.0) < 1e-4
    assert result["Z"].max() < 1.0 + 1e-3  # and it does not overshoot


def test_linear_table_is_sampled_at_each_step_start():
    rows = [(0.0, 3760, 3760, 3760, 3760), (1.0, 3760, 3759, 3760, 3761)]
    result = quadfmu.simulate(rows, stop_time=2.0)
    k = 51  # the row at t = 0.51 s shows the speeds applied from 0.50 s (fmpy's convention)
    # Linear interpolation halfway: 3759.5 up to the rounding of the interpolation weights.
    assert abs(result["n2"][k] - 3759.5) < 1e-9
    assert result["n2"][0] == 3760.0 and result["n2"][-1] == 3759.0


def test_held_table_steps_at_its_breakpoints_and_equals_per_step_rows():
    rows = [(0.0, 3760, 3760, 3760, 3760), (1.0, 3760, 3759, 3760, 3761)]
    held = quadfmu.simulate(rows, stop_time=2.0, interpolation="hold")
    assert held["n2"][100] == 3760.0  # applied over 0.99..1.00 s
    assert held["n2"][101] == 3759.0  # applied over 1.00..1.01 s
    per_step = np.array([CASES[1]] * 100 + [CASE2] * 100, dtype=float)
    _assert_same_run(quadfmu.simulate(per_step, stop_time=2.0), held)


def test_input_file_and_fmpy_signal_equal_the_same_table(tmp_path):
    rows = [(0.0, 3760, 3760, 3760, 3760), (0.5, 3760, 3759, 3760, 3761),
            (0.5, 3759, 3760, 3761, 3760), (1.0, 3759, 3761, 3759, 3761)]
    path = tmp_path / "rpm.csv"
    path.write_text('"time","n1","n2","n3","n4"\n'
                    + "".join(",".join(map(str, r)) + "\n" for r in rows))
    from_table = quadfmu.simulate(rows, stop_time=1.0)
    _assert_same_run(quadfmu.simulate(path, stop_time=1.0), from_table)
    signal = fmpy_read_csv(path)  # the structured array fmpy itself makes of the file
    _assert_same_run(quadfmu.simulate(signal, stop_time=1.0), from_table)


def test_stop_time_off_the_step_grid_ends_with_a_shorter_step():
    constant = quadfmu.simulate(CASE2, stop_time=0.105, step=0.01)
    controlled = quadfmu.simulate(lambda t, y: CASE2, stop_time=0.105, step=0.01)
    assert constant.time[-1] == 0.105 and len(constant) == 12
    _assert_same_run(controlled, constant)


# ---- the CSV round trip ---------------------------------------------------------------


def test_csv_round_trip_keeps_numbers_and_metadata(case2, tmp_path):
    path = case2.to_csv(tmp_path / "run.csv")
    back = quadfmu.read_csv(path)
    _assert_same_run(back, case2)
    assert back.units == case2.units and back.parameters == case2.parameters
    assert back.fmu == case2.fmu and back.settings == case2.settings
    meta = json.loads((tmp_path / "run.csv.json").read_text())
    assert meta["fmu"]["guid"] == case2.fmu.guid
    assert not list(tmp_path.glob("*.part"))


def test_csv_is_the_format_fmpy_reads(case2, tmp_path):
    signal = fmpy_read_csv(case2.to_csv(tmp_path / "run.csv"))
    np.testing.assert_array_equal(signal["time"], case2.time)
    np.testing.assert_array_equal(signal["Y"], case2["Y"])


def test_read_csv_of_an_fmpy_result_takes_units_from_the_variable_table(case2, tmp_path):
    structured = np.array(list(zip(case2.time, case2["X"], case2["phi"], strict=True)),
                          dtype=[("time", float), ("X", float), ("phi", float)])
    fmpy_write_csv(tmp_path / "fmpy.csv", structured)
    back = quadfmu.read_csv(tmp_path / "fmpy.csv")
    np.testing.assert_array_equal(back["phi"], case2["phi"])
    assert back.units == {"X": "m", "phi": "rad"} and back.parameters == {}
    assert back.fmu is None


def test_to_csv_leaves_the_old_file_whole_when_writing_fails(case2, tmp_path, monkeypatch):
    path = tmp_path / "run.csv"
    path.write_text("old\n")

    def refuse(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr("quadfmu_build.files.os.replace", refuse)
    # The error names the file asked for, not the temporary one beside it.
    with pytest.raises(OSError, match=f"cannot write {path}: disk full"):
        case2.to_csv(path)
    assert path.read_text() == "old\n"
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_read_csv_names_the_line_of_a_bad_value(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text('"time","X"\n0,1\n0.01,x\n')
    with pytest.raises(quadfmu.ResultFileError, match=r"line 3, column 2 \(X\)"):
        quadfmu.read_csv(path)


def test_to_dataframe_has_time_units_and_parameters(case2):
    pytest.importorskip("pandas")
    df = case2.to_dataframe()
    assert list(df.columns) == ["time", *case2.names]
    np.testing.assert_array_equal(df["Z"].to_numpy(), case2["Z"])
    assert df.attrs["units"]["Z"] == "m" and df.attrs["parameters"]["m"] == 1.0


# ---- errors, raised before the FMU is touched -------------------------------------------


@pytest.fixture
def no_fmu(monkeypatch):
    """Fails the test if simulate gets as far as finding or loading the FMU."""

    def touched(*args, **kwargs):
        raise AssertionError("the FMU was touched before the options were checked")

    monkeypatch.setattr(simulation, "ensure_fmu", touched)
    monkeypatch.setattr(simulation, "_load_model", touched)


BAD_OPTIONS = [
    ({"parameters": {"mass": 1.0}}, quadfmu.UnknownNameError, "unknown parameter 'mass'"),
    ({"parameters": {"Ix": 1.0}}, quadfmu.UnknownNameError, "did you mean 'Ixx'"),
    ({"outputs": ["phii"]}, quadfmu.UnknownNameError, "unknown output 'phii'; did you mean 'phi'"),
    ({"initial": {"z": 1.0}}, quadfmu.UnknownNameError, "did you mean 'Z'"),
    ({"parameter_set": "os5"}, quadfmu.UnknownNameError, "did you mean 'os4'"),
    ({"stop_time": 0.0}, quadfmu.OptionError, "stop_time = 0.0 must be a finite number > 0"),
    ({"stop_time": -1.0}, quadfmu.OptionError, "stop_time = -1.0 must be a finite number > 0"),
    ({"stop_time": math.inf}, quadfmu.OptionError, "stop_time = inf must be a finite number > 0"),
    ({"stop_time": math.nan}, quadfmu.OptionError, "stop_time = nan must be a finite number > 0"),
    ({"step": 0.0}, quadfmu.OptionError, "^step = 0.0 must be a finite number > 0"),
    ({"step": -0.01}, quadfmu.OptionError, "^step = -0.01 must be a finite number > 0"),
    ({"step": 10.0}, quadfmu.OptionError, "longer than stop_time"),
    ({"parameters": {"m": 0.0}}, quadfmu.ParameterValueError, "m = 0 kg must be > 0"),
    ({"parameters": {"Ixx": math.nan}}, quadfmu.ParameterValueError, "not a finite number"),
    ({"parameters": {"b": -1e-5}}, quadfmu.ParameterValueError, "must be >= 0"),
    ({"parameters": {"formulation": 3}}, quadfmu.ParameterValueError, "must be <= 2"),
    ({"initial": {"Z": math.inf}}, quadfmu.ParameterValueError, "initial Z"),
    ({"formulation": "euler"}, quadfmu.OptionError, "formulation must be 'body'"),
    ({"interpolation": "cubic"}, quadfmu.OptionError, "interpolation must be one of"),
]


@pytest.mark.parametrize(("options", "error", "message"), BAD_OPTIONS,
                         ids=[m for _, _, m in BAD_OPTIONS])
def test_bad_option_raises_a_specific_error_before_the_fmu_is_touched(
        no_fmu, options, error, message):
    with pytest.raises(error, match=message.replace("(", r"\(")):
        quadfmu.simulate(CASE2, **options)


BAD_RPM = [
    ((3760, 3760, 3760, -1), "n4 = -1 rpm is out of range"),
    ((3760, 100001, 3760, 3760), "n2 = 100001 rpm is out of range"),
    ((math.nan, 3760, 3760, 3760), "n1 = nan is not a finite number"),
    ((3760, 3760, 3760), "shape"),
    ([[0, 3760, 3760, 3760, 3760], [-1, 3760, 3760, 3760, 3760]], "times must not decrease"),
    ([[0, 3760, 3760, 3760, 3760], [1, 3760, 3760, -5, 3760]], "n3 = -5 rpm in breakpoint 1"),
    (np.full((7, 4), 3760.0), "7 rows but the run has 500 communication steps"),
    (None, "no rotor speeds given"),
    ("no-such-file.csv", "no such file"),
]


@pytest.mark.parametrize(("rpm", "message"), BAD_RPM, ids=[m for _, m in BAD_RPM])
def test_bad_rotor_speeds_raise_before_the_fmu_is_touched(no_fmu, rpm, message):
    with pytest.raises((quadfmu.RpmError, quadfmu.InputFileError), match=message):
        quadfmu.simulate(rpm)


def test_callable_returning_a_bad_rpm_names_the_time():
    with pytest.raises(quadfmu.RpmError, match=r"n2 = -3 rpm from the rpm callable at t = 0\.5 s"):
        quadfmu.simulate(lambda t, y: (3760, -3 if t >= 0.5 else 3760, 3760, 3760),
                         stop_time=1.0)


BAD_FILES = [
    ('"time","n1","n2","n3","n4"\n0,3760,3760,3760,3760\n1,3760,abc,3760,3761\n',
     3, 3, "'abc' is not a number"),
    ('"time","n1","n2","n3","n4"\n0,3760,3760,3760,3760\n1,3760,3760\n',
     3, None, "3 values, but the header has 5 columns"),
    ('"time","N1","n2","n3","n4"\n0,3760,3760,3760,3760\n', 1, 2, "did you mean 'n1'"),
    ('"time","n1","n2","n3"\n0,3760,3760,3760\n', 1, None, "no column for n4"),
    ('"t","n1","n2","n3","n4"\n0,3760,3760,3760,3760\n', 1, 1, "first column must be 'time'"),
    ('"time","n1","n2","n3","n4"\n1,3760,3760,3760,3760\n0.5,3760,3760,3760,3760\n',
     3, 1, "earlier than 1 s on line 2"),
    ('"time","n1","n2","n3","n4"\n0,3760,3760,3760,3760\n\n1,3760,3760,200000,3760\n',
     4, 4, "200000 rpm is out of range"),
    ('"time","n1","n2","n3","n4"\n0,3760,nan,3760,3760\n', 2, 3, "out of range"),
    ('"time","n1","n2","n3","n4"\n', 1, None, "no data rows"),
    ("", None, None, "the file is empty"),
]


@pytest.mark.parametrize(("text", "line", "column", "message"), BAD_FILES,
                         ids=[m for *_, m in BAD_FILES])
def test_malformed_input_file_names_line_and_column(no_fmu, tmp_path, text, line, column,
                                                     message):
    path = tmp_path / "rpm.csv"
    path.write_text(text)
    with pytest.raises(quadfmu.InputFileError, match=message) as caught:
        quadfmu.simulate(path)
    assert caught.value.line == line and caught.value.column == column
    if line is not None:
        assert f"line {line}" in str(caught.value)


def test_fmu_refusal_reaches_the_exception_with_the_fmus_own_message():
    # The API does not second-guess the FMU's limit on RK4 sub-steps per doStep: the FMU
    # refuses, and its log message (logging is on) is the exception's text.
    with pytest.raises(quadfmu.FMUError, match="RK4 sub-steps of internal_step = 1e-12") \
            as caught:
        quadfmu.simulate(CASE2, parameters={"internal_step": 1e-12})
    assert caught.value.function == "fmi2DoStep"
    with pytest.raises(quadfmu.FMUError, match="RK4 sub-steps"):
        quadfmu.simulate(lambda t, y: CASE2, parameters={"internal_step": 1e-12})


def test_unknown_name_error_lists_valid_names_when_nothing_is_close():
    with pytest.raises(quadfmu.UnknownNameError) as caught:
        quadfmu.simulate(CASE2, parameters={"weight": 1.0})
    assert caught.value.suggestions == ()
    assert "valid names: m, g, l" in str(caught.value)


def test_fmpy_names_give_the_same_run_as_quadfmus():
    rpm = (3760, 3759, 3760, 3761)
    ours = quadfmu.simulate(rpm, stop_time=0.5, step=0.02, parameters={"m": 1.2},
                            initial={"Z": 2.0, "psi": 0.3})
    for fmpy_words in (dict(output_interval=0.02), dict(step_size=0.02)):
        theirs = quadfmu.simulate(rpm, stop_time=0.5, **fmpy_words,
                                  start_values={"m": 1.2, "Z": 2.0, "psi": 0.3})
        assert theirs.settings == ours.settings and theirs.parameters == ours.parameters
        for name in ours.values:
            # One FMU, the same start values and steps: bit for bit.
            np.testing.assert_array_equal(theirs[name], ours[name], err_msg=name)


@pytest.mark.parametrize(("options", "message"), [
    (dict(step=0.01, output_interval=0.02), "name the same communication step; give one"),
    (dict(start_values={"n1": 3760.0}), "n1 is a rotor speed"),
    (dict(start_values={"m": 1.2}, parameters={"m": 1.1}), "m given twice"),
    (dict(start_values={"Z": 1.0}, initial={"Z": 2.0}), "Z given twice"),
    (dict(start_values={"mass": 1.2}), "unknown parameter 'mass'"),
])
def test_fmpy_names_that_disagree_are_refused_before_the_fmu(options, message):
    with pytest.raises(quadfmu.OptionError, match=message):
        quadfmu.simulation.check((3760, 3760, 3760, 3760), **options)
