"""Every artefact for one platform into one folder, and its manifest: what
``python build_fmu.py`` makes in dist/ and the wheel's build (setup.py) in the package."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadfmu_build.batch import batch_library_for
from quadfmu_build.files import atomic_write
from quadfmu_build.fmus import build
from quadfmu_build.platforms import SUFFIXES, parse_platforms, platform_dir
from quadfmu_build.tables import fmi_versions, load_spec, model_tables, write_table

# Where each FMI version's FMU goes in a build's folder (dist/, the wheel's package folder).
FMI_FOLDERS = {"2.0": "", "3.0": "fmi3/"}
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Artefact:
    """One file a build makes: its path in the build's folder ("/"-separated), what it is
    ("fmu", "batch library", "table", or "ssp" for a system a caller adds), the model it
    belongs to (its model identifier; "" for the batch library), its FMI version ("" but for
    an FMU), and how it is made."""

    path: str
    kind: str
    model: str
    fmi_version: str
    make: Callable[[Path], Path]

    def describe(self) -> dict[str, str]:
        return {"path": self.path, "kind": self.kind, "model": self.model,
                "fmi_version": self.fmi_version}


# A system over the FMUs that the caller adds to a build (quadfmu.system.ssp_artefacts: the
# build writes no SSP, which needs quadfmu): its file name, model name, and how it is made
# from the path it goes to (the FMUs beside it).
System = tuple[str, str, Callable[[Path], Path]]


def artefacts(platforms: str = "host", *, cc: str | None = None,
              extra_cflags: list[str] | None = None, batch: bool = True,
              systems: Sequence[System] = ()) -> list[Artefact]:
    """Every file a build makes, in the order they are made: each model table's FMU in each
    of its FMI versions, with binaries for ``platforms`` (parse_platforms: "host", this
    machine with its C compiler, or a wheel platform of WHEEL_PLATFORMS with zig, ...); each
    table's rows with every start value resolved, as JSON (an installed package has no
    fmu_src/ to read them from); the ``systems`` given (SSPs over the FMUs); the batch
    library, for the one platform named, or for this machine with its compiler when several
    are."""
    chosen = parse_platforms(platforms)
    flags = extra_cflags or []
    out: list[Artefact] = []
    for table in model_tables():
        model = load_spec(table)["model"]
        name = model["model_identifier"]
        for version in fmi_versions(model):
            out.append(Artefact(
                f"{FMI_FOLDERS[version]}{name}.fmu", "fmu", name, version,
                lambda path, table=table, version=version: build(
                    path, cc=cc, extra_cflags=flags, platforms=platforms,
                    fmi_version=version, model_toml=table)))
        out.append(Artefact(f"tables/{name}.json", "table", name, "",
                            lambda path, table=table: write_table(table, path)))
    out += [Artefact(path, "ssp", name, "", make) for path, name, make in systems]
    if batch:
        ((binaries_dir, how),) = chosen.items() if len(chosen) == 1 else [(platform_dir(),
                                                                            "host")]
        out.append(Artefact(
            "libquadbatch" + SUFFIXES[binaries_dir], "batch library", "", "",
            lambda path: batch_library_for(how, path, cc=cc, extra_cflags=flags)))
    return out


def build_all(out_dir: Path | str, platforms: str = "host", *, cc: str | None = None,
              extra_cflags: list[str] | None = None, batch: bool = True,
              systems: Sequence[System] = (), quiet: bool = True) -> list[Path]:
    """Builds every artefact (see artefacts) into ``out_dir``, and a manifest.json that
    lists them, and returns their paths: ``python build_fmu.py`` into dist/, the wheel's
    build (setup.py) for one wheel platform into the package."""
    out_dir = Path(out_dir)
    made = []
    chosen = artefacts(platforms, cc=cc, extra_cflags=extra_cflags, batch=batch,
                       systems=systems)
    for item in chosen:
        target = out_dir / item.path
        target.parent.mkdir(parents=True, exist_ok=True)
        made.append(item.make(target))
        if not quiet:
            print(f"wrote {target}")
    manifest = {"platforms": platforms, "artefacts": [a.describe() for a in chosen]}
    text = json.dumps(manifest, indent=1) + "\n"
    made.append(atomic_write(out_dir / MANIFEST,
                             lambda tmp: tmp.write_text(text, encoding="utf-8")))
    return made
