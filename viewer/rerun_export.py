"""rerun recordings of a run: `write_rrd` to a file, or streamed to a running viewer.

Entities (E-frame Z up, as docs/conventions.md):

    world                       view coordinates: right-handed, Z up (static)
    world/earth                 E-frame axes (static)
    world/ground                ground grid in the X_E-Y_E plane (static)
    world/trajectory            the whole path of the CoG (static)
    world/vehicle               Transform3D per sample: translation (X, Y, Z) and attitude
    world/vehicle/body          the '+' frame's arms and body axes (static, B-frame)
    world/vehicle/rotors        the four rotor discs, coloured by spin direction (static)
    world/vehicle/thrust        arrows f_i = b·ω_i² per sample, where rotor speeds are known
    timeseries/rpm/n1..n4       rotor speeds, rpm
    timeseries/controls/U1..U4  U1 in N, U2..U4 in N·m
    timeseries/position/X,Y,Z   m
    timeseries/attitude/phi,theta,psi   degrees

Every time-varying entity sits on the `sim_time` timeline (a duration, in seconds) and is
sent as columns (`send_columns`), one call per entity, not one call per sample.
Quaternions leave the run scalar-first and reach rerun scalar-last through
`frames.wxyz_to_xyzw`, the only conversion of their order.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import rerun as rr

from .frames import ROTORS, SPIN_COLOURS, SPIN_NAMES, rotor_positions_B, wxyz_to_xyzw
from .mixer import thrust_per_rotor
from .trajectory import (
    ATTITUDE,
    CONTROLS,
    POSITION,
    RPM,
    Trajectory,
    from_result,
    load_parameter_set,
)

APPLICATION_ID = "quadfmu"
TIMELINE = "sim_time"
DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
AXIS_COLOURS = [(230, 40, 40), (40, 180, 40), (40, 80, 230)]
UNITS = {"n": "rpm", "U1": "N", "U2": "N·m", "U3": "N·m", "U4": "N·m", "pos": "m", "att": "°"}


def _drawing_parameters(trajectory: Trajectory, parameters: Mapping | None) -> dict[str, float]:
    params = dict(load_parameter_set("paper"))
    params.update(trajectory.parameters)
    params.update(dict(parameters or {}))
    return params


def log_static(rec: rr.RecordingStream, params: Mapping[str, float]) -> None:
    """The scene's fixed parts: frames, ground, vehicle geometry, series styles."""
    l = float(params["l"])  # noqa: E741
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
    rec.log("world/vehicle", rr.TransformAxes3D(axis_length=1.6 * l), static=True)
    rec.log(
        "world/vehicle/body",
        rr.LineStrips3D(
            [[(l, 0, 0), (-l, 0, 0)], [(0, l, 0), (0, -l, 0)]],
            colors=(60, 60, 70),
            radii=0.01,
        ),
        static=True,
    )
    centres = rotor_positions_B(l) + (0.0, 0.0, 0.01)
    rec.log(
        "world/vehicle/rotors",
        rr.Cylinders3D(
            lengths=[0.01] * 4,
            radii=[0.45 * l] * 4,
            centers=centres,
            colors=[SPIN_COLOURS[r.spin] for r in ROTORS],
            labels=[f"{r.number} ({SPIN_NAMES[r.spin]})" for r in ROTORS],
        ),
        static=True,
    )
    for group, names, unit in (
        ("rpm", RPM, "rpm"),
        ("controls", CONTROLS, None),
        ("position", POSITION, "m"),
        ("attitude", ATTITUDE, "°"),
    ):
        for name in names:
            label = f"{name} [{unit or UNITS[name]}]"
            rec.log(f"timeseries/{group}/{name}", rr.SeriesLines(names=label), static=True)


