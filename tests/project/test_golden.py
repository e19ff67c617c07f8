"""The golden test: every FMU's modelDescription.xml and a fixed set of runs, bit for bit
those of main 52a7279 (before the issue-22 redesign).

The snapshots in tests/data/golden/ were taken from that commit with

    QUADFMU_GOLDEN_WRITE=1 python -m pytest tests/project/test_golden.py

which writes them instead of comparing (do that again only for a change that means to change
the FMUs or their results, and say so in the commit). Retaken since: QuadClosedLoop's and
QuadSensors' modelDescription.xml for their InitialUnknowns' dependencies (the lines
`<Unknown ... dependencies=...>` alone). The test uses public names only
(quadfmu.simulate, quadfmu.batch.run_batch, quadfmu.linearize, quadfmu.control, the gym id,
fmpy and the session fixtures of conftest.py), so code may move under it.

What is compared:
- modelDescription.xml byte for byte, with two things masked:
  - the FMI 2.0 `guid` and the FMI 3.0 `instantiationToken`. They are a content hash
    (build_fmu.build: sha256 over the names and bytes of the table, the paper set and every
    C source and header that goes into the FMU), so any edit or rename of a source changes
    them while the FMU stays the same; the test checks their form instead, and the binary
    checks at instantiation that it is its own (every run below instantiates). No
    generationDateAndTime is written; it would be masked too.
  - FMI 2.0's `<SourceFiles>` lists: they name the C files shipped in sources/, which the
    redesign regroups (a shared cosim_only.c, say) without changing the FMU; the test checks
    instead that the list names exactly the .c files the FMU's sources/ holds.
- runs: every recorded array's float64 bytes (sha256), plus a few values each, stored as
  exact reprs, so that a failure names the run, the variable and where it first differs.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import re
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

import quadfmu

# tests/data/golden, found from wherever under tests/ this file is moved.
TESTS = next(p for p in Path(__file__).resolve().parents if p.name == "tests")
GOLDEN = TESTS / "data" / "golden"
WRITE = os.environ.get("QUADFMU_GOLDEN_WRITE") == "1"

# Table 1 of the paper, rotor speeds n1..n4 in rpm (typed out here on purpose: the snapshot
# must not follow a change of quadfmu.paper.CASES).
TABLE_1 = {1: (3760, 3760, 3760, 3760), 2: (3760, 3759, 3760, 3761),
           3: (3759, 3760, 3761, 3760), 4: (3759, 3761, 3759, 3761)}

# The content-hash attributes, masked before the byte comparison.
_TOKEN = re.compile(r'\b(guid|instantiationToken|generationDateAndTime)="([^"]*)"')
_SOURCE_FILES = re.compile(r"<SourceFiles>(.*?)</SourceFiles>", re.DOTALL)
_UUID = re.compile(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}")


# ---- snapshots: write or compare ------------------------------------------------------

def _compare_text(name: str, text: str) -> None:
    path = GOLDEN / f"{name}.xml.gz"
    if WRITE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(gzip.compress(text.encode(), mtime=0))
        return
    golden = gzip.decompress(path.read_bytes()).decode()
    if text == golden:
        return
    now, then = text.splitlines(), golden.splitlines()
    line = next((i for i, (a, b) in enumerate(zip(now, then, strict=False)) if a != b),
                min(len(now), len(then)))
    pytest.fail(f"{name}: modelDescription.xml differs from 52a7279's at line {line + 1}:\n"
                f"  then: {then[line] if line < len(then) else '<end>'}\n"
                f"  now:  {now[line] if line < len(now) else '<end>'}\n"
                f"  ({len(then)} lines then, {len(now)} now)")


def _fingerprint(values: np.ndarray) -> dict:
    """The sha256 of the float64 bytes, the shape, and the values at four flat indices."""
    a = np.ascontiguousarray(values, dtype=np.float64)
    flat = a.ravel()
    picks = sorted({0, flat.size // 3, 2 * flat.size // 3, flat.size - 1}) if flat.size else []
    return {"shape": list(a.shape), "sha256": hashlib.sha256(a.tobytes()).hexdigest(),
            "samples": [[i, repr(float(flat[i]))] for i in picks]}


def _compare_run(name: str, arrays: dict[str, np.ndarray]) -> None:
    """arrays (variable -> values) against the snapshot `name`, variable by variable."""
    now = {key: _fingerprint(value) for key, value in arrays.items()}
    path = GOLDEN / "runs" / f"{name}.json"
    if WRITE:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(now, separators=(",", ":")) + "\n", encoding="utf-8")
        return
    then = json.loads(path.read_text(encoding="utf-8"))
    problems = []
    if list(now) != list(then):
        problems.append(f"variables then {list(then)}, now {list(now)}")
    for key in then.keys() & now.keys():
        a, b = then[key], now[key]
        if a == b:
            continue
        if a["shape"] != b["shape"]:
            problems.append(f"{key}: shape then {a['shape']}, now {b['shape']}")
            continue
        where = next((f"flat index {i}: then {x}, now {y}" for (i, x), (_, y)
                      in zip(a["samples"], b["samples"], strict=False) if x != y),
                     "between the stored samples (same values at them)")
        problems.append(f"{key}: differs, first at {where}")
    if problems:
        pytest.fail(f"run {name!r} differs from 52a7279's:\n  " + "\n  ".join(sorted(problems)))


def _result_arrays(result) -> dict[str, np.ndarray]:
    """A quadfmu Result as arrays: time, then every recorded variable in its order."""
    return {"time": result.time, **{n: result[n] for n in result.names}}


def _structured_arrays(rows: np.ndarray) -> dict[str, np.ndarray]:
    """An fmpy result (structured array) as arrays by field."""
    return {n: rows[n] for n in rows.dtype.names}


def _rows(columns: dict[str, np.ndarray]) -> np.ndarray:
    """Columns (time first) as the structured array fmpy takes as input."""
    names = list(columns)
    out = np.zeros(len(columns[names[0]]), dtype=[(n, np.float64) for n in names])
    for n in names:
        out[n] = columns[n]
    return out


# ---- the model descriptions -----------------------------------------------------------

FMUS = {  # snapshot name -> the session fixture that builds it
    "Quadcopter-2.0": "fmu_path",
    "Quadcopter-3.0": "fmu3_path",
    "QuadController-2.0": "controller_fmu_path",
    "QuadController-3.0": "controller_fmu3_path",
    "QuadClosedLoop-2.0": "closed_loop_fmu_path",
    "QuadSensors-2.0": "sensors_fmu_path",
    "QuadSensors-3.0": "sensors_fmu3_path",
    "QuadEstimator-2.0": "estimator_fmu_path",
    "QuadEstimator-3.0": "estimator_fmu3_path",
}


@pytest.mark.parametrize("name", FMUS)
def test_model_description_is_byte_for_byte_52a7279s(name, request):
    fmu = request.getfixturevalue(FMUS[name])
    with zipfile.ZipFile(fmu) as z:
        text = z.read("modelDescription.xml").decode("utf-8")
        shipped = sorted(Path(n).name for n in z.namelist()
                         if n.startswith("sources/") and n.endswith(".c"))
    tokens = _TOKEN.findall(text)
    expected = "instantiationToken" if name.endswith("3.0") else "guid"
    assert [key for key, _ in tokens] == [expected], tokens
    assert _UUID.fullmatch(tokens[0][1]), f"{expected} {tokens[0][1]!r} is not a braced UUID"
    for listed in _SOURCE_FILES.findall(text):  # FMI 2.0: once under each interface
        names = re.findall(r'<File name="([^"]+)"/>', listed)
        assert sorted(names) == shipped, f"SourceFiles {names} against sources/ {shipped}"
    assert bool(_SOURCE_FILES.search(text)) == name.endswith("2.0")
    text = _SOURCE_FILES.sub("<SourceFiles>*</SourceFiles>", _TOKEN.sub(r'\1="*"', text))
    _compare_text(name, text)


# ---- the plant through quadfmu.simulate -----------------------------------------------

@pytest.mark.parametrize("case", TABLE_1)
def test_table_1_co_simulation_fmi2_and_fmi3(case, fmu_path, fmu3_path):
    fmi2 = quadfmu.simulate(TABLE_1[case], stop_time=5.0, fmu=fmu_path)
    fmi3 = quadfmu.simulate(TABLE_1[case], stop_time=5.0, fmu=fmu3_path)
    _compare_run(f"cs2-case{case}", _result_arrays(fmi2))
    _compare_run(f"cs3-case{case}", _result_arrays(fmi3))


@pytest.mark.parametrize("case", TABLE_1)
def test_table_1_model_exchange(case, fmu_path):
    rpm = dict(zip(("n1", "n2", "n3", "n4"), TABLE_1[case], strict=True))
    rows = fmpy.simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode",
                             stop_time=2.0, output_interval=0.01, start_values=rpm)
    _compare_run(f"me-case{case}", _structured_arrays(rows))


def test_the_model_beyond_the_paper(fmu_path):
    """The extensions the paper's defaults switch off, and the motors and battery."""
    hybrid = quadfmu.simulate(TABLE_1[3], stop_time=3.0, formulation="hybrid", fmu=fmu_path)
    extended = quadfmu.simulate(
        TABLE_1[2], stop_time=3.0, fmu=fmu_path, initial={"Z": 0.3},
        parameters={"configuration": 2, "tau_rotor": 0.05, "drag_lin": 0.1, "drag_quad": 0.02,
                    "drag_rot": 0.001, "ground": 1, "ground_effect_radius": 0.1,
                    "gyro_form": 2, "n_max": 3900})
    gust = {"n1": 3760, "n2": 3760, "n3": 3760, "n4": 3760, "wind_x_E": 2.0, "Fy_E": 0.1}
    wind = quadfmu.simulate(lambda t, outputs: gust, stop_time=2.0, fmu=fmu_path)
    battery = quadfmu.simulate(throttle=(0.5, 0.5, 0.5, 0.5), parameter_set="f450",
                               stop_time=2.0, fmu=fmu_path)
    _compare_run("cs2-case3-hybrid", _result_arrays(hybrid))
    _compare_run("cs2-extensions", _result_arrays(extended))
    _compare_run("cs2-wind-force", _result_arrays(wind))
    _compare_run("cs2-f450-throttle", _result_arrays(battery))


