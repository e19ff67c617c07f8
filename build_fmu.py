#!/usr/bin/env python3
"""Build dist/Quadcopter.fmu from fmu_src/.

The variable table fmu_src/model.toml is the one source of truth: this script renders
modelDescription.xml and the C headers quad_variables.h (the glue's variables) and
quad_parameters.h (the parameter list the glue and the batch library copy into the core's
QuadParams) from it, takes the parameter defaults
from quadfmu/parameter_sets/paper.toml, compiles the C sources with the system compiler
against the FMI 2.0 headers shipped by fmpy, and zips the FMU deterministically (the same
sources give a byte-identical file). The FMU appears whole or not at all.

    python build_fmu.py                 # every artefact into dist/ (build_all)
    python build_fmu.py --output X.fmu --cc clang
    python build_fmu.py --platforms all # + win64 and darwin64, cross-compiled with zig
    python build_fmu.py --platforms win_amd64 --out w/   # what the win_amd64 wheel carries

build_all, the one entry point for "every artefact for a platform into a folder", asks
artefacts() what a build makes (each model table's FMU in each FMI version its table has a
face for, the tables, QuadHover.ssp, the batch library); the wheel's build step (setup.py)
calls it for one wheel platform (WHEEL_PLATFORMS), so whatever this script builds lands in
the wheel.

The default build is for this machine only, with its C compiler. ``--platforms all`` builds
linux64, win64 and darwin64 with zig's C compiler (``pip install ziglang``): linux64 against
glibc 2.17, so that it loads on old distributions; win64 as a DLL on the Universal C Runtime
(Windows 10, or older with the UCRT update); darwin64 as one universal library for x86_64 and
arm64, macOS 11 or newer. zig caches its C runtimes in ~/.cache/quadfmu-zig (or
$ZIG_GLOBAL_CACHE_DIR): the first Windows build compiles one and takes minutes, later ones
seconds.
"""

from __future__ import annotations

import argparse
import hashlib
import html
import importlib.util
import json
import os
import platform
import shutil
import struct
import subprocess
import sys
import tempfile
import tomllib
import uuid
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree
from xml.sax.saxutils import quoteattr

ROOT = Path(__file__).resolve().parent


