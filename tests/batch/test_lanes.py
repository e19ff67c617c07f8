"""The lane-blocked batch core: every instruction set flies bit for bit as one vehicle at a time
does, and as the FMU does, with every extension, the motors and the disturbance inputs; vehicles
stop on their own (tilt, box) while the rest of their block flies on."""

from __future__ import annotations

import platform

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu.batch import OUTPUT_NAMES, STOP_REASONS, available_isas, run_batch
from quadfmu.errors import OptionError

STEP, STOP = 0.01, 0.6


def mixed_fleet(motors: bool = False):
    """21 vehicles of eight kinds (keys), so that blocks are full, partial and mixed in order:
    the paper's model, a rotor lag, the X frame, drag, the ground, ground effect, the printed
    gyroscopic sign, and a gust with wind. Both formulations. With `motors`, every vehicle is
    driven by throttles through motors and battery (input_mode 2; a batch takes one kind of
    input), the 'paper' ones as well."""
    n = 21
    rng = np.random.default_rng(7)
    kinds = ["paper"] * 9 + ["lag"] * 2 + ["cross", "drag", "ground", "effect", "printed"] + \
            ["drag"] * 2 + ["gust"] * 3
    params = {"m": rng.uniform(0.95, 1.05, n), "Jtp": rng.uniform(1e-5, 1e-4, n),
              "tau_rotor": np.zeros(n), "configuration": np.ones(n), "drag_lin": np.zeros(n),
              "drag_quad": np.zeros(n), "ground": np.zeros(n),
              "ground_effect_radius": np.zeros(n), "gyro_form": np.ones(n),
              "input_mode": np.ones(n),
              # the pack's outputs along its curve: table points, between them, full
              "SoC_start": np.resize([1.0, 0.5, 0.05, 0.73, 0.31, 0.975, 0.2], n)}
    rows = 3760 + rng.uniform(-20, 20, size=(n, 6, 4))
    force = np.zeros((n, 6, 3))
    wind = np.zeros((n, 6, 3))
    initial = {"Z": rng.uniform(1, 3, n), "p": rng.uniform(-0.3, 0.3, n),
               "Xdot": rng.uniform(-1, 1, n)}
    for i, kind in enumerate(kinds):
        if kind == "lag":
            params["tau_rotor"][i] = 0.03
        elif kind == "cross":
            params["configuration"][i] = 2
        elif kind == "drag":
            params["drag_lin"][i], params["drag_quad"][i] = 0.2, 0.05
        elif kind == "ground":
            params["ground"][i] = 1
            initial["Z"][i] = 0.02
            rows[i] = 3000.0  # too little thrust to lift: it lands and rests
        elif kind == "effect":
            params["ground_effect_radius"][i] = 0.12
        elif kind == "printed":
            params["gyro_form"][i] = 2
        elif kind == "gust":
            force[i, 3] = [1.0, 0.0, -0.5]  # the 1 N gust, in the fourth row only
            wind[i] = [2.0, -1.0, 0.0]
    formulation = np.array([1, 2] * 10 + [1])
    inputs = {"rpm": rows}
    if motors:
        params["input_mode"][:] = 2
        inputs = {"throttle": rng.uniform(0.5, 0.6, size=(n, 6, 4))}
    return dict(**inputs, params=params, initial=initial, formulation=formulation, F_E=force,
                wind_E=wind, stop_time=STOP, step=STEP, rpm_interval=0.1)


def lane_isas():
    return [name.split()[0] for name, runs in available_isas() if runs]


