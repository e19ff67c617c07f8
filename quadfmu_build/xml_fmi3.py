"""modelDescription.xml and sources/buildDescription.xml for FMI 3.0, rendered from a table."""

from __future__ import annotations

from xml.etree import ElementTree

from quadfmu_build.compilers import CFLAGS
from quadfmu_build.errors import BuildError
from quadfmu_build.paths import MODEL_TOML
from quadfmu_build.tables import number_text, state_names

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
        base = {k: number_text(x) for k, x in unit.items() if k != "display"}
        if base:
            E(element, "BaseUnit", base)
        for display, factor in unit.get("display", []):
            E(element, "DisplayUnit", {"name": display, "factor": number_text(float(factor))})
    categories = E(root, "LogCategories")
    for name, description in model["log_categories"]:
        E(categories, "Category", {"name": name, "description": description})
    E(root, "DefaultExperiment", {"startTime": number_text(exp["start_time"]),
                                  "stopTime": number_text(exp["stop_time"]),
                                  "stepSize": number_text(exp["step_size"])})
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
                attrs[key] = number_text(v[key])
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