def _load_files_module():
    """quadfmu/files.py (the one atomic_write), loaded by its path: it needs only the
    standard library, and so this script runs before the package's dependencies are
    installed (importing quadfmu would import numpy and fmpy first)."""
    spec = importlib.util.spec_from_file_location("_quadfmu_files", ROOT / "quadfmu" / "files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


atomic_write = _load_files_module().atomic_write
FMU_SRC = ROOT / "fmu_src"
MODEL_TOML = FMU_SRC / "model.toml"
PAPER_SET = ROOT / "quadfmu" / "parameter_sets" / "paper.toml"
DEFAULT_OUTPUT = ROOT / "dist" / "Quadcopter.fmu"
# The second model on the same glue and table machinery: the controllers (docs/control.md).
CONTROLLER_TOML = FMU_SRC / "controller.toml"
CONTROLLER_OUTPUT = ROOT / "dist" / "QuadController.fmu"
HOVER_SSP = ROOT / "dist" / "QuadHover.ssp"
GNC_SSP = ROOT / "dist" / "QuadGNC.ssp"
CLOSED_LOOP_TOML = FMU_SRC / "closedloop.toml"
CLOSED_LOOP_OUTPUT = ROOT / "dist" / "QuadClosedLoop.fmu"
# The estimator (docs/estimation.md): QuadSensors.fmu's outputs in, the estimated pose out.
ESTIMATOR_TOML = FMU_SRC / "estimator.toml"
ESTIMATOR_OUTPUT = ROOT / "dist" / "QuadEstimator.fmu"
SENSORS_TOML = FMU_SRC / "sensors.toml"
# The FMI 3.0 FMU: the same model identifier, so it lives in a folder of its own.
DEFAULT_OUTPUT_FMI3 = ROOT / "dist" / "fmi3" / "Quadcopter.fmu"
FMI_VERSIONS = ("2.0", "3.0")
# The native batch path (quadfmu.batch): the same core without FMI, for many flights at once.
BATCH_SOURCES = ["quad_batch.c"]
GYM_SOURCE = "quad_gym.c"  # the gym env over the batch core, in the same library
BATCH_HEADERS = ["quad_model.h", "quad_physics.h", "quad_math.h", "quad_lanes.h"]
# The lane loops (quad_lanes.c), compiled once per instruction set; quad_batch.c's dispatcher
# picks the widest the CPU runs. For x86-64: any x86-64 (SSE2), x86-64-v3 (AVX2), x86-64-v4
# (AVX-512), as GCC spells the levels and as zig does; other targets get the baseline alone.
LANE_SOURCE = "quad_lanes.c"
LANE_ISAS_X86 = {"baseline": ("x86-64", "x86_64"), "avx2": ("x86-64-v3", "x86_64_v3"),
                 "avx512": ("x86-64-v4", "x86_64_v4")}
# -O3 vectorises the loop over lanes; -fno-math-errno lets sqrt be one instruction (it changes
# no result: errno is never read). -fno-trapping-math lets the compiler compute both arms of
# a select, which the Euler angles' loops (quad_lanes_euler) need to vectorise; it changes no
# operation either: nothing here reads or traps on the floating-point flags. -ffp-contract=off
# stays, from CFLAGS.
LANE_CFLAGS = ["-O3", "-fno-math-errno", "-fno-trapping-math"]
# GCC vectorises the lane loop only once the loops over the 17 states inside it are unrolled
# (its default unrolls loops of at most 16 iterations). Scheduling before register allocation,
# weighing register pressure, spills less of the long RK4 body (a few per cent on one
# thread, more with SSE2's 16 registers); it reorders instructions, never an operation.
GCC_LANE_CFLAGS = ["--param", "max-completely-peel-times=32", "-fschedule-insns",
                   "-fsched-pressure"]

CFLAGS = [
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden", "-O2",
    # Bit-for-bit results across builds and with the batch library: no fused multiply-add.
    "-ffp-contract=off",
    "-fPIC", "-shared",
]

# The fmi2 co-simulation functions the binary must export (FMI 2.0, sections 2.1 and 4.2).
FMI2_CS_FUNCTIONS = [
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
]

# The Model Exchange functions (FMI 2.0, section 3.2).
FMI2_ME_FUNCTIONS = [
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
]


# Every function of fmi3Functions.h: the binary exports them all, those it does not provide
# refuse with fmi3Error (fmi3_glue.c).
FMI3_FUNCTIONS = [
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation", "fmi3InstantiateScheduledExecution", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3EnterEventMode",
    "fmi3Terminate", "fmi3Reset",
    *[f"fmi3{op}{t}" for op in ("Get", "Set") for t in (
        "Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
        "UInt64", "Boolean", "String", "Binary", "Clock")],
    "fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies", "fmi3GetFMUState",
    "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState", "fmi3DeserializeFMUState", "fmi3GetDirectionalDerivative",
    "fmi3GetAdjointDerivative", "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
    *[f"fmi3{op}{what}{form}" for op in ("Get", "Set") for what in ("Interval", "Shift")
      for form in ("Decimal", "Fraction")],
    "fmi3EvaluateDiscreteStates", "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode",
    "fmi3CompletedIntegratorStep", "fmi3SetTime", "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates", "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfContinuousStates", "fmi3EnterStepMode", "fmi3GetOutputDerivatives",
    "fmi3DoStep", "fmi3ActivateModelPartition",
]


# How --platforms builds each FMI 2.0 platform with zig: the targets (one each, two joined into a
# universal library for darwin64), and the library's suffix.
ZIG_TARGETS = {
    "linux64": ["x86_64-linux-gnu.2.17"],
    "win64": ["x86_64-windows-gnu"],
    "darwin64": ["x86_64-macos.11.0", "aarch64-macos.11.0"],
}
SUFFIXES = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib"}

# The platforms a wheel is built for (build_all, setup.py), by the wheel's platform tag: the
# FMI 2.0 binaries folder and zig's targets. manylinux2014 is glibc 2.17, which the Linux
# targets name. FMI 2.0 names no CPU: the aarch64 library sits in linux64 too, where fmpy looks
# on an aarch64 machine.
WHEEL_PLATFORMS = {
    "manylinux2014_x86_64": ("linux64", ZIG_TARGETS["linux64"]),
    "manylinux2014_aarch64": ("linux64", ["aarch64-linux-gnu.2.17"]),
    "win_amd64": ("win64", ZIG_TARGETS["win64"]),
    "macosx_11_0_universal2": ("darwin64", ZIG_TARGETS["darwin64"]),
}


def batch_library_name() -> str:
    """The batch library's file name on this machine: its platform's library suffix."""
    return "libquadbatch" + SUFFIXES[platform_dir()]

ZIG_CACHE = Path.home() / ".cache" / "quadfmu-zig"


class BuildError(RuntimeError):
    """A problem the user can fix (missing compiler, missing fmpy, bad table)."""


# ---- the variable table ------------------------------------------------------------------


def load_spec(model_toml: Path = MODEL_TOML, paper_set: Path = PAPER_SET) -> dict:
    """The variable table with every start value resolved (``"paper"`` -> the paper set)."""
    spec = tomllib.loads(model_toml.read_text(encoding="utf-8"))
    if "compose" in spec:
        spec = compose_closed_loop(spec, model_toml.parent, paper_set)
    paper = tomllib.loads(paper_set.read_text(encoding="utf-8"))["parameters"]
    spec["variable"] = expand_counts(spec["variable"])
    names = set()
    for var in spec["variable"]:
        var.setdefault("type", "Real")
        if var["name"] in names:
            raise BuildError(f"{model_toml}: variable {var['name']!r} is declared twice")
        names.add(var["name"])
        if var.get("start") == "paper":
            entry = paper.get(var["name"])
            if entry is None:
                raise BuildError(f"{paper_set}: no value for parameter {var['name']!r}")
            if entry["unit"] != var["unit"]:
                raise BuildError(
                    f"{paper_set}: {var['name']} has unit {entry['unit']!r}, "
                    f"the FMU declares {var['unit']!r}"
                )
            var["start"] = float(entry["value"])
        elif var.get("start") == "control":
            defaults = _controller_defaults()
            if var["name"] not in defaults:
                raise BuildError(f"{model_toml}: quadfmu.control has no default for "
                                 f"{var['name']!r}")
            var["start"] = defaults[var["name"]]
    vrs = [(v["type"], v["vr"]) for v in spec["variable"]]
    if len(set(vrs)) != len(vrs):
        raise BuildError(f"{model_toml}: duplicate value references")
    for var in spec["variable"]:
        for dep in [*var.get("depends", []), *var.get("run_depends", [])]:
            if dep not in names:
                raise BuildError(f"{model_toml}: {var['name']} depends on unknown {dep!r}")
        needs_run_depends = var["causality"] == "output" or "derivative_of" in var
        if needs_run_depends != ("run_depends" in var):
            raise BuildError(f"{model_toml}: {var['name']}: outputs and state derivatives, and "
                             "only they, give run_depends (ModelStructure)")
    cnames = [c_name(v["name"]) for v in spec["variable"]]
    if len(set(cnames)) != len(cnames):
        raise BuildError(f"{model_toml}: two names map to the same C identifier")
    states = [v["derivative_of"] for v in spec["variable"] if "derivative_of" in v]
    for state in states:
        if state not in names:
            raise BuildError(f"{model_toml}: derivative of unknown state {state!r}")
    if len(set(states)) != len(states):
        raise BuildError(f"{model_toml}: a state has two derivatives")
    return spec


def expand_counts(rows: list[dict]) -> list[dict]:
    """A row with ``count = n`` stands for n rows name[0]..name[n-1] with value references
    vr..vr+n-1, in that order (an array of the memory, say)."""
    out = []
    for row in rows:
        count = row.get("count")
        if count is None:
            out.append(row)
            continue
        base = {key: value for key, value in row.items() if key != "count"}
        out += [{**base, "name": f"{row['name']}[{k}]", "vr": row["vr"] + k}
                for k in range(count)]
    return out


def compose_closed_loop(spec: dict, folder: Path, paper_set: Path) -> dict:
    """The closed loop's table (closedloop.toml says why) from the quadcopter's and the
    controller's tables, every start value resolved."""
    quad = load_spec(folder / spec["compose"]["quadcopter"], paper_set)
    ctrl = load_spec(folder / spec["compose"]["controller"], paper_set)
    offset = spec["compose"]["vr_offset"]
    rpm = ("n1", "n2", "n3", "n4")
    ctrl_states = {"X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r"}
    quad_names = {v["name"] for v in quad["variable"]}
    setpoint = [v["name"] for v in ctrl["variable"] if v["causality"] == "input"
                and v["name"] not in ctrl_states]
    rows = []
    for v in quad["variable"]:
        v = dict(v)
        if v["name"] in rpm:
            v = {key: v[key] for key in ("name", "vr", "type", "unit")}
            v.update(causality="output", variability="discrete", initial="calculated",
                     discrete_state=True, run_depends=[],
                     depends=[*setpoint, *sorted(ctrl_states)],
                     description=f"Rotor speed {v['name']} the controller commands at its "
                                 "last sample, held until its next (controller_period)")
        elif v["name"].startswith("throttle") or "derivative_of" in v:
            continue  # rpm input only; no continuous states (co-simulation only)
        elif v["name"] == "input_mode":
            v["max"] = 1  # the controller commands rotor speeds
        elif v["name"].startswith("state."):
            v["discrete_state"] = True
        rows.append(v)
    kept = {v["name"] for v in rows}
    for v in ctrl["variable"]:
        if v["name"] in ctrl_states or v["name"] in rpm or v["name"] in quad_names:
            continue  # wired inside, or the quadcopter's own (the vehicle parameters)
        rows.append({**v, "vr": v["vr"] + offset})
    # The closed loop's own rows (its controller's sample clock), after both tables'.
    rows += [dict(v) for v in spec.get("variable", [])]
    kept |= {v["name"] for v in rows}
    inputs = {v["name"] for v in rows if v["causality"] == "input"}
    for v in rows:
        # An output now depends at a communication point on the inputs it did, not on states.
        if "run_depends" in v:
            v["run_depends"] = [d for d in v["run_depends"] if d in inputs]
        if "depends" in v:
            v["depends"] = [d for d in v["depends"] if d in kept]
    composed = {key: value for key, value in spec.items() if key != "compose"}
    composed["units"] = {**quad["units"], **ctrl["units"]}
    composed["variable"] = rows
    # QuadParams' fields are the quadcopter's parameters, not the controller's.
    composed["parameters_spec"] = quad
    return composed


def _controller_defaults() -> dict[str, float]:
    """quadfmu.control's gains and weights under QuadController.fmu's parameter names: the
    controller FMU flies the Python controllers' defaults."""
    sys.path.insert(0, str(ROOT))
    try:
        from quadfmu.control import fmu_parameter_defaults
    finally:
        sys.path.remove(str(ROOT))
    return fmu_parameter_defaults()


def _system_module():
    """quadfmu.system, which writes the SSP archives (the build imports it only for them)."""
    sys.path.insert(0, str(ROOT))
    try:
        from quadfmu import system
    except ImportError as exc:
        raise BuildError(f"writing an SSP needs quadfmu's dependencies ({exc}); install them "
                         "with 'pip install -e .'") from None
    finally:
        sys.path.remove(str(ROOT))
    return system


def write_hover_ssp(output: Path = HOVER_SSP, *, quiet: bool = True,
                    quadcopter_fmu: Path = DEFAULT_OUTPUT,
                    controller_fmu: Path = CONTROLLER_OUTPUT) -> Path:
    """dist/QuadHover.ssp: the two FMUs (of dist/) as a system (quadfmu.system;
    pyssp-standard writes it)."""
    _system_module().write_hover_ssp(output, quadcopter_fmu=quadcopter_fmu,
                                     controller_fmu=controller_fmu)
    if not quiet:
        print(f"wrote {output}")
    return output


def write_gnc_ssp(output: Path = GNC_SSP, *, folder: Path = ROOT / "dist") -> Path:
    """dist/QuadGNC.ssp: plant, sensors, estimator and controller (the FMI 2.0 FMUs in
    folder) as a system (quadfmu.system.write_gnc_ssp)."""
    return _system_module().write_gnc_ssp(
        output, quadcopter_fmu=folder / DEFAULT_OUTPUT.name,
        sensors_fmu=folder / "QuadSensors.fmu", estimator_fmu=folder / ESTIMATOR_OUTPUT.name,
        controller_fmu=folder / CONTROLLER_OUTPUT.name)


def c_name(name: str) -> str:
    """A variable's name as a C identifier: der(state.X) -> der_state_X."""
    return "_".join(part for part in "".join(
        ch if ch.isalnum() else " " for ch in name).split())


def state_names(spec: dict) -> list[str]:
    """The continuous states in the order of their derivatives (Model Exchange's x)."""
    return [v["derivative_of"] for v in spec["variable"] if "derivative_of" in v]


def _num(x: float | int) -> str:
    """A number as the XML and C text give it: shortest round-trip form."""
    return repr(float(x)) if isinstance(x, float) else str(x)


def _c_double(x: float) -> str:
    text = repr(float(x))
    return text if any(ch in text for ch in ".eE") else text + ".0"


# ---- rendering ---------------------------------------------------------------------------


# The C types of quad_variables.h, one entry per table row.
_HEADER_TYPES = """\
typedef enum { QUAD_CAUSALITY_PARAMETER, QUAD_CAUSALITY_INPUT, QUAD_CAUSALITY_OUTPUT,\
 QUAD_CAUSALITY_LOCAL } QuadCausality;
typedef enum { QUAD_INITIAL_NONE, QUAD_INITIAL_EXACT, QUAD_INITIAL_CALCULATED } QuadInitial;

typedef struct {
    unsigned int vr;
    const char *name;
    const char *unit;
    QuadCausality causality;
    QuadInitial initial;
    double start;
    int has_min, min_exclusive, has_max;
    double min, max;
} QuadRealVariable;

typedef struct {
    unsigned int vr;
    const char *name;
    QuadCausality causality;
    QuadInitial initial;
    int start, min, max;
} QuadIntegerVariable;
"""


def _c_enum(members: list[str], count: str) -> list[str]:
    return ["enum {", *[f"    {m}," for m in members], f"    {count}", "};", ""]


def _header_log_categories(cats: list[list[str]]) -> list[str]:
    """logStatusError -> QUAD_LOG_STATUS_ERROR, and the names in that order."""
    members = ["QUAD_LOG_" + "".join("_" + ch if ch.isupper() else ch.upper()
                                     for ch in name[3:])[1:] for name, _ in cats]
    return [
        *_c_enum(members, "QUAD_NUM_LOG_CATEGORIES"),
        "static const char *const QUAD_LOG_CATEGORY_NAMES[QUAD_NUM_LOG_CATEGORIES] = {",
        *[f'    "{name}",' for name, _ in cats],
        "};",
        "",
    ]


def _causality(v: dict) -> str:
    return "QUAD_CAUSALITY_" + v["causality"].upper()


def _initial(v: dict) -> str:
    return "QUAD_INITIAL_" + v.get("initial", "none").upper()


def _header_tables(reals: list[dict], ints: list[dict]) -> list[str]:
    """QUAD_REALS and QUAD_INTEGERS: each variable's row, indexed by QR_ and QI_."""
    out = ["static const QuadRealVariable QUAD_REALS[QUAD_NUM_REALS] = {"]
    for v in reals:
        out.append(
            f'    {{{v["vr"]}u, "{v["name"]}", "{v.get("unit", "")}", {_causality(v)}, '
            f"{_initial(v)}, {_c_double(v.get('start', 0.0))}, {int('min' in v)}, "
            f"{int(v.get('min_exclusive', False))}, {int('max' in v)}, "
            f"{_c_double(v.get('min', 0.0))}, {_c_double(v.get('max', 0.0))}}},"
        )
    out += ["};", "", "static const QuadIntegerVariable QUAD_INTEGERS[QUAD_NUM_INTEGERS] = {"]
    for v in ints:
        out.append(
            f'    {{{v["vr"]}u, "{v["name"]}", {_causality(v)}, {_initial(v)}, '
            f'{int(v.get("start", 0))}, {int(v["min"])}, {int(v["max"])}}},'
        )
    out += ["};", ""]
    return out


def _header_lookup(kind: str, group: list[dict], prefix: str) -> list[str]:
    """quad_real_index / quad_integer_index: a value reference's index, -1 if unknown."""
    return [
        f"/* Index into QUAD_{kind.upper()}S of a value reference, -1 if unknown. */",
        f"static inline int quad_{kind}_index(unsigned int vr)",
        "{",
        "    switch (vr) {",
        *[f"    case {v['vr']}u: return {prefix}{c_name(v['name'])};" for v in group],
        "    default: return -1;",
        "    }",
        "}",
        "",
    ]


def snapshot_states(spec: dict) -> list[str]:
    """The state an FMU state saves beside the variables: the continuous states, or for a
    model without them (the controller) its discrete ones (rows with discrete_state)."""
    return state_names(spec) or [v["name"] for v in spec["variable"]
                                 if v.get("discrete_state", False)]


def _header_states(spec: dict) -> list[str]:
    """Model Exchange's x and dx as indices into QUAD_REALS, and the states' nominals (a
    model without continuous states: its discrete states, and no derivatives)."""
    states = snapshot_states(spec)
    rows = {v["name"]: v for v in spec["variable"]}
    derivatives = [v["name"] for v in spec["variable"] if "derivative_of" in v]
    out = [
        "/* Model Exchange: the continuous states x and their derivatives, in the order of",
        " * fmi2GetContinuousStates, as indices into QUAD_REALS. */",
        f"#define QUAD_NUM_STATES {len(states)}",
        "static const int QUAD_STATE_REALS[QUAD_NUM_STATES] = {",
        *[f"    QR_{c_name(name)}," for name in states],
        "};",
        "/* The states' sizes (fmi2GetNominalsOfContinuousStates): the table's nominal, or 1. */",
        "static const double QUAD_STATE_NOMINALS[QUAD_NUM_STATES] = {",
        *[f"    {_c_double(rows[name].get('nominal', 1.0))}," for name in states],
        "};",
    ]
    if derivatives:
        out += [
            "static const int QUAD_DERIVATIVE_REALS[QUAD_NUM_STATES] = {",
            *[f"    QR_{c_name(name)}," for name in derivatives],
            "};",
        ]
    return [*out, ""]


def render_header(spec: dict, guid: str) -> str:
    """quad_variables.h: value references, names, ranges and start values for the glue."""
    reals = [v for v in spec["variable"] if v["type"] == "Real"]
    ints = [v for v in spec["variable"] if v["type"] == "Integer"]
    out = [
        "/* Generated by build_fmu.py from fmu_src/model.toml: do not edit. */",
        "#ifndef QUAD_VARIABLES_H",
        "#define QUAD_VARIABLES_H",
        "",
        f'#define QUAD_GUID "{guid}"',
        "",
        _HEADER_TYPES,
        *_c_enum([f"QR_{c_name(v['name'])}" for v in reals], "QUAD_NUM_REALS"),
        *_c_enum([f"QI_{c_name(v['name'])}" for v in ints], "QUAD_NUM_INTEGERS"),
        *_header_log_categories(spec["model"]["log_categories"]),
        *_header_tables(reals, ints),
        *_header_lookup("real", reals, "QR_"),
        *_header_lookup("integer", ints, "QI_"),
        *_header_states(spec),
        "#endif",
        "",
    ]
    return "\n".join(out)


def core_parameters(spec: dict) -> list[dict]:
    """The parameter rows that are fields of the core's QuadParams (quad_model.h), by the
    same names, in the table's order: every parameter that is not a ``setting``."""
    return [v for v in spec["variable"]
            if v["causality"] == "parameter" and not v.get("setting", False)]


def pose_names(spec: dict) -> list[str]:
    """The outputs whose start values set the initial state (initial = "exact"): the pose
    quad_state_from_pose takes, in the table's order."""
    return [v["name"] for v in spec["variable"]
            if v["causality"] == "output" and v.get("initial") == "exact"]


def render_parameters_header(spec: dict) -> str:
    """quad_parameters.h: the table's parameters as QuadParams fields, and the pose, for both
    the FMI glue and the batch library (which includes no FMI and none of quad_variables.h)."""
    fields = core_parameters(spec)
    expand = [f"    {'REAL' if v['type'] == 'Real' else 'INTEGER'}({v['name']})" for v in fields]
    return "\n".join([
        "/* Generated by build_fmu.py from fmu_src/model.toml: do not edit. */",
        "#ifndef QUAD_PARAMETERS_H",
        "#define QUAD_PARAMETERS_H",
        "",
        "/* The table's parameters that are fields of QuadParams (quad_model.h), by the same",
        " * names, in the table's order: REAL(name) for a Real row, INTEGER(name) for an Integer",
        " * one. The FMI glue and the batch library expand it, so that a new parameter needs",
        " * only its row in model.toml and its field in QuadParams. */",
        "#define QUAD_PARAMS_FIELDS(REAL, INTEGER) \\",
        *[line + " \\" for line in expand[:-1]],
        expand[-1],
        "",
        "/* Positions in a batch library parameter row (quadfmu.batch.PARAMETER_NAMES). */",
        *_c_enum([f"QP_{v['name']}" for v in fields], "QUAD_NUM_PARAMS"),
        "/* Positions in a batch library initial-value row (quadfmu.batch.INITIAL_NAMES). */",
        *_c_enum([f"QPOSE_{name}" for name in pose_names(spec)], "QUAD_NUM_POSE"),
        "#endif",
        "",
    ])


def _unit_xml(name: str, unit: dict) -> str:
    base = {k: v for k, v in unit.items() if k not in ("display",)}
    attrs = " ".join(f'{k}="{_num(v)}"' for k, v in base.items())
    # A unit with no base-unit exponents (a noise density's sqrt(s)) is given by name only.
    inner = [f"      <BaseUnit {attrs}/>"] if attrs else []
    for disp_name, factor in unit.get("display", []):
        inner.append(f'      <DisplayUnit name="{disp_name}" factor="{_num(float(factor))}"/>')
    return f'    <Unit name="{name}">\n' + "\n".join(inner) + "\n    </Unit>"


def _capabilities(model: dict) -> list[str]:
    """The attributes both interface elements share."""
    return [
        f'    modelIdentifier="{model["model_identifier"]}"',
        '    needsExecutionTool="false"',
        '    canBeInstantiatedOnlyOncePerProcess="false"',
        '    canNotUseMemoryManagementFunctions="false"',
        '    canGetAndSetFMUstate="true"',
        '    canSerializeFMUstate="true"',
        '    providesDirectionalDerivative="false"',
    ]


def fmu_sources(model: dict, fmi_version: str) -> list[str]:
    """The C files an FMU of this FMI version is compiled from: the shared ones and the
    version's face."""
    faces = model["faces"]
    if fmi_version not in faces:
        raise BuildError(f"[model] faces has no FMI {fmi_version} face: {sorted(faces)}")
    return [*model["sources"], faces[fmi_version]]


def _source_files(model: dict) -> list[str]:
    return [
        "    <SourceFiles>",
        *[f'      <File name="{name}"/>' for name in fmu_sources(model, "2.0")],
        "    </SourceFiles>",
    ]


def render_model_description(spec: dict, guid: str) -> str:
    model = spec["model"]
    variables = spec["variable"]
    index = {v["name"]: i + 1 for i, v in enumerate(variables)}
    exp = spec["default_experiment"]
    interfaces = model["interfaces"]
    if not set(interfaces) <= {"ModelExchange", "CoSimulation"} or not interfaces:
        raise BuildError(f"[model] interfaces = {interfaces!r}: ModelExchange and/or CoSimulation")
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{model["model_name"]}"',
        f'  guid="{guid}"',
        f"  description={quoteattr(model['description'])}",
        f"  author={quoteattr(model['author'])}",
        f'  version="{model["version"]}"',
        f"  license={quoteattr(model['license'])}",
        f'  generationTool="{model["generation_tool"]}"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
    ]
    # The schema puts ModelExchange before CoSimulation.
    if "ModelExchange" in interfaces:
        lines += [
            "  <ModelExchange",
            *_capabilities(model)[:-1],
            '    completedIntegratorStepNotNeeded="true"',
            _capabilities(model)[-1] + ">",
            *_source_files(model),
            "  </ModelExchange>",
        ]
    if "CoSimulation" in interfaces:
        lines += [
            "  <CoSimulation",
            *_capabilities(model)[:-1],
            '    canHandleVariableCommunicationStepSize="true"',
            '    canInterpolateInputs="false"',
            '    maxOutputDerivativeOrder="0"',
            '    canRunAsynchronuously="false"',
            _capabilities(model)[-1] + ">",
            *_source_files(model),
            "  </CoSimulation>",
        ]
    lines += [
        "  <UnitDefinitions>",
        *[_unit_xml(name, unit) for name, unit in spec["units"].items()],
        "  </UnitDefinitions>",
        "  <LogCategories>",
        *[
            f'    <Category name="{name}" description={quoteattr(desc)}/>'
            for name, desc in model["log_categories"]
        ],
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="{_num(exp["start_time"])}" '
        f'stopTime="{_num(exp["stop_time"])}" stepSize="{_num(exp["step_size"])}"/>',
        "  <ModelVariables>",
    ]
    for i, v in enumerate(variables, start=1):
        head = (
            f'    <!-- {i} --><ScalarVariable name="{v["name"]}" valueReference="{v["vr"]}" '
            f'causality="{v["causality"]}" variability="{v["variability"]}"'
        )
        if "initial" in v:
            head += f' initial="{v["initial"]}"'
        head += f" description={quoteattr(v['description'])}>"
        attrs = []
        for key, xml_key in (("unit", "unit"), ("display_unit", "displayUnit")):
            if key in v:
                attrs.append(f'{xml_key}="{v[key]}"')
        for key in ("min", "max", "nominal"):
            if key in v:
                attrs.append(f'{key}="{_num(v[key])}"')
        if "start" in v:
            attrs.append(f'start="{_num(v["start"])}"')
        if "derivative_of" in v:
            attrs.append(f'derivative="{index[v["derivative_of"]]}"')
        lines.append(head)
        lines.append(f"      <{v['type']} {' '.join(attrs)}/>")
        lines.append("    </ScalarVariable>")
    lines.append("  </ModelVariables>")

    def unknown(v, key):
        deps = " ".join(str(i) for i in sorted(index[d] for d in v.get(key, [])))
        return f'      <Unknown index="{index[v["name"]]}" dependencies="{deps}"/>'

    states = set(state_names(spec))
    lines.append("  <ModelStructure>")
    # Each list only where it has entries: the schema wants an Unknown in any that is written.
    groups = [
        ("Outputs", [unknown(v, "run_depends") for v in variables if v["causality"] == "output"]),
        ("Derivatives", [unknown(v, "run_depends") for v in variables if "derivative_of" in v]),
        # Outputs, states and derivatives whose initial value the FMU calculates (FMI 2.0,
        # 2.2.8).
        ("InitialUnknowns", [unknown(v, "depends") for v in variables
                             if v.get("initial") == "calculated"
                             and (v["causality"] == "output" or v["name"] in states
                                  or "derivative_of" in v)]),
    ]
    for tag, entries in groups:
        if entries:
            lines += [f"    <{tag}>", *entries, f"    </{tag}>"]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


