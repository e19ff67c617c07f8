"""The native batch path equals the FMU bit for bit, on any core count."""

from __future__ import annotations

import os

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu import fmu as fmu_module
from quadfmu.batch import (
    INITIAL_NAMES,
    OUTPUT_NAMES,
    PARAMETER_NAMES,
    parameter_defaults,
    run_batch,
)
from quadfmu.errors import OptionError, ParameterValueError, RpmError, UnknownNameError


def random_batch(n, seed, *, rows=6):
    rng = np.random.default_rng(seed)
    rpm = 3760 + rng.uniform(-15, 15, size=(n, rows, 4))
    params = {"m": rng.uniform(0.95, 1.05, n), "Ixx": rng.uniform(0.014, 0.017, n),
              "Jtp": rng.uniform(0, 1e-4, n)}
    initial = {"Z": rng.uniform(0, 3, n), "psi": rng.uniform(-3, 3, n),
               "p": rng.uniform(-0.3, 0.3, n), "Xdot": rng.uniform(-1, 1, n)}
    return rpm, params, initial


def test_output_layout_is_the_fmus(fmu_path):
    table = fmu_module.variable_table()["variable"]
    outputs = [v["name"] for v in table if v["causality"] == "output"]
    assert OUTPUT_NAMES == tuple(outputs)
    # Every parameter in the table's order, but the two settings run_batch takes apart.
    parameters = [v["name"] for v in table if v["causality"] == "parameter"]
    assert list(PARAMETER_NAMES) == [
        name for name in parameters if name not in ("internal_step", "formulation")]
    assert set(INITIAL_NAMES) == {v["name"] for v in table if v.get("initial") == "exact"
                                  and v["causality"] == "output"}


@pytest.mark.parametrize("formulation", [1, 2])
def test_batch_equals_fmu_bit_for_bit(fmu_path, formulation):
    n, step, stop = 4, 0.01, 1.2
    rpm, params, initial = random_batch(n, seed=formulation)
    batch = run_batch(rpm=rpm, stop_time=stop, step=step, params=params, initial=initial,
                      formulation=formulation, rpm_interval=0.2)
    for i in range(n):
        s = Slave(fmu_path, instance_name=f"v{i}").initialize(
            formulation=formulation,
            **{k: v[i] for k, v in params.items()}, **{k: v[i] for k, v in initial.items()},
            **dict(zip(("n1", "n2", "n3", "n4"), rpm[i, 0], strict=True)))
        rows = s.run(stop, step, list(OUTPUT_NAMES), lambda k, i=i: rpm[i, k // 20])
        s.free()
        for name in OUTPUT_NAMES:
            # The same core functions and sub-steps: exact equality, not closeness.
            np.testing.assert_array_equal(batch[name][i], np.array(rows[name]), err_msg=name)


def test_threads_give_the_same_results_as_one_thread():
    rpm, params, initial = random_batch(33, seed=9)
    one = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial, threads=1)
    two = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial, threads=2)
    every = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial, threads=0)
    np.testing.assert_array_equal(one.records, two.records)
    np.testing.assert_array_equal(one.records, every.records)


@pytest.mark.parametrize("per_vehicle", ["none", "params", "initial", "inputs", "all"])
def test_inputs_shared_by_every_vehicle_fly_as_the_same_given_per_vehicle(per_vehicle):
    """What every vehicle shares is passed to the C core as one row (a stride of zero); given
    instead as one row per vehicle, it must fly the same, bit for bit, whichever part is
    shared. The vehicles differ by their formulation and the wind only where `inputs` are
    per vehicle."""
    n = 19  # blocks of 8: full and partial
    form = np.array([1, 2] * 9 + [1])
    shared = dict(rpm=[3770.0, 3750.0, 3761.0, 3758.0], params={"m": 0.7, "Jtp": 2e-5},
                  initial={"Z": 1.0, "p": 0.2}, wind_E=[1.0, -0.5, 0.0])
    given = dict(shared)
    if per_vehicle in ("params", "all"):
        given["params"] = {k: np.full(n, v) for k, v in shared["params"].items()}
    if per_vehicle in ("initial", "all"):
        given["initial"] = {k: np.full(n, v) for k, v in shared["initial"].items()}
    if per_vehicle in ("inputs", "all"):
        given["rpm"] = np.tile(shared["rpm"], (n, 1))
        given["wind_E"] = np.tile(shared["wind_E"], (n, 1))
    a = run_batch(**shared, formulation=form, stop_time=0.5, threads=2)
    b = run_batch(**given, formulation=form, stop_time=0.5, threads=2)
    np.testing.assert_array_equal(a.records, b.records)
    assert a.parameters["m"].shape == (n,) and np.all(a.parameters["m"] == 0.7)
    assert np.ptp(a.records[:, -1, OUTPUT_NAMES.index("Y")]) > 0  # the frames differ


