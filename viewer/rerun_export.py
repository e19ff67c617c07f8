"""rerun recordings of a run: `write_rrd` to a file, or streamed to a running viewer.

Entities (E-frame Z up, as docs/conventions.md):

    world                       view coordinates: right-handed, Z up (static)
    world/earth                 E-frame axes (static)
    world/ground                ground grid in the X_E-Y_E plane (static)
    world/trajectory            the whole path of the CoG (static)
    world/vehicle               Transform3D per sample: translation (X, Y, Z) and attitude
    world/vehicle/body          the frame's arms ('+' or 'X') and body axes (static, B-frame)
    world/vehicle/rotors        the four rotor discs, coloured by spin direction (static)
    world/vehicle/thrust        arrows f_i = b·ω_i² per sample, where rotor speeds are known
    world/estimate              a run of the GNC system: Transform3D per sample at the
                                estimator's pose (estimator.X .. qz), and under it the
                                vehicle's arms and rotors translucent (frames.GHOST_OPACITY)
    timeseries/rpm/n1..n4       rotor speeds, rpm
    timeseries/controls/U1..U4  U1 in N, U2..U4 in N·m
    timeseries/position/X,Y,Z   m
    timeseries/attitude/phi,theta,psi   degrees
    timeseries/imu_accel, imu_gyro   the GNC system's raw IMU sensors.imu_ax.. against ax_B..,
                                and sensors.imu_gx.. against p q r (deg/s)
    timeseries/throttle, currents, battery, charge   throttle1..4, i1..i4 [A], V_batt [V]
                                and I_batt [A], SoC and P_batt [W]: runs on throttles
                                (input_mode 2, motors and battery)
    (the groups of viewer.series: a group added there is recorded and viewed too)

Compared runs (`write_runs_rrd`, `send_runs`) each get their own subtree and series, named
by a slug of the run's label: world/<slug>/vehicle, world/<slug>/trajectory, and
timeseries/<group>/<name>/<slug>, so that one view per group overlays every run. A sweep's
fan (`write_fan_rrd`) is world/sweep/run_R (a Transform3D per kept sample and a dot in the
run's colour), world/sweep_trails/run_R (the whole trail, static) and the colour bar as
the text document colour_bar.

Every recording carries a blueprint (`blueprint`), saved into the file and sent when
streaming: the 3D view large, its camera framing the runs' paths, one time-series view per
group beside it (U1 apart from U2..U4, four orders smaller), the time panel on sim_time.

Every time-varying entity sits on the `sim_time` timeline (a duration, in seconds) and is
sent as columns (`send_columns`), one call per entity, not one call per sample.
Quaternions leave the run scalar-first and reach rerun scalar-last through
`frames.wxyz_to_xyzw`, the only conversion of their order.
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadfmu.files import atomic_write

from .frames import (
    GHOST_OPACITY,
    PLUS,
    ROTORS,
    SPIN_COLOURS,
    SPIN_NAMES,
    rotor_positions_B,
    wxyz_to_xyzw,
)
from .series import GROUPS, Group, run_colour, unique_names
from .thrust import ACTUAL_RPM, rotor_thrusts
from .trajectory import POSITION, QUATERNION, RPM, Trajectory, from_result, load_parameter_set

APPLICATION_ID = "quadfmu"
TIMELINE = "sim_time"
DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
AXIS_COLOURS = [(230, 40, 40), (40, 180, 40), (40, 80, 230)]
TRAJECTORY_COLOUR = (200, 0, 160)


def _drawing_parameters(trajectory: Trajectory, parameters: Mapping | None) -> dict[str, float]:
    params = dict(load_parameter_set("paper"))
    params.update(trajectory.parameters)
    params.update(dict(parameters or {}))
    return params


def log_world(rec: rr.RecordingStream) -> None:
    """The fixed world: view coordinates, E-frame axes, ground grid."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/earth",
        rr.Arrows3D(
            origins=np.zeros((3, 3)),
            vectors=np.eye(3),
            colors=AXIS_COLOURS,
            labels=["X_E", "Y_E", "Z_E"],
        ),
        static=True,
    )
    ticks = np.arange(-20.0, 21.0, 1.0)
    grid = [[(x, -20.0, 0.0), (x, 20.0, 0.0)] for x in ticks]
    grid += [[(-20.0, y, 0.0), (20.0, y, 0.0)] for y in ticks]
    rec.log("world/ground", rr.LineStrips3D(grid, colors=(180, 180, 180), radii=0.004), static=True)