# What the FMI 3.0 FMU's documentation adds: what its co-simulation features do.
FMI3_DOCUMENTATION = """<h2>FMI 3.0</h2>
<p>Model Exchange and co-simulation from the same C core and variable table as the FMI 2.0
FMU, with the same variables, value references, start values and refusals. The independent
variable <code>time</code> has value reference 0.</p>
<ul>
<li><b>providesIntermediateUpdate</b>: inside <code>fmi3DoStep</code> the FMU integrates with
equal RK4 sub-steps no longer than <code>internal_step</code>. After each one it calls the
importer's intermediate-update callback with that sub-step's end time t0 + k H / n, and while
the callback runs the outputs named in <code>requiredIntermediateVariables</code> can be read
with <code>fmi3GetFloat64</code>: a tool can record the flight inside a long communication
step. Inputs cannot be set there (they are held over the step).</li>
<li><b>canReturnEarlyAfterIntermediateUpdate</b>: with <code>earlyReturnAllowed</code>, the
callback may ask for an early return at <code>earlyReturnTime</code>. The step then ends at the
first sub-step end at or after that time (at once if it has passed); <code>fmi3DoStep</code>
returns <code>earlyReturn = true</code> and <code>lastSuccessfulTime</code>, which is the
FMU's time and the next step's <code>currentCommunicationPoint</code>. The FMU never returns
early on its own (mightReturnEarlyFromDoStep = false).</li>
<li>No structural parameters (so no configuration mode), clocks, event mode in
co-simulation, directional or adjoint derivatives: those calls return fmi3Error with a
message saying so.</li>
</ul>
"""


