"""One reader of the project's own CSV (quadfmu.result.read_table) behind both of its entry
points, quadfmu.read_csv and the viewer's viewer.trajectory.read_csv: the same awkward
files read the same way, or are refused with the same words. Before issue 22 the two had
different rules: comments and units in the header read in the viewer only, a byte-order
mark and a repeated column name only in quadfmu, 'time' anywhere in the viewer, and the
viewer counted lines without its skipped ones."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import quadfmu
from quadfmu.errors import ResultFileError, TrajectoryError

pytest.importorskip("viser", reason="the viewer is the 'viewer' extra")
from quadfmu.viewer.trajectory import read_csv as viewer_read_csv  # noqa: E402

POSE = '"time","X","Y","Z","phi","theta","psi"'


def both(path):
    return quadfmu.read_csv(path), viewer_read_csv(path)


# (id, file text, column -> values both entry points read)
READABLE = [
    ("plain", f"{POSE}\n0,1,2,3,0,0,0\n0.5,1.5,2,3,0,0,0.25\n",
     {"X": [1.0, 1.5], "psi": [0.0, 0.25]}),
    ("comments", f"# a run, by hand\n{POSE}\n# between rows\n0,1,2,3,0,0,0\n"
                 "  # indented\n0.5,1.5,2,3,0,0,0\n", {"X": [1.0, 1.5]}),
    ("blank-lines", f"\n{POSE}\n\n0,1,2,3,0,0,0\n   \n0.5,1.5,2,3,0,0,0\n\n",
     {"X": [1.0, 1.5]}),
    ("byte-order-mark", f"\ufeff{POSE}\n0,1,2,3,0,0,0\n0.5,1.5,2,3,0,0,0\n",
     {"X": [1.0, 1.5]}),
    ("unquoted-spaced-header", "time, X ,Y, \"Z\" ,phi,theta,psi\n0,1,2,3,0,0,0\n"
                               "0.5, 1.5 ,2,3,0,0,0\n", {"X": [1.0, 1.5], "Z": [3.0, 3.0]}),
    ("crlf", f"{POSE}\r\n0,1,2,3,0,0,0\r\n0.5,1.5,2,3,0,0,0\r\n", {"X": [1.0, 1.5]}),
]


@pytest.mark.parametrize(("text", "expected"), [r[1:] for r in READABLE],
                         ids=[r[0] for r in READABLE])
def test_awkward_files_read_the_same_through_both(tmp_path, text, expected):
    path = tmp_path / "run.csv"
    path.write_bytes(text.encode("utf-8"))
    result, trajectory = both(path)
    np.testing.assert_array_equal(result.time, trajectory.time)
    assert list(result.values) == list(trajectory.values)[:len(result.values)]
    for name, values in expected.items():
        assert result[name].tolist() == values == trajectory[name].tolist(), name


def test_a_unit_in_the_header_is_read_as_a_unit_by_both(tmp_path):
    path = tmp_path / "deg.csv"
    path.write_text('"time","X","Y","Z","phi [deg]","theta","psi"\n0,0,0,0,90,0,0\n'
                    "1,0,0,0,45,0,0\n")
    result, trajectory = both(path)
    # The Result keeps the numbers as written, in the unit the header names ...
    assert result["phi"].tolist() == [90.0, 45.0] and result.units["phi"] == "deg"
    # ... the viewer draws radians. One multiplication by pi/180: an ulp or so.
    np.testing.assert_allclose(trajectory["phi"], [math.pi / 2, math.pi / 4], rtol=1e-15)


# (id, file text, the message both give)
REFUSED = [
    ("time-not-first", '"X","time","Y","Z","phi","theta","psi"\n1,0,0,0,0,0,0\n',
     "{path}, line 1: the first column must be 'time', not 'X'"),
    ("repeated-name", '"time","X","X","Y","Z","phi","theta","psi"\n0,1,2,0,0,0,0,0\n',
     "{path}, line 1, column 3: the column name 'X' appears twice"),
    ("empty-name", '"time","","Y"\n0,1,2\n', "{path}, line 1, column 2: empty column name"),
    # The line in the file, counting the comment and the blank line the reader skips.
    ("bad-number", f"# comment\n{POSE}\n\n0,0,0,0,0,0,0\n0.1,0,zero,0,0,0,0\n",
     "{path}, line 5, column 3 (Y): 'zero' is not a number"),
    ("ragged-row", f"{POSE}\n0,0,0,0,0,0,0\n# x\n0.1,0,0,0\n",
     "{path}, line 4: 4 values, but the header has 7 columns"),
    ("header-only", f"{POSE}\n# nothing flew\n",
     "{path}, line 1: no data rows after the header"),
    ("empty", "# only a comment\n\n",
     "{path}: the file is empty; it needs a header row and data rows"),
    ("not-utf8", b'"time","X"\n0,\xff\n', None),
]


@pytest.mark.parametrize(("text", "message"), [r[1:] for r in REFUSED],
                         ids=[r[0] for r in REFUSED])
def test_awkward_files_are_refused_alike_by_both(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    with pytest.raises(ResultFileError) as from_result:
        quadfmu.read_csv(path)
    with pytest.raises(TrajectoryError) as from_viewer:
        viewer_read_csv(path)
    assert str(from_result.value) == str(from_viewer.value)
    if message is None:
        assert str(from_result.value).startswith(f"{path}: not a UTF-8 text file")
    else:
        assert str(from_result.value) == message.format(path=path)


def test_metadata_that_is_not_quadfmus_is_refused_by_both(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text(f"{POSE}\n0,0,0,0,0,0,0\n")
    (tmp_path / "run.csv.json").write_text(json.dumps({"parameters": {"m": 2.0}}))
    with pytest.raises(ResultFileError, match="not quadfmu result metadata"):
        quadfmu.read_csv(path)
    with pytest.raises(TrajectoryError, match="not quadfmu result metadata"):
        viewer_read_csv(path)


def test_a_nan_reads_as_a_number_but_the_viewer_will_not_draw_it(tmp_path):
    path = tmp_path / "nan.csv"
    path.write_text(f"{POSE}\n\n0,0,0,0,0,0,0\n0.1,nan,0,0,0,0,0\n")
    assert math.isnan(quadfmu.read_csv(path)["X"][1])  # a failed run's row is data
    with pytest.raises(TrajectoryError,
                       match=r"nan.csv, line 4, column 2 \(X\): not a finite number: 'nan'"):
        viewer_read_csv(path)


def test_a_written_result_reads_back_bit_for_bit_through_both(tmp_path):
    time = np.linspace(0.0, 0.3, 4)
    values = {n: np.sin(time + k) / 3 for k, n in enumerate(("X", "Y", "Z", "phi", "theta",
                                                             "psi"))}
    written = quadfmu.Result(time, values, units={n: "m" for n in values},
                             parameters={"m": 1.25})
    path = written.to_csv(tmp_path / "run.csv")
    result, trajectory = both(path)
    for name in values:
        assert result[name].tobytes() == values[name].tobytes() == trajectory[name].tobytes()
    assert result.parameters == {"m": 1.25} and trajectory.parameters["m"] == 1.25
