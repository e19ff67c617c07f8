"""Shared fixtures: the FMUs built from the current sources once for the whole session."""

from __future__ import annotations

import pytest

from quadfmu.fmu import ensure_fmu, ensure_fmu3


def pytest_sessionstart(session):
    """Build the FMUs (FMI 2.0 and 3.0) and the batch library once, before any test, so that
    no test (a CLI run in a subprocess, say) sees a build happen in the middle of it."""
    from quadfmu.batch import ensure_library

    ensure_fmu()
    ensure_fmu3()
    ensure_library()


@pytest.fixture(scope="session")
def fmu_path():
    """dist/Quadcopter.fmu, rebuilt first if it is missing or older than its sources."""
    return ensure_fmu()


@pytest.fixture(scope="session")
def controller_fmu_path(tmp_path_factory):
    """QuadController.fmu built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("controller") / "QuadController.fmu"
    return fmu_build.build(out, model_toml=fmu_build.CONTROLLER_TOML)


@pytest.fixture(scope="session")
def controller_fmu3_path(tmp_path_factory):
    """QuadController.fmu for FMI 3.0, built from the current sources once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("controller3") / "QuadController.fmu"
    return fmu_build.build(out, model_toml=fmu_build.CONTROLLER_TOML, fmi_version="3.0")


@pytest.fixture(scope="session")
def hover_ssp_path(tmp_path_factory, fmu_path, controller_fmu_path):
    """QuadHover.ssp around the two FMUs, with X_ref = 1 m added to the take-off to 1 m."""
    from quadfmu import system

    out = tmp_path_factory.mktemp("ssp") / "QuadHover.ssp"
    params = {system.QUAD: {"formulation": 2}, system.CONTROLLER: {"X_ref": 1.0, "Z_ref": 1.0}}
    return system.write_hover_ssp(out, quadcopter_fmu=fmu_path,
                                  controller_fmu=controller_fmu_path, parameters=params)


@pytest.fixture(scope="session")
def fmu3_path():
    """dist/fmi3/Quadcopter.fmu, the FMI 3.0 FMU, rebuilt first if it is missing or stale."""
    return ensure_fmu3()


@pytest.fixture(scope="session")
def closed_loop_fmu_path(tmp_path_factory):
    """QuadClosedLoop.fmu built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("closed_loop") / "QuadClosedLoop.fmu"
    return fmu_build.build(out, model_toml=fmu_build.CLOSED_LOOP_TOML)


@pytest.fixture(scope="session")
def sweep_of_50(tmp_path_factory):
    """A sweep of 50 case-2 flights over 3 s with their trajectories kept (every 5th point),
    the initial yaw psi0 drawn from [-0.6, 0.6] rad: case 2 rolls toward -Y_B, so the paths
    fan out. Shared by the viewer's browser and rerun tests."""
    from quadfmu.sweep import SweepSpec, run_sweep

    out = tmp_path_factory.mktemp("sweep") / "yaw"
    spec = SweepSpec(vary=["psi0=-0.6:0.6"], samples=50, cases=[2], stop_time=3.0,
                     trajectories=True, trajectory_every=5)
    run_sweep(spec, out=out, progress=False)
    return out


@pytest.fixture(scope="session")
def estimator_fmu_path(tmp_path_factory):
    """QuadEstimator.fmu (FMI 2.0) built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("estimator") / "QuadEstimator.fmu"
    return fmu_build.build(out, model_toml=fmu_build.ESTIMATOR_TOML)


@pytest.fixture(scope="session")
def estimator_fmu3_path(tmp_path_factory):
    """QuadEstimator.fmu in FMI 3.0, built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("estimator3") / "QuadEstimator.fmu"
    return fmu_build.build(out, model_toml=fmu_build.ESTIMATOR_TOML, fmi_version="3.0")


@pytest.fixture(scope="session")
def sensors_fmu_path(tmp_path_factory):
    """QuadSensors.fmu (FMI 2.0) built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("sensors") / "QuadSensors.fmu"
    return fmu_build.build(out, model_toml=fmu_build.SENSORS_TOML)


@pytest.fixture(scope="session")
def sensors_fmu3_path(tmp_path_factory):
    """QuadSensors.fmu in FMI 3.0, built from the current sources, once per session."""
    import fmu_build

    out = tmp_path_factory.mktemp("sensors3") / "QuadSensors.fmu"
    return fmu_build.build(out, model_toml=fmu_build.SENSORS_TOML, fmi_version="3.0")
