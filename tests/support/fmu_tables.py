"""A built FMU's model description read back against the table it was built from."""

from __future__ import annotations

import quadfmu_build


def assert_variables_are_its_table(md, table) -> dict:
    """`md`'s variables are the rows of the table at `table` (a path under fmu_src/), in its
    order, each with its value reference, causality, variability, type and unit; returns
    the table."""
    spec = quadfmu_build.load_spec(table)
    assert [v.name for v in md.modelVariables] == [row["name"] for row in spec["variable"]]
    for v, row in zip(md.modelVariables, spec["variable"], strict=True):
        assert (v.valueReference, v.causality, v.variability, v.type, v.unit) == \
            (row["vr"], row["causality"], row["variability"], row["type"], row.get("unit")), \
            v.name
    return spec