@pytest.mark.parametrize("motors", [False, True], ids=["rpm", "motors"])
@pytest.mark.parametrize("isa", [i for i in lane_isas() if i != "scalar"])
def test_every_instruction_set_flies_bit_for_bit_as_one_vehicle_at_a_time(isa, motors):
    fleet = mixed_fleet(motors)
    lanes = run_batch(**fleet, isa=isa)
    scalar = run_batch(**fleet, isa="scalar")
    assert lanes.isa.startswith(isa) and scalar.isa.startswith("scalar")
    # The same operations in the same order on every lane: the same bits (signed zeros too),
    # not closeness. The records come from the lane loops' outputs, the finals lane by lane.
    np.testing.assert_array_equal(lanes.records.view(np.int64), scalar.records.view(np.int64))
    np.testing.assert_array_equal(lanes.final.view(np.int64), scalar.final.view(np.int64))
    np.testing.assert_array_equal(lanes.stop_step, scalar.stop_step)
    # Every vehicle moves (or, on the ground, lands): equal results from steppers that both
    # did nothing would prove nothing.
    assert np.all(np.ptp(lanes["Z"], axis=1) > 1e-4)  # a tenth of a millimetre in 0.6 s


FMU_INPUTS = {"wind_E": ("wind_x_E", "wind_y_E", "wind_z_E"), "F_E": ("Fx_E", "Fy_E", "Fz_E")}


@pytest.mark.parametrize("motors, vehicle", [(False, 0), (False, 9), (False, 13), (False, 18),
                                            (False, 19), (True, 1), (True, 18)])
