"""Where the FMUs and the batch library live, and building them on demand.

An installed wheel carries them inside the package, in quadfmu/_artefacts/ (found through
importlib.resources), with a manifest.json that lists them: the wheel's build (setup.py)
made them with the build package quadfmu_build, and nothing is built at run time. A source
checkout (pip install -e .) has no such folder: there ``quadfmu_build`` at the repository's top
level (imported with the checkout on sys.path) builds them into dist/, and the package
rebuilds one when it is missing or older than any of its sources, so a user who edits the C
code or the variable table never runs a stale binary.
"""

from __future__ import annotations

import importlib
import importlib.resources
import json
import os
import shutil
import sys
import zipfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree

from quadfmu.errors import ArtefactNotFoundError, FMUBuildError, FMUFileError

REPO_ROOT = Path(__file__).resolve().parents[2]  # quadfmu/fmu/__init__.py -> the checkout
FMU_SRC = REPO_ROOT / "fmu_src"
BUILD_SCRIPT = REPO_ROOT / "build_fmu.py"
BUILD_PACKAGE = REPO_ROOT / "quadfmu_build"
PAPER_SET = Path(__file__).resolve().parents[1] / "parameter_sets" / "paper.toml"
DIST = REPO_ROOT / "dist"
DEFAULT_FMU = DIST / "Quadcopter.fmu"
# The folder inside the package a wheel's build fills (setup.py's ARTEFACTS), and its list.
ARTEFACTS = "_artefacts"
MANIFEST = "manifest.json"
DEFAULT_MODEL = "Quadcopter"
# The FMI 3.0 FMU of the same model (same model identifier, so in a folder of its own).
DEFAULT_FMU3 = DIST / "fmi3" / "Quadcopter.fmu"


def source_files() -> list[Path]:
    """Every file the FMU is built from: fmu_src/, the build's code, the paper's set and the
    conventions every FMU's documentation carries."""
    files = sorted(p for p in FMU_SRC.rglob("*") if p.is_file())
    return [*files, BUILD_SCRIPT, *sorted(BUILD_PACKAGE.glob("*.py")), PAPER_SET,
            REPO_ROOT / "docs" / "conventions.md"]


def is_stale(fmu: Path) -> bool:
    if not fmu.is_file():
        return True
    built = fmu.stat().st_mtime
    return any(p.stat().st_mtime > built for p in source_files() if p.exists())


@lru_cache(maxsize=1)
def _build_module():
    """The build package quadfmu_build of this checkout, imported by its name with the checkout
    on sys.path (as setup.py and the tests import it: one module, one BuildError)."""
    if not (BUILD_PACKAGE / "__init__.py").is_file():
        raise FMUBuildError(
            f"{BUILD_PACKAGE} not found: quadfmu builds its FMU from a source checkout "
            "(pip install -e .)"
        )
    if str(REPO_ROOT) not in sys.path:
        sys.path.append(str(REPO_ROOT))
    return importlib.import_module("quadfmu_build")



def build(output: Path | str = DEFAULT_FMU, **kwargs) -> Path:
    """Builds the FMU (see quadfmu_build.build) and returns its path."""
    module = _build_module()
    try:
        return module.build(output, **kwargs)
    except module.BuildError as exc:
        raise FMUBuildError(str(exc)) from None


def build_all(out_dir: Path | str, **kwargs) -> list[Path]:
    """Builds every artefact for this machine into out_dir (see quadfmu_build.build_all; the
    caller passes the SSPs to write beside the FMUs as systems=quadfmu.system.ssp_artefacts(),
    since this module is below quadfmu.system)."""
    module = _build_module()
    try:
        return module.build_all(out_dir, "host", **kwargs)
    except module.BuildError as exc:
        raise FMUBuildError(str(exc)) from None


def build_batch_library(output: Path | str | None = None, **kwargs) -> Path:
    """Builds the batch library (see quadfmu_build.build_batch_library; default:
    default_batch_library()) and returns its path."""
    module = _build_module()
    try:
        return module.build_batch_library(output, **kwargs)
    except module.BuildError as exc:
        raise FMUBuildError(str(exc)) from None


# ---- what there is: the installed package's artefacts, or the checkout's --------------------