def test_record_every_and_final_only_agree():
    rpm, params, initial = random_batch(3, seed=4)
    full = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial)
    sparse = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial, record_every=6)
    final = run_batch(rpm=rpm, stop_time=0.6, params=params, initial=initial, record_every=0)
    np.testing.assert_array_equal(sparse.records, full.records[:, ::6])
    np.testing.assert_array_equal(final.final, full.records[:, -1])
    # k * 0.06 against 6k * 0.01: the same times, rounded differently (ulps of <= 0.6 s).
    np.testing.assert_allclose(sparse.time, full.time[::6], rtol=0, atol=1e-15)
    with pytest.raises(OptionError, match="record_every=0"):
        final["X"]


def test_overflowing_vehicle_stops_and_is_reported_others_fly_on():
    # A legal but absurd mass: the thrust acceleration overflows a double in one step.
    m = np.array([1.0, 1e-306])
    r = run_batch(rpm=[1e5, 1e5, 1e5, 1e5], stop_time=3.0, step=1.0, internal_step=1.0,
                  params={"m": m})
    assert r.failed_step[0] == -1 and r.failed_step[1] >= 0
    assert np.all(np.isfinite(r.records))  # the FMU's rule: refuse the step, keep the state


@pytest.mark.parametrize("kwargs, error, words", [
    ({"rpm": [3760, 3760, -1, 3760]}, RpmError, "rpm n[0, 0, 2] = -1.0 must be finite and >= 0"),
    ({"rpm": [3760, 3760, 3760]}, RpmError, "4 values"),
    ({"rpm": [3760] * 4, "params": {"m": 0.0}}, ParameterValueError,
     "parameter m[0] = 0.0 must be finite and > 0 and <= 10000 kg"),
    ({"rpm": [3760] * 4, "params": {"Ixy": 1.0}}, UnknownNameError, "did you mean 'Iyy' or 'Ixx'"),
    ({"rpm": [3760] * 4, "initial": {"Z": np.nan}}, ParameterValueError, "initial value Z"),
    ({"rpm": [3760] * 4, "stop_time": -1.0}, OptionError, "stop_time = -1.0"),
    ({"rpm": [3760] * 4, "stop_time": 0.015}, OptionError, "whole number of steps"),
    ({"rpm": [3760] * 4, "formulation": 3}, OptionError, "formulation must be 1 or 2"),
    ({"rpm": np.full((3, 4), 3760.0), "params": {"m": [1.0, 1.1]}}, OptionError,
     "number of vehicles"),
])
def test_bad_batch_input_is_named(kwargs, error, words):
    kwargs.setdefault("stop_time", 0.1)
    with pytest.raises(error) as info:
        run_batch(**kwargs)
    assert words in str(info.value)


