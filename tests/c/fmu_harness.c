/*
 * A whole FMU life cycle from C, as an importer runs it, for FMI 2.0 or (compiled with
 * -DFMI_VERSION=3) FMI 3.0: the target of the memory checkers (valgrind, AddressSanitizer,
 * UndefinedBehaviorSanitizer) and, built for Windows, of wine.
 *
 *     fmu_harness BINARY GUID-OR-TOKEN [REPEAT [NX]]
 *
 * loads the FMU's shared library (dlopen or LoadLibrary), resolves every function by name
 * (for FMI 3.0 every function of fmi3Functions.h must be exported), and runs: a co-simulation
 * instance through initialisation, steps with changing rpm, FMU state get/set/serialise/
 * deserialise (the continuation from a restored state must be bit for bit the original),
 * refused bad calls and recovery from them, terminate, reset and a second run; then a Model
 * Exchange instance integrated by a small RK4 loop here. For FMI 3.0 the co-simulation
 * instance also has an intermediate-update callback (called once per RK4 sub-step, reading an
 * output each time) and makes an early return and the step that continues from it. It prints
 * the final outputs as exact decimal numbers and "N passed, N failed". Exit status 0 only if
 * every check passed. NX is the number of continuous states (default 13, the core's; a model
 * extension may append more). Drivers: tests/fmu/test_fmu_robustness.py,
 * tests/packaging/test_fmu_platforms.py, test_fmi3_platforms.py and test_wheels.py.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef FMI_VERSION
#define FMI_VERSION 2
#endif

#if FMI_VERSION == 3
#include "fmi3Functions.h"
typedef fmi3Instance Instance;
typedef fmi3Float64 Real;
typedef fmi3ValueReference ValueReference;
typedef fmi3FMUState State;
typedef fmi3Byte Byte;
typedef fmi3Status Status;
#define FMI_OK fmi3OK
#define FMI_ERROR fmi3Error
#define FMI_TRUE fmi3True
#define FMI_FALSE fmi3False
#define VERSION "3.0"
#elif FMI_VERSION == 2
#include "fmi2Functions.h"
typedef fmi2Component Instance;
typedef fmi2Real Real;
typedef fmi2ValueReference ValueReference;
typedef fmi2FMUstate State;
typedef fmi2Byte Byte;
typedef fmi2Status Status;
#define FMI_OK fmi2OK
#define FMI_ERROR fmi2Error
#define FMI_TRUE fmi2True
#define FMI_FALSE fmi2False
#define VERSION "2.0"
/* FMI 2.0's spelling of the functions both versions have, so the code below reads once. */
#define GetFMUState GetFMUstate
#define SetFMUState SetFMUstate
#define FreeFMUState FreeFMUstate
#define SerializedFMUStateSize SerializedFMUstateSize
#define SerializeFMUState SerializeFMUstate
#define DeserializeFMUState DeSerializeFMUstate
#define GetContinuousStateDerivatives GetDerivatives
#else
#error "FMI_VERSION is 2 or 3"
#endif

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

