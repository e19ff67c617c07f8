"""The quadcopter in the browser (viser) and in rerun recordings.

- `viewer.cli`: `add_view_arguments` and `run_view` for `quadfmu view`; `python -m viewer`.
- `viewer.rerun_export.write_rrd`: a run as a .rrd recording.
- `viewer.trajectory`: the plain run (time + named arrays) everything here takes.

viser and rerun-sdk come with the `viewer` extra: `pip install -e .[viewer]`.
"""
