"""QuadHover.ssp: the SSD against the SSP 1.0 schema, and the pair flown in libcosim from the
SSP, coupled by name, at 1, 10 and 20 ms; the same loop as quadfmu.simulate with the master's
one-step delay."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

import quadfmu
from quadfmu.control import LQR, CascadedPID, Setpoint
from quadfmu.fmu import system

pytest.importorskip("libcosimpy.CosimExecution")


def test_ssd_is_valid_against_the_ssp_schema(hover_ssp_path):
    import fmpy
    import xmlschema

    schema = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    with zipfile.ZipFile(hover_ssp_path) as z:
        names = z.namelist()
        ssd = z.read("SystemStructure.ssd")
    xmlschema.XMLSchema10(str(schema)).validate(ssd)  # raises on the first violation
    assert {"resources/Quadcopter.fmu", "resources/QuadController.fmu"} <= set(names)


def test_ssd_connects_by_name_and_sets_the_take_off(hover_ssp_path):
    from pyssp_standard import SSP

    with SSP(hover_ssp_path, mode="r") as ssp, ssp.system_structure as ssd:
        pairs = {(c.start_element, c.start_connector, c.end_element, c.end_connector)
                 for c in ssd.connections()}
    assert pairs == {
        *[("quadcopter", n, "controller", n) for n in system.STATE_NAMES],
        *[("controller", n, "quadcopter", n) for n in system.RPM_NAMES],
    }
    assert system.ssd_parameters(hover_ssp_path)["controller"]["Z_ref"] == 1.0


@pytest.mark.parametrize("step, mode", [(0.001, 1), (0.01, 1), (0.02, 1), (0.01, 2)])
def test_libcosim_flies_to_the_setpoint_and_stays(hover_ssp_path, step, mode):
    run = system.run_libcosim(hover_ssp_path, stop_time=10.0, step=step,
                              start_values={system.CONTROLLER: {"mode": mode}})
    t = run["time"]
    error = np.sqrt((run["X"] - 1.0) ** 2 + run["Y"] ** 2 + (run["Z"] - 1.0) ** 2)
    assert np.all(error[t >= 5.0] < 0.02)  # the brief's 2 cm, from 5 s to 10 s
    assert error[0] > 1.4  # it started 1.41 m away


@pytest.mark.parametrize("mode, cls, tolerance", [
    # The LQR: equal to rounding (3e-15 m seen), so a gain or sign wrong in either shows.
    (1, LQR, 1e-9),
    # The PID: its integrator sums the late state's error over one step more in the FMU than
    # in the delayed Python controller (0.1 mm seen over 10 s): the brief's 1 mm.
    (2, CascadedPID, 1e-3),
])
def test_libcosim_loop_equals_quadfmu_simulate_with_the_masters_delay(hover_ssp_path, mode,
                                                                      cls, tolerance):
    """libcosim steps both FMUs side by side: quadfmu.simulate with system.delayed flies the
    Python controller the same way. Two implementations of one controller checking each
    other."""
    run = system.run_libcosim(hover_ssp_path, stop_time=10.0, step=0.01,
                              start_values={system.CONTROLLER: {"mode": mode}})
    ctrl = system.delayed(cls("paper", setpoint=Setpoint(X=1.0, Z=1.0)))
    ref = quadfmu.simulate(ctrl, stop_time=10.0, step=0.01, parameters={"formulation": 2})
    for name in ("X", "Y", "Z"):
        assert np.max(np.abs(run[name][1:] - ref[name][1:])) < tolerance, name


def test_a_push_is_rejected_within_a_centimetre_in_five_seconds(hover_ssp_path):
    """1 N along X_E for 0.5 s after settling (at 6 s), then back within 1 cm by 11.5 s."""
    def push(t):
        return {"Fx_E": 1.0} if 6.0 <= t < 6.5 - 1e-9 else {}

    run = system.run_libcosim(hover_ssp_path, stop_time=12.0, step=0.01, overrides=push)
    t = run["time"]
    error = np.sqrt((run["X"] - 1.0) ** 2 + run["Y"] ** 2 + (run["Z"] - 1.0) ** 2)
    assert np.max(error[(t > 6.0) & (t < 8.0)]) > 0.02  # the push did move it
    assert np.all(error[t >= 11.5] < 0.01)  # the brief's 1 cm within 5 s of the push's end


def test_quadfmu_system_equals_libcosim(hover_ssp_path):
    """quadfmu.system.run (fmpy's FMU API, libcosim's algorithm) and libcosim itself."""
    ours = system.run(hover_ssp_path, stop_time=4.0, step=0.01)
    theirs = system.run_libcosim(hover_ssp_path, stop_time=4.0, step=0.01)
    for name in system.STATE_NAMES:
        # The same FMUs in the same order of calls: equal to rounding (7e-16 m seen); a
        # master that let the controller see the new state first differs by centimetres.
        assert np.max(np.abs(ours[name] - theirs[name])) < 1e-9, name


def test_fmpy_simulate_ssp_flies_the_same_system(hover_ssp_path):
    """fmpy 0.3.32's simulate_ssp: it takes the SSD's start values only as a parameter set,
    and starts every connection at 0, so its first 10 ms fly with the rotors stopped. Given
    the same, libcosim flies the same trajectory."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    parameter_set = ParameterSet()
    parameter_set.parameters = []
    for component, values in system.ssd_parameters(hover_ssp_path).items():
        for name, value in values.items():
            p = Parameter()
            p.name, p.value = f"{component}.{name}", value
            p.type = "Integer" if isinstance(value, int) else "Real"
            parameter_set.parameters.append(p)
    h = 0.01
    fmpy_rows = simulate_ssp(str(hover_ssp_path), stop_time=6.0, step_size=h,
                             parameter_set=parameter_set)
    stopped = {n: 0.0 for n in system.RPM_NAMES}
    cosim = system.run_libcosim(hover_ssp_path, stop_time=6.0, step=h,
                                overrides=lambda t: stopped if t < h / 2 else {})
    # fmpy's row k holds the outputs after step k (labelled with the step's start time) and
    # adds steps while its accumulated time is below stop_time.
    k = min(len(fmpy_rows), len(cosim["X"]) - 1)
    for name in system.STATE_NAMES:
        ours = cosim[name][1:k + 1]
        theirs = fmpy_rows[f"quadcopter.{name}"][:k]
        assert np.max(np.abs(ours - theirs)) < 1e-9, name  # as above, 1e-15 m seen
    assert abs(cosim["X"][-1] - 1.0) < 0.02  # and it flew


