/*
 * FMI 3.0 face of the shared glue (fmu_glue.h): Model Exchange and co-simulation, the same
 * instance, state machine, checks, logging and FMU states as the FMI 2.0 face, exported under
 * the fmi3 names with the standard's types and state tables (FMI 3.0, sections 3.2 and 4.2).
 *
 * What FMI 3.0 adds and this FMU does with it:
 * - Co-simulation calls the importer's intermediate-update callback after every internal RK4
 *   sub-step (providesIntermediateUpdate), at the sub-step's time t0 + k H / n, with the
 *   instance showing that sub-step's state: the importer may read the outputs it named in
 *   requiredIntermediateVariables. With earlyReturnAllowed it may ask fmi3DoStep to return
 *   early (canReturnEarlyAfterIntermediateUpdate): the step ends at the first sub-step end at
 *   or after the earlyReturnTime it gives (at once if that time has passed), and fmi3DoStep
 *   reports earlyReturn and lastSuccessfulTime, the time the next step starts from. The FMU
 *   never returns early on its own (mightReturnEarlyFromDoStep = false).
 * - The independent variable time has value reference 0 (FMI 3.0 declares it explicitly).
 * - No structural parameters, clocks, event mode in co-simulation, directional or adjoint
 *   derivatives: those functions are refused with fmi3Error and a message saying so.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_glue.h"

typedef char glue_codes_are_fmi3s[(GLUE_ERROR == (int)fmi3Error &&
                                   GLUE_DISCARD == (int)fmi3Discard) ? 1 : -1];
typedef char fmi3_int32_is_int[sizeof(fmi3Int32) == sizeof(int) ? 1 : -1];
typedef char fmi3_vr_is_unsigned[sizeof(fmi3ValueReference) == sizeof(unsigned int) ? 1 : -1];

/* The value reference of the independent variable, time. */
#define TIME_VR 0u

typedef struct {
    GlueInstance glue; /* first: a GlueInstance* is an Fmi3Instance* */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
    fmi3IntermediateUpdateCallback intermediate_update;
    int early_return_allowed;
    /* requiredIntermediateVariables of fmi3InstantiateCoSimulation, by table index. */
    int n_required;
    unsigned char required_real[FMU_NUM_REALS];
    unsigned char required_integer[FMU_NUM_INTEGERS];
} Fmi3Instance;

#define GLUE(c) ((GlueInstance *)(c))

static void log_fmi3(const GlueInstance *inst, GlueStatus status, const char *category,
                     const char *message)
{
    const Fmi3Instance *f = (const Fmi3Instance *)inst;
    if (f->log_message == NULL) return;
    f->log_message(f->env, (fmi3Status)status, category, message);
}

/* FMI 3.0 has no memory callbacks: the C library's. */
static void *allocate_fmi3(const GlueInstance *inst, size_t n, size_t size)
{
    (void)inst;
    return calloc(n, size);
}

static void release_fmi3(const GlueInstance *inst, void *p)
{
    (void)inst;
    free(p);
}

/* The serialised layout's version is the last character. */
static const GlueFace FACE = {"fmi3", log_fmi3, allocate_fmi3, release_fmi3,
                              {'Q', 'U', 'A', 'D', 'F', 'M', 'I', '3'}};

#define ENTER(c, fn, allowed) GLUE_ENTER_OR_RETURN(c, fn, allowed, GLUE_EITHER, fmi3Error)
#define ENTER_FOR(c, fn, allowed, type) GLUE_ENTER_OR_RETURN(c, fn, allowed, type, fmi3Error)

/* A function this FMU does not provide: fmi3Error with the reason, in any phase. */
#define REFUSE(c, fn, reason)                                                               \
    do {                                                                                    \
        ENTER(c, fn, PH_ANY_LIVE);                                                          \
        return (fmi3Status)glue_fail(GLUE(c), "%s: %s", fn, reason);                        \
    } while (0)

/* ---- inquiry, logging, life cycle ------------------------------------------------------- */

FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[])
{
    ENTER(c, "fmi3SetDebugLogging", PH_ANY_LIVE);
    return (fmi3Status)glue_set_debug_logging(GLUE(c), "fmi3SetDebugLogging", loggingOn,
                                              nCategories, categories);
}

static void instantiate_failed(fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                               const char *fn, const char *why)
{
    char buf[300];
    if (log == NULL) return;
    strcpy(buf, fn);
    strcat(buf, ": ");
    strncat(buf, why, sizeof buf - strlen(buf) - 1);
    log(env, fmi3Error, "logStatusError", buf);
}

/* Both interfaces' instantiation: the checks, the instance, its defaults. */
static Fmi3Instance *instantiate(const char *fn, int fmu_type, fmi3String instanceName,
                                 fmi3String instantiationToken, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    Fmi3Instance *inst;
    char *name_copy;
    size_t len;
    if (instanceName == NULL || instanceName[0] == '\0') {
        instantiate_failed(env, log, fn, "instanceName must be a non-empty string");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, FMU_GUID) != 0) {
        instantiate_failed(env, log, fn, "instantiationToken does not match this binary's "
                           "modelDescription.xml (" FMU_GUID ")");
        return NULL;
    }
    len = strlen(instanceName);
    inst = (Fmi3Instance *)calloc(1, sizeof(Fmi3Instance));
    name_copy = (char *)malloc(len + 1);
    if (inst == NULL || name_copy == NULL) {
        free(inst);
        free(name_copy);
        instantiate_failed(env, log, fn, "out of memory");
        return NULL;
    }
    memcpy(name_copy, instanceName, len + 1);
    inst->env = env;
    inst->log_message = log;
    glue_init(&inst->glue, &FACE, name_copy, fmu_type, loggingOn);
    glue_log(&inst->glue, GLUE_OK, FMU_LOG_CALLS, "%s: %s instance \"%.80s\"", fn,
             glue_type_name(fmu_type), instanceName);
    return inst;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                                      fmi3String instantiationToken,
                                                      fmi3String resourcePath,
                                                      fmi3Boolean visible,
                                                      fmi3Boolean loggingOn,
                                                      fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    if (!FMU_MODEL_EXCHANGE) {
        instantiate_failed(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange",
                           "this FMU offers co-simulation only");
        return NULL;
    }
    return instantiate("fmi3InstantiateModelExchange", GLUE_MODEL_EXCHANGE, instanceName,
                       instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    static const char fn[] = "fmi3InstantiateCoSimulation";
    Fmi3Instance *inst;
    size_t i;
    (void)resourcePath;
    (void)visible;
    if (eventModeUsed) {
        instantiate_failed(instanceEnvironment, logMessage, fn, "eventModeUsed = true, but "
                           "this FMU has no event mode in co-simulation (hasEventMode = false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0 && requiredIntermediateVariables == NULL) {
        instantiate_failed(instanceEnvironment, logMessage, fn,
                           "requiredIntermediateVariables is NULL with "
                           "nRequiredIntermediateVariables > 0");
        return NULL;
    }
    /* Only the outputs are declared intermediateUpdate = true. */
    for (i = 0; i < nRequiredIntermediateVariables; ++i) {
        const unsigned int vr = requiredIntermediateVariables[i];
        const int k = fmu_real_index(vr);
        if (k < 0 || FMU_REALS[k].causality != FMU_CAUSALITY_OUTPUT) {
            instantiate_failed(instanceEnvironment, logMessage, fn,
                               "requiredIntermediateVariables names a value reference that is "
                               "not an output (only outputs have intermediateUpdate = true)");
            return NULL;
        }
    }
    inst = instantiate(fn, GLUE_CO_SIMULATION, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
    if (inst == NULL) return NULL;
    inst->intermediate_update = intermediateUpdate;
    inst->early_return_allowed = earlyReturnAllowed ? 1 : 0;
    for (i = 0; i < nRequiredIntermediateVariables; ++i)
        inst->required_real[fmu_real_index(requiredIntermediateVariables[i])] = 1;
    inst->n_required = (int)nRequiredIntermediateVariables;
    return inst;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    instantiate_failed(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution",
                       "this FMU offers Model Exchange and co-simulation only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance c)
{
    GlueInstance *inst = GLUE(c);
    if (inst == NULL) return;
    if (inst->s.phase == PH_INTERMEDIATE) {
        /* Freeing the instance inside fmi3DoStep would pull it from under the step. */
        glue_fail(inst, "fmi3FreeInstance may not be called in the %s state",
                  glue_phase_name(inst->s.phase));
        return;
    }
    glue_log(inst, GLUE_OK, FMU_LOG_CALLS, "fmi3FreeInstance");
    free(inst->instance_name);
    free(inst);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime)
{
    (void)toleranceDefined; /* fixed-step RK4: the internal step sets the accuracy */
    (void)tolerance;
    ENTER(c, "fmi3EnterInitializationMode", PH_INSTANTIATED);
    if (glue_setup_experiment(GLUE(c), "fmi3EnterInitializationMode", startTime,
                              stopTimeDefined, stopTime) != GLUE_OK)
        return fmi3Error;
    glue_enter_initialization_mode(GLUE(c));
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    ENTER(c, "fmi3ExitInitializationMode", PH_INIT);
    return (fmi3Status)glue_exit_initialization_mode(GLUE(c), "fmi3ExitInitializationMode");
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    ENTER_FOR(c, "fmi3EnterEventMode", PH_CONT, GLUE_MODEL_EXCHANGE);
    GLUE(c)->s.phase = PH_EVENT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance c)
{
    ENTER(c, "fmi3Terminate", PH_STEP_COMPLETE | PH_EVENT | PH_CONT);
    GLUE(c)->s.phase = PH_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance c)
{
    ENTER(c, "fmi3Reset", PH_ANY_LIVE);
    glue_reset(GLUE(c));
    return fmi3OK;
}

/* ---- getting and setting variables ---------------------------------------------------- */

/* The common entry of the getters and setters: phase, arrays, nValues (this FMU has no
 * arrays: one value per value reference) and, inside an intermediate update, the variables
 * the importer asked for. */
static fmi3Status enter_access(fmi3Instance c, const char *fn, int allowed,
                               const fmi3ValueReference vr[], size_t nvr, const void *values,
                               size_t nValues)
{
    Fmi3Instance *f = (Fmi3Instance *)c;
    size_t i;
    ENTER(c, fn, allowed);
    if (glue_check_arrays(GLUE(c), fn, vr, nvr, values) != GLUE_OK) return fmi3Error;
    if (nValues != nvr)
        return (fmi3Status)glue_fail(GLUE(c), "%s: nValues = %lu, expected nValueReferences = "
                                     "%lu (this FMU has no arrays)", fn,
                                     (unsigned long)nValues, (unsigned long)nvr);
    if (f->glue.s.phase == PH_INTERMEDIATE)
        for (i = 0; i < nvr; ++i) {
            const int k = fmu_real_index(vr[i]);
            if (k < 0 || !f->required_real[k])
                return (fmi3Status)glue_fail(GLUE(c), "%s: value reference %u is not among "
                                             "the requiredIntermediateVariables", fn, vr[i]);
        }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Float64 values[], size_t nValues)
{
    static const char fn[] = "fmi3GetFloat64";
    size_t i;
    if (enter_access(c, fn, PH_READABLE | PH_INTERMEDIATE, vr, nvr, values, nValues) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == TIME_VR)
            values[i] = GLUE(c)->s.time;
        else if (glue_get_reals(GLUE(c), fn, &vr[i], 1, &values[i]) != GLUE_OK)
            return fmi3Error;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Float64 values[], size_t nValues)
{
    static const char fn[] = "fmi3SetFloat64";
    size_t i;
    if (enter_access(c, fn, PH_INPUTS_SETTABLE, vr, nvr, values, nValues) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; ++i)
        if (vr[i] == TIME_VR)
            return (fmi3Status)glue_fail(GLUE(c), "%s: time (value reference 0) is the "
                                         "independent variable: it cannot be set", fn);
    return (fmi3Status)glue_set_reals(GLUE(c), fn, vr, nvr, values);
}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Int32 values[], size_t nValues)
{
    if (enter_access(c, "fmi3GetInt32", PH_READABLE | PH_INTERMEDIATE, vr, nvr, values,
                     nValues) != fmi3OK)
        return fmi3Error;
    return (fmi3Status)glue_get_integers(GLUE(c), "fmi3GetInt32", vr, nvr, values);
}

FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 values[], size_t nValues)
{
    if (enter_access(c, "fmi3SetInt32", PH_DISCRETE_SETTABLE, vr, nvr, values, nValues) !=
        fmi3OK)
        return fmi3Error;
    return (fmi3Status)glue_set_integers(GLUE(c), "fmi3SetInt32", vr, nvr, values);
}

/* The types of which this FMU has no variables: every value reference is unknown. */
#define NO_VARIABLES(Type, type_name, ctype)                                                \
    FMI3_Export fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[],     \
                                         size_t nvr, ctype values[], size_t nValues)        \
    {                                                                                       \
        if (enter_access(c, "fmi3Get" #Type, PH_READABLE | PH_INTERMEDIATE, vr, nvr, values, \
                         nValues) != fmi3OK)                                                \
            return fmi3Error;                                                               \
        return (fmi3Status)glue_no_variables(GLUE(c), "fmi3Get" #Type, type_name, vr, nvr,   \
                                             values);                                       \
    }                                                                                       \
    FMI3_Export fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[],     \
                                         size_t nvr, const ctype values[], size_t nValues)  \
    {                                                                                       \
        if (enter_access(c, "fmi3Set" #Type, PH_DISCRETE_SETTABLE, vr, nvr, values,          \
                         nValues) != fmi3OK)                                                \
            return fmi3Error;                                                               \
        return (fmi3Status)glue_no_variables(GLUE(c), "fmi3Set" #Type, type_name, vr, nvr,   \
                                             values);                                       \
    }

