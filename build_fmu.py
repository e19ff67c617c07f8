#!/usr/bin/env python3
"""Build the FMUs, the batch library and the variable tables from fmu_src/ into dist/: the
command over the build package quadfmu_build (which says what each of its modules does).

Each model's variable table (fmu_src/<Model>/*.toml) is the one source of truth: the build
renders its modelDescription.xml (FMI 2.0 and 3.0) and C headers from it, takes the
parameter defaults from quadfmu/parameter_sets/paper.toml, compiles the C sources against the
FMI headers shipped by fmpy, and zips each FMU deterministically (the same sources give a
byte-identical file). Every file appears whole or not at all. The systems over the FMUs
(dist/QuadHover.ssp, dist/QuadGNC.ssp) are quadfmu.system's, written here after the FMUs.

    python build_fmu.py                 # every artefact into dist/
    python build_fmu.py --output X.fmu --cc clang
    python build_fmu.py --platforms all # + win64 and darwin64, cross-compiled with zig
    python build_fmu.py --platforms win_amd64 --out w/   # what the win_amd64 wheel carries

The default build is for this machine only, with its C compiler. ``--platforms all`` builds
linux64, win64 and darwin64 with zig's C compiler (``pip install ziglang``): linux64 against
glibc 2.17, so that it loads on old distributions; win64 as a DLL on the Universal C Runtime
(Windows 10, or older with the UCRT update); darwin64 as one universal library for x86_64 and
arm64, macOS 11 or newer. zig caches its C runtimes in ~/.cache/quadfmu-zig (or
$ZIG_GLOBAL_CACHE_DIR): the first Windows build compiles one and takes minutes, later ones
seconds.
"""

from __future__ import annotations

import argparse
import sys

import quadfmu_build
from quadfmu_build import BuildError


def _systems() -> list:
    """quadfmu.system's SSPs over the FMUs (the build package writes none: it never imports
    quadfmu)."""
    try:
        from quadfmu.system import ssp_artefacts
    except ImportError as exc:
        raise BuildError(f"writing an SSP needs quadfmu's dependencies ({exc}); install them "
                         "with 'pip install -e .'") from None
    return ssp_artefacts()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        description="Build the Quadcopter FMUs (FMI 2.0 and FMI 3.0, co-simulation and Model "
                    "Exchange) from fmu_src/.",
        epilog="example: python build_fmu.py --fmi 3.0 --platforms all",
    )
    parser.add_argument("--output", "-o",
                        help="build only the FMU (and the batch library), to this path")
    parser.add_argument("--out", default=str(quadfmu_build.paths.DIST),
                        help="the folder every artefact goes to (default: dist/): the FMUs, "
                             "the batch library, the tables an installed package reads")
    parser.add_argument("--fmi", choices=quadfmu_build.FMI_VERSIONS, default="2.0",
                        help="with --output: the FMI version of the FMU (default: 2.0; "
                             "without --output both are built, FMI 3.0 into dist/fmi3/)")
    parser.add_argument("--cc", help="C compiler (default: $CC, then cc, gcc, clang)")
    parser.add_argument("--extra-cflags", default="",
                        help="extra compiler flags, e.g. '-fsanitize=address -g'")
    parser.add_argument("--platforms", default="host",
                        help="host (default: this machine, its compiler), one wheel "
                             f"platform "
                             f"({', '.join(quadfmu_build.WHEEL_PLATFORMS)}: everything for "
                             "it, with zig), or for the FMU alone all (linux64, win64 and "
                             "darwin64, with zig; FMI 3.0 puts them under x86_64-linux, "
                             "x86_64-windows, x86_64-darwin and aarch64-darwin) or a "
                             "comma-separated list of those")
    parser.add_argument("--no-batch", action="store_true",
                        help="build only the FMU, not the batch library dist/libquadbatch.so")
    parser.add_argument("--batch-target", action="append", default=[], metavar="ZIG_TARGET",
                        help="also cross-compile the batch library with zig for this target, "
                             "e.g. aarch64-macos.11.0 (Apple silicon), into "
                             "dist/libquadbatch-ZIG_TARGET.<suffix>; may be repeated")
    args = parser.parse_args(argv)
    try:
        flags = args.extra_cflags.split()
        if args.output is None:
            quadfmu_build.build_all(args.out, args.platforms, cc=args.cc, extra_cflags=flags,
                                batch=not args.no_batch, systems=_systems(), quiet=False)
            return 0
        quadfmu_build.build(args.output, cc=args.cc, extra_cflags=flags, platforms=args.platforms,
                        fmi_version=args.fmi, quiet=False)
        if not args.no_batch:
            quadfmu_build.build_batch_library(cc=args.cc, extra_cflags=flags, quiet=False)
        for target in args.batch_target:
            quadfmu_build.build_batch_library(
                quadfmu_build.paths.DIST / quadfmu_build.cross_batch_library_name(target),
                extra_cflags=flags, quiet=False, zig_target=target)
    except BuildError as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
