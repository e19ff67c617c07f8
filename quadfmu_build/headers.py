"""The C headers a table is rendered into: the glue's variables header and the core's
parameter list (QUAD_PARAMS_FIELDS, shared with the batch library)."""

from __future__ import annotations

from pathlib import Path

from quadfmu_build.errors import BuildError
from quadfmu_build.files import atomic_write
from quadfmu_build.tables import (
    c_double,
    c_name,
    core_parameters,
    output_names,
    pose_names,
    snapshot_states,
)

# ---- rendering ---------------------------------------------------------------------------


# The C types of a variables header, one entry per table row (the glue's names).
_HEADER_TYPES = """\
typedef enum { FMU_CAUSALITY_PARAMETER, FMU_CAUSALITY_INPUT, FMU_CAUSALITY_OUTPUT,\
 FMU_CAUSALITY_LOCAL } FmuCausality;
typedef enum { FMU_INITIAL_NONE, FMU_INITIAL_EXACT, FMU_INITIAL_CALCULATED } FmuInitial;

typedef struct {
    unsigned int vr;
    const char *name;
    const char *unit;
    FmuCausality causality;
    FmuInitial initial;
    double start;
    int has_min, min_exclusive, has_max;
    double min, max;
} FmuRealVariable;

typedef struct {
    unsigned int vr;
    const char *name;
    FmuCausality causality;
    FmuInitial initial;
    int start, min, max;
} FmuIntegerVariable;
"""


def _c_enum(members: list[str], count: str) -> list[str]:
    return ["enum {", *[f"    {m}," for m in members], f"    {count}", "};", ""]


def _header_log_categories(cats: list[list[str]]) -> list[str]:
    """logStatusError -> FMU_LOG_STATUS_ERROR, and the names in that order."""
    members = ["FMU_LOG_" + "".join("_" + ch if ch.isupper() else ch.upper()
                                     for ch in name[3:])[1:] for name, _ in cats]
    return [
        *_c_enum(members, "FMU_NUM_LOG_CATEGORIES"),
        "static const char *const FMU_LOG_CATEGORY_NAMES[FMU_NUM_LOG_CATEGORIES] = {",
        *[f'    "{name}",' for name, _ in cats],
        "};",
        "",
    ]


def _causality(v: dict) -> str:
    return "FMU_CAUSALITY_" + v["causality"].upper()


def _initial(v: dict) -> str:
    return "FMU_INITIAL_" + v.get("initial", "none").upper()


def _header_tables(reals: list[dict], ints: list[dict]) -> list[str]:
    """FMU_REALS and FMU_INTEGERS: each variable's row, indexed by QR_ and QI_."""
    out = ["static const FmuRealVariable FMU_REALS[FMU_NUM_REALS] = {"]
    for v in reals:
        out.append(
            f'    {{{v["vr"]}u, "{v["name"]}", "{v.get("unit", "")}", {_causality(v)}, '
            f"{_initial(v)}, {c_double(v.get('start', 0.0))}, {int('min' in v)}, "
            f"{int(v.get('min_exclusive', False))}, {int('max' in v)}, "
            f"{c_double(v.get('min', 0.0))}, {c_double(v.get('max', 0.0))}}},"
        )
    out += ["};", "", "static const FmuIntegerVariable FMU_INTEGERS[FMU_NUM_INTEGERS] = {"]
    for v in ints:
        out.append(
            f'    {{{v["vr"]}u, "{v["name"]}", {_causality(v)}, {_initial(v)}, '
            f'{int(v.get("start", 0))}, {int(v["min"])}, {int(v["max"])}}},'
        )
    out += ["};", ""]
    return out


def _header_lookup(kind: str, group: list[dict], prefix: str) -> list[str]:
    """fmu_real_index / fmu_integer_index: a value reference's index, -1 if unknown."""
    return [
        f"/* Index into FMU_{kind.upper()}S of a value reference, -1 if unknown. */",
        f"static inline int fmu_{kind}_index(unsigned int vr)",
        "{",
        "    switch (vr) {",
        *[f"    case {v['vr']}u: return {prefix}{c_name(v['name'])};" for v in group],
        "    default: return -1;",
        "    }",
        "}",
        "",
    ]


def _header_states(spec: dict) -> list[str]:
    """Model Exchange's x and dx as indices into FMU_REALS, and the states' nominals (a
    model without continuous states: its discrete states, and no derivatives)."""
    states = snapshot_states(spec)
    rows = {v["name"]: v for v in spec["variable"]}
    derivatives = [v["name"] for v in spec["variable"] if "derivative_of" in v]
    out = [
        "/* Model Exchange: the continuous states x and their derivatives, in the order of",
        " * fmi2GetContinuousStates, as indices into FMU_REALS. */",
        f"#define FMU_NUM_STATES {len(states)}",
        "static const int FMU_STATE_REALS[FMU_NUM_STATES] = {",
        *[f"    QR_{c_name(name)}," for name in states],
        "};",
        "/* The states' sizes (fmi2GetNominalsOfContinuousStates): the table's nominal, or 1. */",
        "static const double FMU_STATE_NOMINALS[FMU_NUM_STATES] = {",
        *[f"    {c_double(rows[name].get('nominal', 1.0))}," for name in states],
        "};",
    ]
    if derivatives:
        out += [
            "static const int FMU_DERIVATIVE_REALS[FMU_NUM_STATES] = {",
            *[f"    QR_{c_name(name)}," for name in derivatives],
            "};",
        ]
    return [*out, ""]