/* Value references of fmu_src/Quadcopter/model.toml used here. */
enum {
    VR_TIME = 0, VR_N1 = 1, VR_N2 = 2, VR_N3 = 3, VR_N4 = 4, VR_Z = 12, VR_PHI = 13, VR_R = 21,
    VR_FORMULATION = 110
};
static const ValueReference OUTPUTS[] = {10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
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

/* Touch every byte of a message, so that a checker sees an unterminated or freed string. */
static void count_message(const char *category, const char *message)
{
    log_count += (unsigned long)(strlen(category) + strlen(message) > 0);
}

#if FMI_VERSION == 3
/* Every function of the FMI 3.0 API must be exported, whether this FMU provides it or not. */
static const char *const ALL_FUNCTIONS[] = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation", "fmi3InstantiateScheduledExecution", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3EnterEventMode",
    "fmi3Terminate", "fmi3Reset", "fmi3GetFloat32", "fmi3GetFloat64", "fmi3GetInt8",
    "fmi3GetUInt8", "fmi3GetInt16", "fmi3GetUInt16", "fmi3GetInt32", "fmi3GetUInt32",
    "fmi3GetInt64", "fmi3GetUInt64", "fmi3GetBoolean", "fmi3GetString", "fmi3GetBinary",
    "fmi3GetClock", "fmi3SetFloat32", "fmi3SetFloat64", "fmi3SetInt8", "fmi3SetUInt8",
    "fmi3SetInt16", "fmi3SetUInt16", "fmi3SetInt32", "fmi3SetUInt32", "fmi3SetInt64",
    "fmi3SetUInt64", "fmi3SetBoolean", "fmi3SetString", "fmi3SetBinary", "fmi3SetClock",
    "fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies", "fmi3GetFMUState",
    "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState", "fmi3DeserializeFMUState", "fmi3GetDirectionalDerivative",
    "fmi3GetAdjointDerivative", "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
    "fmi3GetIntervalDecimal", "fmi3GetIntervalFraction", "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction", "fmi3SetIntervalDecimal", "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal", "fmi3SetShiftFraction", "fmi3EvaluateDiscreteStates",
    "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep",
    "fmi3SetTime", "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
    "fmi3GetEventIndicators", "fmi3GetContinuousStates", "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfEventIndicators", "fmi3GetNumberOfContinuousStates", "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives", "fmi3DoStep", "fmi3ActivateModelPartition"};
#define N_ALL_FUNCTIONS (sizeof ALL_FUNCTIONS / sizeof ALL_FUNCTIONS[0])

/* The functions called here. */
#define FUNCTIONS(X)                                                                        \
    X(GetVersion) X(SetDebugLogging) X(InstantiateModelExchange) X(InstantiateCoSimulation) \
    X(FreeInstance) X(EnterInitializationMode) X(ExitInitializationMode) X(EnterEventMode)  \
    X(Terminate) X(Reset) X(GetFloat64) X(SetFloat64) X(SetInt32) X(GetFMUState)           \
    X(SetFMUState) X(FreeFMUState) X(SerializedFMUStateSize) X(SerializeFMUState)          \
    X(DeserializeFMUState) X(UpdateDiscreteStates) X(EnterContinuousTimeMode)              \
    X(CompletedIntegratorStep) X(SetTime) X(SetContinuousStates)                           \
    X(GetContinuousStateDerivatives) X(GetEventIndicators) X(GetContinuousStates)          \
    X(GetNominalsOfContinuousStates) X(GetNumberOfContinuousStates) X(DoStep)              \
    X(EnterConfigurationMode)
#define PREFIX "fmi3"
#define TYPE_OF(name) fmi3##name##TYPE
#else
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
#define PREFIX "fmi2"
#define TYPE_OF(name) fmi2##name##TYPE
#endif

typedef struct {
#define FIELD(name) TYPE_OF(name) *name;
    FUNCTIONS(FIELD)
#undef FIELD
} Api;

/* dlsym gives an object pointer; ISO C has no cast from it to a function pointer, so the
 * bytes are copied (POSIX guarantees the two have the same representation). */