# ---- control: the Python controllers, the linearisation, the controller FMUs -----------

@pytest.fixture(scope="module")
def lqr_flight(fmu_path):
    """The Python LQR flying the FMU from the origin towards (1, 0, 1) m for 0.5 s at 1 ms:
    the truth the sensors' run below measures."""
    from quadfmu.control import LQR, Setpoint

    controller = LQR("paper", setpoint=Setpoint(X=1.0, Y=0.0, Z=1.0))
    return quadfmu.simulate(controller, stop_time=0.5, step=0.001, fmu=fmu_path)


def test_python_controllers_and_linearisation(lqr_flight, fmu_path):
    from quadfmu.control import CascadedPID, Setpoint

    pid = quadfmu.simulate(CascadedPID("paper", setpoint=Setpoint(X=0.5, Y=-0.5, Z=1.0)),
                           stop_time=2.0, fmu=fmu_path)
    model = quadfmu.linearize("paper")
    model_u = quadfmu.linearize("paper", formulation="body", inputs="U", trim={"psi": 0.3})
    _compare_run("lqr-flight", _result_arrays(lqr_flight))
    _compare_run("pid-flight", _result_arrays(pid))
    _compare_run("linearize", {"A": model.A, "B": model.B, "A_U": model_u.A, "B_U": model_u.B})


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_controller_fmu(version, request):
    fmu = request.getfixturevalue("controller_fmu_path" if version == "2.0"
                                  else "controller_fmu3_path")
    t = np.linspace(0.0, 0.5, 51)
    state = _rows({"time": t, "X": 0.2 * t, "Z": 0.5 + t, "phi": 0.05 * np.sin(8 * t),
                   "q": 0.1 * np.cos(5 * t), "Ydot": -0.1 * t})
    runs = {}
    for mode in (1, 2):  # LQR, cascaded PID
        rows = fmpy.simulate_fmu(str(fmu), stop_time=0.5, output_interval=0.01, input=state,
                                 start_values={"mode": mode, "X_ref": 1.0, "Z_ref": 1.0,
                                               "psi_ref": 0.2})
        runs.update({f"mode{mode}.{k}": v for k, v in _structured_arrays(rows).items()})
    _compare_run(f"controller-{version}", runs)


