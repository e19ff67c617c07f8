"""rerun recordings, read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import dataclasses
import shutil
import socket
import subprocess
import time

import numpy as np
import pytest
from processes import interrupt, reaped

rr = pytest.importorskip("rerun", reason="rerun-sdk is in the 'viewer' extra")
from rerun.chunk import RrdReader  # noqa: E402

from quadfmu.model.paper import CASES  # noqa: E402
from quadfmu.viewer import rerun_export  # noqa: E402
from quadfmu.viewer.frames import wxyz_to_xyzw  # noqa: E402
from quadfmu.viewer.trajectory import load_parameter_set, read_csv, simulate_run  # noqa: E402

PARAMS = load_parameter_set("paper")
NS_PER_S = 1_000_000_000


@pytest.fixture(scope="module")
def case4(fmu_path):
    return simulate_run(CASES[4], fmu=fmu_path, label="case 4")


def read_entity(path, entity: str, *, static: bool = False, store=None) -> dict[str, list]:
    """Every column of an entity's chunks, concatenated in time order."""
    columns: dict[str, list] = {}
    for chunk in RrdReader(path).stream(store=store):
        if chunk.entity_path != entity or chunk.is_static != static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            columns.setdefault(name, []).extend(batch.column(name).to_pylist())
    if not static and "sim_time" in columns:
        order = np.argsort([_seconds(t) for t in columns["sim_time"]], kind="stable")
        columns = {k: [v[i] for i in order] for k, v in columns.items()}
    return columns


def _seconds(value) -> float:
    if hasattr(value, "total_seconds"):
        return value.total_seconds()
    return float(value) / NS_PER_S


def _rows(column) -> np.ndarray:
    """A column of one vector per row (each row a batch of one) as an (N, k) array."""
    return np.array([row[0] if isinstance(row[0], list) else row for row in column], dtype=float)


def test_one_transform_per_sample_with_the_runs_positions_and_attitudes(tmp_path, case4):
    path = rerun_export.write_rrd(case4, tmp_path / "case4.rrd")
    vehicle = read_entity(path, "/world/vehicle")
    assert len(vehicle["Transform3D:translation"]) == len(case4)
    # sim_time is a duration in whole nanoseconds: 1e-9 s is its resolution.
    np.testing.assert_allclose([_seconds(t) for t in vehicle["sim_time"]], case4.time, atol=1e-9)
    # rerun stores translations as float32: 1e-6 relative is float32's resolution with margin.
    np.testing.assert_allclose(_rows(vehicle["Transform3D:translation"]), case4.positions(),
                               rtol=1e-6, atol=1e-6)
    quaternions = _rows(vehicle["Transform3D:quaternion"])
    np.testing.assert_allclose(quaternions, wxyz_to_xyzw(case4.quaternions()), rtol=1e-6,
                               atol=1e-6)
    # Case 4 yaws: the rotation about Z shows in the z and w components of rerun's xyzw.
    assert abs(quaternions[-1, 2]) > 1e-3 and quaternions[-1, 3] > 0.9


def test_geometry_is_static_and_series_are_on_sim_time(tmp_path, case4):
    path = rerun_export.write_rrd(case4, tmp_path / "case4.rrd")
    rotors = read_entity(path, "/world/vehicle/rotors", static=True)
    centres = _rows(rotors["Cylinders3D:centers"][0])
    l = PARAMS["l"]  # noqa: E741
    np.testing.assert_allclose(centres[:, :2], [[l, 0], [0, -l], [-l, 0], [0, l]], atol=1e-6)
    assert read_entity(path, "/world", static=True)["ViewCoordinates:xyz"]  # Z up
    assert read_entity(path, "/world/trajectory", static=True)["LineStrips3D:strips"]
    for entity, expected in (
        ("/timeseries/rpm/n2", case4["n2"]),
        ("/timeseries/controls/U4", case4["U4"]),
        ("/timeseries/position/Z", case4["Z"]),
        ("/timeseries/attitude/psi", np.degrees(case4["psi"])),
    ):
        series = read_entity(path, entity)
        values = _rows(series["Scalars:scalars"]).ravel()
        # Scalars are float64 end to end.
        np.testing.assert_allclose(values, expected, rtol=1e-12, atol=1e-15)
    thrust = read_entity(path, "/world/vehicle/thrust")
    assert len(thrust["Arrows3D:vectors"]) == len(case4)
    assert all(len(row) == 4 for row in thrust["Arrows3D:vectors"])