def log_vehicle(rec: rr.RecordingStream, params: Mapping[str, float],
                entity: str = "world/vehicle", *, ghost=None) -> None:
    """A vehicle's fixed parts in its B-frame: body axes, arms, rotor discs by spin. The
    rotors' labels are hidden in the view (they pile up at a distance) and kept for the
    selection panel. `ghost` (an RGB) makes it the estimated vehicle: translucent, its arms
    in that colour, no axes."""
    l = float(params["l"])  # noqa: E741
    rotors = rotor_positions_B(l, params.get("configuration", PLUS))
    alpha = (int(round(255 * GHOST_OPACITY)),) if ghost is not None else (255,)
    if ghost is None:
        rec.log(entity, rr.TransformAxes3D(axis_length=1.6 * l), static=True)
    rec.log(
        f"{entity}/body",
        rr.LineStrips3D(  # the arms: rotor 1 to 3 and 2 to 4
            [[rotors[0], rotors[2]], [rotors[1], rotors[3]]],
            colors=tuple(ghost or (60, 60, 70)) + alpha,
            radii=0.01,
        ),
        static=True,
    )
    centres = rotors + (0.0, 0.0, 0.01)
    rec.log(
        f"{entity}/rotors",
        rr.Cylinders3D(
            lengths=[0.01] * 4,
            radii=[0.45 * l] * 4,
            centers=centres,
            colors=[tuple(SPIN_COLOURS[r.spin]) + alpha for r in ROTORS],
            labels=[f"{r.number} ({SPIN_NAMES[r.spin]})" for r in ROTORS],
            show_labels=False,
        ),
        static=True,
    )


def log_static(rec: rr.RecordingStream, params: Mapping[str, float]) -> None:
    """The scene's fixed parts of one run: the world and the vehicle."""
    log_world(rec)
    log_vehicle(rec, params)


def series_path(group: Group, name: str, slug: str = "") -> str:
    return f"timeseries/{group.key}/{name}" + (f"/{slug}" if slug else "")


def log_series_styles(rec: rr.RecordingStream, names, *, slug: str = "", label: str = "",
                      colour=None) -> None:
    """Each series' name (with its unit) and colour: a run's components in the axes'
    colours, or every component of a compared run in the run's colour."""
    for group in GROUPS:
        if not group.present(names):
            continue
        for j, name in enumerate(group.names):
            if name not in names:
                continue
            shown = f"{label} {group.labels[j]}".strip()
            rgb = colour if colour is not None else group.colour(j)
            rec.log(series_path(group, name, slug),
                    rr.SeriesLines(names=f"{shown} [{group.unit_of(name)}]", colors=[rgb]),
                    static=True)


def slug(label: str) -> str:
    """An entity path segment from a run's label: "case 2" -> "case_2"."""
    return re.sub(r"[^A-Za-z0-9_]+", "_", label).strip("_") or "run"


def run_slugs(runs: list[Trajectory]) -> list[str]:
    return unique_names([slug(run.label or f"run {k + 1}") for k, run in enumerate(runs)],
                        lambda base, n: f"{base}_{n}")


