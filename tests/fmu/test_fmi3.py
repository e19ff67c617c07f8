"""The FMI 3.0 FMU (dist/fmi3/Quadcopter.fmu) against the table, against the FMI 2.0 FMU and
against itself: it is the same model, so co-simulation must agree with FMI 2.0's bit for
bit, and what FMI 3.0 adds (intermediate update after each RK4 sub-step, early return) must
be consistent with the steps it splits."""

from __future__ import annotations

import ctypes
import io
import math
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import read_build_description
from fmu_driver import Fmi3, Slave

from quadfmu.fmu import variable_table

ROTORS = ("n1", "n2", "n3", "n4")
OUTPUTS = ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r",
           "U1", "U2", "U3", "U4")
HOVER = 3760.0
ERROR = r"status 3 \(error\)"  # how fmpy reports an fmi3Error


_UNZIPPED: dict[str, str] = {}


def unzipped(path: str) -> str:
    if path not in _UNZIPPED:
        _UNZIPPED[path] = extract(path)
    return _UNZIPPED[path]


def manoeuvre(seed, n):
    """n random rotor speed commands around hover, held one communication step each."""
    rng = np.random.default_rng(seed)
    return HOVER + rng.uniform(-400.0, 400.0, size=(n, 4))


# ---- the files ---------------------------------------------------------------------------

