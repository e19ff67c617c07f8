"""The wheel's build step: setuptools packages quadfmu as usual, and while it does, build_py
compiles the C sources and renders the model descriptions with the build package quadfmu_build
(quadfmu_build.build_all: every FMU the build makes, the batch library and the variable tables,
and quadfmu.system's SSPs over the FMUs) into quadfmu/_artefacts/, where quadfmu finds them
at run time through importlib.resources.

Why a setuptools hook rather than scikit-build-core or meson-python: the build is already
Python (quadfmu_build renders modelDescription.xml and the C headers from the tables in fmu_src/,
zips the FMU deterministically, cross-compiles with zig from PyPI); CMake or meson would
only call it, and bring their own compiler detection, which is what a machine without a C
compiler lacks. setuptools runs the same code that ``python build_fmu.py`` runs.

One wheel per platform, each built on any machine with zig (ziglang, a build requirement):

    pip wheel . -C--build-option=--plat-name=win_amd64     # or manylinux2014_x86_64,
                                                           # manylinux2014_aarch64,
                                                           # macosx_11_0_universal2
    pip wheel .                                            # this machine's platform, with zig
    pip wheel . -C--build-option=--cc=cc                   # this machine, its own compiler

The libraries are loaded through ctypes, not imported, so a wheel serves every Python 3:
its tag is py3-none-<platform>. An editable install (pip install -e .) builds nothing here:
the checkout builds dist/ on first use, as before.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_py import build_py
from setuptools.errors import SetupError

ROOT = Path(__file__).resolve().parent
# Inside the package; quadfmu.fmu.ARTEFACTS names the same folder.
ARTEFACTS = "_artefacts"
# The build package and quadfmu (for its SSPs) from the source tree the sdist carries, imported
# by their names as everywhere else.
sys.path.insert(0, str(ROOT))

import quadfmu_build  # noqa: E402


class BuildPyWithArtefacts(build_py):
    """build_py, then every artefact for the wheel's platform into quadfmu/_artefacts/."""

    def run(self):
        super().run()
        if self.editable_mode:
            return
        platform_name, cc = getattr(self.distribution, "quadfmu_target", (None, None))
        if platform_name is None:  # build_py on its own: this machine, with zig
            platform_name = quadfmu_build.host_wheel_platform()
        out = Path(self.build_lib) / "quadfmu" / ARTEFACTS
        # build/lib is kept between builds: no other platform's library may stay in it.
        shutil.rmtree(out, ignore_errors=True)
        from quadfmu.system import ssp_artefacts

        try:
            quadfmu_build.build_all(out, platform_name, cc=cc, systems=ssp_artefacts(), quiet=False)
        except quadfmu_build.BuildError as exc:
            raise SetupError(f"quadfmu: {exc}") from None


class PlatformWheel(bdist_wheel):
    """bdist_wheel for one platform (--plat-name, or this machine's), tagged py3-none-PLAT,
    and --cc for a build with this machine's own C compiler instead of zig."""

    user_options = [
        *bdist_wheel.user_options,
        ("cc=", None, "build for this machine with this C compiler instead of zig "
                      "(the wheel is then tagged with the plain platform, e.g. linux_x86_64)"),
    ]

    def initialize_options(self):
        super().initialize_options()
        self.cc = None

    def finalize_options(self):
        supplied = self.plat_name is not None
        super().finalize_options()
        if self.cc:
            if supplied:
                raise SetupError(f"quadfmu: --cc {self.cc} builds for this machine only; "
                                 f"--plat-name {self.plat_name} needs zig (leave out --cc)")
            self.quadfmu_tag = self.plat_name.replace("-", "_").replace(".", "_")
            self.distribution.quadfmu_target = ("host", self.cc)
            return
        try:
            tag = self.plat_name if supplied else quadfmu_build.host_wheel_platform()
        except quadfmu_build.BuildError as exc:
            raise SetupError(f"quadfmu: {exc}") from None
        if tag not in quadfmu_build.WHEEL_PLATFORMS:
            raise SetupError(f"quadfmu: --plat-name {tag}: a wheel is built for one of "
                             + ", ".join(quadfmu_build.WHEEL_PLATFORMS)
                             + " (or with --cc, for this machine)")
        self.quadfmu_tag = tag
        self.distribution.quadfmu_target = (tag, None)

    def get_tag(self):
        return "py3", "none", self.quadfmu_tag


class CompiledDistribution(Distribution):
    """A distribution with compiled parts, though no extension module: its files go to
    platlib (the wheel's root, Root-Is-Purelib: false), where auditwheel looks."""

    def has_ext_modules(self):
        return True


setup(distclass=CompiledDistribution,
      cmdclass={"build_py": BuildPyWithArtefacts, "bdist_wheel": PlatformWheel})