def test_batch_equals_quadfmu_simulate_row_for_row(fmu_path):
    import quadfmu

    rng = np.random.default_rng(21)
    rows = 3760 + rng.uniform(-10, 10, size=(120, 4))
    api = quadfmu.simulate(rows, stop_time=1.2, step=0.01, initial={"Z": 2.0, "r": 0.1})
    batch = run_batch(rpm=rows[None], stop_time=1.2, step=0.01, rpm_interval=0.01,
                      initial={"Z": 2.0, "r": 0.1})
    np.testing.assert_array_equal(batch.time, api.time)
    for name in OUTPUT_NAMES:
        # Same C code, same inputs, and the same row convention (U1..U4 at t_k+1 are
        # those of the step that ended there): exact equality.
        np.testing.assert_array_equal(batch[name][0], api[name], err_msg=name)


def test_batch_equals_fmu_with_every_parameter_off_its_default(fmu_path):
    extras = {"tau_rotor": 0.03, "drag_lin": 0.2, "drag_quad": 0.05, "drag_rot": 1e-3,
              "configuration": 2, "ground": 1, "ground_effect_radius": 0.12, "n_max": 3770.0}
    # The paper's parameters each scaled by its own factor, so that a parameter read from
    # another's place in the batch row changes the flight.
    paper = parameter_defaults()
    for k, name in enumerate(("g", "l", "Ixx", "Iyy", "Izz", "b", "d", "Jtp", "m")):
        extras[name] = paper[name] * (1.0 + 0.01 * (k + 1))
    rpm = np.array([[3765.0, 3755.0, 3780.0, 3752.0]])
    batch = run_batch(rpm=rpm, stop_time=1.0, step=0.01, params=extras,
                      initial={"Z": 0.3, "Xdot": 1.0})
    s = Slave(fmu_path).initialize(**extras, Z=0.3, Xdot=1.0,
                                   **dict(zip(("n1", "n2", "n3", "n4"), rpm[0], strict=True)))
    rows = s.run(1.0, 0.01, list(OUTPUT_NAMES))
    s.free()
    for name in OUTPUT_NAMES:
        np.testing.assert_array_equal(batch[name][0], np.array(rows[name]), err_msg=name)
    # The lag has settled after 33 time constants (exp(-33) of the start's offset is below
    # 1e-12 rpm; seen: exact); n3 is held to n_max.
    assert batch.final_value("n1_actual")[0] == pytest.approx(3765.0, abs=1e-9)
    assert batch.final_value("n3_actual")[0] == pytest.approx(3770.0, abs=1e-9)