def test_closed_loop_fmu(closed_loop_fmu_path):
    rows = fmpy.simulate_fmu(str(closed_loop_fmu_path), stop_time=2.0, output_interval=0.01,
                             start_values={"X_ref": 1.0, "Z_ref": 1.0, "Fy_E": 0.2})
    _compare_run("closed-loop-2.0", _structured_arrays(rows))


# ---- sensors and estimator, chained on the LQR flight ---------------------------------

TRUTH = ("X", "Y", "Z", "Xdot", "Ydot", "Zdot", "p", "q", "r", "qw", "qx", "qy", "qz",
         "ax_B", "ay_B", "az_B")
ESTIMATOR_INPUTS = ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz", "baro_alt",
                    "mag_x", "mag_y", "mag_z", "gps_X", "gps_Y", "gps_Z", "gps_Xdot",
                    "gps_Ydot", "gps_Zdot", "gps_fix")


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_sensors_then_estimator(version, lqr_flight, request):
    suffix = "_path" if version == "2.0" else "3_path"
    sensors = request.getfixturevalue("sensors_fmu" + suffix)
    estimator = request.getfixturevalue("estimator_fmu" + suffix)
    truth = _rows({"time": lqr_flight.time, **{n: lqr_flight[n] for n in TRUTH}})
    measured = fmpy.simulate_fmu(str(sensors), stop_time=0.5, output_interval=0.001,
                                 input=truth, start_values={"seed": 7})
    readings = _rows({"time": measured["time"],
                      **{n: measured[n] for n in ESTIMATOR_INPUTS}})
    estimate = fmpy.simulate_fmu(str(estimator), stop_time=0.5, output_interval=0.001,
                                 input=readings)
    _compare_run(f"sensors-{version}", _structured_arrays(measured))
    _compare_run(f"estimator-{version}", _structured_arrays(estimate))