def test_lanes_equal_the_fmu_for_each_kind_of_vehicle(fmu_path, motors, vehicle):
    """A paper vehicle, a lagging one, one on the ground and two gusts, and with motors a paper
    one and a gust, each flown by the FMU with its inputs set before every step, against the
    widest lanes."""
    fleet = mixed_fleet(motors)
    batch = run_batch(**fleet)
    params = {k: v[vehicle] for k, v in fleet["params"].items()}
    for k in ("configuration", "ground", "gyro_form", "input_mode"):
        params[k] = int(params[k])
    inputs = ("throttle1", "throttle2", "throttle3", "throttle4") if params["input_mode"] == 2 \
        else ("n1", "n2", "n3", "n4")
    hold = round(0.1 / STEP)

    def values(k):
        row = min(k // hold, 5)
        out = dict(zip(inputs, fleet["throttle" if motors else "rpm"][vehicle, row],
                       strict=True))
        for name, fmu_names in FMU_INPUTS.items():
            out.update(zip(fmu_names, fleet[name][vehicle, row], strict=True))
        return out

    s = Slave(fmu_path).initialize(formulation=int(fleet["formulation"][vehicle]), **params,
                                   **{k: v[vehicle] for k, v in fleet["initial"].items()},
                                   **values(0))
    rows = {name: [v] for name, v in zip(OUTPUT_NAMES, s.getn(OUTPUT_NAMES), strict=True)}
    for k in range(round(STOP / STEP)):
        s.set(**values(k))
        s.step(STEP, k * STEP)
        for name, v in zip(OUTPUT_NAMES, s.getn(OUTPUT_NAMES), strict=True):
            rows[name].append(v)
    s.free()
    for name in OUTPUT_NAMES:
        # The FMU's own physics source and sub-steps: exact equality, not closeness.
        np.testing.assert_array_equal(batch[name][vehicle], np.array(rows[name]), err_msg=name)


def tilt_cos(result):
    """R33 = cos(tilt) per record, as the C core computes it from the quaternion."""
    qx, qy = result["qx"], result["qy"]
    return 1.0 - (qx * (qx + qx) + qy * (qy + qy))


def test_a_vehicle_stops_at_its_tilt_or_box_and_its_block_flies_on():
    n = 8  # one block
    initial = {"p": np.zeros(n), "Xdot": np.zeros(n)}
    initial["p"][2] = 3.0      # rolls past 0.5 rad within a few tenths of a second
    initial["Xdot"][5] = 4.0   # leaves |X| <= 1 m after about a quarter of a second
    kwargs = dict(rpm=[3760.0, 3759.0, 3760.0, 3761.0], stop_time=1.0, step=STEP,
                  initial=initial)
    free = run_batch(**kwargs)
    box = ((-1.0, 1.0), (-1.0, 1.0), (-5.0, 5.0))
    held = run_batch(**kwargs, stop_tilt=0.5, stop_box=box)

    assert [STOP_REASONS[r] for r in held.stop_reason] == \
        ["none", "none", "tilt", "none", "none", "box", "none", "none"]
    # The step that ended beyond the limit, from the free flight's records (record k + 1 is
    # the state after step k).
    tilted = int(np.argmax(tilt_cos(free)[2] < np.cos(0.5))) - 1
    left = int(np.argmax(np.abs(free["X"][5]) > 1.0)) - 1
    assert held.stop_step[2] == tilted > 0 and held.stop_step[5] == left > 0
    for v, k in ((2, tilted), (5, left)):
        # Flown as in free flight up to the stop, then held there.
        np.testing.assert_array_equal(held.records[v, :k + 2], free.records[v, :k + 2])
        assert np.all(held.records[v, k + 1:] == held.records[v, k + 1])
    others = [0, 1, 3, 4, 6, 7]
    np.testing.assert_array_equal(held.records[others], free.records[others])
    assert np.all(held.stop_step[others] == -1)


@pytest.mark.parametrize("isa", [i for i in lane_isas() if i != "scalar"])
def test_a_lane_far_out_but_finite_flies_on_beside_one_that_overflows(isa):
    """The lane steppers tell a lane finite by the sum of its state; that sum overflows for
    states that are all finite (X = Y = 1.5e308 m), and such a lane must fly on, as one vehicle
    at a time does, while a lane whose step overflows stops (the mass of 1e-306 kg)."""
    n = 8
    far = np.zeros(n)
    far[[1, 2]] = 1.5e308
    m = np.ones(n)
    m[5] = 1e-306
    kwargs = dict(rpm=[1e5] * 4, stop_time=3.0, step=1.0, internal_step=1.0,
                  params={"m": m}, initial={"X": far, "Y": far}, stop_box=None)
    lanes = run_batch(**kwargs, isa=isa)
    scalar = run_batch(**kwargs, isa="scalar")
    np.testing.assert_array_equal(lanes.records, scalar.records)
    np.testing.assert_array_equal(lanes.stop_reason, scalar.stop_reason)
    assert [STOP_REASONS[r] for r in lanes.stop_reason] == \
        ["none"] * 5 + ["not finite"] + ["none"] * 2
    assert np.all(lanes["X"][1:3, -1] == 1.5e308)  # flown on: Zdot grows, X stays put


@pytest.mark.parametrize("isa", [i for i in lane_isas() if i != "scalar"])
def test_a_lane_that_overflows_late_goes_back_to_its_last_finite_state(isa):
    """A full block keeps no copy of its state before a step: a lane whose step is not finite
    is flown again from its start, through the input rows it had, to the state before that
    step. Vehicle 3 (1e-306 kg) has rotor speeds of 1e-150 rpm or so in rows 0-2, a thrust
    of a tenth of g or so that differs from row to row (a replay that missed a row would end
    elsewhere), until row 3 spins them up and its thrust overflows."""
    n, rows = 8, 5
    m = np.ones(n)
    m[3] = 1e-306
    rpm = np.tile(3760.0 + np.arange(rows)[:, None] * np.ones(4), (n, 1, 1))
    rpm[3, :3] = np.array([0.0, 1.0, 2.0])[:, None] * 1e-150 * np.ones(4)
    rpm[3, 3:] = 1e5
    kwargs = dict(rpm=rpm, rpm_interval=0.1, stop_time=0.5, step=0.01, params={"m": m})
    lanes = run_batch(**kwargs, isa=isa)
    scalar = run_batch(**kwargs, isa="scalar")
    assert [STOP_REASONS[r] for r in lanes.stop_reason] == \
        ["none"] * 3 + ["not finite"] + ["none"] * 4
    assert lanes.stop_step[3] == 30  # the first step of row 3
    np.testing.assert_array_equal(lanes.records, scalar.records)
    assert np.all(np.isfinite(lanes.records))
    # Held from the stop on, where the rows' thrusts left it (not in free fall).
    assert np.all(lanes["Z"][3, 31:] == lanes["Z"][3, 30])
    assert lanes["Z"][3, 30] != pytest.approx(-0.5 * 9.81 * 0.3 ** 2, rel=1e-3)


def hard_attitudes():
    """Initial attitudes (and spins, so that each sweeps) whose Euler angles' atan2 are hard:
    gimbal lock (theta at +-90 deg and within 1e-9 of it), angles whose tangents are the
    table's points k/64 and halfway between them, zeros of either sign, +-pi, subnormal and
    tiny angles, then random ones over the whole range; 2,048 vehicles, whose 3 x 51 angles
    a vehicle send some 750 atan2 to the exact routine."""
    rng = np.random.default_rng(27)
    k = np.arange(0, 129) / 128.0
    special = np.concatenate([np.arctan(k), -np.arctan(k), np.pi / 2 - np.arctan(k),
                              [0.0, -0.0, np.pi, -np.pi, 5e-324, -1e-310, 1e-200, 3e-9]])
    n = 2048
    angles = rng.uniform(-np.pi, np.pi, size=(n, 3))
    angles[:, 1] /= 2  # theta in [-pi/2, pi/2]
    m = len(special)
    angles[:m, 0] = special
    angles[m:2 * m, 2] = special
    angles[2 * m:3 * m, 1] = np.clip(special, -np.pi / 2, np.pi / 2)
    lock = np.array([np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-9])
    angles[3 * m:3 * m + 40, 1] = np.resize(lock, 40)
    spin = rng.uniform(-20.0, 20.0, size=(n, 3))
    spin[: 3 * m + 20] = 0.0  # these keep their hard attitude at the first records
    return {"phi": angles[:, 0], "theta": angles[:, 1], "psi": angles[:, 2],
            "p": spin[:, 0], "q": spin[:, 1], "r": spin[:, 2]}


@pytest.mark.parametrize("isa", [i for i in lane_isas() if i != "scalar"])
def test_the_lanes_euler_angles_are_the_scalar_routines_bits_at_hard_attitudes(isa):
    """Each instruction set's Euler angles (quad_lanes_euler_*, through a record of them) are
    phys_euler_from_quat's bits, and as float32 those bits rounded once."""
    kwargs = dict(rpm=[3760.0] * 4, stop_time=0.05, step=1e-3, initial=hard_attitudes(),
                  record=["phi", "theta", "psi"])
    scalar = run_batch(**kwargs, isa="scalar")
    lanes = run_batch(**kwargs, isa=isa)
    np.testing.assert_array_equal(lanes.records.view(np.int64), scalar.records.view(np.int64))
    single = run_batch(**kwargs, isa=isa, dtype="float32")
    np.testing.assert_array_equal(single.records.view(np.int32),
                                  scalar.records.astype(np.float32).view(np.int32))
    theta = scalar["theta"][:, 0]
    assert np.sum(np.abs(theta) == np.float64(np.pi / 2)) >= 10  # gimbal lock was recorded
    assert np.all(scalar["phi"][np.abs(theta) == np.pi / 2, 0] == 0.0)


def test_the_widest_instruction_set_runs_unless_told_and_is_named():
    supported = [name for name, runs in available_isas() if runs]
    assert supported[0].startswith("scalar") and len(supported) >= 2
    assert run_batch(rpm=[3760.0] * 4, stop_time=0.02).isa == supported[-1]
    with pytest.raises(OptionError, match="isa = 'sse9'"):
        run_batch(rpm=[3760.0] * 4, stop_time=0.02, isa="sse9")


@pytest.mark.parametrize("kwargs, words", [
    ({"F_E": [1.0, 0.0]}, "F_E must have 3 values"),
    ({"wind_E": [np.nan, 0.0, 0.0]}, "wind_E[0, 0, 0] = nan"),
    ({"stop_box": ((1.0, -1.0), (0, 1), (0, 1))}, "stop_box"),
    ({"stop_tilt": -0.1}, "stop_tilt = -0.1"),
    ({"F_E": np.zeros((1, 3, 3)), "rpm": np.full((1, 2, 4), 3760.0)}, "disagree on their rows"),
])
def test_bad_disturbance_and_limit_inputs_are_named(kwargs, words):
    kwargs = {"rpm": [3760.0] * 4, "stop_time": 0.1, **kwargs}
    with pytest.raises(OptionError) as info:
        run_batch(**kwargs)
    assert words in str(info.value)


LANE_LOOP = "double (*restrict x)[QUAD_LANES])\n{\n    int l;\n    for (l = 0;"


def _vector_report(tmp_path, source_name: str, isa: str, extra: tuple[str, ...] = ()):
    """(source text, GCC's report of the loops it vectorised) of a batch source compiled as
    the build compiles it for `isa`; skips where the compiler is not GCC for x86-64."""
    import subprocess

    from quadfmu import fmu as fmu_module
    from quadfmu_build.build_cache import cached_build

    build = fmu_module._build_module()
    cc = build.find_compiler()
    if not build.compiler_is_gcc([cc]) or platform.machine().lower() not in (
            "x86_64", "amd64"):
        pytest.skip("the report read here is GCC's, for x86-64")
    sources, report = tmp_path / "src", tmp_path / "vector-report.txt"
    sources.mkdir()
    for name in [source_name, *build.BATCH_HEADERS]:
        (sources / name).write_text(build.batch_source(name).read_text(encoding="utf-8"))
    build.write_core_headers(sources, build.load_spec())
    flags = [*build.lane_builds(True, True, False)[isa], *extra]
    # Through the build cache, as a library is: the report is the compile's product.
    cached_build([[cc, *build.CFLAGS, *flags, "-I", ".", "-c", source_name, "-o", "lanes.o",
                   f"-fopt-info-vec-optimized={report}"]], sources, report,
                 lambda cmd: subprocess.run(cmd, cwd=sources, capture_output=True, check=True))
    return (sources / source_name).read_text(encoding="utf-8"), report.read_text()


def _line_of(source: str, text: str, before: int = 0) -> int:
    """The line number of the end of text in source, or of the line `before` lines above."""
    return source[:source.index(text) + len(text)].count("\n") + 1 - before


def _vectorised_at(report: str, source_name: str, line: int) -> list[str]:
    """The report's 'loop vectorized' lines for the loop at line."""
    return [m for m in report.splitlines()
            if m.startswith(f"{source_name}:{line}:") and "loop vectorized" in m]


@pytest.mark.parametrize("isa", ["baseline", "avx512"])
def test_the_lane_loop_vectorises_for_every_kind_it_is_compiled_for(tmp_path, isa):
    """A branch left in the inlined physics (a feature read at run time, a struct copied
    whole) stops GCC vectorising the loop over lanes, and the lanes fly no faster than one
    vehicle at a time, with every result still bit for bit right: only the compiler's report
    tells. Each kind of LANE_KINDS, in each formulation, must give one vectorised lane loop."""
    import re

    # Without identical code folding: kinds whose code is the same (the 'X' frame without a
    # rotor lag is the paper's model) keep a copy, and a report, each.
    source, report = _vector_report(tmp_path, "quad_lanes.c", isa, ("-fno-ipa-icf",))
    kinds = re.findall(r"^    X\((\w+),", source, flags=re.M)
    assert "paper" in kinds and len(kinds) == len(set(kinds)) >= 10
    vectorised = _vectorised_at(report, "quad_lanes.c", _line_of(source, LANE_LOOP))
    assert len(vectorised) == 2 * len(kinds), report[-3000:]


@pytest.mark.parametrize("isa", ["baseline", "avx2"])
def test_the_gym_step_s_lane_loops_vectorise(tmp_path, isa):
    """The gym env's controls loop and its observations-and-rewards loop (once per
    formulation) are vector loops, compiled per instruction set as the physics is: a
    conditional load or a lane's strided store left in them makes them scalar, and the env
    slower than the core by half again, with every observation still right."""
    source, report = _vector_report(tmp_path, "quad_gym_lanes.c", isa)
    controls = _vectorised_at(report, "quad_gym_lanes.c",
                              _line_of(source, "double input[4], F[3];", before=1))
    observe = _vectorised_at(report, "quad_gym_lanes.c",
                             _line_of(source, "double xl[QUAD_NX], R[9], xi_dot[3]", before=1))
    width = "32 byte" if isa == "avx2" else "16 byte"
    assert len(controls) == 1 and width in controls[0], report
    assert len(observe) == 2 and all(width in m for m in observe), report
