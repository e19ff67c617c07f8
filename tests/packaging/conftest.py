"""The Quadcopter FMU built for every platform (zig), once for each module that asks: FMI 2.0
(test_fmu_platforms.py) and FMI 3.0 (test_fmi3_platforms.py)."""

from __future__ import annotations

import pytest
from platforms import all_platforms_fmu


@pytest.fixture(scope="module")
def all_fmu(tmp_path_factory):
    return all_platforms_fmu(tmp_path_factory.mktemp("all"), "2.0")


@pytest.fixture(scope="module")
def all_fmu3(tmp_path_factory):
    return all_platforms_fmu(tmp_path_factory.mktemp("all3"), "3.0")