def installed_dir() -> Path | None:
    """quadfmu/_artefacts/ of an installed wheel, None in a source checkout. A wheel is
    installed as plain files, so the folder has a path that fmpy and ctypes can open."""
    folder = importlib.resources.files("quadfmu") / ARTEFACTS
    if not (folder / MANIFEST).is_file():
        return None
    return Path(str(folder))


@lru_cache(maxsize=1)
def _installed_manifest() -> dict | None:
    folder = installed_dir()
    if folder is None:
        return None
    return json.loads((folder / MANIFEST).read_text(encoding="utf-8"))


def artefact_list() -> list[dict[str, str]]:
    """What there is, each as {"path", "kind", "model", "fmi_version"}: the installed
    manifest's entries, or in a checkout what the build makes for this machine (the FMUs,
    tables and batch library; the SSPs over them are quadfmu.system's)."""
    manifest = _installed_manifest()
    if manifest is not None:
        return manifest["artefacts"]
    return _checkout_artefacts(_table_stamps())


def _table_stamps() -> tuple:
    """What a checkout's artefact list is derived from, by name and modification time: the
    variable tables and the build's code. Reading the tables takes ~60 ms, which every batch run
    paid before its flight; this lets the list be kept while they are unchanged."""
    files = [BUILD_SCRIPT, *sorted(BUILD_PACKAGE.glob("*.py")), *sorted(FMU_SRC.rglob("*.toml"))]
    return tuple((str(p), p.stat().st_mtime_ns) for p in files if p.exists())


@lru_cache(maxsize=1)
def _checkout_artefacts(stamps: tuple) -> list[dict[str, str]]:
    return [item.describe() for item in _build_module().artefacts("host")]


def fmu_versions() -> dict[str, list[str]]:
    """Model identifier -> the FMI versions there is an FMU of it in."""
    out: dict[str, list[str]] = {}
    for entry in artefact_list():
        if entry["kind"] == "fmu":
            out.setdefault(entry["model"], []).append(entry["fmi_version"])
    return out


def _artefact(kind: str, model: str, fmi_version: str,
              progress: Callable[[str], object] | None) -> Path:
    """The path of one artefact: inside the installed package, or in the checkout's dist/,
    built first if it is missing, older than its sources or (an FMU) damaged."""
    entries = [e for e in artefact_list()
               if (e["kind"], e["model"], e["fmi_version"]) == (kind, model, fmi_version)]
    if not entries:
        there = "; ".join(f"{name} (FMI {', '.join(versions)})"
                          for name, versions in fmu_versions().items())
        what = f"no FMI {fmi_version} FMU of {model}" if kind == "fmu" else f"no {kind}"
        raise ArtefactNotFoundError(f"{what} here; there are: {there}")
    relative = entries[0]["path"]
    folder = installed_dir()
    if folder is not None:
        path = folder / relative
        damage = "missing" if not path.is_file() else (
            fmu_damage(path) if kind == "fmu" else None)
        if damage is not None:
            raise FMUFileError(f"{path}: {damage}; the installation is damaged: reinstall "
                               "quadfmu")
        return path
    path = DIST / relative
    reason = "missing or older than its sources" if is_stale(path) else (
        fmu_damage(path) if kind == "fmu" else None)
    if reason is not None:
        if progress is not None:
            progress(f"building {path} ({reason})")
        module = _build_module()
        (item,) = [a for a in module.artefacts("host") if a.path == relative]
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            item.make(path)
        except module.BuildError as exc:
            raise FMUBuildError(str(exc)) from None
    return path


def fmu_path(model: str = DEFAULT_MODEL, fmi_version: str = "2.0", *,
             progress: Callable[[str], object] | None = None) -> Path:
    """The FMU of ``model`` (its model identifier) in ``fmi_version`` ("2.0", "3.0"): the
    installed one, or the checkout's, built first when stale (``progress`` is told before)."""
    return _artefact("fmu", model, fmi_version, progress)


def batch_library(progress: Callable[[str], object] | None = None) -> Path:
    """The batch library: the installed one, or the checkout's, built first when stale."""
    return _artefact("batch library", "", "", progress)


def default_batch_library() -> Path:
    """Where the batch library is: inside the installed package, or the checkout's dist/
    (not built here; batch_library() builds it)."""
    (entry,) = [e for e in artefact_list() if e["kind"] == "batch library"]
    folder = installed_dir()
    return (folder if folder is not None else DIST) / entry["path"]