def test_cli_system_writes_the_csv_of_simulate(hover_ssp_path, tmp_path):
    import json
    import subprocess
    import sys

    from quadfmu.fmu.result import read_csv

    out = tmp_path / "run.csv"
    done = subprocess.run([sys.executable, "-m", "quadfmu", "system", str(hover_ssp_path),
                           "--stop-time", "3", "--output", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = read_csv(out)
    sim = quadfmu.simulate((3760.0,) * 4, stop_time=0.02)
    assert list(result.values) == list(sim.values)  # the columns of quadfmu simulate
    assert abs(result["Z"][-1] - 1.0) < 0.05 and result["X"][-1] > 0.9  # it flew
    meta = json.loads((tmp_path / "run.csv.json").read_text())
    assert meta["settings"]["system"]["controller"]["X_ref"] == 1.0
    bad = subprocess.run([sys.executable, "-m", "quadfmu", "system", str(hover_ssp_path),
                          "--set", "controller.nope=1"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "controller" in bad.stderr and "nope" in bad.stderr


def test_the_same_fmus_give_a_byte_identical_ssp(fmu_path, controller_fmu_path, tmp_path):
    """Written 2 s apart (the zip format's clock ticks in 2 s): the archive must carry
    neither the time it was written nor its files' times."""
    import time

    first = system.write_hover_ssp(tmp_path / "a.ssp", quadcopter_fmu=fmu_path,
                                   controller_fmu=controller_fmu_path)
    time.sleep(2.1)
    second = system.write_hover_ssp(tmp_path / "b.ssp", quadcopter_fmu=fmu_path,
                                    controller_fmu=controller_fmu_path)
    assert first.read_bytes() == second.read_bytes()
    assert oct(first.stat().st_mode & 0o777) == "0o644"