NO_VARIABLES(Float32, "Float32", fmi3Float32)
NO_VARIABLES(Int8, "Int8", fmi3Int8)
NO_VARIABLES(UInt8, "UInt8", fmi3UInt8)
NO_VARIABLES(Int16, "Int16", fmi3Int16)
NO_VARIABLES(UInt16, "UInt16", fmi3UInt16)
NO_VARIABLES(UInt32, "UInt32", fmi3UInt32)
NO_VARIABLES(Int64, "Int64", fmi3Int64)
NO_VARIABLES(UInt64, "UInt64", fmi3UInt64)
NO_VARIABLES(Boolean, "Boolean", fmi3Boolean)
NO_VARIABLES(String, "String", fmi3String)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    if (enter_access(c, "fmi3GetBinary", PH_READABLE | PH_INTERMEDIATE, vr, nvr, values,
                     nValues) != fmi3OK)
        return fmi3Error;
    return (fmi3Status)glue_no_variables(GLUE(c), "fmi3GetBinary", "Binary", vr, nvr, values);
}

FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[],
                                     size_t nValues)
{
    (void)valueSizes;
    if (enter_access(c, "fmi3SetBinary", PH_DISCRETE_SETTABLE, vr, nvr, values, nValues) !=
        fmi3OK)
        return fmi3Error;
    return (fmi3Status)glue_no_variables(GLUE(c), "fmi3SetBinary", "Binary", vr, nvr, values);
}