def log_run(rec: rr.RecordingStream, trajectory: Trajectory, params: Mapping[str, float],
            *, slug: str = "", colour=None) -> None:
    """Everything of a finished run, batched: one send_columns per entity. With `slug` the
    run is one of several (world/<slug>/..., series .../<slug>); see the module docstring."""
    world = f"world/{slug}" if slug else "world"
    if slug:
        log_vehicle(rec, params, f"{world}/vehicle")
        log_series_styles(rec, trajectory.values, slug=slug, label=trajectory.label,
                          colour=colour)
    else:
        log_static(rec, params)
        log_series_styles(rec, trajectory.values)
    index = [rr.TimeColumn(TIMELINE, duration=trajectory.time)]
    positions = trajectory.positions()
    rec.log(f"{world}/trajectory",
            rr.LineStrips3D([positions], colors=colour or TRAJECTORY_COLOUR), static=True)
    rec.send_columns(
        f"{world}/vehicle",
        indexes=index,
        columns=rr.Transform3D.columns(
            translation=positions, quaternion=wxyz_to_xyzw(trajectory.quaternions())
        ),
    )
    if trajectory.has_estimate():
        log_vehicle(rec, params, f"{world}/estimate", ghost=colour or TRAJECTORY_COLOUR)
        rec.send_columns(f"{world}/estimate", indexes=index, columns=rr.Transform3D.columns(
            translation=trajectory.estimated_positions(),
            quaternion=wxyz_to_xyzw(trajectory.estimated_quaternions())))
    rpm_names = next((names for names in (ACTUAL_RPM, RPM) if trajectory.has(*names)), None)
    if rpm_names is not None and "b" in params:
        rpm = np.column_stack([trajectory[n] for n in rpm_names])
        thrust = rotor_thrusts(rpm, params["b"])  # (N, 4), N
        scale = float(params["l"]) / (params["m"] * params["g"] / 4.0)
        vectors = np.zeros((len(trajectory), 4, 3))
        vectors[:, :, 2] = thrust * scale
        origins = np.broadcast_to(
            rotor_positions_B(params["l"], params.get("configuration", PLUS)), vectors.shape)
        rec.send_columns(
            f"{world}/vehicle/thrust",
            indexes=index,
            columns=rr.Arrows3D.columns(
                vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3)
            ).partition([4] * len(trajectory)),
        )
    for group in GROUPS:
        if not group.present(trajectory):
            continue
        for name in group.names:
            if name not in trajectory:
                continue
            rec.send_columns(
                series_path(group, name, slug),
                indexes=index,
                columns=rr.Scalars.columns(scalars=group.to_unit(trajectory[name])),
            )