static int load_api(Library lib, Api *api)
{
    int missing = 0;
    void *address;
#if FMI_VERSION == 3
    size_t i;
    for (i = 0; i < N_ALL_FUNCTIONS; ++i)
        if (symbol(lib, ALL_FUNCTIONS[i]) == NULL) {
            printf("FAIL missing export %s\n", ALL_FUNCTIONS[i]);
            ++missing;
        }
#endif
#define RESOLVE(name)                                                                       \
    address = symbol(lib, PREFIX #name);                                                    \
    memcpy(&api->name, &address, sizeof address);                                           \
    if (address == NULL) {                                                                  \
        printf("FAIL missing export " PREFIX #name "\n");                                   \
        ++missing;                                                                          \
    }
    FUNCTIONS(RESOLVE)
#undef RESOLVE
    return missing;
}

/* ---- the calls whose arguments differ between the versions -------------------------- */

static Status set_reals(const Api *api, Instance c, const ValueReference *vr, size_t n,
                        const Real *values)
{
#if FMI_VERSION == 3
    return api->SetFloat64(c, vr, n, values, n);
#else
    return api->SetReal(c, vr, n, values);
#endif
}

static Status get_reals(const Api *api, Instance c, const ValueReference *vr, size_t n,
                        Real *values)
{
#if FMI_VERSION == 3
    return api->GetFloat64(c, vr, n, values, n);
#else
    return api->GetReal(c, vr, n, values);
#endif
}

static Status set_formulation(const Api *api, Instance c, int formulation)
{
    const ValueReference vr = VR_FORMULATION;
#if FMI_VERSION == 3
    const fmi3Int32 value = formulation;
    return api->SetInt32(c, &vr, 1, &value, 1);
#else
    const fmi2Integer value = formulation;
    return api->SetInteger(c, &vr, 1, &value);
#endif
}

/* The experiment's set-up and the initialisation mode (one call in FMI 3.0, two in 2.0). */
static void enter_initialization(const Api *api, Instance c, int tolerance_defined,
                                 double tolerance, int stop_defined, double stop,
                                 const char *what)
{
#if FMI_VERSION == 3
    CHECK(api->EnterInitializationMode(c, tolerance_defined ? FMI_TRUE : FMI_FALSE, tolerance, 0.0,
                                       stop_defined ? FMI_TRUE : FMI_FALSE, stop) == FMI_OK, what);
#else
    CHECK(api->SetupExperiment(c, tolerance_defined ? FMI_TRUE : FMI_FALSE, tolerance, 0.0,
                               stop_defined ? FMI_TRUE : FMI_FALSE, stop) == FMI_OK, "setupExperiment");
    CHECK(api->EnterInitializationMode(c) == FMI_OK, what);
#endif
}

/* One doStep; FMI 3.0's flags say whether it returned early and where it ended. */
static Status do_step(const Api *api, Instance c, double t, double h, int *early, double *last)
{
#if FMI_VERSION == 3
    fmi3Boolean event = fmi3True, terminate = fmi3True, returned_early = fmi3True;
    fmi3Float64 last_time = -1.0;
    fmi3Status status = api->DoStep(c, t, h, fmi3True, &event, &terminate, &returned_early,
                                    &last_time);
    if (status == fmi3OK && (event || terminate)) status = fmi3Fatal;
    if (early != NULL) *early = returned_early;
    if (last != NULL) *last = last_time;
    return status;
#else
    if (early != NULL) *early = 0;
    if (last != NULL) *last = t + h;
    return api->DoStep(c, t, h, fmi2True);
#endif
}

#if FMI_VERSION == 3
static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env; (void)status;
    count_message(category, message);
}

/* What the intermediate-update callback sees and does. */
typedef struct {
    const Api *api;
    fmi3Instance c;
    long updates;
    double last_time;
    int reads_ok;
    double early_at; /* ask for an early return at this time (< 0: never) */
} Watch;

static void intermediate_update(fmi3InstanceEnvironment env, fmi3Float64 time,
                                fmi3Boolean set_requested, fmi3Boolean get_allowed,
                                fmi3Boolean step_finished, fmi3Boolean can_return_early,
                                fmi3Boolean *early_requested, fmi3Float64 *early_time)
{
    Watch *w = (Watch *)env;
    const fmi3ValueReference vr = VR_Z;
    fmi3Float64 z = NAN;
    ++w->updates;
    w->reads_ok &= time > w->last_time && !set_requested && get_allowed && step_finished;
    w->last_time = time;
    w->reads_ok &= w->api->GetFloat64(w->c, &vr, 1, &z, 1) == fmi3OK && isfinite(z);
    if (w->early_at >= 0.0 && can_return_early) {
        *early_requested = fmi3True;
        *early_time = w->early_at;
    }
}

static Watch watch = {NULL, NULL, 0, -1.0, 1, -1.0};

static Instance instantiate_co_simulation(const Api *api, const char *token)
{
    const fmi3ValueReference required[1] = {VR_Z};
    Watch fresh = {NULL, NULL, 0, -1.0, 1, -1.0};
    watch = fresh; /* each run's instance is watched from its start */
    watch.api = api;
    watch.c = api->InstantiateCoSimulation("cs", token, "", fmi3False, fmi3True, fmi3False,
                                           fmi3True, required, 1, &watch, log_message,
                                           intermediate_update);
    return watch.c;
}

static Instance instantiate_model_exchange(const Api *api, const char *token)
{
    return api->InstantiateModelExchange("me", token, "", fmi3False, fmi3True, NULL,
                                         log_message);
}

static int wrong_token_refused(const Api *api)
{
    return api->InstantiateCoSimulation("x", "{wrong}", "", fmi3False, fmi3False, fmi3False,
                                        fmi3False, NULL, 0, NULL, log_message, NULL) == NULL;
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)status;
    count_message(category, message);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static Instance instantiate_co_simulation(const Api *api, const char *guid)
{
    return api->Instantiate("cs", fmi2CoSimulation, guid, "", &CALLBACKS, fmi2False, fmi2True);
}

static Instance instantiate_model_exchange(const Api *api, const char *guid)
{
    return api->Instantiate("me", fmi2ModelExchange, guid, "", &CALLBACKS, fmi2False,
                            fmi2True);
}

static int wrong_token_refused(const Api *api)
{
    return api->Instantiate("x", fmi2CoSimulation, "{wrong}", "", &CALLBACKS, fmi2False,
                            fmi2False) == NULL;
}
#endif

/* ---- the life cycle, the same for both ---------------------------------------------- */

static void set_rpm(const Api *api, Instance c, int k)
{
    const ValueReference vr[4] = {VR_N1, VR_N2, VR_N3, VR_N4};
    Real n[4];
    n[0] = 3760.0 + 5.0 * sin(0.1 * k);
    n[1] = 3759.0 + 3.0 * cos(0.07 * k);
    n[2] = 3761.0;
    n[3] = 3760.0 - 4.0 * sin(0.05 * k);
    CHECK(set_reals(api, c, vr, 4, n) == FMI_OK, "set rpm");
}

/* Steps k0..k1-1 of 10 ms with the rpm of step k, and returns the outputs at the end. */
static void fly(const Api *api, Instance c, int k0, int k1, Real out[N_OUTPUTS])
{
    int k, ok = 1, early;
    for (k = k0; k < k1; ++k) {
        set_rpm(api, c, k);
        ok &= do_step(api, c, 0.01 * k, 0.01, &early, NULL) == FMI_OK && !early;
    }
    CHECK(ok, "doStep");
    CHECK(get_reals(api, c, OUTPUTS, N_OUTPUTS, out) == FMI_OK, "getReal outputs");
}

static int all_finite(const Real *v, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void co_simulation(const Api *api, const char *guid, Real final_out[N_OUTPUTS])
{
    Instance c = instantiate_co_simulation(api, guid);
    Real a[N_OUTPUTS], b[N_OUTPUTS], bad = NAN;
    State saved = NULL, restored = NULL;
    Byte *blob;
    size_t size = 0;
    const ValueReference vr_pose[3] = {VR_Z, VR_PHI, VR_R};
    const Real pose[3] = {2.0, 0.1, 0.3};
    const ValueReference vr_n1 = VR_N1;
#if FMI_VERSION == 3
    const fmi3String categories[1] = {"logCalls"};
    const fmi3ValueReference vr_time = VR_TIME;
    fmi3Float64 last = 0.0, t = 0.0;
    int early = 0;
#else
    const fmi2String categories[1] = {"logStatusError"};
    fmi2Real value;
    fmi2Boolean terminated = fmi2True;
    fmi2Status status = fmi2Fatal;
#endif
    CHECK(c != NULL, "instantiate co-simulation");
    if (c == NULL) return;
    CHECK(api->SetDebugLogging(c, FMI_TRUE, 1, categories) == FMI_OK, "setDebugLogging");
#if FMI_VERSION == 2
    CHECK(api->SetDebugLogging(c, fmi2True, 0, NULL) == fmi2OK, "setDebugLogging all");
#endif
    CHECK(set_reals(api, c, vr_pose, 3, pose) == FMI_OK, "start values");
    CHECK(set_formulation(api, c, 2) == FMI_OK, "formulation");
    enter_initialization(api, c, 0, 0.0, 1, 100.0, "enterInitializationMode");
    CHECK(api->ExitInitializationMode(c) == FMI_OK, "exitInitializationMode");
    fly(api, c, 0, 100, a);
#if FMI_VERSION == 3
    /* internal_step 1 ms: ten sub-steps, ten updates per step of 10 ms. */
    CHECK(watch.updates == 1000 && fabs(watch.last_time - 1.0) < 1e-12 && watch.reads_ok,
          "an intermediate update after every sub-step, reading Z");
#endif

    /* Save, serialise, deserialise; the continuation from either is the original's. */
    CHECK(api->GetFMUState(c, &saved) == FMI_OK && saved != NULL, "getFMUstate");
    CHECK(api->SerializedFMUStateSize(c, saved, &size) == FMI_OK && size > 0, "state size");
    blob = (Byte *)malloc(size);
    CHECK(api->SerializeFMUState(c, saved, blob, size) == FMI_OK, "serialize");
    CHECK(api->DeserializeFMUState(c, blob, size, &restored) == FMI_OK, "deserialize");
    free(blob);
    fly(api, c, 100, 200, a);
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "setFMUstate");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "continuation from the saved state is bit-identical");
    CHECK(api->SetFMUState(c, restored) == FMI_OK, "setFMUstate deserialised");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "continuation from the deserialised state too");