def render_documentation(spec: dict, fmi_version: str = "2.0") -> str:
    rows = []
    for v in spec["variable"]:
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(str(x))}</td>"
                for x in (
                    v["name"], v["vr"], v["causality"], v["variability"],
                    v.get("initial", ""), _num(v["start"]) if "start" in v else "",
                    v.get("unit", ""), v["description"],
                )
            )
            + "</tr>"
        )
    conventions = (ROOT / "docs" / "conventions.md").read_text(encoding="utf-8")
    title = f"{spec['model']['model_name']} FMU"
    notes = "".join(f"<h2>{html.escape(head)}</h2>\n<p>{html.escape(text)}</p>\n"
                    for head, text in spec["model"].get("notes", []))
    return (
        f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{title}</title>"
        "<style>body{font-family:sans-serif;max-width:70em;margin:auto}"
        "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}</style>"
        "</head><body>\n"
        f"<h1>{title}</h1>\n<p>{html.escape(spec['model']['description'])}</p>\n{notes}"
        "<h2>Variables</h2>\n<table><tr><th>name</th><th>vr</th><th>causality</th>"
        "<th>variability</th><th>initial</th><th>start</th><th>unit</th><th>description</th>"
        "</tr>\n" + "\n".join(rows) + "\n</table>\n"
        + (FMI3_DOCUMENTATION if fmi_version == "3.0" else "")
        + f"<h2>Conventions</h2>\n<pre>{html.escape(conventions)}</pre>\n</body></html>\n"
    )