def _camera(positions: np.ndarray, arm_length: float) -> rrb.EyeControls3D:
    """An eye that frames the paths (and a vehicle on them), Z up, as viewer.scene's
    whole-run view: from behind-left and above, far enough for the largest extent."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    centre = (lo + hi) / 2.0
    extent = max(float(np.max(hi - lo)), 8.0 * arm_length)
    eye = centre + np.array([-0.55, -1.0, 0.55]) * (1.1 * extent + 1.0)
    return rrb.EyeControls3D(position=eye, look_target=centre, eye_up=(0.0, 0.0, 1.0))


def series_views(names, *, legend: bool = True) -> list[rrb.TimeSeriesView]:
    """One view per group the names cover, a group's right-axis names in a view of their
    own (their scale differs); `legend` False for a fan, whose legend would list every run."""
    views = []
    for group in GROUPS:
        if not group.present(names):
            continue
        left = [n for n in group.names if n not in group.right and n in names]
        right = [n for n in group.right if n in names]
        for part, unit in ((left, group.unit), (right, group.right_unit)):
            if not part:
                continue
            title = group.title if not right else f"{' '.join(part)} [{unit}]"
            views.append(rrb.TimeSeriesView(
                origin=f"timeseries/{group.key}", name=title,
                contents=[f"$origin/{n}/**" for n in part],
                plot_legend=None if legend else rrb.PlotLegend(visible=False)))
    return views


def blueprint(positions: np.ndarray, names, params: Mapping[str, float], *,
              extra=(), legend: bool = True) -> rrb.Blueprint:
    """The layout of a recording (see the module docstring); `extra` views go under the
    3D view (a sweep's colour bar)."""
    space = rrb.Spatial3DView(origin="world", name="3D",
                              eye_controls=_camera(positions, float(params["l"])))
    left = rrb.Vertical(space, *extra, row_shares=[6] + [1] * len(extra)) if extra else space
    views = series_views(names, legend=legend)
    layout = rrb.Horizontal(left, rrb.Vertical(*views), column_shares=[3, 2]) if views \
        else left
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def runs_blueprint(runs: list[Trajectory], params: Mapping[str, float]) -> rrb.Blueprint:
    names = set().union(*(r.values for r in runs))
    return blueprint(np.vstack([r.positions() for r in runs]), names, params)


def log_runs(rec: rr.RecordingStream, runs: list[Trajectory], params) -> None:
    """One run at world/..., several each under its slug (see the module docstring)."""
    if len(runs) == 1:
        log_run(rec, runs[0], params)
        return
    log_world(rec)
    for k, (run, name) in enumerate(zip(runs, run_slugs(runs), strict=True)):
        log_run(rec, run, params, slug=name, colour=run_colour(k))


def _save(path: str | Path, write, default_blueprint) -> Path:
    """Writes a recording to path, whole or not at all (see write_rrd)."""

    def record(tmp: Path) -> None:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        rec.save(tmp, default_blueprint=default_blueprint)  # truncates tmp, keeps its mode
        write(rec)
        rec.flush()
        rec.disconnect()  # closes the file sink, which writes the footer

    return atomic_write(path, record)


def write_runs_rrd(runs: list[Trajectory], path: str | Path, *,
                   parameters: Mapping | None = None) -> Path:
    """Runs compared in one recording (one run: as write_rrd)."""
    runs = [from_result(r) for r in runs]
    params = _drawing_parameters(runs[0], parameters)
    return _save(path, lambda rec: log_runs(rec, runs, params), runs_blueprint(runs, params))


def write_rrd(result, path: str | Path, *, parameters: Mapping | None = None) -> Path:
    """Writes the run to a .rrd file at `path`, whole or not at all.

    `result` is anything `trajectory.from_result` takes: an object with `.time` and its
    outputs as `result["X"]` or `result.X`, a dict of arrays, an fmpy result or a
    Trajectory. `parameters` (or the result's own) give l, b, m, g for the geometry; the
    paper's set fills what neither gives. The recording goes to a temporary file in the
    same folder, which is renamed onto `path` only once rerun has finished it.
    """
    return write_runs_rrd([from_result(result)], path, parameters=parameters)


def connect(url: str = DEFAULT_VIEWER_URL) -> rr.RecordingStream:
    """A recording stream connected to a rerun viewer the user started, e.g. with
    `rerun --bind 127.0.0.1`. The SDK's own serve functions are not used: they bind
    every interface."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
    rec.connect_grpc(url)
    return rec


def send_run(result, url: str = DEFAULT_VIEWER_URL, *, parameters: Mapping | None = None) -> None:
    """Sends a finished run to a running rerun viewer."""
    send_runs([from_result(result)], url, parameters=parameters)


def send_runs(runs, url: str = DEFAULT_VIEWER_URL, *, parameters: Mapping | None = None) -> None:
    """Sends finished runs (several: compared) and their blueprint to a rerun viewer."""
    runs = [from_result(r) for r in runs]
    params = _drawing_parameters(runs[0], parameters)
    rec = connect(url)
    try:
        rec.send_blueprint(runs_blueprint(runs, params))
        log_runs(rec, runs, params)
        rec.flush()
    finally:
        rec.disconnect()


# ---- a sweep's fan --------------------------------------------------------------------------


def log_fan(rec: rr.RecordingStream, fan, params: Mapping[str, float], *, step: float) -> None:
    """A sweep's kept trajectories: per run a Transform3D stream (send_columns, one call
    per run) with a dot in the run's colour, the whole trail static, the attitude and
    position series in the run's colour, and the colour bar as a text document."""
    log_world(rec)
    for run, points, colour in zip(fan.runs, fan.positions, fan.colours, strict=True):
        rgb = tuple(int(c) for c in colour)
        name = f"run_{int(run)}"
        time = np.arange(len(points)) * step
        index = [rr.TimeColumn(TIMELINE, duration=time)]
        rec.log(f"world/sweep_trails/{name}", rr.LineStrips3D([points], colors=[rgb],
                                                              radii=0.005), static=True)
        rec.log(f"world/sweep/{name}", rr.Points3D([[0.0, 0.0, 0.0]], colors=[rgb],
                                                   radii=0.03), static=True)
        rec.send_columns(f"world/sweep/{name}", indexes=index,
                         columns=rr.Transform3D.columns(translation=points))
        for j, axis in enumerate(POSITION):
            rec.log(series_path(GROUPS[1], axis, name),
                    rr.SeriesLines(names=f"{name} {axis} [m]", colors=[rgb]), static=True)
            rec.send_columns(series_path(GROUPS[1], axis, name), indexes=index,
                             columns=rr.Scalars.columns(scalars=points[:, j]))
    rec.log("colour_bar", rr.TextDocument(_colour_bar_markdown(fan),
                                          media_type=rr.MediaType.MARKDOWN), static=True)


