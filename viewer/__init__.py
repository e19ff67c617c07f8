"""quadfmu.viewer: the quadcopter in the browser (viser) and in rerun recordings.

The folder viewer/ installs as the package quadfmu.viewer (pyproject.toml's package-dir);
its modules import each other relatively, so that name is set there alone.

- `quadfmu.viewer.cli`: `add_view_arguments` and `run_view` for `quadfmu view`;
  `python -m quadfmu.viewer`.
- `quadfmu.viewer.rerun_export.write_rrd`: a run as a .rrd recording (with its blueprint);
  `write_runs_rrd` runs compared, `write_fan_rrd` a sweep's fan.
- `quadfmu.viewer.trajectory`: the plain run (time + named arrays) everything here takes.
- `quadfmu.viewer.series`: the groups of curves plotted (viser charts, rerun views, the page).
- `quadfmu.viewer.plots`, `.sweep_view`, `.export_page`: charts, sweep fans, the exported
  page's overlay. docs/viewer.md is the guide.

viser and rerun-sdk come with the `viewer` extra: `pip install -e .[viewer]`.
"""
