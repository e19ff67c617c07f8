"""The FMUs as systems, QuadHover.ssp and QuadGNC.ssp (pyssp-standard), and running them.

    from quadfmu.fmu import system
    system.write_hover_ssp("dist/QuadHover.ssp")              # SSP 1.0, both FMUs inside
    rows = system.run_libcosim("dist/QuadHover.ssp", stop_time=10.0, step=0.01)

The SSD connects outputs to the inputs of the same names; bindings set the formulation and
the setpoint. libcosim and fmpy step the FMUs side by side (Jacobi: the rotor speeds over
[t_k, t_k+1) answer the state at t_k-1); so does `run`, with fmpy's FMU API, and `delayed`
makes a quadfmu.control controller fly quadfmu.simulate with that delay.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from quadfmu.checks import positive_number
from quadfmu.errors import OptionError, UnknownNameError
from quadfmu.files import atomic_write
from quadfmu.fmu import FMUFileError, archive_damage, fmu_damage
from quadfmu.model.vehicle import STATE_NAMES

RPM_NAMES = ("n1", "n2", "n3", "n4")
QUAD, CONTROLLER = "quadcopter", "controller"
NS = 1_000_000_000  # libcosim counts time in nanoseconds
REPRODUCIBLE_DATE = "1980-01-01T00:00:00Z"
# OMSimulator's vendor annotations (ssc:Annotation type "org.openmodelica"): its command line
# builds no system without a master on ssd:System, and warns about a DefaultExperiment
# without its simulation information. Other tools skip annotations of types they do not know.
OMS_ANNOTATION_TYPE = "org.openmodelica"
OMS_NAMESPACE = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"

# What the hover system starts with: the hybrid formulation (its outputs are what the
# controller reads) and a take-off to 1 m above the start.
HOVER_PARAMETERS = {QUAD: {"formulation": 2}, CONTROLLER: {"Z_ref": 1.0}}


def write_hover_ssp(path: str | os.PathLike, *, quadcopter_fmu: str | os.PathLike,
                    controller_fmu: str | os.PathLike,
                    parameters: Mapping[str, Mapping[str, float]] | None = None,
                    stop_time: float = 10.0, step: float = 0.01) -> Path:
    """Writes the SSP (atomically) and returns its path. parameters: per component
    ("quadcopter", "controller"), start values by variable name; default HOVER_PARAMETERS.
    step: the communication step OMSimulator's fixed-step master takes (SSP 1.0 has no
    field for it; the other tools take theirs from the command line)."""
    fmus = {QUAD: quadcopter_fmu, CONTROLLER: controller_fmu}
    ports = {QUAD: (RPM_NAMES, STATE_NAMES), CONTROLLER: (STATE_NAMES, RPM_NAMES)}
    connections = [*[(QUAD, n, CONTROLLER, n) for n in STATE_NAMES],
                   *[(CONTROLLER, n, QUAD, n) for n in RPM_NAMES]]
    return _write_ssp(path, "QuadHover", fmus, ports, connections,
                      HOVER_PARAMETERS if parameters is None else parameters, stop_time, step)


# ---- QuadGNC.ssp: the loop closed on what the sensors say ---------------------------------

SENSORS, ESTIMATOR = "sensors", "estimator"
# What QuadSensors.fmu reads of the plant (docs/sensors.md) and QuadEstimator.fmu of it.
TRUTH_NAMES = ("X", "Y", "Z", "Xdot", "Ydot", "Zdot", "p", "q", "r", "qw", "qx", "qy", "qz",
               "ax_B", "ay_B", "az_B")
SENSOR_NAMES = ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz", "baro_alt",
                "mag_x", "mag_y", "mag_z", "gps_X", "gps_Y", "gps_Z", "gps_Xdot", "gps_Ydot",
                "gps_Zdot", "gps_fix")
# The take-off to 1 m and 1 m east, flown on the estimate. At the IMU's 1 kHz the estimator
# predicts with every sample (docs/estimation.md); the controller is tuned for 10 ms and
# holds at 1 ms too (its documentation).
GNC_PARAMETERS = {QUAD: {"formulation": 2}, CONTROLLER: {"X_ref": 1.0, "Z_ref": 1.0}}
GNC_STEP = 0.001


def write_gnc_ssp(path: str | os.PathLike, *, quadcopter_fmu: str | os.PathLike,
                  sensors_fmu: str | os.PathLike, estimator_fmu: str | os.PathLike,
                  controller_fmu: str | os.PathLike,
                  parameters: Mapping[str, Mapping[str, float]] | None = None,
                  stop_time: float = 60.0, step: float = GNC_STEP) -> Path:
    """QuadGNC.ssp (atomically): plant -> sensors -> estimator -> controller -> plant, the
    controller reading the estimate under the names it reads the truth by. parameters: per
    component ("quadcopter", "sensors", "estimator", "controller"); default GNC_PARAMETERS."""
    fmus = {QUAD: quadcopter_fmu, SENSORS: sensors_fmu, ESTIMATOR: estimator_fmu,
            CONTROLLER: controller_fmu}
    ports = {QUAD: (RPM_NAMES, TRUTH_NAMES), SENSORS: (TRUTH_NAMES, SENSOR_NAMES),
             ESTIMATOR: (SENSOR_NAMES, STATE_NAMES), CONTROLLER: (STATE_NAMES, RPM_NAMES)}
    connections = [*[(QUAD, n, SENSORS, n) for n in TRUTH_NAMES],
                   *[(SENSORS, n, ESTIMATOR, n) for n in SENSOR_NAMES],
                   *[(ESTIMATOR, n, CONTROLLER, n) for n in STATE_NAMES],
                   *[(CONTROLLER, n, QUAD, n) for n in RPM_NAMES]]
    return _write_ssp(path, "QuadGNC", fmus, ports, connections,
                      GNC_PARAMETERS if parameters is None else parameters, stop_time, step)


def ssp_artefacts() -> list[tuple[str, str, Callable[[Path], Path]]]:
    """The systems a build puts beside the FMI 2.0 FMUs of its folder (quadfmu_build's
    ``systems``: the build itself writes no SSP): (file name, system name, write it at a
    path)."""
    def hover(path: Path) -> Path:
        return write_hover_ssp(path, quadcopter_fmu=path.parent / "Quadcopter.fmu",
                               controller_fmu=path.parent / "QuadController.fmu")

    def gnc(path: Path) -> Path:
        return write_gnc_ssp(path, quadcopter_fmu=path.parent / "Quadcopter.fmu",
                             sensors_fmu=path.parent / "QuadSensors.fmu",
                             estimator_fmu=path.parent / "QuadEstimator.fmu",
                             controller_fmu=path.parent / "QuadController.fmu")

    return [("QuadHover.ssp", "QuadHover", hover), ("QuadGNC.ssp", "QuadGNC", gnc)]


def _write_ssp(path, name, fmus, ports, connections, parameters, stop_time, step):
    """An SSP 1.0 archive of co-simulation FMUs (component -> FMU path) with the connectors
    `ports` (component -> (inputs, outputs)), the connections (from, output, to, input),
    start values as parameter bindings and OMSimulator's fixed-step master at `step`;
    written with pyssp-standard, atomically."""
    from pyssp_standard import SSP
    from pyssp_standard.common_content_ssc import TypeReal
    from pyssp_standard.parameter_types import ParameterType
    from pyssp_standard.ssd import (
        Component,
        Connection,
        Connector,
        DefaultExperiment,
        ParameterBinding,
        System,
    )
    from pyssp_standard.ssv import SSVElem

    path = Path(path)
    unknown = set(parameters) - set(fmus)
    if unknown:
        raise OptionError(f"parameters for unknown component(s) {sorted(unknown)}; the "
                          f"system has {', '.join(repr(c) for c in fmus)}")
    fmus = {c: Path(f) for c, f in fmus.items()}
    for component_name, fmu in fmus.items():
        if not fmu.is_file():
            raise OptionError(f"the {component_name} FMU {fmu} does not exist "
                              "(python build_fmu.py)")

    def component(name: str) -> Component:
        inputs, outputs = ports[name]
        c = Component()
        c.name, c.component_type = name, "application/x-fmu-sharedlibrary"
        c.source = f"resources/{fmus[name].name}"
        # Only connected connectors: fmpy sets every declared input at every step.
        c.connectors = [Connector(name=n, kind="input", type_=TypeReal(None)) for n in inputs]
        c.connectors += [Connector(name=n, kind="output", type_=TypeReal(None))
                         for n in outputs]
        values = parameters.get(name, {})
        if values:
            ssv = SSVElem(name=f"{name}_start_values")
            for var, value in values.items():
                kind = "Integer" if isinstance(value, int) else "Real"
                typed = ParameterType(kind, {"value": repr(value)})
                # No unit attribute: the FMU's own unit applies (pyssp writes None otherwise).
                typed.parameter = {k: v for k, v in typed.parameter.items() if v is not None}
                ssv.parameters.append({"name": var, "type_name": kind, "type_value": typed})
            c.parameter_bindings = [ParameterBinding(ssv=ssv)]
        return c

    path.parent.mkdir(parents=True, exist_ok=True)
    # pyssp makes the archive in a scratch folder; atomic_write puts it in place, rezipped.
    scratch = tempfile.TemporaryDirectory(prefix="quadfmu-ssp-")
    part = Path(scratch.name) / path.name
    try:
        with SSP(part, mode="w") as ssp:
            for fmu in fmus.values():
                ssp.add_resource(fmu)
            with ssp.system_structure as ssd:
                ssd.name, ssd.version = name, "1.0"
                # The same FMUs give the same file: no clock in it (the FMUs' zips also date
                # every entry 1980-01-01).
                ssd.top_level_metadata.update({"generationTool": "quadfmu",
                                               "generationDateAndTime": REPRODUCIBLE_DATE})
                system = System(name=name)
                system.elements = [component(c) for c in fmus]
                system.connections = [Connection(start_element=a, start_connector=out,
                                                 end_element=b, end_connector=inp)
                                      for a, out, b, inp in connections]
                system.annotations.add_annotation(_oms_annotation(
                    "FixedStepMaster", description="oms-ma", stepSize=repr(float(step))))
                ssd.system = system
                experiment = DefaultExperiment()
                experiment.start_time, experiment.stop_time = 0.0, float(stop_time)
                experiment.annotations.add_annotation(_oms_annotation(
                    None, resultFile=f"{name}_res.csv", loggingInterval="0"))
                ssd.default_experiment = experiment
        atomic_write(path, lambda tmp: _rezip_reproducibly(part, tmp))
    finally:
        scratch.cleanup()
    return path


def _oms_annotation(solver: str | None, **attributes: str):
    """An ssc:Annotation of OMSimulator's: oms:Annotations / oms:SimulationInformation with
    the attributes, or with an oms:<solver> element holding them (a master on ssd:System)."""
    from lxml import etree
    from pyssp_standard.common_content_ssc import Annotation

    def tag(name):
        return etree.QName(OMS_NAMESPACE, name)

    annotation = Annotation(OMS_ANNOTATION_TYPE)
    oms = etree.Element(tag("Annotations"), nsmap={"oms": OMS_NAMESPACE})
    information = etree.SubElement(oms, tag("SimulationInformation"))
    if solver is None:
        information.attrib.update(attributes)
    else:
        etree.SubElement(information, tag(solver), attrib=attributes)
    annotation.add_element(oms)
    return annotation


def _rezip_reproducibly(archive: Path, target: Path) -> None:
    """The archive's entries again into target, sorted, dated 1980-01-01, files only: the
    bytes then depend on the contents alone (pyssp-standard zips with the files' times)."""
    import zipfile

    with zipfile.ZipFile(archive) as z:
        entries = sorted((i.filename, z.read(i)) for i in z.infolist() if not i.is_dir())
    with zipfile.ZipFile(target, "w") as z:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o100644 << 16
            z.writestr(info, data, compresslevel=9)


def ssd_parameters(ssp: str | os.PathLike) -> dict[str, dict[str, float]]:
    """The start values the SSD's component parameter bindings give, per component."""
    from pyssp_standard import SSP

    out: dict[str, dict[str, float]] = {}
    with SSP(ssp, mode="r") as archive:
        with archive.system_structure as ssd:
            for element in ssd.system.elements:
                values = {}
                for binding in element.parameter_bindings or []:
                    for p in binding.ssv.parameters if binding.ssv is not None else []:
                        text = p["type_value"].parameter["value"]
                        values[p["name"]] = int(text) if p["type_name"] == "Integer" \
                            else float(text)
                out[element.name] = values
    return out


def check_ssp(ssp: str | os.PathLike) -> Path:
    """ssp as a Path, if it is a readable SSP archive: FileNotFoundError if it is missing,
    FMUFileError (naming the file) if it is not a zip with a well-formed
    SystemStructure.ssd; the one answer for a damaged file, as an FMU gets."""
    ssp = Path(ssp)
    if not ssp.is_file():
        raise FileNotFoundError(2, "No such file", str(ssp))
    damage = archive_damage(ssp, kind="SSP", description="SystemStructure.ssd")
    if damage is not None:
        raise FMUFileError(f"{ssp}: {damage}")
    return ssp


def check_components(start_values: Mapping[str, Mapping[str, float]] | None,
                     components: Iterable[str]) -> None:
    """UnknownNameError for a component of start_values the system does not have (a typo
    there would otherwise set nothing and fly the defaults)."""
    components = tuple(components)
    for name in start_values or {}:
        if name not in components:
            raise UnknownNameError("component", name, components)


def _check_times(stop_time: float, step: float) -> int:
    step = positive_number("step", step, unit="s")
    n = round(stop_time / step)
    if n < 1 or abs(stop_time / step - n) > 1e-9:
        raise OptionError(f"stop_time {stop_time} is not a whole number of steps {step}")
    return n


def run_libcosim(ssp: str | os.PathLike, *, stop_time: float, step: float = 0.01,
                 start_values: Mapping[str, Mapping[str, float]] | None = None,
                 overrides: Callable[[float], Mapping[str, float]] | None = None
                 ) -> dict[str, np.ndarray]:
    """Runs the SSP in libcosim (libcosimpy) at a fixed step; returns time and the
    quadcopter's state outputs at every communication point (at t_0 the start, hover at the
    origin). start_values add to the SSD's bindings. overrides(t_k), if given, names
    quadcopter variables and the values libcosim holds them at over the step from t_k (a
    force on Fx_E, say); a name left out again goes back to its connection."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    ssp = check_ssp(ssp)
    n = _check_times(stop_time, step)
    # libcosim traces every FMI call otherwise (megabytes for a 1 ms QuadGNC.ssp run).
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * NS)))
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    check_components(start_values, index)
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    for comp, values in (start_values or {}).items():
        for var, value in values.items():
            if isinstance(value, int):
                execution.integer_initial_value(index[comp], refs[comp][var], value)
            else:
                execution.real_initial_value(index[comp], refs[comp][var], float(value))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    manipulator = CosimManipulator.create_override() if overrides is not None else None
    if manipulator is not None:
        execution.add_manipulator(manipulator)
    q = index[QUAD]
    rows = np.zeros((n + 1, len(STATE_NAMES)))
    held: set[str] = set()
    for k in range(n):
        if manipulator is not None:
            now = dict(overrides(k * step))
            released = sorted(held - set(now))
            if released:
                manipulator.reset_variables(q, CosimVariableType.REAL,
                                            [refs[QUAD][v] for v in released])
            if now:
                manipulator.slave_real_values(q, [refs[QUAD][v] for v in now],
                                              [float(x) for x in now.values()])
            held = set(now)
        if not execution.step(1):
            raise RuntimeError(f"libcosim refused the step at t = {k * step} s")
        rows[k + 1] = observer.last_real_values(q, [refs[QUAD][v] for v in STATE_NAMES])
    out = {name: rows[:, i] for i, name in enumerate(STATE_NAMES)}
    out["time"] = np.arange(n + 1) * step
    return out


def delayed(controller):
    """controller(t, outputs) as a Jacobi master runs it: the rotor speeds returned at t_k
    are its answer at t_k-1 (at t_0, its answer at t_0)."""
    last: list = []

    def late(t, outputs):
        answer = controller(t, outputs)
        previous = last[0] if last else answer
        last[:] = [answer]
        return previous

    return late


# ---- running an SSP with fmpy's FMU API --------------------------------------------------


def structure(ssp: Path):
    """Components (name -> FMU path inside the archive), connections and start values."""
    from pyssp_standard import SSP

    with SSP(ssp, mode="r") as archive, archive.system_structure as ssd:
        components = {e.name: e.source for e in ssd.system.elements}
        connections = [(c.start_element, c.start_connector, c.end_element, c.end_connector)
                       for c in ssd.connections()]
    return components, connections, ssd_parameters(ssp)


def run(ssp: str | os.PathLike, *, stop_time: float, step: float = 0.01,
        start_values: Mapping[str, Mapping[str, float]] | None = None,
        record: Mapping[str, Sequence[str]] | None = None,
        overrides: Callable[[float], Mapping[str, Mapping[str, float]]] | None = None):
    """Runs an SSP of co-simulation FMUs as libcosim's fixed-step algorithm does, with fmpy:
    initialisation passes outputs to connected inputs until they settle; then every step,
    all FMUs step from t_k (inputs as they are), their outputs at t_k+1 go to the connected
    inputs. Returns a quadfmu Result of the component whose FMU is the Quadcopter (its inputs
    n1..n4 first, then all its outputs), as quadfmu.simulate does; record adds other
    components' Real variables as columns "component.name" (QuadGNC.ssp's estimate, say).
    overrides(t_k), if given, gives per component inputs set over the step from t_k after the
    connections' (a force on the quadcopter's Fx_E, a GNSS outage on the sensors')."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from quadfmu.fmu.result import FMUIdentity, Result

    ssp = check_ssp(ssp)
    n = _check_times(stop_time, step)
    components, connections, bound = structure(ssp)
    check_components(start_values, components)
    with tempfile.TemporaryDirectory(prefix="quadfmu-ssp-") as tmp:
        import zipfile

        with zipfile.ZipFile(ssp) as z:
            z.extractall(tmp)
        slaves, refs, models = {}, {}, {}
        initialised = False
        try:
            for name, source in components.items():
                fmu = Path(tmp) / source
                damage = "missing" if not fmu.is_file() else fmu_damage(fmu)
                if damage is not None:
                    raise FMUFileError(f"{ssp}: component {name!r}, {source}: {damage}")
                md = read_model_description(fmu)
                if md.coSimulation is None:
                    raise OptionError(f"{ssp}: component {name!r} ({source}) has no "
                                      "co-simulation interface")
                s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, unzipdir=str(fmu) + ".d"),
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=name)
                s.instantiate()
                s.setupExperiment(startTime=0.0, stopTime=n * step)
                slaves[name], models[name] = s, md
                refs[name] = {v.name: v for v in md.modelVariables}
                values = {**bound.get(name, {}), **(start_values or {}).get(name, {})}
                for var, value in values.items():
                    if var not in refs[name]:
                        raise OptionError(f"component {name!r} has no variable {var!r}")
                    v = refs[name][var]
                    if v.type == "Integer":
                        s.setInteger([v.valueReference], [int(value)])
                    else:
                        s.setReal([v.valueReference], [float(value)])
            for s in slaves.values():
                s.enterInitializationMode()

            # The connections grouped by the component they leave and the one they enter:
            # one fmi2GetReal per source and one fmi2SetReal per destination each transfer.
            sources: dict[str, list] = {}
            for a, out, b, inp in connections:
                sources.setdefault(a, []).append((refs[a][out].valueReference, b,
                                                  refs[b][inp].valueReference))

            def transfer():
                """Every output read first, then every input set (Jacobi, as libcosim)."""
                incoming: dict[str, tuple[list, list]] = {}
                for a, links in sources.items():
                    values = slaves[a].getReal([vr for vr, _, _ in links])
                    for (_, b, vr_in), value in zip(links, values, strict=True):
                        incoming.setdefault(b, ([], []))
                        incoming[b][0].append(vr_in)
                        incoming[b][1].append(value)
                for b, (vrs_in, values) in incoming.items():
                    slaves[b].setReal(vrs_in, values)

            for _ in slaves:  # as many passes as there are FMUs: no algebraic loop remains
                transfer()
            for s in slaves.values():
                s.exitInitializationMode()
            initialised = True
            quad = next((name for name, md in models.items() if md.modelName == "Quadcopter"),
                        None)
            if quad is None:
                raise OptionError(f"{ssp}: no component is the Quadcopter FMU")
            md = models[quad]
            recorded = [*RPM_NAMES, *[v.name for v in md.modelVariables
                                      if v.causality == "output"]]
            vrs = [refs[quad][v].valueReference for v in recorded]
            extra = [(c, name) for c, names in (record or {}).items() for name in names]
            for c, name in extra:
                if c not in refs or name not in refs[c] or refs[c][name].type != "Real":
                    raise OptionError(f"record: component {c!r} has no Real variable {name!r}")
            extra_vrs = {c: [refs[c][name].valueReference for cc, name in extra if cc == c]
                         for c in dict.fromkeys(c for c, _ in extra)}

            def sample():
                row = list(slaves[quad].getReal(vrs))
                for c, c_vrs in extra_vrs.items():
                    row += slaves[c].getReal(c_vrs)
                return row

            table = np.empty((n + 1, len(recorded) + len(extra)))
            table[0] = sample()
            for k in range(n):
                for c, values in (overrides(k * step) if overrides else {}).items():
                    slaves[c].setReal([refs[c][v].valueReference for v in values],
                                      [float(x) for x in values.values()])
                for s in slaves.values():
                    s.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
                table[k + 1] = sample()  # n1..n4 of the step just taken
                transfer()
            recorded += [f"{c}.{name}" for c, name in extra]
            table[0, :4] = table[1, :4]
            parameters = {v.name: float(slaves[quad].getReal([v.valueReference])[0])
                          if v.type == "Real" else
                          float(slaves[quad].getInteger([v.valueReference])[0])
                          for v in md.modelVariables if v.causality == "parameter"}
        finally:
            for s in slaves.values():
                if initialised:
                    s.terminate()
                s.freeInstance()
    units = {name: (refs[quad][name].unit if name in refs[quad] else
                    refs[name.split(".")[0]][name.split(".", 1)[1]].unit) or ""
             for name in recorded}
    formulation = {1: "body", 2: "hybrid"}.get(int(parameters.get("formulation", 1)), "body")
    return Result(
        np.arange(n + 1) * step, {name: table[:, j] for j, name in enumerate(recorded)},
        units=units, parameters=parameters, parameter_set=None,
        fmu=FMUIdentity(guid=md.guid, path=f"{ssp}!{components[quad]}",
                        model_name=md.modelName, fmi_version=md.fmiVersion,
                        generation_tool=md.generationTool or ""),
        settings={"start_time": 0.0, "stop_time": n * step, "step": step,
                  "formulation": formulation, "input": f"system {ssp.name}",
                  "system": {c: dict(v) for c, v in bound.items()}},
    )
