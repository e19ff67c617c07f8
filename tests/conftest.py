"""Shared fixtures: one FMU built from the current sources for the whole session."""

from __future__ import annotations

import pytest

from quadfmu.fmu import ensure_fmu


@pytest.fixture(scope="session")
def fmu_path():
    """dist/Quadcopter.fmu, rebuilt first if it is missing or older than its sources."""
    return ensure_fmu()