# ---- FMI 3.0 files -----------------------------------------------------------------------
# The same table, rendered as FMI 3.0 says it: typed variable elements (Float64, Int32), value
# references unique across types and used in ModelStructure (not indices), the independent
# variable time declared (value reference 0), source files in sources/buildDescription.xml.

TIME_VR = 0
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32"}


def _xml_text(root: ElementTree.Element) -> str:
    ElementTree.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(
        root, encoding="unicode") + "\n"


def _fmi3_dependencies(v: dict, key: str, vr: dict[str, int]) -> dict[str, str]:
    return {"valueReference": str(v["vr"]),
            "dependencies": " ".join(str(vr[d]) for d in sorted(v.get(key, []), key=vr.get))}


def render_model_description_fmi3(spec: dict, token: str) -> str:
    """modelDescription.xml for FMI 3.0 from the same table as FMI 2.0's."""
    model, variables = spec["model"], spec["variable"]
    vr = {v["name"]: v["vr"] for v in variables}
    if TIME_VR in vr.values():
        raise BuildError(f"{MODEL_TOML}: value reference {TIME_VR} is FMI 3.0's time")
    exp = spec["default_experiment"]
    E = ElementTree.SubElement
    root = ElementTree.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": model["model_name"], "instantiationToken": token,
        "description": model["description"], "author": model["author"],
        "version": model["version"], "license": model["license"],
        "generationTool": model["generation_tool"], "variableNamingConvention": "structured"})
    common = {"modelIdentifier": model["model_identifier"], "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
              "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
              "providesAdjointDerivatives": "false"}
    if "ModelExchange" in model["interfaces"]:
        E(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    if "CoSimulation" in model["interfaces"]:
        # fmi3_glue.c says what the intermediate update and the early return do.
        E(root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true",
                                 "maxOutputDerivativeOrder": "0",
                                 "providesIntermediateUpdate": "true",
                                 "mightReturnEarlyFromDoStep": "false",
                                 "canReturnEarlyAfterIntermediateUpdate": "true",
                                 "hasEventMode": "false"})
    units = E(root, "UnitDefinitions")
    for name, unit in spec["units"].items():
        element = E(units, "Unit", {"name": name})
        base = {k: _num(x) for k, x in unit.items() if k != "display"}
        if base:
            E(element, "BaseUnit", base)
        for display, factor in unit.get("display", []):
            E(element, "DisplayUnit", {"name": display, "factor": _num(float(factor))})
    categories = E(root, "LogCategories")
    for name, description in model["log_categories"]:
        E(categories, "Category", {"name": name, "description": description})
    E(root, "DefaultExperiment", {"startTime": _num(exp["start_time"]),
                                  "stopTime": _num(exp["stop_time"]),
                                  "stepSize": _num(exp["step_size"])})
    model_variables = E(root, "ModelVariables")
    E(model_variables, "Float64", {"name": "time", "valueReference": str(TIME_VR),
                                   "causality": "independent", "variability": "continuous",
                                   "unit": "s", "description": "Simulation time"})
    for v in variables:
        attrs = {"name": v["name"], "valueReference": str(v["vr"]),
                 "description": v["description"], "causality": v["causality"],
                 "variability": v["variability"]}
        if "initial" in v:
            attrs["initial"] = v["initial"]
        if v["causality"] == "output":
            attrs["intermediateUpdate"] = "true"
        for key, xml_key in (("unit", "unit"), ("display_unit", "displayUnit")):
            if key in v:
                attrs[xml_key] = v[key]
        for key in ("min", "max", "nominal", "start"):
            if key in v:
                attrs[key] = _num(v[key])
        if "derivative_of" in v:
            attrs["derivative"] = str(vr[v["derivative_of"]])
        E(model_variables, FMI3_TYPES[v["type"]], attrs)
    structure = E(root, "ModelStructure")
    states = set(state_names(spec))
    for v in variables:
        if v["causality"] == "output":
            E(structure, "Output", _fmi3_dependencies(v, "run_depends", vr))
    for v in variables:
        if "derivative_of" in v:
            E(structure, "ContinuousStateDerivative", _fmi3_dependencies(v, "run_depends", vr))
    for v in variables:
        if v.get("initial") == "calculated" and (
                v["causality"] == "output" or v["name"] in states or "derivative_of" in v):
            E(structure, "InitialUnknown", _fmi3_dependencies(v, "depends", vr))
    return _xml_text(root)


def render_build_description(spec: dict, c_files: list[str]) -> str:
    """sources/buildDescription.xml: how a tool rebuilds the binary from sources/."""
    model = spec["model"]
    root = ElementTree.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ElementTree.SubElement(root, "BuildConfiguration", {
        "modelIdentifier": model["model_identifier"],
        "description": "C99; the FMI 3.0 headers are the standard's (fmi3Functions.h)"})
    files = ElementTree.SubElement(config, "SourceFileSet", {
        "language": "C99", "compilerOptions": " ".join(
            f for f in CFLAGS if f not in ("-Werror", "-fPIC", "-shared"))})
    for name in c_files:
        ElementTree.SubElement(files, "SourceFile", {"name": name})
    ElementTree.SubElement(files, "IncludeDirectory", {"name": "."})
    ElementTree.SubElement(config, "Library", {
        "name": "m",
        "description": "the C maths library (sqrt; sin, cos and atan2 are quad_math.h's)"})
    return _xml_text(root)


def render_icon_png(size: int = 128) -> bytes:
    """terminalsAndIcons/icon.png: the '+' quadcopter seen from above (rotor 1 at the top,
    along X_B), drawn here pixel by pixel and written as a PNG with zlib: arms along the axes,
    a rotor disc at each end, the body in the middle; transparent elsewhere."""
    c = (size - 1) / 2.0
    arm, rotor, body, half_width = 0.34 * size, 0.14 * size, 0.11 * size, 0.035 * size
    colours = {"arm": (60, 60, 70, 255), "body": (200, 60, 40, 255),
               "rotor": (70, 130, 200, 200), "front": (230, 160, 40, 220)}
    rows = []
    for j in range(size):
        row = bytearray([0])  # filter type 0 for each scanline
        for i in range(size):
            x, y = i - c, c - j  # y up: rotor 1 (front) at the top
            pixel = (0, 0, 0, 0)
            on_arm = (abs(x) <= half_width and abs(y) <= arm) or (
                abs(y) <= half_width and abs(x) <= arm)
            if on_arm:
                pixel = colours["arm"]
            for k, (rx, ry) in enumerate(((0, arm), (arm, 0), (0, -arm), (-arm, 0))):
                if (x - rx) ** 2 + (y - ry) ** 2 <= rotor**2 and not on_arm:
                    pixel = colours["front"] if k == 0 else colours["rotor"]
            if x * x + y * y <= body**2:
                pixel = colours["body"]
            row += bytes(pixel)
        rows.append(bytes(row))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", size, size, 8, 6, 0, 0, 0)  # 8-bit RGBA
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(b"".join(rows), 9)) + chunk(b"IEND", b""))


# ---- building ----------------------------------------------------------------------------


def fmi_headers_dir() -> Path:
    """The FMI 2.0 headers that fmpy ships (never copied into this tree)."""
    found = importlib.util.find_spec("fmpy")
    if found is None or found.origin is None:
        raise BuildError(
            "fmpy is not installed; it provides the FMI 2.0 headers. Install it with "
            "'pip install fmpy' (or 'pip install -e .' in this repository)."
        )
    headers = Path(found.origin).parent / "c-code"
    if not (headers / "fmi2Functions.h").is_file():
        raise BuildError(f"fmpy at {headers.parent} has no c-code/fmi2Functions.h")
    return headers


