/*
 * A whole FMU life cycle from C, as an importer runs it: the target of the memory checkers
 * (valgrind, AddressSanitizer, UndefinedBehaviorSanitizer) and, built for Windows, of wine.
 *
 *     fmu_harness BINARY GUID [REPEAT [NX]]
 *
 * loads the FMU's shared library (dlopen or LoadLibrary), resolves every fmi2 function by
 * name, and runs: a co-simulation instance through initialisation, steps with changing rpm,
 * FMU state get/set/serialise/deserialise (the continuation from a restored state must be
 * bit for bit the original), refused bad calls and recovery from them, terminate, reset and a
 * second run; then a Model Exchange instance integrated by a small RK4 loop here. It prints
 * the final outputs as exact decimal numbers and "N passed, N failed". Exit status 0 only if
 * every check passed. NX is the number of continuous states (default 13, the core's; a model
 * extension may append more). Drivers: tests/test_fmu_robustness.py, test_fmu_platforms.py.
 */
#include <math.h>
#include <stdarg.h>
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
static void close_library(Library lib) { FreeLibrary(lib); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
static void close_library(Library lib) { dlclose(lib); }
#endif

/* Value references of fmu_src/model.toml used here. */
enum {
    VR_N1 = 1, VR_N2 = 2, VR_N3 = 3, VR_N4 = 4,
    VR_X = 10, VR_Z = 12, VR_PHI = 13, VR_THETA = 14, VR_PSI = 15, VR_P = 19, VR_R = 21,
    VR_U1 = 29, VR_M = 100, VR_INTERNAL_STEP = 109, VR_FORMULATION = 110
};
static const fmi2ValueReference OUTPUTS[] = {10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
                                             22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};
#define N_OUTPUTS (sizeof OUTPUTS / sizeof OUTPUTS[0])
#define MAX_NX 64
static size_t NX = 13;

static int passed = 0, failed = 0;
static unsigned long log_count = 0;

#define CHECK(cond, what)                                                                   \
    do {                                                                                    \
        if (cond) {                                                                         \
            ++passed;                                                                       \
        } else {                                                                            \
            ++failed;                                                                       \
            printf("FAIL %s (line %d)\n", what, __LINE__);                                  \
        }                                                                                   \
    } while (0)

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)status;
    /* Touch every byte, so that a checker sees an unterminated or freed string. */
    log_count += (unsigned long)(strlen(category) + strlen(message) > 0);
}

/* Every function, resolved by name: a missing export fails the run. */
#define FUNCTIONS(X)                                                                        \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)    \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate)   \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)  \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)               \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                  \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives)     \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus)              \
    X(GetBooleanStatus) X(GetStringStatus) X(EnterEventMode) X(NewDiscreteStates)          \
    X(EnterContinuousTimeMode) X(CompletedIntegratorStep) X(SetTime)                       \
    X(SetContinuousStates) X(GetDerivatives) X(GetEventIndicators) X(GetContinuousStates)  \
    X(GetNominalsOfContinuousStates)

typedef struct {
#define FIELD(name) fmi2##name##TYPE *name;
    FUNCTIONS(FIELD)
#undef FIELD
} Api;

/* dlsym gives an object pointer; ISO C has no cast from it to a function pointer, so the
 * bytes are copied (POSIX guarantees the two have the same representation). */