def copy_fmus(out_dir: Path | str) -> list[Path]:
    """Every installed FMU, and the SSP system over them, into out_dir under its path in the
    package (Quadcopter.fmu, fmi3/..., written atomically); FileNotFoundError in a checkout
    (build_all builds them)."""
    folder = installed_dir()
    if folder is None:
        raise FileNotFoundError("no installed FMUs: this is a source checkout")
    from quadfmu.files import atomic_write

    out = []
    for entry in artefact_list():
        if entry["kind"] in ("fmu", "ssp"):
            target = Path(out_dir) / entry["path"]
            target.parent.mkdir(parents=True, exist_ok=True)
            source = folder / entry["path"]
            out.append(atomic_write(target, lambda tmp, source=source:
                                    shutil.copyfile(source, tmp)))
    return out


def fmu_damage(path: Path | str) -> str | None:
    """What is wrong with the FMU file at path (None: a zip archive with a well-formed
    modelDescription.xml, which is all that can be told without loading it)."""
    return archive_damage(path, kind="FMU", description="modelDescription.xml")


def archive_damage(path: Path | str, *, kind: str, description: str) -> str | None:
    """What is wrong with a zip archive of `kind` (FMU, SSP) that must hold the XML file
    `description` at its root; None when nothing is, as far as can be told unopened."""
    try:
        with zipfile.ZipFile(path) as archive:
            broken = archive.testzip()
            if broken is not None:
                return f"damaged {kind}: its member {broken} fails its CRC check"
            try:
                xml = archive.read(description)
            except KeyError:
                return f"not an {kind}: the archive has no {description}"
    except zipfile.BadZipFile as exc:
        return f"not an {kind}, or a truncated one: not a readable zip archive ({exc})"
    except (OSError, EOFError, zipfile.LargeZipFile) as exc:
        return f"damaged {kind}: cannot read the archive ({exc})"
    try:
        ElementTree.fromstring(xml)
    except ElementTree.ParseError as exc:
        return f"damaged {kind}: {description} is not well-formed XML ({exc})"
    return None


def ensure_fmu(path: Path | str | None = None, *,
               progress: Callable[[str], object] | None = None) -> Path:
    """The path of a readable, up-to-date FMU: ``path`` as given (FileNotFoundError if it
    is missing, FMUFileError if it is damaged), else $QUADFMU_FMU, else the default one,
    built first if it is missing, older than its sources or damaged. ``progress`` is told
    (one line) before a build."""
    if path is None and os.environ.get("QUADFMU_FMU"):
        path = os.environ["QUADFMU_FMU"]
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"FMU not found: {path}")
        damage = fmu_damage(path)
        if damage is not None:
            raise FMUFileError(f"{path}: {damage}")
        return path
    return fmu_path(progress=progress)


def ensure_fmu3(*, progress: Callable[[str], object] | None = None) -> Path:
    """dist/fmi3/Quadcopter.fmu (or the installed one), the FMI 3.0 FMU, built first if it
    is missing, older than its sources or damaged."""
    return fmu_path(DEFAULT_MODEL, "3.0", progress=progress)


@lru_cache(maxsize=1)
def variable_table() -> dict:
    """The quadcopter's variable table (fmu_src/Quadcopter/model.toml) with every start value
    resolved (parameters from the paper set), and the build's derived lists under "derived": read
    from the installed package's tables/, or built from the checkout's fmu_src/."""
    folder = installed_dir()
    if folder is None:
        return _build_module().runtime_table()
    (entry,) = [e for e in artefact_list()
                if (e["kind"], e["model"]) == ("table", DEFAULT_MODEL)]
    return json.loads((folder / entry["path"]).read_text(encoding="utf-8"))


def core_parameter_names() -> tuple[str, ...]:
    """The parameters that are fields of the core's QuadParams, in the table's order (that
    of the batch library's parameter rows; quadfmu_build.core_parameters)."""
    return tuple(variable_table()["derived"]["core_parameters"])


def pose_names() -> tuple[str, ...]:
    """The outputs whose start values set the initial state, in the table's order (that of
    the batch library's initial rows; quadfmu_build.pose_names)."""
    return tuple(variable_table()["derived"]["pose_names"])


def output_names() -> tuple[str, ...]:
    """The outputs in the table's order: the fields of the core's QuadOutputs, which the
    build generates from the table, and so the columns of the batch library's output rows
    (quadfmu_build.output_names)."""
    return tuple(variable_table()["derived"]["output_names"])