# ---- the batch core and the gym env ---------------------------------------------------

def _batch_arrays(result) -> dict[str, np.ndarray]:
    return {"time": result.time, "records": result.records, "final": result.final,
            "stop_step": result.stop_step, "stop_reason": result.stop_reason}


def test_batch_core():
    from quadfmu.batch import run_batch

    rpm = np.array([TABLE_1[case] for case in TABLE_1], dtype=float)
    runs = {}
    for formulation in (1, 2):
        result = run_batch(rpm=rpm, stop_time=2.0, step=0.01, formulation=formulation)
        runs.update({f"form{formulation}.{k}": v for k, v in _batch_arrays(result).items()})
    disturbed = run_batch(rpm=rpm, stop_time=2.0, step=0.01, formulation=[1, 2, 1, 2],
                          params={"m": [0.9, 1.0, 1.1, 1.2]},
                          wind_E=[[1, 0, 0], [0, 2, 0], [0, 0, -1], [1, 1, 1]],
                          F_E=[[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.5]],
                          stop_tilt=0.5, threads=2)
    runs.update({f"disturbed.{k}": v for k, v in _batch_arrays(disturbed).items()})
    _compare_run("batch", runs)


def test_gym_steps():
    gymnasium = pytest.importorskip("gymnasium")
    import quadfmu.gym as qgym

    envs = gymnasium.make_vec(qgym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    obs, _ = envs.reset(seed=3)
    runs = {"reset": obs}
    actions = np.array([[0.1, -0.1, 0.05, 0.0], [0.0, 0.0, 0.0, 0.0],
                        [-0.2, 0.2, 0.1, -0.1], [0.3, 0.3, 0.3, 0.3]], dtype=np.float32)
    for k in range(5):
        obs, reward, terminated, truncated, _ = envs.step(np.roll(actions, k, axis=0))
        runs.update({f"step{k}.obs": obs, f"step{k}.reward": reward,
                     f"step{k}.done": np.asarray(terminated) | np.asarray(truncated)})
    envs.close()
    _compare_run("gym", runs)
