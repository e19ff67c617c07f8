"""One FMU: its sources (the table's [model] names them), its GUID from their digest, the
rendered files, the binaries for each platform, zipped deterministically."""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path

from quadfmu_build.compilers import compile_library, find_compiler, fmi_headers_dir, zig_cc
from quadfmu_build.docs_html import render_documentation
from quadfmu_build.errors import BuildError
from quadfmu_build.files import atomic_write
from quadfmu_build.headers import (
    render_header,
    render_outputs_header,
    render_parameters_header,
    variables_header_name,
)
from quadfmu_build.paths import DEFAULT_OUTPUT, DEFAULT_OUTPUT_FMI3, FMU_SRC, MODEL_TOML, PAPER_SET
from quadfmu_build.platforms import SUFFIXES, binary_folders, library_suffix, parse_platforms
from quadfmu_build.png import render_icon_png
from quadfmu_build.tables import core_spec, find_source, fmu_sources, include_dirs, load_spec
from quadfmu_build.xml_fmi2 import render_model_description
from quadfmu_build.xml_fmi3 import render_build_description, render_model_description_fmi3

FMI_VERSIONS = ("2.0", "3.0")


def source_digest(spec_files: list[Path], sources: list[Path]) -> str:
    h = hashlib.sha256()
    for path in [*spec_files, *sources]:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def write_zip(staging: Path, target: Path) -> None:
    """Deterministic zip: sorted entries, fixed timestamps and permissions; written
    atomically, with the usual mode for the user's umask (quadfmu_build.files.atomic_write)."""
    target.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w") as zf:
            for path in sorted(p for p in staging.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(path.relative_to(staging).as_posix(),
                                       date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3
                mode = 0o755 if path.suffix in SUFFIXES.values() else 0o644
                info.external_attr = (0o100000 | mode) << 16
                zf.writestr(info, path.read_bytes(), compresslevel=9)

    atomic_write(target, write)


def build(output: Path | str | None = None, *, cc: str | None = None,
          extra_cflags: list[str] | None = None, platforms: str = "host",
          fmi_version: str = "2.0", quiet: bool = True,
          model_toml: Path = MODEL_TOML) -> Path:
    """Builds the FMU of the table ``model_toml`` (the quadcopter's, or CONTROLLER_TOML) in
    ``fmi_version`` ("2.0" or "3.0") for ``platforms`` (see parse_platforms) and returns its
    path (default: dist/Quadcopter.fmu for FMI 2.0, dist/fmi3/Quadcopter.fmu for FMI 3.0)."""
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"fmi_version = {fmi_version!r}: choose from {', '.join(FMI_VERSIONS)}")
    fmi3 = fmi_version == "3.0"
    output = Path(output) if output is not None else (DEFAULT_OUTPUT_FMI3 if fmi3
                                                       else DEFAULT_OUTPUT)
    chosen = parse_platforms(platforms)
    compiler = find_compiler(cc) if "host" in chosen.values() else None
    if any(how != "host" for how in chosen.values()):
        zig_cc()  # fail early and clearly if zig is missing
    fmi_headers_dir()  # fail early and clearly if fmpy is missing
    spec = load_spec(model_toml)
    model = spec["model"]
    c_files = fmu_sources(model, fmi_version)
    dirs = include_dirs(model_toml, model)
    sources = []
    for name in c_files:
        path = find_source(name, dirs)
        if path is None:
            raise BuildError(f"{model_toml}: source {name!r} is in none of "
                             + ", ".join(str(d.relative_to(FMU_SRC.parent)) for d in dirs))
        sources.append(path)
    # The model's binding to the glue (its fmu_model.h, found first in its own folder) and the
    # headers its table names; the generated ones are written below.
    headers = [path for name in dict.fromkeys(["fmu_model.h", *model["headers"]])
               if (path := find_source(name, dirs)) is not None]
    # The quadcopter's table too: the core's generated headers come from it.
    digest = source_digest(list(dict.fromkeys([model_toml, MODEL_TOML, PAPER_SET])),
                           sources + headers)
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"

    with tempfile.TemporaryDirectory(prefix="quadfmu-build-") as tmp:
        staging = Path(tmp) / "fmu"
        src_out = staging / "sources"
        src_out.mkdir(parents=True)
        for path in sources + headers:
            shutil.copyfile(path, src_out / path.name)
        (src_out / variables_header_name(spec)).write_text(
            render_header(spec, guid), encoding="utf-8")
        for name, render in (("quad_parameters.h", render_parameters_header),
                             ("quad_outputs.h", render_outputs_header)):
            if name in model["headers"]:
                (src_out / name).write_text(render(core_spec(spec)), encoding="utf-8")
        description = (render_model_description_fmi3 if fmi3 else render_model_description)(
            spec, guid)
        (staging / "modelDescription.xml").write_text(description, encoding="utf-8")
        doc = staging / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(render_documentation(spec, fmi_version),
                                        encoding="utf-8")
        if fmi3:
            (src_out / "buildDescription.xml").write_text(
                render_build_description(spec, c_files), encoding="utf-8")
            (staging / "terminalsAndIcons").mkdir()
            (staging / "terminalsAndIcons" / "icon.png").write_bytes(render_icon_png())
        for folder, how in binary_folders(chosen, fmi_version):
            bin_dir = staging / "binaries" / folder
            bin_dir.mkdir(parents=True)
            target = bin_dir / (model["model_identifier"] + library_suffix(folder))
            compile_library(compiler if how == "host" else how, src_out, c_files, target,
                            extra_cflags or [])
            if not quiet:
                print(f"built binaries/{folder}/{target.name} "
                      f"({how if how == 'host' else 'zig ' + ', '.join(how)})")
        write_zip(staging, output)
    if not quiet:
        print(f"wrote {output} (FMI {fmi_version}, {'instantiationToken' if fmi3 else 'GUID'} "
              f"{guid})")
    return output
