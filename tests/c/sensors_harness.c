/*
 * QuadSensors.fmu's binary driven from C, as an importer runs it, for the same bits on every
 * platform (built for Windows and run under wine by tests/packaging/test_sensors_platforms.py):
 *
 *     sensors_harness BINARY GUID
 *
 * instantiates a co-simulation instance, sets seed 42, flies 2 s of a made-up truth at a
 * 10 ms step and prints every output every 100 ms as the hex of its bits ("VR BITS").
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name)
{
    return (void *)(size_t)GetProcAddress(lib, name);
}
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
#endif

/* Value references of fmu_src/QuadSensors/sensors.toml: the truth inputs 1-16, the outputs 100-122. */
#define N_TRUTH 16
#define FIRST_OUTPUT 100
#define N_OUTPUTS 23
#define VR_SEED 200

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    (void)name;
    (void)category;
    printf("log %d %s\n", (int)status, message);
}

/* A function's address from the library: an object pointer that ISO C does not convert to a
 * function pointer, so its bytes are copied (POSIX guarantees the same representation). */
#define RESOLVE(var, name)                                                                  \
    do {                                                                                    \
        void *address = symbol(lib, name);                                                  \
        if (address == NULL) return 3;                                                      \
        memcpy(&var, &address, sizeof address);                                             \
    } while (0)

int main(int argc, char **argv)
{
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference truth_vr[N_TRUTH], out_vr[N_OUTPUTS], seed_vr = VR_SEED;
    double truth[N_TRUTH], out[N_OUTPUTS];
    fmi2Integer seed = 42;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *leave;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2Component c;
    Library lib;
    int k, i;
    if (argc != 3) return 2;
    lib = open_library(argv[1]);
    if (lib == NULL) return 3;
    RESOLVE(instantiate, "fmi2Instantiate");
    RESOLVE(setup, "fmi2SetupExperiment");
    RESOLVE(enter, "fmi2EnterInitializationMode");
    RESOLVE(leave, "fmi2ExitInitializationMode");
    RESOLVE(set_real, "fmi2SetReal");
    RESOLVE(set_integer, "fmi2SetInteger");
    RESOLVE(get_real, "fmi2GetReal");
    RESOLVE(do_step, "fmi2DoStep");
    c = instantiate("sensors", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
    if (c == NULL) return 4;
    for (i = 0; i < N_TRUTH; ++i) truth_vr[i] = (fmi2ValueReference)(i + 1);
    for (i = 0; i < N_OUTPUTS; ++i) out_vr[i] = (fmi2ValueReference)(FIRST_OUTPUT + i);
    if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 5;
    if (set_integer(c, &seed_vr, 1, &seed) != fmi2OK) return 5;
    if (enter(c) != fmi2OK || leave(c) != fmi2OK) return 6;
    for (k = 0; k <= 200; ++k) {
        const double t = 0.01 * k;
        /* A tilted, turning, climbing vehicle: X Y Z, velocities, rates, quaternion, force. */
        const double row[N_TRUTH] = {3.0 * t, -t, 0.5 * t * t, 3.0, -1.0, t, 0.1, -0.2, 0.3,
                                     0.98, 0.1, -0.1, 0.1 * t, 0.2, -0.1, 9.81 + t};
        for (i = 0; i < N_TRUTH; ++i) truth[i] = row[i];
        if (set_real(c, truth_vr, N_TRUTH, truth) != fmi2OK) return 7;
        if (k % 10 == 0) {
            if (get_real(c, out_vr, N_OUTPUTS, out) != fmi2OK) return 8;
            for (i = 0; i < N_OUTPUTS; ++i) {
                uint64_t bits;
                memcpy(&bits, &out[i], sizeof bits);
                printf("%d %016" PRIx64 "\n", FIRST_OUTPUT + i, bits);
            }
        }
        if (k < 200 && do_step(c, t, 0.01, fmi2True) != fmi2OK) return 9;
    }
    printf("done\n");
    return 0;
}