def _colour_bar_markdown(fan) -> str:
    from .sweep_view import COLOUR_MAP, colour_map

    ticks = np.linspace(fan.low, fan.high, 5)
    u = np.linspace(0.0, 1.0, 5)
    rows = [f"| {v:.4g} | `#{c[0]:02x}{c[1]:02x}{c[2]:02x}` |"
            for v, c in zip(ticks, colour_map(u), strict=True)]
    return (f"**{fan.label}**\n\nColour map {COLOUR_MAP}, low to high:\n\n"
            f"| {fan.colour_by} | colour |\n|--:|:--|\n" + "\n".join(rows))


def fan_blueprint(fan, params: Mapping[str, float]) -> rrb.Blueprint:
    return blueprint(np.vstack(fan.positions), set(POSITION), params, legend=False,
                     extra=[rrb.TextDocumentView(origin="colour_bar", name="colour bar")])


def write_fan_rrd(fan, path: str | Path, *, parameters: Mapping | None = None) -> Path:
    """A sweep's fan (viewer.sweep_view.load_fan) as a .rrd file, whole or not at all."""
    from quadfmu.sweep import SweepSpec

    spec = SweepSpec.from_file(fan.directory / "manifest.json")
    step = spec.step * spec.trajectory_every
    params = dict(load_parameter_set(spec.param_set))
    params.update(dict(parameters or {}))
    return _save(path, lambda rec: log_fan(rec, fan, params, step=step),
                 fan_blueprint(fan, params))


def send_fan(fan, url: str = DEFAULT_VIEWER_URL, *, parameters: Mapping | None = None) -> None:
    from quadfmu.sweep import SweepSpec

    spec = SweepSpec.from_file(fan.directory / "manifest.json")
    params = dict(load_parameter_set(spec.param_set))
    params.update(dict(parameters or {}))
    rec = connect(url)
    try:
        rec.send_blueprint(fan_blueprint(fan, params))
        log_fan(rec, fan, params, step=spec.step * spec.trajectory_every)
        rec.flush()
    finally:
        rec.disconnect()


class LiveRerun:
    """Streams samples of a live flight to a running rerun viewer, one row at a time, with
    the blueprint (its camera on the start, the flight's groups beside it)."""

    def __init__(self, url: str, parameters: Mapping[str, float]) -> None:
        self.rec = connect(url)
        self.params = dict(parameters)
        names = {n for g in GROUPS for n in g.names}
        self.rec.send_blueprint(blueprint(np.zeros((1, 3)), names, self.params))
        log_static(self.rec, self.params)
        log_series_styles(self.rec, names)

    def log_sample(self, sample: Mapping[str, float]) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=float(sample["time"]))
        q = np.array([sample[n] for n in QUATERNION])
        rec.log(
            "world/vehicle",
            rr.Transform3D(translation=[sample[n] for n in POSITION], quaternion=wxyz_to_xyzw(q)),
        )
        for group in GROUPS:
            if not group.present(sample):
                continue
            for name in group.names:
                if name in sample:
                    value = float(group.to_unit(np.asarray(sample[name])))
                    rec.log(series_path(group, name), rr.Scalars(value))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