#define NO_CLOCKS "this FMU has no clocks"

FMI3_Export fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    REFUSE(c, "fmi3GetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    REFUSE(c, "fmi3SetClock", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    REFUSE(c, "fmi3GetNumberOfVariableDependencies", "the dependencies are those of "
           "modelDescription.xml's ModelStructure (providesPerElementDependencies = false)");
}

FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[],
                                                   size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    REFUSE(c, "fmi3GetVariableDependencies", "the dependencies are those of "
           "modelDescription.xml's ModelStructure (providesPerElementDependencies = false)");
}

/* ---- FMU states -------------------------------------------------------------------------- */

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    ENTER(c, "fmi3GetFMUState", PH_ANY_LIVE);
    return (fmi3Status)glue_get_fmu_state(GLUE(c), "fmi3GetFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    ENTER(c, "fmi3SetFMUState", PH_ANY_LIVE);
    return (fmi3Status)glue_set_fmu_state(GLUE(c), "fmi3SetFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    ENTER(c, "fmi3FreeFMUState", PH_ANY_LIVE);
    return (fmi3Status)glue_free_fmu_state(GLUE(c), "fmi3FreeFMUState", FMUState);
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState,
                                                  size_t *size)
{
    ENTER(c, "fmi3SerializedFMUStateSize", PH_ANY_LIVE);
    return (fmi3Status)glue_serialized_size_of(GLUE(c), "fmi3SerializedFMUStateSize", FMUState,
                                               "FMUState", size);
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                             fmi3Byte serializedState[], size_t size)
{
    ENTER(c, "fmi3SerializeFMUState", PH_ANY_LIVE);
    return (fmi3Status)glue_serialize_fmu_state(GLUE(c), "fmi3SerializeFMUState", FMUState,
                                                serializedState, size);
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                               size_t size, fmi3FMUState *FMUState)
{
    ENTER(c, "fmi3DeserializeFMUState", PH_ANY_LIVE);
    return (fmi3Status)glue_deserialize_fmu_state(GLUE(c), "fmi3DeserializeFMUState",
                                                  serializedState, size, FMUState);
}

/* ---- what this FMU does not provide: fmi3_refused.h -------------------------------------- */

#include "fmi3_refused.h"

/* ---- Model Exchange ------------------------------------------------------------------------
 * As in FMI 2.0 (fmi2_glue.c): no events, the quaternion's norm left to the importer's
 * integrator and pulled back to 1 by the derivative. */

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime)
{
    ENTER_FOR(c, "fmi3UpdateDiscreteStates", PH_EVENT, GLUE_MODEL_EXCHANGE);
    if (discreteStatesNeedUpdate == NULL || terminateSimulation == NULL ||
        nominalsOfContinuousStatesChanged == NULL || valuesOfContinuousStatesChanged == NULL ||
        nextEventTimeDefined == NULL || nextEventTime == NULL)
        return (fmi3Status)glue_fail(GLUE(c), "fmi3UpdateDiscreteStates: an output argument "
                                     "is NULL");
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    ENTER_FOR(c, "fmi3EnterContinuousTimeMode", PH_EVENT, GLUE_MODEL_EXCHANGE);
    GLUE(c)->s.phase = PH_CONT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_FOR(c, "fmi3CompletedIntegratorStep", PH_CONT, GLUE_MODEL_EXCHANGE);
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi3Status)glue_fail(GLUE(c), "fmi3CompletedIntegratorStep: %s is NULL",
                                     enterEventMode == NULL ? "enterEventMode"
                                                            : "terminateSimulation");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    ENTER_FOR(c, "fmi3SetTime", PH_EVENT | PH_CONT, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_set_time(GLUE(c), "fmi3SetTime", time);
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance c,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    ENTER_FOR(c, "fmi3SetContinuousStates", PH_CONT, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_set_continuous_states(GLUE(c), "fmi3SetContinuousStates",
                                                  continuousStates, nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{
    ENTER_FOR(c, "fmi3GetContinuousStateDerivatives", PH_DERIVATIVES, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_get_derivatives(GLUE(c), "fmi3GetContinuousStateDerivatives",
                                            derivatives, nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators)
{
    (void)eventIndicators;
    ENTER_FOR(c, "fmi3GetEventIndicators", PH_ME_EVAL, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_get_event_indicators(GLUE(c), "fmi3GetEventIndicators",
                                                 nEventIndicators);
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    ENTER_FOR(c, "fmi3GetContinuousStates", PH_ME_EVAL, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_get_continuous_states(GLUE(c), "fmi3GetContinuousStates",
                                                  continuousStates, nContinuousStates);
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{
    ENTER_FOR(c, "fmi3GetNominalsOfContinuousStates", PH_NOMINALS, GLUE_MODEL_EXCHANGE);
    return (fmi3Status)glue_get_nominals(GLUE(c), "fmi3GetNominalsOfContinuousStates",
                                         nominals, nContinuousStates);
}

/* A count the importer asks for into *out (arg names it in a refusal). */
static fmi3Status give_count(fmi3Instance c, const char *fn, const char *arg, size_t *out,
                             size_t count)
{
    if (out == NULL) return (fmi3Status)glue_fail(GLUE(c), "%s: %s is NULL", fn, arg);
    *out = count;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators)
{
    ENTER_FOR(c, "fmi3GetNumberOfEventIndicators", PH_ANY_LIVE, GLUE_MODEL_EXCHANGE);
    return give_count(c, "fmi3GetNumberOfEventIndicators", "nEventIndicators",
                      nEventIndicators, 0);
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates)
{
    ENTER_FOR(c, "fmi3GetNumberOfContinuousStates", PH_ANY_LIVE, GLUE_MODEL_EXCHANGE);
    return give_count(c, "fmi3GetNumberOfContinuousStates", "nContinuousStates",
                      nContinuousStates, FMU_NX);
}

/* ---- co-simulation ------------------------------------------------------------------------ */

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    REFUSE(c, "fmi3EnterStepMode", "co-simulation goes to step mode directly from "
           "initialisation: this FMU has no event mode in co-simulation (hasEventMode = false)");
}

FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[],
                                                size_t nvr, const fmi3Int32 orders[],
                                                fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    REFUSE(c, "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder = 0)");
}

/* An early return the importer asked for and the step has not reached yet. */
typedef struct {
    int pending;
    double time;
} EarlyReturn;

/* After each sub-step: the importer's callback, in Intermediate Update Mode; whether the
 * step ends here. */
static int intermediate_update(GlueInstance *g, void *ctx, long k, long n, double t_k)
{
    Fmi3Instance *f = (Fmi3Instance *)g;
    EarlyReturn *early = (EarlyReturn *)ctx;
    const double tol = 1e-9 * (t_k > 1.0 ? t_k : (t_k < -1.0 ? -t_k : 1.0));
    const int can_return_early = f->early_return_allowed && k < n;
    fmi3Boolean requested = fmi3False;
    fmi3Float64 requested_time = t_k;
    g->s.phase = PH_INTERMEDIATE;
    f->intermediate_update(f->env, t_k, fmi3False, f->n_required > 0 ? fmi3True : fmi3False,
                           fmi3True, can_return_early ? fmi3True : fmi3False, &requested,
                           &requested_time);
    if (g->s.phase != PH_INTERMEDIATE) return 1; /* a call in the callback failed */
    g->s.phase = PH_STEP_COMPLETE;
    if (!can_return_early) return 0;
    if (requested) {
        early->pending = 1;
        early->time = requested_time;
    }
    /* The step ends at the first sub-step end at or after the requested time. */
    return early->pending && t_k >= early->time - tol;
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime)
{
    Fmi3Instance *f = (Fmi3Instance *)c;
    EarlyReturn early = {0, 0.0};
    double t_end = currentCommunicationPoint + communicationStepSize;
    GlueStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_FOR(c, "fmi3DoStep", PH_STEP_COMPLETE, GLUE_CO_SIMULATION);
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL)
        return (fmi3Status)glue_fail(GLUE(c), "fmi3DoStep: an output argument is NULL");
    status = glue_do_step(GLUE(c), "fmi3DoStep", currentCommunicationPoint,
                          communicationStepSize,
                          f->intermediate_update != NULL ? intermediate_update : NULL, &early,
                          &t_end);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = status == GLUE_OK && t_end < currentCommunicationPoint + communicationStepSize
                       ? fmi3True
                       : fmi3False;
    *lastSuccessfulTime = GLUE(c)->s.time;
    return (fmi3Status)status;
}
