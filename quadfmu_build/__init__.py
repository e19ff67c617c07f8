"""The build of the FMUs, the batch library and the tables an installed package reads, from
fmu_src/: one module per job. ``python build_fmu.py`` is its command; quadfmu (quadfmu.fmu),
setup.py and the tests import it as ``quadfmu_build`` with the source tree on sys.path. It
imports nothing of quadfmu, so it runs before the package's dependencies are installed.

    tables      the variable tables, read, checked and resolved
    headers     the C headers rendered from a table
    xml_fmi2    xml_fmi3    docs_html    png     the files inside an FMU
    fmus        one FMU: its sources, GUID, rendered files, binaries, the zip
    batch       the batch library (the core without FMI, lane loops per instruction set)
    compilers   the host compiler, zig, the flags, fmpy's FMI headers
    build_cache compiled libraries kept by their inputs, for builds that repeat
    platforms   FMI 2.0 folders, FMI 3.0 tuples, zig targets, wheel platforms
    macho       the universal Mach-O writer
    exports     the functions each FMU binary exports
    artefacts   every artefact for one platform into one folder, with its manifest
    lazy        the package's names imported when first used (quadfmu's too)
    files       the one atomic write (quadfmu.files re-exports it)
    paths       the source tree's default paths
"""

from quadfmu_build.lazy import lazy_getattr

# name -> the module it lives in, imported when first used (PEP 562): quadfmu.errors and
# quadfmu.files import quadfmu_build.files, and `import quadfmu` must not load the whole build.
_HOMES = {
    "artefacts": ("FMI_FOLDERS", "MANIFEST", "Artefact", "artefacts", "build_all"),
    "batch": ("BATCH_HEADERS", "BATCH_SOURCES", "EULER_LANE_SOURCE", "GYM_LANE_SOURCE",
              "GYM_SOURCE", "LANE_SOURCE", "batch_source", "build_batch_library",
              "compiler_is_gcc", "lane_builds"),
    "compilers": ("CFLAGS", "GCC_LANE_CFLAGS", "LANE_CFLAGS", "compile_binary", "compile_library",
                  "find_compiler", "fmi_headers_dir", "zig_cc", "zig_environment"),
    "errors": ("BuildError",),
    "exports": ("FMI2_CS_FUNCTIONS", "FMI2_ME_FUNCTIONS", "FMI3_FUNCTIONS"),
    "fmus": ("FMI_VERSIONS", "build"),
    "headers": ("render_header", "render_outputs_header", "render_parameters_header",
                "write_core_headers"),
    "paths": ("BATCH", "CLOSED_LOOP_OUTPUT", "CLOSED_LOOP_TOML", "CONTROLLER_OUTPUT",
              "CONTROLLER_TOML", "CORE", "DEFAULT_OUTPUT", "DEFAULT_OUTPUT_FMI3",
              "ESTIMATOR_OUTPUT", "ESTIMATOR_TOML", "FMU_SRC", "GLUE", "MODEL_TOML", "PAPER_SET",
              "ROOT", "SENSORS_TOML"),
    "platforms": ("SUFFIXES", "WHEEL_PLATFORMS", "ZIG_TARGETS", "batch_library_name",
                  "binary_folders", "cross_batch_library_name", "host_wheel_platform",
                  "library_suffix", "parse_platforms", "platform_dir"),
    "tables": ("c_name", "core_parameters", "find_source", "load_spec", "model_tables",
               "output_names", "pose_names", "runtime_table", "state_names", "write_table"),
    "xml_fmi2": ("render_model_description",),
    "xml_fmi3": ("render_model_description_fmi3",),
}
_HOME_OF = {name: module for module, names in _HOMES.items() for name in names}

__all__ = [
    "BATCH", "BATCH_HEADERS", "BATCH_SOURCES", "CFLAGS", "CLOSED_LOOP_OUTPUT", "CLOSED_LOOP_TOML",
    "CONTROLLER_OUTPUT", "CONTROLLER_TOML", "CORE", "DEFAULT_OUTPUT", "DEFAULT_OUTPUT_FMI3",
    "ESTIMATOR_OUTPUT", "ESTIMATOR_TOML", "EULER_LANE_SOURCE", "FMI2_CS_FUNCTIONS",
    "FMI2_ME_FUNCTIONS", "FMI3_FUNCTIONS", "FMI_FOLDERS", "FMI_VERSIONS", "FMU_SRC",
    "GCC_LANE_CFLAGS", "GLUE", "GYM_LANE_SOURCE", "GYM_SOURCE", "LANE_CFLAGS", "LANE_SOURCE",
    "MANIFEST", "MODEL_TOML", "PAPER_SET", "ROOT", "SENSORS_TOML", "SUFFIXES", "WHEEL_PLATFORMS",
    "ZIG_TARGETS", "Artefact", "artefacts", "batch_library_name", "batch_source", "binary_folders",
    "build", "build_all", "build_batch_library", "BuildError", "c_name", "compile_binary",
    "compile_library", "compiler_is_gcc", "core_parameters", "cross_batch_library_name",
    "find_compiler", "find_source", "fmi_headers_dir", "host_wheel_platform", "lane_builds",
    "library_suffix", "load_spec", "model_tables", "output_names", "parse_platforms",
    "platform_dir", "pose_names", "render_header", "render_model_description",
    "render_model_description_fmi3", "render_outputs_header", "render_parameters_header",
    "runtime_table", "state_names", "write_core_headers", "write_table", "zig_cc",
    "zig_environment"
]


__getattr__ = lazy_getattr(__name__, {name: (f"{__name__}.{module}", name)
                                       for name, module in _HOME_OF.items()}, globals())


def __dir__():
    return sorted({*globals(), *__all__})