def test_fmi3_fmu_passes_fmpy_validate(fmu3_path):
    out = subprocess.run([shutil.which("fmpy"), "validate", str(fmu3_path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "No problems found" in out.stdout, out.stdout + out.stderr


def test_both_model_descriptions_are_the_table(fmu_path, fmu3_path):
    table = variable_table()
    md2, md3 = read_model_description(str(fmu_path)), read_model_description(str(fmu3_path))
    assert md3.fmiVersion == "3.0" and md3.guid != md2.guid
    v2 = {v.name: v for v in md2.modelVariables}
    v3 = {v.name: v for v in md3.modelVariables}
    time = v3.pop("time")
    assert (time.valueReference, time.causality) == (0, "independent")
    assert list(v3) == list(v2) == [row["name"] for row in table["variable"]]
    for row in table["variable"]:
        a, b = v2[row["name"]], v3[row["name"]]
        assert b.type == {"Real": "Float64", "Integer": "Int32"}[row["type"]], row["name"]
        for attr, key in (("valueReference", "vr"), ("causality", "causality"),
                          ("variability", "variability"), ("initial", "initial"),
                          ("unit", "unit"), ("min", "min"), ("max", "max"),
                          ("nominal", "nominal")):
            assert getattr(b, attr) == getattr(a, attr), (row["name"], attr)
            if key in row and attr in ("valueReference", "causality", "variability",
                                       "initial", "unit"):
                assert str(getattr(b, attr)) == str(row[key]), (row["name"], attr)
        if "start" in row:
            assert float(b.start) == float(a.start) == float(row["start"]), row["name"]
        else:
            assert b.start is None and a.start is None, row["name"]
        assert (a.derivative and a.derivative.name) == (b.derivative and b.derivative.name)
    # Outputs, derivatives and initial unknowns name the same variables with the same
    # dependencies (by value reference in FMI 3.0, by index in 2.0).
    for kind in ("outputs", "derivatives", "initialUnknowns"):
        def deps(md, kind=kind):
            return [(u.variable.name, sorted(d.name for d in (u.dependencies or [])))
                    for u in getattr(md, kind)]
        assert deps(md3) == deps(md2), kind
    assert md3.numberOfContinuousStates == md2.numberOfContinuousStates == len(md2.derivatives)
    cs = md3.coSimulation
    assert cs.providesIntermediateUpdate and cs.canReturnEarlyAfterIntermediateUpdate
    assert not cs.mightReturnEarlyFromDoStep and not cs.hasEventMode
    assert md3.modelExchange.modelIdentifier == cs.modelIdentifier == "Quadcopter"


def test_fmi3_fmu_holds_icon_build_description_and_documentation(fmu3_path):
    from PIL import Image

    with zipfile.ZipFile(fmu3_path) as zf:
        names = set(zf.namelist())
        icon = Image.open(io.BytesIO(zf.read("terminalsAndIcons/icon.png"))).convert("RGBA")
        doc = zf.read("documentation/index.html").decode()
    assert "binaries/x86_64-linux/Quadcopter.so" in names
    # The drawing: transparent corners, the body at the centre, an arm along each axis and
    # a rotor at each end, the front one (rotor 1) in its own colour.
    w, h = icon.size
    assert icon.getpixel((0, 0))[3] == 0 and icon.getpixel((w - 1, h - 1))[3] == 0
    assert icon.getpixel((w // 2, h // 2))[:3] == (200, 60, 40)
    front, right = icon.getpixel((w // 2 + 12, int(0.16 * h))), icon.getpixel(
        (int(0.84 * w), h // 2 + 12))
    assert front[3] > 0 and right[3] > 0 and front[:3] != right[:3]
    assert icon.getpixel((int(0.16 * w), int(0.16 * h)))[3] == 0  # nothing between arms
    configs = read_build_description(str(fmu3_path), validate=True)
    [config] = configs
    [files] = config.sourceFileSets
    table = variable_table()["model"]
    assert files.sourceFiles == [*table["sources"], table["faces"]["3.0"]]
    assert {f"sources/{n}" for n in files.sourceFiles} <= names
    assert "providesIntermediateUpdate" in doc and "earlyReturnTime" in doc


def test_fmi3_binary_rebuilds_from_its_build_description(fmu3_path, tmp_path):
    """What sources/buildDescription.xml lists (files, language, options, include folder,
    library) is all it takes: compiled with the system compiler and the FMI 3.0 headers,
    the binary flies the same flight bit for bit."""
    from quadfmu import fmu as fmu_module

    build_fmu = fmu_module._build_module()
    [config] = read_build_description(str(fmu3_path), validate=True)
    [files] = config.sourceFileSets
    assert files.language == "C99"
    unzipdir = Path(extract(str(fmu3_path), unzipdir=str(tmp_path / "rebuilt")))
    with zipfile.ZipFile(fmu3_path) as zf:
        root = ElementTree.fromstring(zf.read("sources/buildDescription.xml"))
    options = root.find("BuildConfiguration/SourceFileSet").get("compilerOptions").split()
    includes = [d.get("name") for d in root.iter("IncludeDirectory")]
    libraries = [f"-l{lib.get('name')}" for lib in root.iter("Library")]
    binary = unzipdir / "binaries" / "x86_64-linux" / "Quadcopter.so"
    binary.unlink()
    subprocess.run([build_fmu.find_compiler(), *options, "-fPIC", "-shared",
                    "-I", str(build_fmu.fmi_headers_dir()), *[f"-I{d}" for d in includes],
                    *files.sourceFiles, "-o", str(binary), *libraries],
                   cwd=unzipdir / "sources", check=True)
    start = {"n1": 3800.0, "n4": 3700.0}
    rebuilt = simulate_fmu(str(unzipdir), stop_time=0.5, output=["Z", "phi"],
                           start_values=start)
    original = simulate_fmu(str(fmu3_path), stop_time=0.5, output=["Z", "phi"],
                            start_values=start)
    np.testing.assert_array_equal(rebuilt["Z"], original["Z"])
    np.testing.assert_array_equal(rebuilt["phi"], original["phi"])


# ---- the same model as FMI 2.0 -----------------------------------------------------------

@pytest.mark.parametrize("h", [0.001, 0.01, 0.0137, 0.05])
def test_co_simulation_is_bit_for_bit_fmi2(fmu_path, fmu3_path, h):
    commands = manoeuvre(seed=int(h * 1e4), n=int(round(1.0 / h)))
    start = {"X": 0.5, "psi": 0.3, "formulation": 2 if h > 0.01 else 1}
    two = Slave(fmu_path).initialize(**start)
    three = Fmi3(fmu3_path).initialize(**start)
    # The same FMU once more with an intermediate-update callback: its sub-step by sub-step
    # path must give the same numbers as the whole-step one.
    watched = Fmi3(fmu3_path, name="watched",
                   intermediateUpdate=lambda *args: None).initialize(**start)
    for k, rpm in enumerate(commands):
        rotors = dict(zip(ROTORS, rpm, strict=True))
        two.set(**rotors)
        three.set(**rotors)
        watched.set(**rotors)
        two.step(h, k * h)
        three.time = watched.time = k * h
        assert three.step(h)[2] is False
        watched.step(h)
        a = two.getn(OUTPUTS)
        assert three.get(OUTPUTS) == a == watched.get(OUTPUTS), k
    assert abs(a[OUTPUTS.index("X")] - 0.5) > 1e-3  # it flew somewhere


def test_model_exchange_under_cvode_matches_co_simulation(fmu3_path, fmu_path):
    start = {"n1": 3800.0, "n2": 3700.0, "n3": 3790.0, "n4": 3750.0, "internal_step": 1e-4}
    names = ["X", "Y", "Z", "phi", "theta", "psi", "p", "q", "r"]
    cs = simulate_fmu(str(fmu3_path), fmi_type="CoSimulation", stop_time=1.0,
                      output_interval=0.01, start_values=start, output=names)
    me = simulate_fmu(str(fmu3_path), fmi_type="ModelExchange", solver="CVode", stop_time=1.0,
                      output_interval=0.01, start_values=start, output=names,
                      relative_tolerance=1e-12)
    me2 = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", stop_time=1.0,
                       output_interval=0.01, start_values=start, output=names,
                       relative_tolerance=1e-12)
    for name in names:
        # RK4 at 0.1 ms is ~1e-14 off the exact solution over 1 s and CVode at rtol 1e-12
        # ~1e-10 (seen: 2.3e-10 in Y); a wrong derivative is off by far more than 1e-8.
        assert np.max(np.abs(me[name] - cs[name])) < 1e-8, name
        # The same derivatives as FMI 2.0's, so CVode takes the same steps.
        np.testing.assert_array_equal(me[name], me2[name])
    assert np.ptp(cs["phi"]) > 0.01  # the manoeuvre happened


# ---- intermediate update and early return ------------------------------------------------

def test_intermediate_update_comes_after_every_substep_with_its_time_and_state(fmu3_path):
    seen = []
    watcher = {}

    def update(env, t, set_requested, get_allowed, finished, can_return_early, early, when):
        seen.append((t, bool(get_allowed), bool(finished), bool(can_return_early)))
        seen[-1] += tuple(watcher["fmu"].get(["Z", "phi"]))

    start = {"n1": 3900.0, "n2": 3700.0, "internal_step": 0.001}
    fmu = Fmi3(fmu3_path, intermediateUpdate=update,
               requiredIntermediateVariables=[10, 12, 13])
    watcher["fmu"] = fmu
    fmu.initialize(**start)
    H, n = 0.0105, 11  # 11 sub-steps of 0.0105/11 s, none longer than internal_step
    fmu.step(H)
    fmu.step(H)
    assert len(seen) == 2 * n
    times = [s[0] for s in seen]
    expected = [k * H / n for k in range(1, n)] + [H] + [H + k * H / n for k in range(1, n)]
    # Sub-step ends as t0 + k H / n: equal to the last bit but for t0 + H/n's own rounding.
    np.testing.assert_allclose(times, expected + [2 * H], rtol=0, atol=1e-15)
    assert all(s[1] and s[2] and not s[3] for s in seen)  # no early return without asking
    # Each sub-step's state is that of stepping the FMU one sub-step at a time.
    fine = Fmi3(fmu3_path, name="fine").initialize(**start)
    for k in range(n):
        fine.step(H / n)
        assert list(seen[k][4:]) == fine.get(["Z", "phi"]), k


def test_intermediate_update_reads_only_the_variables_asked_for(fmu3_path):
    failures = []

    def update(env, t, *rest):
        try:
            fmu.get(["X"])  # not among requiredIntermediateVariables
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception
            failures.append(str(exc))

    fmu = Fmi3(fmu3_path, intermediateUpdate=update, requiredIntermediateVariables=[12])
    fmu.initialize()
    with pytest.raises(Exception, match=ERROR):
        fmu.step(0.01)
    assert failures and any("not among the requiredIntermediateVariables" in m
                            for _, m in fmu.messages)


def test_early_return_stops_at_the_substep_asked_for_and_the_next_step_continues(fmu3_path):
    requests = []

    def update(env, t, set_req, get_allowed, finished, can_return_early, early, when):
        requests.append((t, bool(can_return_early)))
        if can_return_early and len(requests) == 2:
            early[0] = True
            when[0] = 0.0035  # between sub-steps 3 and 4 of 0.001

    start = {"n1": 3900.0, "n3": 3700.0, "internal_step": 0.001}
    fmu = Fmi3(fmu3_path, intermediateUpdate=update, earlyReturnAllowed=True)
    fmu.initialize(**start)
    _, _, early, last = fmu.step(0.01)
    assert early is True and last == pytest.approx(0.004, abs=1e-15)
    assert [t for t, _ in requests] == pytest.approx([0.001, 0.002, 0.003, 0.004])
    # The FMU is at 4 ms: a step from the old communication point's end is refused.
    with pytest.raises(Exception, match=ERROR):
        Fmi3.step(_at(fmu, 0.01), 0.01)
    assert any("does not match the instance's time 0.0040000000000000001" in m
               for _, m in fmu.messages)


def _at(fmu, t):
    fmu.time = t
    return fmu


def test_after_early_return_the_flight_is_the_uninterrupted_one(fmu3_path):
    def update(env, t, set_req, get_allowed, finished, can_return_early, early, when):
        if can_return_early and abs(t - 0.004) < 1e-12:
            early[0] = True
            when[0] = t

    start = {"n1": 3900.0, "n3": 3700.0, "n2": 3800.0, "internal_step": 0.001}
    interrupted = Fmi3(fmu3_path, intermediateUpdate=update, earlyReturnAllowed=True)
    interrupted.initialize(**start)
    whole = Fmi3(fmu3_path, name="whole").initialize(**start)
    _, _, early, last = interrupted.step(0.01)
    # Asked for at a sub-step end: the step ends there, not one sub-step later.
    assert early and interrupted.time == last == pytest.approx(0.004, abs=1e-15)
    interrupted.step(0.01 - last)  # from lastSuccessfulTime to the old step's end
    whole.step(0.01)
    # The same sub-steps of 1 ms, but 0.006/6 and 0.01/10 round differently in the last bit:
    # the states agree to rounding (seen: 1e-17 m), a lost or doubled sub-step is ~1e-5 m off.
    np.testing.assert_allclose(interrupted.get(OUTPUTS), whole.get(OUTPUTS), rtol=1e-12,
                               atol=1e-14)
    assert interrupted.time == pytest.approx(0.01, abs=1e-15)


def test_no_early_return_unless_the_instance_allows_it(fmu3_path):
    offers = []

    def update(env, t, set_req, get_allowed, finished, can_return_early, early, when):
        offers.append(bool(can_return_early))
        early[0] = True  # asked for, but not allowed: ignored
        when[0] = t

    fmu = Fmi3(fmu3_path, intermediateUpdate=update).initialize(internal_step=0.001)
    _, _, early, last = fmu.step(0.005)
    assert not early and last == 0.005 and offers == [False] * 5


# ---- instances, FMU states, refusals -----------------------------------------------------

def test_several_instances_fly_their_own_flights(fmu3_path):
    a = Fmi3(fmu3_path, name="a").initialize(n1=3900.0)
    b = Fmi3(fmu3_path, name="b").initialize(n3=3900.0)
    alone = Fmi3(fmu3_path, name="alone").initialize(n1=3900.0)
    for _ in range(50):
        a.step(0.01)
        b.step(0.01)
        alone.step(0.01)
    assert a.get(OUTPUTS) == alone.get(OUTPUTS) != b.get(OUTPUTS)
    # '+' layout: rotor 1 fast pitches one way, rotor 3 fast the other.
    assert a.get(["theta"])[0] * b.get(["theta"])[0] < 0


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_fmu_state_restores_and_survives_serialisation(fmu3_path, interface):
    fmu = Fmi3(fmu3_path, interface=interface).initialize(n1=3850.0)
    if interface == "ModelExchange":
        fmu.fmu.enterContinuousTimeMode()

        def advance():  # one explicit Euler step of 1 ms: enough to change every state
            x = np.array(fmu.vector("fmi3GetContinuousStates"))
            dx = np.array(fmu.vector("fmi3GetContinuousStateDerivatives"))
            fmu.set_states(list(x + 1e-3 * dx))
    else:
        def advance():
            fmu.step(0.05)
    advance()
    state = fmu.fmu.getFMUState()
    blob = fmu.fmu.serializeFMUState(state)
    advance()
    after = fmu.get(OUTPUTS)
    fmu.fmu.setFMUState(state)
    fmu.time = 0.05 if interface == "CoSimulation" else fmu.time
    advance()
    assert fmu.get(OUTPUTS) == after
    restored = fmu.fmu.deserializeFMUState(blob)
    fmu.fmu.setFMUState(restored)
    fmu.time = 0.05 if interface == "CoSimulation" else fmu.time
    advance()
    assert fmu.get(OUTPUTS) == after
    assert bytes(blob[:8]) == b"QUADFMI3"
    fmu.fmu.freeFMUState(state)
    fmu.fmu.freeFMUState(restored)


def test_model_exchange_counts_derivatives_and_nominals(fmu3_path, fmu_path):
    fmu = Fmi3(fmu3_path, interface="ModelExchange").initialize(n2=3900.0)
    nx = fmu.fmu.getNumberOfContinuousStates()
    assert nx == read_model_description(str(fmu_path)).numberOfContinuousStates
    assert fmu.fmu.getNumberOfEventIndicators() == 0
    fmu.fmu.enterContinuousTimeMode()
    dx = fmu.vector("fmi3GetContinuousStateDerivatives")
    names = [d.variable.name for d in fmu.md.derivatives]
    assert list(dx) == fmu.get(names)
    assert dx[names.index("der(state.p)")] != 0.0  # rotor 2 fast: a roll moment
    nominals = [float(d.variable.derivative.nominal or 1.0) for d in fmu.md.derivatives]
    assert fmu.vector("fmi3GetNominalsOfContinuousStates") == nominals
    assert max(nominals) > 1.0  # the rotor speeds' 3760 rpm


# Bad calls on both FMUs: the same refusals, the same messages but for the function's name.
BAD = {
    "negative rpm": ({"n1": -1.0}, "SetReal", "SetFloat64"),
    "zero mass": ({"m": 0.0}, "SetReal", "SetFloat64"),
    "NaN arm": ({"l": math.nan}, "SetReal", "SetFloat64"),
    "formulation 3": ({"formulation": 3}, "SetInteger", "SetInt32"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_gets_the_fmi2_refusal_and_message(fmu_path, fmu3_path, case):
    values, name2, name3 = BAD[case]
    two, three = Slave(fmu_path), Fmi3(fmu3_path)
    with pytest.raises(Exception):  # noqa: B017 - fmpy raises a bare Exception
        two.set(**values)
    with pytest.raises(Exception, match=ERROR):
        three.set(**values)
    [message2] = two.errors()
    [message3] = [m for s, m in three.messages if s >= 3]
    assert message3 == message2.replace("fmi2" + name2, "fmi3" + name3)


@pytest.mark.parametrize("function, args, reason", [
    ("fmi3EnterConfigurationMode", (), "no structural parameters"),
    ("fmi3EnterStepMode", (), "hasEventMode = false"),
    ("fmi3GetClock", (None, 0, None), "no clocks"),
    ("fmi3EvaluateDiscreteStates", (), "providesEvaluateDiscreteStates = false"),
])
def test_what_the_fmu_does_not_provide_is_refused_with_the_reason(fmu3_path, function, args,
                                                                   reason):
    fmu = Fmi3(fmu3_path).initialize()
    status = getattr(fmu.fmu.dll, function)(fmu.fmu.component, *args)
    assert status == 3
    assert reason in fmu.messages[-1][1]
    # ... and the instance is in the error state, as after any fmi3Error.
    with pytest.raises(Exception, match=ERROR):
        fmu.step(0.01)


def test_fmi3_refuses_a_foreign_instantiation_token(fmu3_path, fmu_path):
    md = read_model_description(str(fmu_path))
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped(str(fmu3_path)),
                    modelIdentifier="Quadcopter", instanceName="x")
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(logMessage=lambda env, s, c, m: messages.append(m.decode()))
    assert any("instantiationToken does not match" in m for m in messages)
    assert ctypes.sizeof(ctypes.c_double) == 8


def test_controller_fmi3_fmu_is_the_fmi2_one(controller_fmu3_path, controller_fmu_path):
    """The second model on the same glue gets the FMI 3.0 face too: it validates and closes
    the same loop values as its FMI 2.0 FMU, bit for bit."""
    three = controller_fmu3_path
    out = subprocess.run([shutil.which("fmpy"), "validate", str(three)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and "No problems found" in out.stdout, out.stdout
    start = {"Z_ref": 1.0, "X_ref": 0.5}
    # A measured climb towards the setpoint: the rotor speeds follow it.
    signal = np.array([(0.0, 0.0, 0.0), (0.5, 0.8, 0.3)],
                      dtype=[("time", float), ("Z", float), ("X", float)])
    a = simulate_fmu(str(three), stop_time=0.5, start_values=start, input=signal)
    b = simulate_fmu(str(controller_fmu_path), stop_time=0.5, start_values=start,
                     input=signal)
    assert a.dtype.names == b.dtype.names
    for name in b.dtype.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert np.ptp(b["n1"]) > 1.0  # the controller reacted


# ---- quadfmu with either FMU -------------------------------------------------------------

@pytest.mark.parametrize("kind", ["constant", "per step", "table", "controller"])
def test_quadfmu_simulate_flies_the_fmi3_fmu_as_the_fmi2_one(fmu_path, fmu3_path, kind):
    import quadfmu

    rpm = {"constant": (3800.0, 3760.0, 3720.0, 3760.0),
           "per step": manoeuvre(seed=7, n=100),
           "table": [(0.0, 3760.0, 3760.0, 3760.0, 3760.0), (1.0, 3900.0, 3700.0, 3760.0,
                                                               3760.0)],
           "controller": lambda t, y: (3800.0 - 50.0 * y["Z"],) * 4}[kind]
    two = quadfmu.simulate(rpm, stop_time=1.0, fmu=fmu_path)
    three = quadfmu.simulate(rpm, stop_time=1.0, fmu=fmu3_path)
    assert three.fmu.fmi_version == "3.0" and two.fmu.fmi_version == "2.0"
    for name in OUTPUTS:
        np.testing.assert_array_equal(three[name], two[name], err_msg=name)
    assert np.ptp(two["Z"]) > 1e-3  # it moved


def test_cli_info_and_simulate_take_the_fmi3_fmu(fmu3_path, tmp_path):
    import sys

    info = subprocess.run([sys.executable, "-m", "quadfmu", "info", "--fmu", str(fmu3_path)],
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "3.0: Model Exchange and co-simulation" in info.stdout
    out = tmp_path / "run.csv"
    run = subprocess.run([sys.executable, "-m", "quadfmu", "simulate", "--fmu", str(fmu3_path),
                          "--case", "3", "--stop-time", "0.5", "--output", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert out.read_text().count("\n") > 50


def test_stepper_steps_the_fmi3_fmu_as_the_fmi2_one(fmu_path, fmu3_path):
    from quadfmu.fmu.stepper import Stepper

    hover = (3760.0,) * 4
    with Stepper(rpm=hover, fmu=fmu_path) as two, Stepper(rpm=hover, fmu=fmu3_path) as three:
        for rpm in manoeuvre(seed=3, n=30):
            assert three.do_step(rpm) == two.do_step(rpm)
        assert three.outputs()["Z"] != 0.0
