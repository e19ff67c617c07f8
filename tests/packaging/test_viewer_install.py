"""The viewer's folder viewer/ is the package quadfmu.viewer in each way quadfmu is used: as
pyproject.toml lists it (a wheel's contents: tests/packaging/test_wheels.py checks the built wheel),
in an editable install, and in a plain checkout on PYTHONPATH; and nowhere does quadfmu
install a package named `viewer`, a name any other project may install too."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# A fresh venv and an editable install (pip, no network, nothing compiled) take seconds; the
# bound is for a machine under load.
TIMEOUT = 300


def run(cmd, *, env=None, cwd=None) -> subprocess.CompletedProcess:
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env,
                            cwd=cwd, timeout=TIMEOUT)
    assert result.returncode == 0, (cmd, result.stdout[-3000:], result.stderr[-3000:])
    return result


def packages_of_the_tree() -> set[str]:
    """Every folder with an __init__.py under quadfmu/, viewer/ (with its own) under the name
    it installs as, and the build package quadfmu_build."""
    found = {"quadfmu_build"}
    for top, name in ((ROOT / "quadfmu", "quadfmu"), (ROOT / "viewer", "quadfmu.viewer")):
        for init in top.rglob("__init__.py"):
            parts = init.parent.relative_to(top).parts
            if "__pycache__" not in parts and "_artefacts" not in parts:
                found.add(".".join([name, *parts]))
    return found


def test_pyproject_installs_every_package_of_the_tree_under_quadfmu_alone():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = set(config["packages"])
    # A subpackage left off the list would be missing from the wheel, silently.
    assert packages == packages_of_the_tree()
    # Top-level names of the project's own: quadfmu and its build, nothing generic.
    assert {name.split(".")[0] for name in packages} == {"quadfmu", "quadfmu_build"}
    assert config["package-dir"] == {"quadfmu.viewer": "viewer"}


def _checkout_python(code: str, checkout: Path, cwd: Path) -> str:
    """`code` run by a python with no site-packages (-S: no installed quadfmu, no editable
    finder) and the checkout on PYTHONPATH, from outside it."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    return run([sys.executable, "-S", "-c", code], env=env, cwd=cwd).stdout


def test_a_plain_checkout_imports_its_viewer_folder_as_quadfmu_viewer(tmp_path):
    # (Its folder viewer/ is importable as `viewer` too, as every folder of a checkout on
    # PYTHONPATH is: nothing is installed.)
    out = _checkout_python("import importlib.util as u; "
                           "print(u.find_spec('quadfmu.viewer.series').origin)", ROOT, tmp_path)
    assert out.strip() == str(ROOT / "viewer" / "series.py")


def test_an_installed_quadfmu_takes_its_own_viewer_not_a_folder_beside_it(tmp_path):
    # site-packages as a wheel leaves it, beside another project's `viewer` package and a
    # stray pyproject.toml: quadfmu.viewer is the one inside quadfmu.
    site = tmp_path / "site"
    shutil.copytree(ROOT / "quadfmu", site / "quadfmu",
                    ignore=shutil.ignore_patterns("__pycache__", "_artefacts"))
    shutil.copytree(ROOT / "viewer", site / "quadfmu" / "viewer",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "quadfmu_build", site / "quadfmu_build",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (site / "viewer").mkdir()
    (site / "viewer" / "__init__.py").write_text("raise ImportError('another project')\n")
    (site / "pyproject.toml").write_text('[project]\nname = "quadfmu"\n')
    out = _checkout_python("import quadfmu.viewer as v; print(v.__file__)", site, tmp_path)
    assert out.strip() == str(site / "quadfmu" / "viewer" / "__init__.py")


def fresh_venv(folder: Path) -> Path:
    """A new venv reaching this one's site-packages through a plain path line (so none of
    its .pth files, this environment's own editable install among them, runs there)."""
    run([sys.executable, "-m", "venv", "--without-pip", folder])
    site = Path(sysconfig.get_paths(vars={"base": str(folder), "platbase": str(folder)})["purelib"])
    (site / "_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return folder / "bin" / "python"


def test_editable_install_maps_the_folder_and_a_checkout_keeps_its_own_viewer(tmp_path):
    python = fresh_venv(tmp_path / "venv")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run([sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-index",
         "--no-deps", "--no-build-isolation", "--no-cache-dir", "-e", ROOT], env=env)
    # setuptools' own finder maps the nested package to the top-level folder (asked with
    # quadfmu's checkout finder taken off), and maps no `viewer`.
    code = (
        "import importlib, importlib.util, sys, quadfmu\n"
        "print(importlib.util.find_spec('viewer'))\n"
        "sys.meta_path.remove(quadfmu._checkout_viewer.CheckoutViewerFinder)\n"
        "for finder in sys.meta_path:\n"
        "    spec = finder.find_spec('quadfmu.viewer', quadfmu.__path__)\n"
        "    if spec:\n"
        "        print(finder.__module__, spec.origin)\n"
        "        break\n"
    )
    lines = run([python, "-c", code], env=env, cwd=tmp_path).stdout.splitlines()
    assert lines == ["None",
                     f"__editable___quadfmu_0_1_0_finder {ROOT / 'viewer' / '__init__.py'}"]
    # Another checkout on PYTHONPATH (a worktree beside the editable install): its quadfmu
    # takes its own viewer/, not the one the install maps.
    other = tmp_path / "other"
    shutil.copytree(ROOT / "viewer", other / "viewer",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "quadfmu", other / "quadfmu",
                    ignore=shutil.ignore_patterns("__pycache__", "_artefacts"))
    shutil.copy(ROOT / "pyproject.toml", other)
    out = run([python, "-c", "import quadfmu.viewer.series as s; print(s.__file__)"],
              env={**env, "PYTHONPATH": str(other)}, cwd=tmp_path).stdout
    assert out.strip() == str(other / "viewer" / "series.py")