def test_an_x_vehicle_is_recorded_with_its_rotors_and_arms_on_the_diagonals(tmp_path, case4):
    x_run = dataclasses.replace(case4, parameters={**case4.parameters, "configuration": 2.0})
    path = rerun_export.write_rrd(x_run, tmp_path / "x.rrd")
    l = PARAMS["l"]  # noqa: E741
    expected = l / np.sqrt(2) * np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]])
    rotors = read_entity(path, "/world/vehicle/rotors", static=True)
    np.testing.assert_allclose(_rows(rotors["Cylinders3D:centers"][0])[:, :2], expected,
                               atol=1e-6)
    arms = read_entity(path, "/world/vehicle/body", static=True)["LineStrips3D:strips"][0]
    ends = np.array([np.asarray(strip, dtype=float).reshape(-1, 3)[:, :2] for strip in arms])
    np.testing.assert_allclose(ends, expected[[[0, 2], [1, 3]]], atol=1e-6)  # 1-3 and 2-4
    thrust = read_entity(path, "/world/vehicle/thrust")
    np.testing.assert_allclose(_rows(thrust["Arrows3D:origins"][0])[:, :2], expected,
                               atol=1e-6)


def test_recording_matches_the_csv_of_the_same_run(tmp_path, case4):
    names = ["time", "n1", "n2", "n3", "n4", "X", "Y", "Z", "phi", "theta", "psi",
             "qw", "qx", "qy", "qz", "U1", "U2", "U3", "U4"]
    csv_path = tmp_path / "case4.csv"
    np.savetxt(csv_path, np.column_stack([case4[n] for n in names]), delimiter=",",
               header=",".join(names), comments="", fmt="%.17g")
    from_csv = read_csv(csv_path)
    path = rerun_export.write_rrd(from_csv, tmp_path / "from_csv.rrd")
    vehicle = read_entity(path, "/world/vehicle")
    assert len(vehicle["Transform3D:translation"]) == len(from_csv)
    # float32 storage, as above.
    np.testing.assert_allclose(_rows(vehicle["Transform3D:translation"]), from_csv.positions(),
                               rtol=1e-6, atol=1e-6)