def variables_header_name(spec: dict) -> str:
    """The file name of a model's generated variables header ([model] variables_header)."""
    name = spec["model"].get("variables_header", "")
    if not name.endswith("_variables.h") or not c_name(name) == name.replace(".", "_"):
        raise BuildError(f"[model] variables_header = {name!r}: a name like "
                         "quadcopter_variables.h")
    return name


def render_header(spec: dict, guid: str) -> str:
    """The model's variables header (variables_header_name): value references, names,
    ranges and start values, under the names the glue reads (FMU_REALS, fmu_real_index,
    ...), and each row's index in its type's table (QR_name, QI_name) for the model's
    binding. Its guard is its own file name."""
    reals = [v for v in spec["variable"] if v["type"] == "Real"]
    ints = [v for v in spec["variable"] if v["type"] == "Integer"]
    name = variables_header_name(spec)
    guard = name.replace(".", "_").upper()
    out = [
        f"/* Generated by build_fmu.py from the table of {spec['model']['model_identifier']}: "
        "do not edit. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f'#define FMU_GUID "{guid}"',
        "",
        _HEADER_TYPES,
        *_c_enum([f"QR_{c_name(v['name'])}" for v in reals], "FMU_NUM_REALS"),
        *_c_enum([f"QI_{c_name(v['name'])}" for v in ints], "FMU_NUM_INTEGERS"),
        *_header_log_categories(spec["model"]["log_categories"]),
        *_header_tables(reals, ints),
        *_header_lookup("real", reals, "QR_"),
        *_header_lookup("integer", ints, "QI_"),
        *_header_states(spec),
        "#endif",
        "",
    ]
    return "\n".join(out)


def render_parameters_header(spec: dict) -> str:
    """quad_parameters.h: the table's parameters as QuadParams fields, and the pose, for both
    the FMI glue and the batch library (which includes no FMI and no variables header)."""
    fields = core_parameters(spec)
    expand = [f"    {'REAL' if v['type'] == 'Real' else 'INTEGER'}({v['name']})" for v in fields]
    defaults = [f"    SET({v['name']}, "
                f"{c_double(v['start']) if v['type'] == 'Real' else int(v['start'])})"
                for v in fields if v.get("extension", False)]
    return "\n".join([
        "/* Generated by build_fmu.py from fmu_src/Quadcopter/model.toml: do not edit. */",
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
        "/* The extensions' start values, SET(name, value) (quad_params_defaults): the table's",
        " * alone, so that the C core's tests start from the defaults users get. */",
        "#define QUAD_EXTENSION_DEFAULTS(SET) \\",
        *[line + " \\" for line in defaults[:-1]],
        defaults[-1],
        "",
        "/* Positions in a batch library parameter row (quadfmu.batch.PARAMETER_NAMES). */",
        *_c_enum([f"QP_{v['name']}" for v in fields], "QUAD_NUM_PARAMS"),
        "/* Positions in a batch library initial-value row (quadfmu.batch.INITIAL_NAMES). */",
        *_c_enum([f"QPOSE_{name}" for name in pose_names(spec)], "QUAD_NUM_POSE"),
        "#endif",
        "",
    ])


def render_outputs_header(spec: dict) -> str:
    """quad_outputs.h: the quadcopter table's outputs as the core's QuadOutputs, in the
    table's order, and as the list QUAD_OUTPUT_FIELDS(POSE, OUTPUT) the FMU's binding copies
    them into its variables with (POSE for the outputs whose start values set the initial
    state, OUTPUT for the others); the batch library's output rows are QuadOutputs. An output
    is its row in model.toml: the core computes it, the rest follows."""
    rows = {v["name"]: v for v in spec["variable"]}
    names, pose = output_names(spec), set(pose_names(spec))
    fields = [f"    {'POSE' if name in pose else 'OUTPUT'}({name})" for name in names]
    width = max(len(name) for name in names)
    return "\n".join([
        f"/* Generated by build_fmu.py from the table of {spec['model']['model_identifier']}: "
        "do not edit. */",
        "#ifndef QUAD_OUTPUTS_H",
        "#define QUAD_OUTPUTS_H",
        "",
        "/* The table's outputs, in its order (their descriptions are the table's). */",
        "typedef struct {",
        *[f"    double {name + ';':<{width + 1}} /* [{rows[name].get('unit', '1')}] */"
          for name in names],
        "} QuadOutputs;",
        "",
        "#define QUAD_OUTPUT_FIELDS(POSE, OUTPUT) \\",
        *[line + " \\" for line in fields[:-1]],
        fields[-1],
        "",
        "#endif",
        "",
    ])


def write_core_headers(folder: Path, spec: dict) -> Path:
    """The core's generated headers (quad_parameters.h, quad_outputs.h) of the quadcopter
    table ``spec`` into ``folder``, for a build or a test that compiles the core."""
    for name, text in (("quad_parameters.h", render_parameters_header(spec)),
                       ("quad_outputs.h", render_outputs_header(spec))):
        atomic_write(Path(folder) / name, lambda tmp, text=text: tmp.write_text(
            text, encoding="utf-8"))
    return Path(folder)
