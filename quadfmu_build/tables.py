"""The variable tables (fmu_src/*/*.toml): each model's rows read, checked and resolved
(start = "paper" from the paper's parameter set), and what the build derives from them."""

from __future__ import annotations

import copy
import functools
import json
import tomllib
from pathlib import Path

from quadfmu_build.errors import BuildError
from quadfmu_build.files import atomic_write
from quadfmu_build.paths import CORE, FMU_SRC, GLUE, MODEL_TOML, PAPER_SET


def load_spec(model_toml: Path = MODEL_TOML, paper_set: Path = PAPER_SET) -> dict:
    """The variable table with every start value resolved (``"paper"`` -> the paper set)."""
    spec = read_toml(model_toml)
    if "compose" in spec:
        spec = compose_closed_loop(spec, model_toml.parent, paper_set)
    paper = read_toml(paper_set)["parameters"]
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
    commanded = {v["name"]: v["depends"] for v in ctrl["variable"] if v["name"] in rpm}
    rows = []
    for v in quad["variable"]:
        v = dict(v)
        if v["name"] in rpm:
            v = {key: v[key] for key in ("name", "vr", "type", "unit")}
            v.update(causality="output", variability="discrete", initial="calculated",
                     discrete_state=True, run_depends=[],
                     depends=list(commanded[v["name"]]),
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
    # n1..n4 are unknowns here, the controller's answer to the pose: what depended on them at
    # initialisation depends on what they do (an InitialUnknown lists knowns only).
    rows_by_name = {v["name"]: v for v in rows}
    for v in rows:
        if "depends" in v and v["name"] not in rpm:
            v["depends"] = list(dict.fromkeys(
                known for d in v["depends"]
                for known in (rows_by_name[d]["depends"] if d in rpm else [d])))
    composed = {key: value for key, value in spec.items() if key != "compose"}
    composed["units"] = {**quad["units"], **ctrl["units"]}
    composed["variable"] = rows
    # QuadParams' fields are the quadcopter's parameters, not the controller's.
    composed["parameters_spec"] = quad
    return composed


def c_name(name: str) -> str:
    """A variable's name as a C identifier: der(state.X) -> der_state_X."""
    return "_".join(part for part in "".join(
        ch if ch.isalnum() else " " for ch in name).split())


def state_names(spec: dict) -> list[str]:
    """The continuous states in the order of their derivatives (Model Exchange's x)."""
    return [v["derivative_of"] for v in spec["variable"] if "derivative_of" in v]


def number_text(x: float | int) -> str:
    """A number as the XML and C text give it: shortest round-trip form."""
    return repr(float(x)) if isinstance(x, float) else str(x)


def c_double(x: float) -> str:
    """A number as a C double literal (always with a point or an exponent)."""
    text = repr(float(x))
    return text if any(ch in text for ch in ".eE") else text + ".0"


def snapshot_states(spec: dict) -> list[str]:
    """The state an FMU state saves beside the variables: the continuous states, or for a
    model without them (the controller) its discrete ones (rows with discrete_state)."""
    return state_names(spec) or [v["name"] for v in spec["variable"]
                                 if v.get("discrete_state", False)]


def core_parameters(spec: dict) -> list[dict]:
    """The parameter rows that are fields of the core's QuadParams (quad_model.h), by the
    same names, in the table's order: every parameter that is not a ``setting``."""
    return [v for v in spec["variable"]
            if v["causality"] == "parameter" and not v.get("setting", False)]


def output_names(spec: dict) -> list[str]:
    """The outputs in the table's order: the fields of the core's QuadOutputs (generated
    into quad_outputs.h) and the columns of the batch library's output rows."""
    return [v["name"] for v in spec["variable"] if v["causality"] == "output"]


def core_spec(spec: dict) -> dict:
    """The table the core's generated headers come from (quad_parameters.h,
    quad_outputs.h): the quadcopter's, which is this one, the closed loop's composed one, or
    for the models that only read the core (sensors, estimator) fmu_src/Quadcopter's."""
    if "parameters_spec" in spec:
        return spec["parameters_spec"]
    return spec if spec["model"]["model_identifier"] == "Quadcopter" else load_spec(MODEL_TOML)


def pose_names(spec: dict) -> list[str]:
    """The outputs whose start values set the initial state (initial = "exact"): the pose
    quad_state_from_pose takes, in the table's order."""
    return [v["name"] for v in spec["variable"]
            if v["causality"] == "output" and v.get("initial") == "exact"]


def fmu_sources(model: dict, fmi_version: str) -> list[str]:
    """The C files an FMU of this FMI version is compiled from: the shared ones and the
    version's face."""
    faces = model["faces"]
    if fmi_version not in faces:
        raise BuildError(f"[model] faces has no FMI {fmi_version} face: {sorted(faces)}")
    return [*model["sources"], faces[fmi_version]]


def include_dirs(model_toml: Path, model: dict) -> list[Path]:
    """Where a model's sources are found, in this order (its include path): the table's folder,
    the model's folder in fmu_src/ (its .c, its binding fmu_model.h; the same folder unless the
    table is a changed copy elsewhere), the core, the glue, then the folders [model] include
    names (the closed loop's two models, for their bindings)."""
    own = FMU_SRC / model["model_identifier"]
    return list(dict.fromkeys([model_toml.parent, own, CORE, GLUE,
                               *(FMU_SRC / name for name in model.get("include", []))]))


def read_toml(path: Path) -> dict:
    """The TOML file at path, parsed: a copy of the one parse of its text (a build of every
    FMU reads the same tables some thirty times, and parsing was half its time)."""
    return copy.deepcopy(_parsed(Path(path).read_text(encoding="utf-8")))


@functools.lru_cache(maxsize=32)
def _parsed(text: str) -> dict:
    return tomllib.loads(text)


def find_source(name: str, dirs: list[Path]) -> Path | None:
    """The first file ``name`` in ``dirs``; None if there is none (a generated header)."""
    return next((d / name for d in dirs if (d / name).is_file()), None)


def model_tables() -> list[Path]:
    """The variable tables the build makes an FMU of: each fmu_src/<Model>/*.toml with a
    [model], in the order of their file names (the manifest's order)."""
    return sorted((path for path in FMU_SRC.glob("*/*.toml")
                   if "model" in read_toml(path)),
                  key=lambda path: path.name)


def fmi_versions(model: dict) -> list[str]:
    """The FMI versions a model's FMU is built in: those its table gives a face for."""
    return sorted(model["faces"])


def runtime_table(model_toml: Path = MODEL_TOML) -> dict:
    """The table's rows as load_spec resolves them, and under "derived" what this script
    derives from them for the batch library's layout: what quadfmu reads at run time."""
    spec = load_spec(model_toml)
    return {**spec, "derived": {"core_parameters": [v["name"] for v in core_parameters(spec)],
                                "pose_names": pose_names(spec),
                                "output_names": output_names(spec)}}


def write_table(model_toml: Path, out: Path) -> Path:
    """runtime_table as JSON, for an installed package (which has no fmu_src/)."""
    text = json.dumps(runtime_table(model_toml), indent=1, sort_keys=True) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