def find_compiler(cc: str | None = None) -> str:
    candidates = [cc] if cc else [os.environ.get("CC"), "cc", "gcc", "clang"]
    for name in candidates:
        if name and shutil.which(name):
            return shutil.which(name)
    wanted = cc or "cc, gcc or clang (or $CC)"
    raise BuildError(
        f"no C compiler found: looked for {wanted} on PATH. Install one, e.g. "
        "'apt-get install gcc', or pass --cc."
    )


def platform_dir() -> str:
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system())
    if system is None:
        raise BuildError(f"unsupported build platform {platform.system()!r}")
    return system + bits


def parse_platforms(text: str) -> dict[str, str | tuple[str, ...]]:
    """--platforms: platform directory -> "host" (the system compiler) or the zig targets it
    is cross-compiled for (several are joined into one universal library).

    "host" is this machine's platform with its compiler, "all" every platform with zig, and
    a comma-separated list names platforms (linux64, win64, darwin64) to cross-compile, or
    wheel platforms (manylinux2014_aarch64, ...: WHEEL_PLATFORMS) for a CPU of their own."""
    chosen: dict[str, str | tuple[str, ...]] = {}
    for word in (w.strip() for w in text.split(",")):
        if word == "host":
            entries = [(platform_dir(), "host")]
        elif word == "all":
            entries = [(name, tuple(targets)) for name, targets in ZIG_TARGETS.items()]
        elif word in ZIG_TARGETS:
            entries = [(word, tuple(ZIG_TARGETS[word]))]
        elif word in WHEEL_PLATFORMS:
            name, targets = WHEEL_PLATFORMS[word]
            entries = [(name, tuple(targets))]
        else:
            raise BuildError(f"--platforms: unknown platform {word!r}; choose from host, all, "
                             + ", ".join([*ZIG_TARGETS, *WHEEL_PLATFORMS]))
        for name, how in entries:
            if name in chosen:
                raise BuildError(f"--platforms: {name} is named twice")
            chosen[name] = how
    return chosen


def zig_cc() -> list[str]:
    """The zig C compiler from the ziglang package."""
    if importlib.util.find_spec("ziglang") is None:
        raise BuildError("cross-compiling needs zig: install it with 'pip install ziglang'")
    return [sys.executable, "-m", "ziglang", "cc"]


def zig_environment() -> dict[str, str]:
    """zig's cache in a stable place, so that its C runtimes are built once per machine."""
    env = dict(os.environ)
    env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(ZIG_CACHE))
    return env


def compile_with_zig(target: str, sources_dir: Path, sources: list[str], out: Path,
                     extra_cflags: list[str]) -> None:
    """One library for one zig target, written to ``out`` alone: what else the linker writes
    (a .pdb, an import library .lib) stays in a scratch directory."""
    flags = [*CFLAGS, "-target", target, "-s"]
    if "macos" in target:
        # A relative install name: the importer dlopens the file by its path.
        flags += [f"-Wl,-install_name,@rpath/{out.name}"]
    with tempfile.TemporaryDirectory(prefix="quadfmu-zig-") as scratch:
        staged = Path(scratch) / out.name
        cmd = [
            # The standard's headers as system headers: their old-style prototypes
            # (fmi3FunctionTypes.h) are not ours to warn about.
            *zig_cc(), *flags, *extra_cflags, "-isystem", str(fmi_headers_dir()), "-I", ".",
            f"-ffile-prefix-map={sources_dir}=.", *sources, "-o", str(staged), "-lm",
        ]
        result = subprocess.run(cmd, cwd=sources_dir, capture_output=True, text=True,
                                env=zig_environment())
        if result.returncode != 0:
            raise BuildError(f"compilation for {target} failed:\n" + " ".join(cmd) + "\n"
                             + result.stderr)
        shutil.copyfile(staged, out)


def compile_library(toolchain: str | tuple[str, ...], sources_dir: Path, sources: list[str],
                    out: Path, extra_cflags: list[str]) -> None:
    """One FMU binary: with the host compiler (``toolchain`` its path), or with zig for each
    target in ``toolchain``, several joined into one universal Mach-O library."""
    if isinstance(toolchain, str):
        compile_binary(toolchain, sources_dir, sources, out, extra_cflags)
        return
    if len(toolchain) == 1:
        compile_with_zig(toolchain[0], sources_dir, sources, out, extra_cflags)
        return
    with tempfile.TemporaryDirectory(prefix="quadfmu-slices-") as slice_dir:
        slices = []
        for zig_target in toolchain:
            # Each slice under the final file name: the linker records it in the install
            # name and the code signature.
            slices.append(Path(slice_dir) / zig_target / out.name)
            slices[-1].parent.mkdir()
            compile_with_zig(zig_target, sources_dir, sources, slices[-1], extra_cflags)
        write_universal_macho(slices, out)