static int load_api(Library lib, Api *api)
{
    int missing = 0;
    void *address;
#define RESOLVE(name)                                                                       \
    address = symbol(lib, "fmi2" #name);                                                    \
    memcpy(&api->name, &address, sizeof address);                                           \
    if (address == NULL) {                                                                  \
        printf("FAIL missing export fmi2" #name "\n");                                      \
        ++missing;                                                                          \
    }
    FUNCTIONS(RESOLVE)
#undef RESOLVE
    return missing;
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static void set_rpm(const Api *api, fmi2Component c, int k)
{
    const fmi2ValueReference vr[4] = {VR_N1, VR_N2, VR_N3, VR_N4};
    fmi2Real n[4];
    n[0] = 3760.0 + 5.0 * sin(0.1 * k);
    n[1] = 3759.0 + 3.0 * cos(0.07 * k);
    n[2] = 3761.0;
    n[3] = 3760.0 - 4.0 * sin(0.05 * k);
    CHECK(api->SetReal(c, vr, 4, n) == fmi2OK, "set rpm");
}

/* Steps k0..k1-1 of 10 ms with the rpm of step k, and returns the outputs at the end. */
static void fly(const Api *api, fmi2Component c, int k0, int k1, fmi2Real out[N_OUTPUTS])
{
    int k, ok = 1;
    for (k = k0; k < k1; ++k) {
        set_rpm(api, c, k);
        ok &= api->DoStep(c, 0.01 * k, 0.01, fmi2True) == fmi2OK;
    }
    CHECK(ok, "doStep");
    CHECK(api->GetReal(c, OUTPUTS, N_OUTPUTS, out) == fmi2OK, "getReal outputs");
}

static int all_finite(const fmi2Real *v, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void co_simulation(const Api *api, const char *guid, fmi2Real final_out[N_OUTPUTS])
{
    fmi2Component c = api->Instantiate("cs", fmi2CoSimulation, guid, "", &CALLBACKS, fmi2False,
                                       fmi2True);
    fmi2Real a[N_OUTPUTS], b[N_OUTPUTS], value, bad;
    fmi2FMUstate saved = NULL, restored = NULL;
    fmi2Byte *blob;
    size_t size = 0;
    const fmi2String categories[1] = {"logStatusError"};
    const fmi2ValueReference vr_pose[3] = {VR_Z, VR_PHI, VR_R};
    const fmi2Real pose[3] = {2.0, 0.1, 0.3};
    const fmi2ValueReference vr_form = VR_FORMULATION;
    fmi2Integer form = 2;
    const fmi2ValueReference vr_n1 = VR_N1;
    fmi2Boolean terminated = fmi2True;
    fmi2Status status = fmi2Fatal;
    CHECK(c != NULL, "instantiate co-simulation");
    if (c == NULL) return;
    CHECK(api->SetDebugLogging(c, fmi2True, 1, categories) == fmi2OK, "setDebugLogging");
    CHECK(api->SetDebugLogging(c, fmi2True, 0, NULL) == fmi2OK, "setDebugLogging all");
    CHECK(api->SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, 100.0) == fmi2OK,
          "setupExperiment");
    CHECK(api->SetReal(c, vr_pose, 3, pose) == fmi2OK, "start values");
    CHECK(api->SetInteger(c, &vr_form, 1, &form) == fmi2OK, "formulation");
    CHECK(api->EnterInitializationMode(c) == fmi2OK, "enterInitializationMode");
    CHECK(api->ExitInitializationMode(c) == fmi2OK, "exitInitializationMode");
    fly(api, c, 0, 100, a);

    /* Save, serialise, deserialise; the continuation from either is the original's. */
    CHECK(api->GetFMUstate(c, &saved) == fmi2OK && saved != NULL, "getFMUstate");
    CHECK(api->SerializedFMUstateSize(c, saved, &size) == fmi2OK && size > 0, "state size");
    blob = (fmi2Byte *)malloc(size);
    CHECK(api->SerializeFMUstate(c, saved, blob, size) == fmi2OK, "serialize");
    CHECK(api->DeSerializeFMUstate(c, blob, size, &restored) == fmi2OK, "deserialize");
    free(blob);
    fly(api, c, 100, 200, a);
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "setFMUstate");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "continuation from the saved state is bit-identical");
    CHECK(api->SetFMUstate(c, restored) == fmi2OK, "setFMUstate deserialised");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "continuation from the deserialised state too");

    /* Refused calls, each followed by recovery through the saved state. */
    bad = NAN;
    CHECK(api->SetReal(c, &vr_n1, 1, &bad) == fmi2Error, "NaN rpm refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->SetReal(c, OUTPUTS, 1, &bad) == fmi2Error, "start value after init refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->DoStep(c, 1.0, -0.01, fmi2True) == fmi2Error, "negative step refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->DoStep(c, 5.0, 0.01, fmi2True) == fmi2Error, "wrong time refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->GetReal(c, NULL, 1, &value) == fmi2Error, "NULL vr refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->DeSerializeFMUstate(c, (const fmi2Byte *)"garbage", 7, &restored) == fmi2Error,
          "garbage state refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    CHECK(api->EnterEventMode(c) == fmi2Error, "Model Exchange call refused");
    CHECK(api->SetFMUstate(c, saved) == fmi2OK, "recover");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "after recovery the flight is unchanged");

    CHECK(api->GetRealStatus(c, fmi2LastSuccessfulTime, &value) == fmi2OK &&
          fabs(value - 2.0) < 1e-12, "last successful time");
    CHECK(api->GetBooleanStatus(c, fmi2Terminated, &terminated) == fmi2OK && !terminated,
          "terminated status");
    CHECK(api->GetStatus(c, fmi2PendingStatus, &status) == fmi2Discard,
          "a status kind that is not an fmi2Status is discarded");
    CHECK(api->FreeFMUstate(c, &saved) == fmi2OK && saved == NULL, "freeFMUstate");
    CHECK(api->FreeFMUstate(c, &restored) == fmi2OK, "freeFMUstate deserialised");
    CHECK(api->Terminate(c) == fmi2OK, "terminate");

    /* Reset and a second, plain run. */
    CHECK(api->Reset(c) == fmi2OK, "reset");
    CHECK(api->SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup 2");
    CHECK(api->EnterInitializationMode(c) == fmi2OK, "init 2");
    CHECK(api->ExitInitializationMode(c) == fmi2OK, "exit init 2");
    fly(api, c, 0, 300, final_out);
    CHECK(all_finite(final_out, N_OUTPUTS), "outputs finite");
    CHECK(api->Terminate(c) == fmi2OK, "terminate 2");
    api->FreeInstance(c);
}

static void model_exchange(const Api *api, const char *guid, fmi2Real out[N_OUTPUTS])
{
    fmi2Component c = api->Instantiate("me", fmi2ModelExchange, guid, "", &CALLBACKS,
                                       fmi2False, fmi2True);
    fmi2EventInfo info;
    fmi2Real x[MAX_NX], k1[MAX_NX], k2[MAX_NX], k3[MAX_NX], k4[MAX_NX], xs[MAX_NX];
    fmi2Real nominal[MAX_NX];
    fmi2Boolean enter_event = fmi2True, terminate = fmi2True;
    const fmi2ValueReference vr_rpm[2] = {VR_N1, VR_N3};
    const fmi2Real rpm[2] = {3759.0, 3761.0};
    const double h = 1e-3;
    int k, ok = 1;
    size_t i;
    CHECK(c != NULL, "instantiate Model Exchange");
    if (c == NULL) return;
    CHECK(api->GetNominalsOfContinuousStates(c, nominal, NX) == fmi2OK, "nominals");
    CHECK(api->SetupExperiment(c, fmi2True, 1e-8, 0.0, fmi2False, 0.0) == fmi2OK, "setup");
    CHECK(api->SetReal(c, vr_rpm, 2, rpm) == fmi2OK, "rpm");
    CHECK(api->EnterInitializationMode(c) == fmi2OK, "init");
    CHECK(api->ExitInitializationMode(c) == fmi2OK, "exit init");
    CHECK(api->NewDiscreteStates(c, &info) == fmi2OK && !info.newDiscreteStatesNeeded &&
          !info.nextEventTimeDefined, "newDiscreteStates");
    CHECK(api->EnterContinuousTimeMode(c) == fmi2OK, "continuous-time mode");
    CHECK(api->GetContinuousStates(c, x, NX) == fmi2OK, "states");
    CHECK(api->GetEventIndicators(c, NULL, 0) == fmi2OK, "no event indicators");
    /* One second of classical RK4, the importer's own integrator. */
    for (k = 0; k < 1000; ++k) {
        const double t = k * h;
        ok &= api->SetTime(c, t) == fmi2OK;
        ok &= api->SetContinuousStates(c, x, NX) == fmi2OK;
        ok &= api->GetDerivatives(c, k1, NX) == fmi2OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
        ok &= api->SetTime(c, t + 0.5 * h) == fmi2OK;
        ok &= api->SetContinuousStates(c, xs, NX) == fmi2OK;
        ok &= api->GetDerivatives(c, k2, NX) == fmi2OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
        ok &= api->SetContinuousStates(c, xs, NX) == fmi2OK;
        ok &= api->GetDerivatives(c, k3, NX) == fmi2OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
        ok &= api->SetTime(c, t + h) == fmi2OK;
        ok &= api->SetContinuousStates(c, xs, NX) == fmi2OK;
        ok &= api->GetDerivatives(c, k4, NX) == fmi2OK;
        for (i = 0; i < NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        ok &= api->SetContinuousStates(c, x, NX) == fmi2OK;
        ok &= api->CompletedIntegratorStep(c, fmi2True, &enter_event, &terminate) == fmi2OK;
        ok &= !enter_event && !terminate;
    }
    CHECK(ok, "integration through the Model Exchange functions");
    CHECK(api->GetReal(c, OUTPUTS, N_OUTPUTS, out) == fmi2OK, "outputs");
    CHECK(all_finite(out, N_OUTPUTS), "outputs finite");
    CHECK(api->EnterEventMode(c) == fmi2OK, "event mode");
    CHECK(api->DoStep(c, 1.0, 0.01, fmi2True) == fmi2Error, "co-simulation call refused");
    CHECK(api->Reset(c) == fmi2OK, "reset after error");
    CHECK(api->SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK, "setup 2");
    CHECK(api->EnterInitializationMode(c) == fmi2OK, "init 2");
    CHECK(api->ExitInitializationMode(c) == fmi2OK, "exit init 2");
    CHECK(api->Terminate(c) == fmi2OK, "terminate");
    api->FreeInstance(c);
}

int main(int argc, char **argv)
{
    Library lib;
    Api api;
    fmi2Real cs[N_OUTPUTS], me[N_OUTPUTS];
    int repeat, r;
    size_t i;
    if (argc < 3) {
        fprintf(stderr, "usage: %s BINARY GUID [REPEAT [NX]]\n", argv[0]);
        return 2;
    }
    repeat = argc > 3 ? atoi(argv[3]) : 1;
    if (argc > 4) NX = (size_t)atoi(argv[4]);
    if (NX < 13 || NX > MAX_NX) {
        fprintf(stderr, "NX must be in [13, %d]\n", MAX_NX);
        return 2;
    }
    lib = open_library(argv[1]);
    if (lib == NULL) {
        printf("FAIL cannot load %s\n", argv[1]);
        return 1;
    }
    if (load_api(lib, &api) != 0) return 1;
    CHECK(strcmp(api.GetVersion(), "2.0") == 0, "fmi2GetVersion");
    CHECK(strcmp(api.GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform");
    CHECK(api.Instantiate("x", fmi2CoSimulation, "{wrong}", "", &CALLBACKS, fmi2False,
                          fmi2False) == NULL, "wrong GUID refused");
    for (r = 0; r < repeat; ++r) {
        co_simulation(&api, argv[2], cs);
        model_exchange(&api, argv[2], me);
    }
    for (i = 0; i < N_OUTPUTS; ++i) printf("cs %u %.17g\n", OUTPUTS[i], cs[i]);
    for (i = 0; i < N_OUTPUTS; ++i) printf("me %u %.17g\n", OUTPUTS[i], me[i]);
    printf("log messages: %lu\n", log_count);
    close_library(lib);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