def log_run(rec: rr.RecordingStream, trajectory: Trajectory, params: Mapping[str, float]) -> None:
    """Everything of a finished run, batched: one send_columns per entity."""
    log_static(rec, params)
    index = [rr.TimeColumn(TIMELINE, duration=trajectory.time)]
    positions = trajectory.positions()
    rec.log("world/trajectory", rr.LineStrips3D([positions], colors=(200, 0, 160)), static=True)
    rec.send_columns(
        "world/vehicle",
        indexes=index,
        columns=rr.Transform3D.columns(
            translation=positions, quaternion=wxyz_to_xyzw(trajectory.quaternions())
        ),
    )
    if trajectory.has(*RPM) and "b" in params:
        rpm = np.column_stack([trajectory[n] for n in RPM])
        thrust = thrust_per_rotor(rpm, params["b"])  # (N, 4), N
        scale = float(params["l"]) / (params["m"] * params["g"] / 4.0)
        vectors = np.zeros((len(trajectory), 4, 3))
        vectors[:, :, 2] = thrust * scale
        origins = np.broadcast_to(rotor_positions_B(params["l"]), vectors.shape)
        rec.send_columns(
            "world/vehicle/thrust",
            indexes=index,
            columns=rr.Arrows3D.columns(
                vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3)
            ).partition([4] * len(trajectory)),
        )
    for group, names, to_unit in (
        ("rpm", RPM, None),
        ("controls", CONTROLS, None),
        ("position", POSITION, None),
        ("attitude", ATTITUDE, np.degrees),
    ):
        for name in names:
            if name not in trajectory:
                continue
            values = trajectory[name] if to_unit is None else to_unit(trajectory[name])
            rec.send_columns(
                f"timeseries/{group}/{name}",
                indexes=index,
                columns=rr.Scalars.columns(scalars=values),
            )


def write_rrd(result, path: str | Path, *, parameters: Mapping | None = None) -> Path:
    """Writes the run to a .rrd file at `path`, whole or not at all.

    `result` is anything `trajectory.from_result` takes: an object with `.time` and its
    outputs as `result["X"]` or `result.X`, a dict of arrays, an fmpy result or a
    Trajectory. `parameters` (or the result's own) give l, b, m, g for the geometry; the
    paper's set fills what neither gives. The recording goes to a temporary file in the
    same folder, which is renamed onto `path` only once rerun has finished it.
    """
    path = Path(path)
    trajectory = from_result(result)
    params = _drawing_parameters(trajectory, parameters)
    # A name of our own in the same folder (so the rename cannot cross file systems);
    # rerun creates the file, with the permissions any new file gets.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        rec.save(tmp)
        log_run(rec, trajectory, params)
        rec.flush()
        rec.disconnect()  # closes the file sink, which writes the footer
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def connect(url: str = DEFAULT_VIEWER_URL) -> rr.RecordingStream:
    """A recording stream connected to a rerun viewer the user started, e.g. with
    `rerun --bind 127.0.0.1`. The SDK's own serve functions are not used: they bind
    every interface."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
    rec.connect_grpc(url)
    return rec


def send_run(result, url: str = DEFAULT_VIEWER_URL, *, parameters: Mapping | None = None) -> None:
    """Sends a finished run to a running rerun viewer."""
    trajectory = from_result(result)
    rec = connect(url)
    try:
        log_run(rec, trajectory, _drawing_parameters(trajectory, parameters))
        rec.flush()
    finally:
        rec.disconnect()


class LiveRerun:
    """Streams samples of a live flight to a running rerun viewer, one row at a time."""

    def __init__(self, url: str, parameters: Mapping[str, float]) -> None:
        self.rec = connect(url)
        self.params = dict(parameters)
        log_static(self.rec, self.params)

    def log_sample(self, sample: Mapping[str, float]) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=float(sample["time"]))
        q = np.array([sample[n] for n in ("qw", "qx", "qy", "qz")])
        rec.log(
            "world/vehicle",
            rr.Transform3D(translation=[sample[n] for n in POSITION], quaternion=wxyz_to_xyzw(q)),
        )
        for group, names, convert in (
            ("rpm", RPM, float),
            ("controls", CONTROLS, float),
            ("position", POSITION, float),
            ("attitude", ATTITUDE, np.degrees),
        ):
            for name in names:
                if name in sample:
                    rec.log(f"timeseries/{group}/{name}", rr.Scalars(float(convert(sample[name]))))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
