"""modelDescription.xml for FMI 2.0, rendered from a table."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from quadfmu_build.errors import BuildError
from quadfmu_build.tables import fmu_sources, number_text, state_names


def _unit_xml(name: str, unit: dict) -> str:
    base = {k: v for k, v in unit.items() if k not in ("display",)}
    attrs = " ".join(f'{k}="{number_text(v)}"' for k, v in base.items())
    # A unit with no base-unit exponents (a noise density's sqrt(s)) is given by name only.
    inner = [f"      <BaseUnit {attrs}/>"] if attrs else []
    for disp_name, factor in unit.get("display", []):
        factor_text = number_text(float(factor))
        inner.append(f'      <DisplayUnit name="{disp_name}" factor="{factor_text}"/>')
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
        f'  <DefaultExperiment startTime="{number_text(exp["start_time"])}" '
        f'stopTime="{number_text(exp["stop_time"])}" stepSize="{number_text(exp["step_size"])}"/>',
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
                attrs.append(f'{key}="{number_text(v[key])}"')
        if "start" in v:
            attrs.append(f'start="{number_text(v["start"])}"')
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
