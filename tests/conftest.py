"""Shared fixtures: one FMU built from the current sources for the whole session."""

from __future__ import annotations

import pytest

from quadfmu.fmu import ensure_fmu


def pytest_sessionstart(session):
    """Build the FMU and the batch library once, before any test, so that no test (a CLI
    run in a subprocess, say) sees a build happen in the middle of it."""
    from quadfmu.batch import ensure_library

    ensure_fmu()
    ensure_library()


@pytest.fixture(scope="session")
def fmu_path():
    """dist/Quadcopter.fmu, rebuilt first if it is missing or older than its sources."""
    return ensure_fmu()