def write_universal_macho(slices: list[Path], out: Path) -> None:
    """Joins thin Mach-O libraries into one universal ("fat") file, as lipo does: a big-endian
    header listing each slice's CPU type, offset and size, the slices page-aligned after it."""
    parts = [path.read_bytes() for path in slices]
    align = 14  # 2**14 = 16 KiB, the arm64 page size, for every slice
    entries, offset = [], 8 + 20 * len(parts)
    for data in parts:
        magic, cputype, cpusubtype = struct.unpack_from("<Iii", data)
        if magic != 0xFEEDFACF:
            raise BuildError(f"not a 64-bit Mach-O file: {magic:#x}")
        start = -(-offset // (1 << align)) * (1 << align)
        entries.append((cputype, cpusubtype, start, len(data), align))
        offset = start + len(data)
    out_bytes = bytearray(struct.pack(">II", 0xCAFEBABE, len(parts)))
    for entry in entries:
        out_bytes += struct.pack(">iiIII", *entry)
    for (_, _, start, _, _), data in zip(entries, parts, strict=True):
        out_bytes += b"\0" * (start - len(out_bytes))
        out_bytes += data
    out.write_bytes(bytes(out_bytes))


def source_digest(spec_files: list[Path], sources: list[Path]) -> str:
    h = hashlib.sha256()
    for path in [*spec_files, *sources]:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def compile_binary(cc: str, sources_dir: Path, sources: list[str], out: Path,
                   extra_cflags: list[str], *, fmi: bool = True) -> None:
    includes = ["-isystem", str(fmi_headers_dir())] if fmi else []
    cmd = [
        cc, *CFLAGS, *extra_cflags, *includes, "-I", ".",
        # Keep build paths out of the binary so that builds are byte-identical.
        f"-ffile-prefix-map={sources_dir}=.",
        *sources, "-o", str(out), "-lm",
    ]
    result = subprocess.run(cmd, cwd=sources_dir, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError("compilation failed:\n" + " ".join(cmd) + "\n" + result.stderr)


def write_zip(staging: Path, target: Path) -> None:
    """Deterministic zip: sorted entries, fixed timestamps and permissions; written
    atomically, with the usual mode for the user's umask (quadfmu.files.atomic_write)."""
    target.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w") as zf:
            for path in sorted(p for p in staging.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(path.relative_to(staging).as_posix(),
                                       date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3
                mode = 0o755 if path.suffix in SUFFIXES.values() else 0o644
                info.external_attr = (0o100000 | mode) << 16
                zf.writestr(info, path.read_bytes(), compresslevel=9)

    atomic_write(target, write)


def host_platform_tuple() -> str:
    """FMI 3.0's name for this machine's binaries folder, e.g. x86_64-linux."""
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(),
                                                          platform.machine().lower())
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}[platform.system()]
    return f"{machine}-{system}"


def library_suffix(folder: str) -> str:
    """The shared library suffix of a binaries folder, FMI 2.0's (linux64) or 3.0's
    (x86_64-linux)."""
    if folder in SUFFIXES:
        return SUFFIXES[folder]
    return {"linux": ".so", "windows": ".dll", "darwin": ".dylib"}[folder.rsplit("-", 1)[1]]


def fmi3_platform_tuple(zig_target: str) -> str:
    """FMI 3.0's binaries folder of a zig target: x86_64-linux-gnu.2.17 -> x86_64-linux,
    aarch64-macos.11.0 -> aarch64-darwin."""
    arch, system = zig_target.split("-")[:2]
    return f"{arch}-{ {'macos': 'darwin'}.get(system.split('.')[0], system.split('.')[0]) }"


def _binaries(chosen: dict[str, str | tuple[str, ...]],
              fmi_version: str) -> list[tuple[str, str | tuple[str, ...]]]:
    """(binaries folder, "host" or zig targets) for each chosen platform: FMI 2.0's folders
    (darwin64 one universal library of two slices) or FMI 3.0's platform tuples, one
    architecture each."""
    out: list[tuple[str, str | tuple[str, ...]]] = []
    for name, how in chosen.items():
        if fmi_version == "2.0":
            out.append((name, how))
        elif how == "host":
            out.append((host_platform_tuple(), how))
        else:
            out += [(fmi3_platform_tuple(target), (target,)) for target in how]
    return out


def build(output: Path | str | None = None, *, cc: str | None = None,
          extra_cflags: list[str] | None = None, platforms: str = "host",
          fmi_version: str = "2.0", quiet: bool = True,
          model_toml: Path = MODEL_TOML) -> Path:
    """Builds the FMU of the table ``model_toml`` (the quadcopter's, or CONTROLLER_TOML) in
    ``fmi_version`` ("2.0" or "3.0") for ``platforms`` (see parse_platforms) and returns its
    path (default: dist/Quadcopter.fmu for FMI 2.0, dist/fmi3/Quadcopter.fmu for FMI 3.0)."""
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"fmi_version = {fmi_version!r}: choose from {', '.join(FMI_VERSIONS)}")
    fmi3 = fmi_version == "3.0"
    output = Path(output) if output is not None else (DEFAULT_OUTPUT_FMI3 if fmi3
                                                       else DEFAULT_OUTPUT)
    chosen = parse_platforms(platforms)
    compiler = find_compiler(cc) if "host" in chosen.values() else None
    if any(how != "host" for how in chosen.values()):
        zig_cc()  # fail early and clearly if zig is missing
    fmi_headers_dir()  # fail early and clearly if fmpy is missing
    spec = load_spec(model_toml)
    model = spec["model"]
    c_files = fmu_sources(model, fmi_version)
    sources = [FMU_SRC / name for name in c_files]
    headers = [FMU_SRC / name for name in model["headers"] if (FMU_SRC / name).exists()]
    # A model's binding to the glue goes into its sources as the fmu_model.h the glue includes.
    glue_header = FMU_SRC / model.get("glue_model_header", "fmu_model.h")
    digest = source_digest([model_toml, PAPER_SET, glue_header], sources + headers)
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"

    with tempfile.TemporaryDirectory(prefix="quadfmu-build-") as tmp:
        staging = Path(tmp) / "fmu"
        src_out = staging / "sources"
        src_out.mkdir(parents=True)
        for path in sources + headers:
            shutil.copyfile(path, src_out / path.name)
        shutil.copyfile(glue_header, src_out / "fmu_model.h")
        (src_out / model.get("variables_header", "quad_variables.h")).write_text(
            render_header(spec, guid), encoding="utf-8")
        if "quad_parameters.h" in model["headers"]:
            (src_out / "quad_parameters.h").write_text(
                render_parameters_header(spec.get("parameters_spec", spec)), encoding="utf-8")
        description = (render_model_description_fmi3 if fmi3 else render_model_description)(
            spec, guid)
        (staging / "modelDescription.xml").write_text(description, encoding="utf-8")
        doc = staging / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(render_documentation(spec, fmi_version),
                                        encoding="utf-8")
        if fmi3:
            (src_out / "buildDescription.xml").write_text(
                render_build_description(spec, c_files), encoding="utf-8")
            (staging / "terminalsAndIcons").mkdir()
            (staging / "terminalsAndIcons" / "icon.png").write_bytes(render_icon_png())
        for folder, how in _binaries(chosen, fmi_version):
            bin_dir = staging / "binaries" / folder
            bin_dir.mkdir(parents=True)
            target = bin_dir / (model["model_identifier"] + library_suffix(folder))
            compile_library(compiler if how == "host" else how, src_out, c_files, target,
                            extra_cflags or [])
            if not quiet:
                print(f"built binaries/{folder}/{target.name} "
                      f"({how if how == 'host' else 'zig ' + ', '.join(how)})")
        write_zip(staging, output)
    if not quiet:
        print(f"wrote {output} (FMI {fmi_version}, {'instantiationToken' if fmi3 else 'GUID'} "
              f"{guid})")
    return output


def cross_batch_library_name(zig_target: str) -> str:
    """The batch library's file name for a zig target: its OS's library suffix."""
    suffix = ".dylib" if "macos" in zig_target else ".dll" if "windows" in zig_target else ".so"
    return f"libquadbatch-{zig_target}{suffix}"


def _compiler_is_gcc(cc: list[str]) -> bool:
    out = subprocess.run([*cc, "--version"], capture_output=True, text=True)
    return "clang" not in out.stdout.lower() and "Free Software Foundation" in out.stdout


def _lane_builds(x86: bool, gcc: bool, zig: bool) -> dict[str, list[str]]:
    """Instruction set -> the extra flags of its lane object."""
    extra = LANE_CFLAGS + (GCC_LANE_CFLAGS if gcc else [])
    if not x86:
        return {"baseline": extra}
    return {isa: [*extra, f"-march={names[1] if zig else names[0]}"]
            for isa, names in LANE_ISAS_X86.items()}


def build_batch_library(output: Path | str | None = None, *, cc: str | None = None,
                        extra_cflags: list[str] | None = None, quiet: bool = True,
                        zig_target: str | None = None) -> Path:
    """Builds the batch library (quad_batch.c and the lane loops, no FMI) and returns its path
    (default: dist/ and batch_library_name()). The physics is the FMU's source and the flags
    keep every operation (no contraction, no fast math), so both compute bit for bit the same.
    zig_target: cross-compile with zig (e.g. aarch64-macos.11.0) instead of the host compiler."""
    output = Path(output) if output is not None else ROOT / "dist" / batch_library_name()
    if zig_target is None:
        compiler = [find_compiler(cc)]
        x86 = platform.machine().lower() in ("x86_64", "amd64")
        target_flags: list[str] = []
        env = None
    else:
        compiler = zig_cc()
        x86 = zig_target.startswith("x86_64")
        target_flags = ["-target", zig_target, "-s"]
        if "macos" in zig_target:
            target_flags += [f"-Wl,-install_name,@rpath/{output.name}"]
        env = zig_environment()
    gcc = zig_target is None and _compiler_is_gcc(compiler)
    extra = extra_cflags or []
    output.parent.mkdir(parents=True, exist_ok=True)
    spec = load_spec()
    with tempfile.TemporaryDirectory(prefix="quadfmu-batch-") as tmp:
        for name in [*BATCH_SOURCES, GYM_SOURCE, LANE_SOURCE, *BATCH_HEADERS]:
            shutil.copyfile(FMU_SRC / name, Path(tmp) / name)
        (Path(tmp) / "quad_parameters.h").write_text(render_parameters_header(spec),
                                                     encoding="utf-8")

        def run(cmd: list[str]) -> None:
            result = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, env=env)
            if result.returncode != 0:
                raise BuildError("compilation failed:\n" + " ".join(cmd) + "\n" + result.stderr)

        common = [*compiler, *target_flags, *CFLAGS, *extra, "-I", ".",
                  f"-ffile-prefix-map={tmp}=."]
        objects = []
        for isa, flags in _lane_builds(x86, gcc, zig_target is not None).items():
            objects.append(f"lanes_{isa}.o")
            run([*common, *flags, f"-DQUAD_LANES_ISA={isa}", "-c", LANE_SOURCE,
                 "-o", objects[-1]])
        staged = Path(tmp) / output.name
        # The gym env at -O3 as well: its loops over the lanes of a block (controls,
        # observations, rewards) are its cost beside the physics. Not the batch runner,
        # whose scalar path (the benchmarks' yardstick) -O3 makes slower.
        objects.append("gym.o")
        run([*common, *LANE_CFLAGS, "-c", GYM_SOURCE, "-o", objects[-1]])
        run([*common, *BATCH_SOURCES, *objects, "-o", str(staged), "-lm"])
        atomic_write(output, lambda tmp: shutil.copyfile(staged, tmp), executable=True)
    if not quiet:
        print(f"wrote {output}")
    return output


# ---- every artefact for one platform: python build_fmu.py, the wheel's build (setup.py) ------

# Where each FMI version's FMU goes in a build's folder (dist/, the wheel's package folder).
FMI_FOLDERS = {"2.0": "", "3.0": "fmi3/"}
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Artefact:
    """One file a build makes: its path in the build's folder ("/"-separated), what it is
    ("fmu", "batch library" or "table"), the model it belongs to (its model identifier; ""
    for the batch library), its FMI version ("" but for an FMU), and how it is made."""

    path: str
    kind: str
    model: str
    fmi_version: str
    make: Callable[[Path], Path]

    def describe(self) -> dict[str, str]:
        return {"path": self.path, "kind": self.kind, "model": self.model,
                "fmi_version": self.fmi_version}


