"""A run of the GNC system in the viewer: the estimated vehicle drawn as a translucent ghost at
the estimator's pose beside the true one, and the raw IMU plotted against the truth, in the
browser's scene and plots (viser) and in the rerun recording; and `quadfmu system` recording
what they show.

Most tests take a run whose estimate is the truth moved and turned by known amounts (cheap,
and a ghost drawn at the truth is told from one drawn at the estimate by metres, not by the
estimator's centimetres); one flies QuadGNC.ssp through the CLI for a fraction of a second.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("viser", reason="viser is in the 'viewer' extra")
rr = pytest.importorskip("rerun", reason="rerun-sdk is in the 'viewer' extra")

from rerun.chunk import RrdReader  # noqa: E402

from quadfmu.fmu import system  # noqa: E402
from quadfmu.model.paper import CASES  # noqa: E402
from quadfmu.viewer import app, rerun_export  # noqa: E402
from quadfmu.viewer.frames import GHOST_OPACITY, quaternion_from_euler, wxyz_to_xyzw  # noqa: E402
from quadfmu.viewer.gltf import glb  # noqa: E402
from quadfmu.viewer.playback import Player  # noqa: E402
from quadfmu.viewer.scene import NODES_PER_GHOST, NODES_PER_VEHICLE, QuadScene  # noqa: E402
from quadfmu.viewer.trajectory import (  # noqa: E402
    Trajectory,
    TrajectoryError,
    load_parameter_set,
    read_csv,
    simulate_run,
)

PARAMS = load_parameter_set("paper")
# The estimate's offset from the truth: far beyond float32's resolution of the poses on the
# wire (1e-6 relative), so a ghost at the truth fails every comparison below.
OFFSET = np.array([0.5, -0.3, 0.2])  # m
YAW = 0.4  # rad, the estimate's heading error
# Poses travel as float32 on the wire and in viser's handles: 1e-6 relative is float32's
# resolution (~6e-8) with margin. (viser sends no move smaller than numpy's allclose, some
# 1e-5 relative: the run is case 2, which rolls away, not case 4, which barely leaves.)
POSE_TOL = 1e-6
IMU = ("sensors.imu_ax", "sensors.imu_ay", "sensors.imu_az", "sensors.imu_gx",
       "sensors.imu_gy", "sensors.imu_gz")
TRUE_IMU = ("ax_B", "ay_B", "az_B", "p", "q", "r")


def with_estimate(run: Trajectory) -> Trajectory:
    """The run with an estimate (its truth moved by OFFSET and yawed by YAW, given as Euler
    angles so the quaternion is derived as for the truth) and a raw IMU (the truth plus a
    bias of 0.1 and a ripple): the columns `quadfmu system QuadGNC.ssp` records."""
    values = {k: v for k, v in run.values.items() if k not in ("qw", "qx", "qy", "qz")}
    for axis, offset in zip("XYZ", OFFSET, strict=True):
        values[f"estimator.{axis}"] = run[axis] + offset
    values["estimator.phi"] = run["phi"]
    values["estimator.theta"] = run["theta"]
    values["estimator.psi"] = run["psi"] + YAW
    ripple = 0.05 * np.sin(40.0 * run.time)
    for raw, true in zip(IMU, TRUE_IMU, strict=True):
        values[raw] = run[true] + 0.1 + ripple
    return Trajectory(run.time, values, dict(run.parameters), label="gnc")


@pytest.fixture(scope="module")
def gnc(fmu_path):
    return with_estimate(simulate_run(CASES[2], fmu=fmu_path, stop_time=2.0, label="case 2"))


@pytest.fixture
def server():
    s = app.start_server("127.0.0.1", 0)
    yield s
    app.stop_server(s)


def estimated_pose(run: Trajectory, i: int):
    position = np.array([run[f"estimator.{n}"][i] for n in "XYZ"])
    wxyz = quaternion_from_euler(run["phi"][i], run["theta"][i], run["psi"][i] + YAW)
    return position, wxyz


def same_rotation(a, b) -> bool:
    """q and -q are the same attitude."""
    return min(np.abs(np.asarray(a) - b).max(), np.abs(np.asarray(a) + b).max()) < POSE_TOL


# -- the scene ---------------------------------------------------------------------------------
def test_the_ghost_follows_the_estimate_not_the_truth(server, gnc):
    scene = QuadScene(server, parameters=PARAMS, estimates=[gnc.has_estimate()])
    player = Player(server, scene, gnc, playing=False)
    ghost = server.scene.get_handle_by_name("/estimate")
    vehicle = server.scene.get_handle_by_name("/vehicle")
    assert ghost is not None and server.scene.get_handle_by_name("/estimate/body") is not None
    for t in (0.0, 0.73, 1.5, 2.0):
        player.seek(t)
        i = gnc.index_at(t)
        position, wxyz = estimated_pose(gnc, i)
        np.testing.assert_allclose(ghost.position, position, rtol=POSE_TOL, atol=POSE_TOL)
        assert same_rotation(ghost.wxyz, wxyz), (t, ghost.wxyz, wxyz)
        # ... and the true vehicle stays at the truth, OFFSET away.
        np.testing.assert_allclose(np.asarray(ghost.position) - vehicle.position, OFFSET,
                                   atol=1e-5)  # float32 differences of metres-sized numbers
        assert not same_rotation(ghost.wxyz, vehicle.wxyz)


def test_a_run_without_an_estimate_has_no_ghost_and_the_ghost_is_two_nodes(server, fmu_path,
                                                                           gnc):
    plain = simulate_run(CASES[2], fmu=fmu_path, stop_time=0.5, label="case 2")
    assert not plain.has_estimate() and gnc.has_estimate()
    QuadScene(server, parameters=PARAMS, labels=["a", "b"], estimates=[False, True])
    names = {name for name in server.scene._handle_from_node_name
             if name.startswith(("/vehicle", "/trail", "/path", "/estimate"))}
    assert {"/estimate_2", "/estimate_2/body"} <= names and "/estimate" not in names
    # Each compared run's vehicle and its name label, and one ghost.
    assert len(names) == 2 * (NODES_PER_VEHICLE + 1) + NODES_PER_GHOST, sorted(names)


def test_the_ghost_mesh_is_translucent_and_the_vehicle_opaque():
    triangle = (np.eye(3), np.array([[0, 1, 2]]), np.full((3, 3), 100))
    for opacity, blended in ((1.0, False), (GHOST_OPACITY, True)):
        data = glb(*triangle, opacity=opacity)
        (length,) = np.frombuffer(data[12:16], "<u4")
        material = json.loads(data[20:20 + int(length)])["materials"][0]
        assert material["pbrMetallicRoughness"]["baseColorFactor"][3] == opacity
        assert (material.get("alphaMode") == "BLEND") == blended
    with pytest.raises(ValueError, match="opacity"):
        glb(*triangle, opacity=0.0)


def test_an_estimated_position_without_an_attitude_is_refused_naming_it(gnc):
    values = {k: v for k, v in gnc.values.items()
              if not k.startswith("estimator.") or k in ("estimator.X", "estimator.Y",
                                                          "estimator.Z")}
    with pytest.raises(TrajectoryError, match="estimator.qw"):
        Trajectory(gnc.time, values)
    values = dict(gnc.values, **{"estimator.Y": np.where(gnc.time > 1.0, np.nan, 0.0)})
    with pytest.raises(TrajectoryError, match="'estimator.Y' is nan at sample"):
        Trajectory(gnc.time, values)


# -- the plots ---------------------------------------------------------------------------------
def test_the_imu_plots_hold_the_raw_samples_against_the_truth(server, gnc):
    scene = QuadScene(server, parameters=PARAMS, estimates=[True])
    player = Player(server, scene, gnc, playing=False)
    charts = player.plots.charts
    assert {"imu_accel", "imu_gyro"} <= set(charts)
    for key, names, unit, to_unit in (("imu_accel", IMU[:3] + TRUE_IMU[:3], "m/s²", 1.0),
                                      ("imu_gyro", IMU[3:] + TRUE_IMU[3:], "°/s",
                                       180.0 / np.pi)):
        chart = charts[key]
        labels = [s["label"] for s in chart.handle.series[1:]]
        assert labels == [f"{n.removeprefix('sensors.')} [{unit}]" for n in names]
        for name, y in zip(names, chart.ys, strict=True):
            # The chart's grid is the run's own samples (fewer than MAX_POINTS): exact but for
            # the unit's one multiplication.
            np.testing.assert_allclose(y, gnc[name] * to_unit, rtol=1e-12)
    # A run without the sensors' columns has no IMU plots, though ax_B and p q r are there.
    plain = Trajectory(gnc.time, {k: v for k, v in gnc.values.items() if k not in IMU})
    other = app.start_server("127.0.0.1", 0)
    try:
        player = Player(other, QuadScene(other, parameters=PARAMS), plain, playing=False)
        assert not {"imu_accel", "imu_gyro"} & set(player.plots.charts)
    finally:
        app.stop_server(other)


# -- the rerun recording --------------------------------------------------------------------
def entity(path, name: str, *, static: bool = False) -> dict[str, list]:
    columns: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == name and chunk.is_static == static:
            batch = chunk.to_record_batch()
            for column in batch.schema.names:
                columns.setdefault(column, []).extend(batch.column(column).to_pylist())
    return columns


def rows(column) -> np.ndarray:
    return np.array([row[0] if isinstance(row[0], list) else row for row in column], float)


def test_the_recording_has_the_ghost_at_the_estimate_and_the_imu_series(tmp_path, gnc):
    path = rerun_export.write_rrd(gnc, tmp_path / "gnc.rrd")
    ghost = entity(path, "/world/estimate")
    translation = rows(ghost["Transform3D:translation"])
    order = np.argsort([t.total_seconds() for t in ghost["sim_time"]], kind="stable")
    expected = np.column_stack([gnc[f"estimator.{n}"] for n in "XYZ"])
    # rerun stores translations as float32: 1e-6 relative with margin.
    np.testing.assert_allclose(translation[order], expected, rtol=POSE_TOL, atol=POSE_TOL)
    quaternions = rows(ghost["Transform3D:quaternion"])[order]
    np.testing.assert_allclose(quaternions, wxyz_to_xyzw(gnc.estimated_quaternions()),
                               rtol=POSE_TOL, atol=POSE_TOL)
    arms = entity(path, "/world/estimate/body", static=True)
    colours = arms["LineStrips3D:colors"][0]
    assert {c & 0xFF for c in colours} == {round(255 * GHOST_OPACITY)}  # RGBA, alpha last
    from test_rerun_export import blueprint_of, views_of

    titles = {view[1] for view in views_of(blueprint_of(path))}
    assert {"accelerometer imu_a against ax_B ay_B az_B", "gyroscope imu_g against p q r"} \
        <= titles
    for group, raw, true in (("imu_accel", IMU[0], "ax_B"), ("imu_gyro", IMU[4], "q")):
        for name in (raw, true):
            series = entity(path, f"/timeseries/{group}/{name}")
            scale = 180.0 / np.pi if group == "imu_gyro" else 1.0
            # Scalars are float64 in rerun: the unit's one multiplication.
            np.testing.assert_allclose(rows(series["Scalars:scalars"])[:, 0],
                                       gnc[name] * scale, rtol=1e-12)


# -- as a user runs it ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gnc_ssp(tmp_path_factory, fmu_path, sensors_fmu_path, estimator_fmu_path,
            controller_fmu_path):
    return system.write_gnc_ssp(tmp_path_factory.mktemp("gnc") / "QuadGNC.ssp",
                                quadcopter_fmu=fmu_path, sensors_fmu=sensors_fmu_path,
                                estimator_fmu=estimator_fmu_path,
                                controller_fmu=controller_fmu_path)


def test_quadfmu_system_records_what_the_viewer_draws_of_the_gnc_system(tmp_path, gnc_ssp,
                                                                        hover_ssp_path):
    csv = tmp_path / "gnc.csv"
    # 0.2 s at the IMU's 1 ms step: 200 steps of four FMUs, a second or two.
    out = subprocess.run([sys.executable, "-m", "quadfmu", "system", str(gnc_ssp), "--step",
                          "0.001", "--stop-time", "0.2", "--output", str(csv), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    run = read_csv(csv)
    assert run.has_estimate() and run.has(*IMU, *TRUE_IMU)
    # The estimate is the estimator's, not the plant's truth copied: it differs, by less
    # than the take-off's first 0.2 s could move the vehicle off it (a metre).
    error = np.linalg.norm(run.estimated_positions() - run.positions(), axis=1)
    assert 0 < error.max() < 1.0, error.max()
    # The hover system has no estimator and no sensors: nothing more is recorded.
    from quadfmu.cli.system import gnc_record

    assert gnc_record(hover_ssp_path) == {}
    assert set(gnc_record(gnc_ssp)) == {system.ESTIMATOR, system.SENSORS}
