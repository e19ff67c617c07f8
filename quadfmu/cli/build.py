"""`quadfmu build`: the FMUs from fmu_src/, or copies of an installed wheel's."""

from __future__ import annotations

import time
from pathlib import Path

import quadfmu.cli.options as options
from quadfmu.errors import UsageError


def add_parser(sub, help: str):
    p = options.command_parser(
        sub, "build", help,
        description="Build the Quadcopter FMU (FMI 2.0, co-simulation and model exchange) "
                    "from fmu_src/ (python build_fmu.py builds every FMU). --out DIR writes "
                    "every FMU there is (FMI 2.0 and, "
                    "under fmi3/, FMI 3.0) into DIR: built for "
                    "this machine in a source checkout, copied from the package when quadfmu "
                    "was installed from a wheel (which carries them, built when it was).",
        examples="  quadfmu build\n"
                 "  quadfmu build --out fmus/\n"
                 "  quadfmu build --output /tmp/Quadcopter.fmu --cc clang\n",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--output", "-o", type=Path, default=None,
                       help="where to write the FMU (default: dist/Quadcopter.fmu)")
    where.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="write every FMU into DIR (made if missing): Quadcopter.fmu, ...")
    p.add_argument("--cc", help="C compiler (default: $CC, then cc, gcc, clang)")
    options.add_quiet_option(p)
    p.set_defaults(run=_run_build)


def _guid(path: Path) -> str:
    from fmpy import read_model_description

    return read_model_description(str(path), validate=False).guid


def _run_build(args) -> int:
    from quadfmu import fmu
    from quadfmu.fmu import system

    progress = options.progress_printer(args)
    started = time.perf_counter()
    if fmu.installed_dir() is not None:
        return _write_installed(args, progress, started)
    if args.out is not None:
        out = options.output_dir("--out", args.out)
        progress(f"building every FMU into {out}")
        paths = fmu.build_all(out, cc=args.cc, systems=system.ssp_artefacts())
        for path in paths:
            if path.suffix == ".fmu":
                print(f"wrote {path} (GUID {_guid(path)})")
            elif path.suffix == ".ssp":
                print(f"wrote {path}")
        print(f"done in {time.perf_counter() - started:.1f} s")
        return 0
    if args.output is not None:
        output = options.existing_parent("--output", args.output)
    else:
        output = fmu.DEFAULT_FMU
        output.parent.mkdir(parents=True, exist_ok=True)  # dist/ of the checkout
    progress(f"building {output}")
    path = fmu.build(output, cc=args.cc)
    print(f"wrote {path} (GUID {_guid(path)}) in {time.perf_counter() - started:.1f} s")
    return 0


def _write_installed(args, progress, started: float) -> int:
    """quadfmu installed from a wheel: its FMUs were built with it, so build writes copies."""
    import shutil

    from quadfmu import fmu

    if args.cc is not None:
        raise UsageError(f"--cc {args.cc}: this quadfmu was installed with its FMUs built; "
                         "there is nothing to compile (quadfmu fmu-path shows them)")
    if args.out is None and args.output is None:
        raise UsageError("this quadfmu was installed with its FMUs built: write them with "
                         "--out DIR (or one with --output FILE); quadfmu fmu-path shows them")
    if args.out is not None:
        paths = fmu.copy_fmus(options.output_dir("--out", args.out))
    else:
        from quadfmu.files import atomic_write

        source = fmu.fmu_path()
        paths = [atomic_write(options.existing_parent("--output", args.output),
                              lambda tmp: shutil.copyfile(source, tmp))]
    for path in paths:
        print(f"wrote {path}" + (f" (GUID {_guid(path)})" if path.suffix == ".fmu" else ""))
    progress(f"copied from {fmu.installed_dir()} in {time.perf_counter() - started:.1f} s")
    return 0
