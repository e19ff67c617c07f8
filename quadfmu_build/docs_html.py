"""documentation/index.html of an FMU: its variables as a table, its notes, the conventions."""

from __future__ import annotations

import html

from quadfmu_build.paths import CONVENTIONS
from quadfmu_build.tables import number_text

FMI3_DOCUMENTATION = """<h2>FMI 3.0</h2>
<p>Model Exchange and co-simulation from the same C core and variable table as the FMI 2.0
FMU, with the same variables, value references, start values and refusals. The independent
variable <code>time</code> has value reference 0.</p>
<ul>
<li><b>providesIntermediateUpdate</b>: inside <code>fmi3DoStep</code> the FMU integrates with
equal RK4 sub-steps no longer than <code>internal_step</code>. After each one it calls the
importer's intermediate-update callback with that sub-step's end time t0 + k H / n, and while
the callback runs the outputs named in <code>requiredIntermediateVariables</code> can be read
with <code>fmi3GetFloat64</code>: a tool can record the flight inside a long communication
step. Inputs cannot be set there (they are held over the step).</li>
<li><b>canReturnEarlyAfterIntermediateUpdate</b>: with <code>earlyReturnAllowed</code>, the
callback may ask for an early return at <code>earlyReturnTime</code>. The step then ends at the
first sub-step end at or after that time (at once if it has passed); <code>fmi3DoStep</code>
returns <code>earlyReturn = true</code> and <code>lastSuccessfulTime</code>, which is the
FMU's time and the next step's <code>currentCommunicationPoint</code>. The FMU never returns
early on its own (mightReturnEarlyFromDoStep = false).</li>
<li>No structural parameters (so no configuration mode), clocks, event mode in
co-simulation, directional or adjoint derivatives: those calls return fmi3Error with a
message saying so.</li>
</ul>
"""


def render_documentation(spec: dict, fmi_version: str = "2.0") -> str:
    rows = []
    for v in spec["variable"]:
        rows.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(str(x))}</td>"
                for x in (
                    v["name"], v["vr"], v["causality"], v["variability"],
                    v.get("initial", ""), number_text(v["start"]) if "start" in v else "",
                    v.get("unit", ""), v["description"],
                )
            )
            + "</tr>"
        )
    conventions = CONVENTIONS.read_text(encoding="utf-8")
    title = f"{spec['model']['model_name']} FMU"
    notes = "".join(f"<h2>{html.escape(head)}</h2>\n<p>{html.escape(text)}</p>\n"
                    for head, text in spec["model"].get("notes", []))
    return (
        f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{title}</title>"
        "<style>body{font-family:sans-serif;max-width:70em;margin:auto}"
        "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}</style>"
        "</head><body>\n"
        f"<h1>{title}</h1>\n<p>{html.escape(spec['model']['description'])}</p>\n{notes}"
        "<h2>Variables</h2>\n<table><tr><th>name</th><th>vr</th><th>causality</th>"
        "<th>variability</th><th>initial</th><th>start</th><th>unit</th><th>description</th>"
        "</tr>\n" + "\n".join(rows) + "\n</table>\n"
        + (FMI3_DOCUMENTATION if fmi_version == "3.0" else "")
        + f"<h2>Conventions</h2>\n<pre>{html.escape(conventions)}</pre>\n</body></html>\n"
    )