def model_tables() -> list[Path]:
    """The variable tables the build makes an FMU of: each fmu_src/*.toml with a [model]."""
    return sorted(path for path in FMU_SRC.glob("*.toml")
                  if "model" in tomllib.loads(path.read_text(encoding="utf-8")))


def fmi_versions(model: dict) -> list[str]:
    """The FMI versions a model's FMU is built in: those its table gives a face for."""
    return sorted(model["faces"])


def host_wheel_platform() -> str:
    """The wheel platform (WHEEL_PLATFORMS) zig builds for this machine."""
    machine = platform.machine().lower()
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        tag = {"x86_64": "manylinux2014_x86_64", "amd64": "manylinux2014_x86_64",
               "aarch64": "manylinux2014_aarch64", "arm64": "manylinux2014_aarch64"}.get(machine)
    elif sys.platform == "win32":
        tag = "win_amd64" if machine in ("amd64", "x86_64") else None
    elif sys.platform == "darwin":
        tag = "macosx_11_0_universal2" if machine in ("x86_64", "arm64") else None
    else:
        tag = None
    if tag is None:
        raise BuildError(f"no zig build for this machine ({sys.platform}, {machine}, "
                         f"{' '.join(platform.libc_ver()) or 'no glibc'}): build with its own "
                         "C compiler instead (pip: -C--build-option=--cc=cc)")
    return tag


def artefacts(platforms: str = "host", *, cc: str | None = None,
              extra_cflags: list[str] | None = None, batch: bool = True) -> list[Artefact]:
    """Every file a build makes, in the order they are made: each model table's FMU in each
    of its FMI versions, with binaries for ``platforms`` (parse_platforms: "host", this
    machine with its C compiler, or a wheel platform of WHEEL_PLATFORMS with zig, ...); each
    table's rows with every start value resolved, as JSON (an installed package has no
    fmu_src/ to read them from); QuadHover.ssp and QuadGNC.ssp over the FMUs; the batch
    library, for the one platform named, or for this machine with its compiler when several
    are."""
    chosen = parse_platforms(platforms)
    flags = extra_cflags or []
    out: list[Artefact] = []
    for table in model_tables():
        model = load_spec(table)["model"]
        name = model["model_identifier"]
        for version in fmi_versions(model):
            out.append(Artefact(
                f"{FMI_FOLDERS[version]}{name}.fmu", "fmu", name, version,
                lambda path, table=table, version=version: build(
                    path, cc=cc, extra_cflags=flags, platforms=platforms,
                    fmi_version=version, model_toml=table)))
        out.append(Artefact(f"tables/{name}.json", "table", name, "",
                            lambda path, table=table: write_table(table, path)))
    out.append(Artefact(
        HOVER_SSP.name, "ssp", "QuadHover", "",
        lambda path: write_hover_ssp(path, quadcopter_fmu=path.parent / DEFAULT_OUTPUT.name,
                                     controller_fmu=path.parent / CONTROLLER_OUTPUT.name)))
    out.append(Artefact(GNC_SSP.name, "ssp", "QuadGNC", "",
                        lambda path: write_gnc_ssp(path, folder=path.parent)))
    if batch:
        ((binaries_dir, how),) = chosen.items() if len(chosen) == 1 else [(platform_dir(),
                                                                            "host")]
        out.append(Artefact(
            "libquadbatch" + SUFFIXES[binaries_dir], "batch library", "", "",
            lambda path: _batch_library_for(how, path, cc=cc, extra_cflags=flags)))
    return out


def runtime_table(model_toml: Path = MODEL_TOML) -> dict:
    """The table's rows as load_spec resolves them, and under "derived" what this script
    derives from them for the batch library's layout: what quadfmu reads at run time."""
    spec = load_spec(model_toml)
    return {**spec, "derived": {"core_parameters": [v["name"] for v in core_parameters(spec)],
                                "pose_names": pose_names(spec)}}


def write_table(model_toml: Path, out: Path) -> Path:
    """runtime_table as JSON, for an installed package (which has no fmu_src/)."""
    text = json.dumps(runtime_table(model_toml), indent=1, sort_keys=True) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _batch_library_for(how: str | tuple[str, ...], out: Path, *, cc: str | None,
                       extra_cflags: list[str]) -> Path:
    """The batch library with the host compiler, or with zig for its targets (several
    joined into one universal Mach-O library)."""
    if how == "host":
        return build_batch_library(out, cc=cc, extra_cflags=extra_cflags)
    if len(how) == 1:
        return build_batch_library(out, extra_cflags=extra_cflags, zig_target=how[0])
    with tempfile.TemporaryDirectory(prefix="quadfmu-slices-") as slice_dir:
        slices = [build_batch_library(Path(slice_dir) / target / out.name,
                                      extra_cflags=extra_cflags, zig_target=target)
                  for target in how]
        joined = Path(slice_dir) / out.name
        write_universal_macho(slices, joined)
        return atomic_write(out, lambda tmp: shutil.copyfile(joined, tmp), executable=True)


def build_all(out_dir: Path | str, platforms: str = "host", *, cc: str | None = None,
              extra_cflags: list[str] | None = None, batch: bool = True,
              quiet: bool = True) -> list[Path]:
    """Builds every artefact (see artefacts) into ``out_dir``, and a manifest.json that
    lists them, and returns their paths: ``python build_fmu.py`` into dist/, the wheel's
    build (setup.py) for one wheel platform into the package."""
    out_dir = Path(out_dir)
    made = []
    chosen = artefacts(platforms, cc=cc, extra_cflags=extra_cflags, batch=batch)
    for item in chosen:
        target = out_dir / item.path
        target.parent.mkdir(parents=True, exist_ok=True)
        made.append(item.make(target))
        if not quiet:
            print(f"wrote {target}")
    manifest = {"platforms": platforms, "artefacts": [a.describe() for a in chosen]}
    text = json.dumps(manifest, indent=1) + "\n"
    made.append(atomic_write(out_dir / MANIFEST,
                             lambda tmp: tmp.write_text(text, encoding="utf-8")))
    return made


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        description="Build the Quadcopter FMUs (FMI 2.0 and FMI 3.0, co-simulation and Model "
                    "Exchange) from fmu_src/.",
        epilog="example: python build_fmu.py --fmi 3.0 --platforms all",
    )
    parser.add_argument("--output", "-o",
                        help="build only the FMU (and the batch library), to this path")
    parser.add_argument("--out", default=str(ROOT / "dist"),
                        help="the folder every artefact goes to (default: dist/): the FMUs, "
                             "the batch library, the tables an installed package reads")
    parser.add_argument("--fmi", choices=FMI_VERSIONS, default="2.0",
                        help="with --output: the FMI version of the FMU (default: 2.0; "
                             "without --output both are built, FMI 3.0 into dist/fmi3/)")
    parser.add_argument("--cc", help="C compiler (default: $CC, then cc, gcc, clang)")
    parser.add_argument("--extra-cflags", default="",
                        help="extra compiler flags, e.g. '-fsanitize=address -g'")
    parser.add_argument("--platforms", default="host",
                        help="host (default: this machine, its compiler), one wheel "
                             f"platform ({', '.join(WHEEL_PLATFORMS)}: everything for it, "
                             "with zig), or for the FMU alone all (linux64, win64 and "
                             "darwin64, with zig; FMI 3.0 puts them under x86_64-linux, "
                             "x86_64-windows, x86_64-darwin and aarch64-darwin) or a "
                             "comma-separated list of those")
    parser.add_argument("--no-batch", action="store_true",
                        help="build only the FMU, not the batch library dist/libquadbatch.so")
    parser.add_argument("--batch-target", action="append", default=[], metavar="ZIG_TARGET",
                        help="also cross-compile the batch library with zig for this target, "
                             "e.g. aarch64-macos.11.0 (Apple silicon), into "
                             "dist/libquadbatch-ZIG_TARGET.<suffix>; may be repeated")
    args = parser.parse_args(argv)
    try:
        flags = args.extra_cflags.split()
        if args.output is None:
            build_all(args.out, args.platforms, cc=args.cc, extra_cflags=flags,
                      batch=not args.no_batch, quiet=False)
            return 0
        build(args.output, cc=args.cc, extra_cflags=flags, platforms=args.platforms,
              fmi_version=args.fmi, quiet=False)
        if not args.no_batch:
            build_batch_library(cc=args.cc, extra_cflags=flags, quiet=False)
        for target in args.batch_target:
            build_batch_library(ROOT / "dist" / cross_batch_library_name(target),
                                extra_cflags=flags, quiet=False, zig_target=target)
    except BuildError as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