def test_a_checkout_reads_its_tables_once_until_one_changes(tmp_path, monkeypatch):
    # Reading the tables took ~60 ms, paid by every run_batch before its flight.
    module = fmu_module._build_module()
    calls = []
    real = module.artefacts
    monkeypatch.setattr(module, "artefacts", lambda *a, **k: calls.append(a) or real(*a, **k))
    fmu_module._checkout_artefacts.cache_clear()
    first = fmu_module.artefact_list()
    assert fmu_module.artefact_list() == first
    assert len(calls) == (0 if fmu_module.installed_dir() else 1)
    # A table edited (or added) is seen at the next call.
    table = tmp_path / "model.toml"
    table.write_text("")
    monkeypatch.setattr(fmu_module, "FMU_SRC", tmp_path)
    before = fmu_module._table_stamps()
    stat = table.stat()
    os.utime(table, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert fmu_module._table_stamps() != before
    (tmp_path / "other.toml").write_text("")
    assert len(fmu_module._table_stamps()) == len(before) + 1
    fmu_module._checkout_artefacts.cache_clear()


def test_a_subnormal_mass_with_its_rotors_stopped_falls_freely():
    # The derivative multiplies by 1/m, which overflows for a subnormal mass (the range allows
    # any m > 0): zero thrust times infinity would be NaN where zero over m is zero.
    r = run_batch(rpm=[0.0] * 4, stop_time=0.1, step=0.01, params={"m": [1.0, 1e-310]},
                  initial={"Z": 10.0})
    assert np.all(r.failed_step == -1)
    np.testing.assert_array_equal(r["Z"][1], r["Z"][0])


POSE = ["X", "Y", "Z", "phi", "theta", "psi"]


@pytest.mark.parametrize("formulation", [1, 2])
def test_recording_some_outputs_gives_the_full_records_columns_bit_for_bit(formulation):
    """record= computes only what the asked outputs need (the Euler angles of the whole block
    at once, the controls and the pack only when asked): the values must be the full record's,
    in the order asked, whether drive outputs are among them or not, as float64 and as the
    float64 values rounded once to float32."""
    rpm, params, initial = random_batch(11, seed=30 + formulation)
    params["tau_rotor"] = 0.02  # n*_actual and U* from the lagging rotor states
    common = dict(rpm=rpm, stop_time=0.6, params=params, initial=initial,
                  formulation=formulation, rpm_interval=0.1, record_every=3)
    full = run_batch(**common)
    # The final outputs come from the FMU's phys_outputs, apart from the recording code.
    np.testing.assert_array_equal(full.records[:, -1], full.final)
    for names in (POSE, ["psi", "qz", "U3", "X", "n2_actual", "P_batt"], ["w"],
                  ["Z", "theta", "U1"]):
        some = run_batch(**common, record=names)
        assert some.records.shape == (11, full.records.shape[1], len(names))
        assert some.recorded == tuple(names)
        np.testing.assert_array_equal(
            some.records, full.records[:, :, [OUTPUT_NAMES.index(n) for n in names]])
        np.testing.assert_array_equal(some.final, full.final)
        single = run_batch(**common, record=names, dtype="float32")
        assert single.records.dtype == np.float32
        np.testing.assert_array_equal(single.records, some.records.astype(np.float32))
    assert np.ptp(full["phi"]) > 0 and np.ptp(full["psi"]) > 0  # the angles move


def test_a_callers_buffer_is_recorded_into_and_reused():
    rpm, params, initial = random_batch(9, seed=12)
    common = dict(rpm=rpm, stop_time=0.3, params=params, initial=initial, record=POSE)
    fresh = run_batch(**common)
    out = np.full(fresh.records.shape, np.nan)  # anything left unwritten stays NaN
    for _ in range(2):
        again = run_batch(**common, out=out)
        assert again.records is out
        np.testing.assert_array_equal(out, fresh.records)
    single = np.full(fresh.records.shape, np.nan, dtype=np.float32)
    run_batch(**common, out=single, dtype="float32")
    np.testing.assert_array_equal(single, fresh.records.astype(np.float32))


@pytest.mark.parametrize("kwargs, words", [
    ({"record": "X"}, "record = 'X' must be a list of output names"),
    ({"record": []}, "record = [] names no output"),
    ({"record": ["X", "X"]}, "names 'X' twice"),
    ({"record": [3]}, "3 is not an output name"),
    ({"dtype": "float16"}, "dtype = 'float16' must be 'float64' or 'float32'"),
    ({"out": np.empty((2, 11, 6))}, "out has shape (2, 11, 6); this run records (3, 11, 6)"),
    ({"out": np.empty((3, 11, 6), np.float32)}, "out has dtype float32; this run records float64"),
    ({"out": np.empty((3, 11, 12))[:, :, ::2]}, "out must be a C-contiguous"),
    ({"out": [[0.0]]}, "out must be a numpy array, got list"),
    ({"out": np.empty((3, 11, 6)), "record_every": 0}, "record_every=0 records nothing"),
])
def test_bad_record_dtype_or_buffer_is_named(kwargs, words):
    kwargs = {"record": POSE, **kwargs}
    with pytest.raises(OptionError) as info:
        run_batch(rpm=np.full((3, 4), 3760.0), stop_time=0.1, **kwargs)
    assert words in str(info.value)


def test_an_output_not_recorded_is_named_and_unknown_names_still_are():
    r = run_batch(rpm=[3760.0] * 4, stop_time=0.1, record=["Z"])
    assert r["Z"].shape == (1, 11)
    with pytest.raises(OptionError, match="output 'U1' was not recorded"):
        r["U1"]
    assert r.final_value("U1").shape == (1,)
    with pytest.raises(UnknownNameError):
        run_batch(rpm=[3760.0] * 4, stop_time=0.1, record=["Zed"])