def test_write_rrd_takes_a_dict_and_leaves_no_file_when_it_fails(tmp_path, case4, monkeypatch):
    as_dict = {"time": case4.time, **case4.values}
    assert rerun_export.write_rrd(as_dict, tmp_path / "dict.rrd").stat().st_size > 0

    target = tmp_path / "broken.rrd"

    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rerun_export.rr.Scalars, "columns", fail)
    with pytest.raises(RuntimeError, match="disk full"):
        rerun_export.write_rrd(case4, target)
    assert not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dict.rrd"]  # no temporary left


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# The rerun server writes what it receives without the footer an SDK file gets.
@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_streams_to_a_rerun_server_the_user_started_on_loopback(tmp_path, case4):
    rerun = shutil.which("rerun")
    if rerun is None:
        pytest.skip("the rerun command (rerun-sdk) is not on PATH")
    port = _free_port()
    saved = tmp_path / "received.rrd"
    server = subprocess.Popen(
        [rerun, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    with reaped(server):
        deadline = time.monotonic() + 120  # a bound on the start, not a wait: load 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    pytest.fail("the rerun server did not start")
                time.sleep(0.1)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        rerun_export.send_run(case4, url, parameters=PARAMS)  # flushes and disconnects
        live = rerun_export.LiveRerun(url, PARAMS)
        live.log_sample(case4.sample(10))
        live.close()
        # Ctrl-C makes the server finish its file; then the file holds both recordings.
        interrupt(server, timeout=15)
        received = [read_entity(saved, "/world/vehicle", store=store)
                    for store in RrdReader(saved).recordings()]
        counts = sorted(len(v.get("Transform3D:translation", [])) for v in received)
        assert counts == [1, len(case4)]  # the live sample, the whole run
        whole = next(v for v in received if len(v["Transform3D:translation"]) == len(case4))
        np.testing.assert_allclose(_rows(whole["Transform3D:translation"]), case4.positions(),
                                   rtol=1e-6, atol=1e-6)


def test_quadfmu_simulate_rrd_matches_its_csv(tmp_path):
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    csv_path, rrd_path = tmp_path / "run.csv", tmp_path / "r.rrd"
    done = subprocess.run(
        [sys.executable, "-m", "quadfmu", "simulate", "--case", "4", "--output", str(csv_path),
         "--rrd", str(rrd_path)],
        cwd=repo, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    run = read_csv(csv_path)
    vehicle = read_entity(rrd_path, "/world/vehicle")
    assert len(vehicle["Transform3D:translation"]) == len(run)
    # float32 in the recording against the CSV's doubles.
    np.testing.assert_allclose(_rows(vehicle["Transform3D:translation"]), run.positions(),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(_rows(vehicle["Transform3D:quaternion"]),
                               wxyz_to_xyzw(run.quaternions()), rtol=1e-6, atol=1e-6)


# ---- blueprints, comparisons and sweeps -----------------------------------------------------


def blueprint_of(path) -> dict[str, dict]:
    """The recording's blueprint, read back: entity path -> its columns' first rows."""
    (store,) = RrdReader(path).blueprints()
    out: dict[str, dict] = {}
    for chunk in RrdReader(path).stream(store=store):
        batch = chunk.to_record_batch()
        row = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            values = batch.column(name).to_pylist()
            if values and values[-1] is not None:
                row[name] = values[-1]
    return out


def views_of(blueprint: dict[str, dict]) -> list[tuple[str, str, str, list[str]]]:
    """(class, name, origin, contents) of every view."""
    views = []
    for path, row in blueprint.items():
        if path.startswith("/view/") and "ViewBlueprint:class_identifier" in row:
            contents = blueprint.get(f"{path}/ViewContents", {}).get("ViewContents:query", [])
            views.append((row["ViewBlueprint:class_identifier"][0],
                          row["ViewBlueprint:display_name"][0],
                          row["ViewBlueprint:space_origin"][0], contents))
    return views


def test_every_recording_carries_the_blueprint_with_its_views(tmp_path, case4):
    path = rerun_export.write_rrd(case4, tmp_path / "case4.rrd")
    blueprint = blueprint_of(path)
    views = views_of(blueprint)
    assert [v[:3] for v in views if v[0] == "3D"] == [("3D", "3D", "world")]
    series = {v[1]: (v[2], v[3]) for v in views if v[0] == "TimeSeries"}
    # φ θ ψ together, n1..n4 together; U1 apart from the N·m torques.
    assert series["attitude φ θ ψ"] == ("timeseries/attitude",
                                       ["$origin/phi/**", "$origin/theta/**", "$origin/psi/**"])
    assert series["rotor speeds n1..n4"][1] == [f"$origin/n{i}/**" for i in (1, 2, 3, 4)]
    assert set(series) == {"attitude φ θ ψ", "position X Y Z", "rotor speeds n1..n4",
                           "U1 [N]", "U2 U3 U4 [N·m]"}
    assert blueprint["/time_panel"]["TimePanelBlueprint:timeline"] == ["sim_time"]
    # The 3D view is the large one: three fifths of the width beside the series column.
    (root,) = [row for p, row in blueprint.items() if p.startswith("/container/")
               and "ContainerBlueprint:col_shares" in row]
    assert root["ContainerBlueprint:col_shares"] == [3.0, 2.0]
    # Its camera looks at the middle of the run's path (float32 in the blueprint).
    (eye,) = [row for p, row in blueprint.items() if p.endswith("/EyeControls3D")]
    positions = case4.positions()
    centre = (positions.min(axis=0) + positions.max(axis=0)) / 2
    np.testing.assert_allclose(eye["EyeControls3D:look_target"][0], centre, atol=1e-6)
    # ... from above (Z up), at least eight arm lengths away: the vehicle and its trail fit.
    offset = np.asarray(eye["EyeControls3D:position"][0]) - centre
    assert offset[2] > 0 and np.linalg.norm(offset) > 8 * PARAMS["l"]


def test_a_comparison_records_one_vehicle_per_run_and_overlays_their_series(tmp_path, case4,
                                                                          fmu_path):
    case2 = simulate_run(CASES[2], fmu=fmu_path, label="case 2")
    path = rerun_export.write_runs_rrd([case4, case2], tmp_path / "compare.rrd")
    streams = sorted(e for e in {c.entity_path for c in RrdReader(path).stream()}
                     if e.endswith("/vehicle") and read_entity(path, e))
    assert streams == ["/world/case_2/vehicle", "/world/case_4/vehicle"]
    for run, slug in ((case4, "case_4"), (case2, "case_2")):
        vehicle = read_entity(path, f"/world/{slug}/vehicle")
        # float32 storage, as above.
        np.testing.assert_allclose(_rows(vehicle["Transform3D:translation"]), run.positions(),
                                   rtol=1e-6, atol=1e-6)
        roll = _rows(read_entity(path, f"/timeseries/attitude/phi/{slug}")["Scalars:scalars"])
        np.testing.assert_allclose(roll.ravel(), np.degrees(run["phi"]), rtol=1e-12, atol=1e-15)
    # Case 2 rolls and case 4 does not: the two series are the two runs, not one twice.
    assert np.degrees(case2["phi"][-1]) > 20 and abs(case4["phi"][-1]) < 1e-9
    views = views_of(blueprint_of(path))
    assert ("TimeSeries", "attitude φ θ ψ", "timeseries/attitude") in [v[:3] for v in views]


def test_a_sweep_recording_has_one_transform_stream_per_kept_trajectory(tmp_path, sweep_of_50):
    from quadfmu.sweep import read_summary, read_trajectories
    from quadfmu.viewer.sweep_view import colour_map, load_fan

    fan = load_fan(sweep_of_50)
    path = rerun_export.write_fan_rrd(fan, tmp_path / "fan.rrd")
    table = read_trajectories(sweep_of_50)
    streams = {c.entity_path for c in RrdReader(path).stream()
               if c.entity_path.startswith("/world/sweep/run_") and not c.is_static}
    assert len(streams) == 50
    for run in (0, 17, 49):
        kept = table[table["run"] == run][["X", "Y", "Z"]].to_numpy()
        assert len(kept) == 3.0 / 0.01 / 5 + 1  # every 5th point of 3 s at 0.01 s
        moved = _rows(read_entity(path, f"/world/sweep/run_{run}")["Transform3D:translation"])
        np.testing.assert_allclose(moved, kept, rtol=1e-6, atol=1e-6)  # float32 storage
    # Coloured by the initial yaw: the lowest run has the colour map's low end, the highest
    # its high end.
    yaws = read_summary(sweep_of_50).set_index("run")["psi0"]
    for run, end in ((yaws.idxmin(), 0.0), (yaws.idxmax(), 1.0)):
        dot = read_entity(path, f"/world/sweep/run_{run}", static=True)
        packed = int(dot["Points3D:colors"][0][0])
        rgb = [(packed >> s) & 0xFF for s in (24, 16, 8)]
        assert rgb == colour_map(end).tolist()
    views = views_of(blueprint_of(path))
    assert ("TextDocument", "colour bar", "colour_bar") in [v[:3] for v in views]


def test_a_run_on_throttles_records_the_motors_and_battery_and_a_paper_run_does_not(
        tmp_path, case4):
    import quadfmu

    run = quadfmu.simulate(throttle=[0.3, 0.4, 0.35, 0.45], parameter_set="f450",
                           stop_time=0.5, initial={"Z": 5.0})
    path = rerun_export.write_rrd(run, tmp_path / "battery.rrd")
    for entity, name in (("/timeseries/battery/V_batt", "V_batt"),
                         ("/timeseries/battery/I_batt", "I_batt"),
                         ("/timeseries/charge/SoC", "SoC"),
                         ("/timeseries/charge/P_batt", "P_batt"),
                         ("/timeseries/currents/i3", "i3"),
                         ("/timeseries/throttle/throttle4", "throttle4")):
        values = _rows(read_entity(path, entity)["Scalars:scalars"]).ravel()
        np.testing.assert_allclose(values, run[name], rtol=1e-12, atol=0)  # float64 throughout
    # A run on rotor speeds carries the battery outputs too (a pack at rest), but records
    # no battery series: they would be flat lines.
    paper = rerun_export.write_rrd(case4, tmp_path / "paper.rrd")
    assert not read_entity(paper, "/timeseries/battery/V_batt")
    assert read_entity(paper, "/timeseries/controls/U4")


def test_quadfmu_sweep_rrd_records_one_stream_per_run(tmp_path, capsys):
    from quadfmu import cli

    # In process (the CLI's own main), not a subprocess: the imports would cost seconds.
    out, rrd = tmp_path / "sweep", tmp_path / "fan.rrd"
    assert cli.main(["sweep", "--vary", "m=5%", "--samples", "3", "--case", "2",
                     "--stop-time", "0.5", "--trajectories", "--out", str(out),
                     "--rrd", str(rrd), "--no-progress"]) == 0
    streams = {c.entity_path for c in RrdReader(rrd).stream()
               if c.entity_path.startswith("/world/sweep/run_") and not c.is_static}
    assert streams == {f"/world/sweep/run_{r}" for r in range(3)}
    # Without kept trajectories there is nothing to draw: said before the sweep flies.
    assert cli.main(["sweep", "--vary", "m=5%", "--samples", "3", "--out",
                     str(tmp_path / "other"), "--rrd", str(tmp_path / "x.rrd")]) == 2
    assert "--trajectories" in capsys.readouterr().err
    assert not (tmp_path / "other").exists() and not (tmp_path / "x.rrd").exists()