#if FMI_VERSION == 3
    /* An early return at 2.0035 s ends the step from 2 s at the sub-step end 2.004 s; the
     * next step goes on from there, a step from the old end is refused. */
    watch.early_at = 2.0035;
    CHECK(do_step(api, c, 2.0, 0.01, &early, &last) == fmi3OK && early &&
          fabs(last - 2.004) < 1e-12, "early return at the next sub-step end");
    watch.early_at = -1.0;
    CHECK(api->GetFloat64(c, &vr_time, 1, &t, 1) == fmi3OK && t == last, "time is there");
    CHECK(do_step(api, c, last, 2.01 - last, &early, &last) == fmi3OK && !early &&
          fabs(last - 2.01) < 1e-12, "the next step continues from lastSuccessfulTime");
#endif

    /* Refused calls, each followed by recovery through the saved state. */
    CHECK(set_reals(api, c, &vr_n1, 1, &bad) == FMI_ERROR, "NaN rpm refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
    CHECK(set_reals(api, c, OUTPUTS, 1, &bad) == FMI_ERROR, "start value after init refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
    CHECK(do_step(api, c, 1.0, -0.01, NULL, NULL) == FMI_ERROR, "negative step refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
    CHECK(do_step(api, c, 5.0, 0.01, NULL, NULL) == FMI_ERROR, "wrong time refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
#if FMI_VERSION == 2
    CHECK(api->GetReal(c, NULL, 1, &value) == fmi2Error, "NULL vr refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
#endif
    CHECK(api->DeserializeFMUState(c, (const Byte *)"garbage", 7, &restored) == FMI_ERROR,
          "garbage state refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
#if FMI_VERSION == 3
    CHECK(api->EnterContinuousTimeMode(c) == fmi3Error, "Model Exchange call refused");
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
    CHECK(api->EnterConfigurationMode(c) == fmi3Error, "no configuration mode");
#else
    CHECK(api->EnterEventMode(c) == fmi2Error, "Model Exchange call refused");
#endif
    CHECK(api->SetFMUState(c, saved) == FMI_OK, "recover");
    fly(api, c, 100, 200, b);
    CHECK(memcmp(a, b, sizeof a) == 0, "after recovery the flight is unchanged");

#if FMI_VERSION == 2
    CHECK(api->GetRealStatus(c, fmi2LastSuccessfulTime, &value) == fmi2OK &&
          fabs(value - 2.0) < 1e-12, "last successful time");
    CHECK(api->GetBooleanStatus(c, fmi2Terminated, &terminated) == fmi2OK && !terminated,
          "terminated status");
    CHECK(api->GetStatus(c, fmi2PendingStatus, &status) == fmi2Discard,
          "a status kind that is not an fmi2Status is discarded");
#endif
    CHECK(api->FreeFMUState(c, &saved) == FMI_OK && saved == NULL, "freeFMUstate");
    CHECK(api->FreeFMUState(c, &restored) == FMI_OK, "freeFMUstate deserialised");
    CHECK(api->Terminate(c) == FMI_OK, "terminate");

    /* Reset and a second, plain run. */
    CHECK(api->Reset(c) == FMI_OK, "reset");
    enter_initialization(api, c, 0, 0.0, 0, 0.0, "init 2");
    CHECK(api->ExitInitializationMode(c) == FMI_OK, "exit init 2");
    fly(api, c, 0, 300, final_out);
    CHECK(all_finite(final_out, N_OUTPUTS), "outputs finite");
    CHECK(api->Terminate(c) == FMI_OK, "terminate 2");
    api->FreeInstance(c);
}

static void model_exchange(const Api *api, const char *guid, Real out[N_OUTPUTS])
{
    Instance c = instantiate_model_exchange(api, guid);
    Real x[MAX_NX], k1[MAX_NX], k2[MAX_NX], k3[MAX_NX], k4[MAX_NX], xs[MAX_NX];
    Real nominal[MAX_NX];
    const ValueReference vr_rpm[2] = {VR_N1, VR_N3};
    const Real rpm[2] = {3759.0, 3761.0};
    const double h = 1e-3;
    int k, ok = 1;
    size_t i;
#if FMI_VERSION == 3
    fmi3Boolean enter_event = fmi3True, terminate = fmi3True;
    fmi3Boolean flags[5] = {fmi3True, fmi3True, fmi3True, fmi3True, fmi3True};
    fmi3Float64 next_time = -1.0;
    size_t nx = 0;
#else
    fmi2Boolean enter_event = fmi2True, terminate = fmi2True;
    fmi2EventInfo info;
#endif
    CHECK(c != NULL, "instantiate Model Exchange");
    if (c == NULL) return;
#if FMI_VERSION == 3
    CHECK(api->GetNumberOfContinuousStates(c, &nx) == fmi3OK && nx == NX, "number of states");
#endif
    CHECK(api->GetNominalsOfContinuousStates(c, nominal, NX) == FMI_OK, "nominals");
    CHECK(set_reals(api, c, vr_rpm, 2, rpm) == FMI_OK, "rpm");
    enter_initialization(api, c, 1, 1e-8, 0, 0.0, "init");
    CHECK(api->ExitInitializationMode(c) == FMI_OK, "exit init");
#if FMI_VERSION == 3
    CHECK(api->UpdateDiscreteStates(c, &flags[0], &flags[1], &flags[2], &flags[3], &flags[4],
                                    &next_time) == fmi3OK &&
          !flags[0] && !flags[1] && !flags[2] && !flags[3] && !flags[4],
          "updateDiscreteStates");
#else
    CHECK(api->NewDiscreteStates(c, &info) == fmi2OK && !info.newDiscreteStatesNeeded &&
          !info.nextEventTimeDefined, "newDiscreteStates");
#endif
    CHECK(api->EnterContinuousTimeMode(c) == FMI_OK, "continuous-time mode");
    CHECK(api->GetContinuousStates(c, x, NX) == FMI_OK, "states");
    CHECK(api->GetEventIndicators(c, NULL, 0) == FMI_OK, "no event indicators");
    /* One second of classical RK4, the importer's own integrator. */
    for (k = 0; k < 1000; ++k) {
        const double t = k * h;
        ok &= api->SetTime(c, t) == FMI_OK;
        ok &= api->SetContinuousStates(c, x, NX) == FMI_OK;
        ok &= api->GetContinuousStateDerivatives(c, k1, NX) == FMI_OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
        ok &= api->SetTime(c, t + 0.5 * h) == FMI_OK;
        ok &= api->SetContinuousStates(c, xs, NX) == FMI_OK;
        ok &= api->GetContinuousStateDerivatives(c, k2, NX) == FMI_OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
        ok &= api->SetContinuousStates(c, xs, NX) == FMI_OK;
        ok &= api->GetContinuousStateDerivatives(c, k3, NX) == FMI_OK;
        for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
        ok &= api->SetTime(c, t + h) == FMI_OK;
        ok &= api->SetContinuousStates(c, xs, NX) == FMI_OK;
        ok &= api->GetContinuousStateDerivatives(c, k4, NX) == FMI_OK;
        for (i = 0; i < NX; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        ok &= api->SetContinuousStates(c, x, NX) == FMI_OK;
        ok &= api->CompletedIntegratorStep(c, FMI_TRUE, &enter_event, &terminate) == FMI_OK;
        ok &= !enter_event && !terminate;
    }
    CHECK(ok, "integration through the Model Exchange functions");
    CHECK(get_reals(api, c, OUTPUTS, N_OUTPUTS, out) == FMI_OK, "outputs");
    CHECK(all_finite(out, N_OUTPUTS), "outputs finite");
    CHECK(api->EnterEventMode(c) == FMI_OK, "event mode");
    CHECK(do_step(api, c, 1.0, 0.01, NULL, NULL) == FMI_ERROR, "co-simulation call refused");
    CHECK(api->Reset(c) == FMI_OK, "reset after error");
    enter_initialization(api, c, 0, 0.0, 0, 0.0, "init 2");
    CHECK(api->ExitInitializationMode(c) == FMI_OK, "exit init 2");
    CHECK(api->Terminate(c) == FMI_OK, "terminate");
    api->FreeInstance(c);
}

int main(int argc, char **argv)
{
    Library lib;
    Api api;
    Real cs[N_OUTPUTS], me[N_OUTPUTS];
    int repeat, r;
    size_t i;
    if (argc < 3) {
        fprintf(stderr, "usage: %s BINARY GUID-OR-TOKEN [REPEAT [NX]]\n", argv[0]);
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
    CHECK(strcmp(api.GetVersion(), VERSION) == 0, PREFIX "GetVersion");
#if FMI_VERSION == 2
    CHECK(strcmp(api.GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform");
#endif
    CHECK(wrong_token_refused(&api), "wrong GUID or instantiation token refused");
    for (r = 0; r < repeat; ++r) {
        co_simulation(&api, argv[2], cs);
        model_exchange(&api, argv[2], me);
    }
    for (i = 0; i < N_OUTPUTS; ++i) printf("cs %u %.17g\n", (unsigned)OUTPUTS[i], cs[i]);
    for (i = 0; i < N_OUTPUTS; ++i) printf("me %u %.17g\n", (unsigned)OUTPUTS[i], me[i]);
    printf("log messages: %lu\n", log_count);
    close_library(lib);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
