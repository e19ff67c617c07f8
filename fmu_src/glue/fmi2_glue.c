/*
 * FMI 2.0 face of the shared glue (fmu_glue.h): co-simulation, in which the FMU integrates
 * with its own fixed-step RK4, and Model Exchange, in which the importer's integrator drives
 * the continuous states (docs/model-exchange.md).
 *
 * This file exports the fmi2 functions, checks the phase each may be called in (the FMI 2.0
 * state machines: co-simulation section 4.2.4, Model Exchange section 3.2.3) and translates
 * the standard's types; the instance, its transitions, the value checks, logging and FMU
 * states are the shared glue's, the physics the model core's.
 */
#include <math.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_glue.h"

/* The shared glue's status and interface codes are FMI 2.0's. */
typedef char glue_codes_are_fmi2s[(GLUE_ERROR == (int)fmi2Error &&
                                   GLUE_DISCARD == (int)fmi2Discard &&
                                   GLUE_MODEL_EXCHANGE == (int)fmi2ModelExchange &&
                                   GLUE_CO_SIMULATION == (int)fmi2CoSimulation) ? 1 : -1];
typedef char fmi2_integer_is_int[sizeof(fmi2Integer) == sizeof(int) ? 1 : -1];

typedef struct {
    GlueInstance glue; /* first: a GlueInstance* is an Fmi2Instance* */
    fmi2CallbackFunctions cb;
} Fmi2Instance;

#define GLUE(c) ((GlueInstance *)(c))

static void log_fmi2(const GlueInstance *inst, GlueStatus status, const char *category,
                     const char *message)
{
    const Fmi2Instance *f = (const Fmi2Instance *)inst;
    if (f->cb.logger == NULL) return;
    f->cb.logger(f->cb.componentEnvironment, inst->instance_name, (fmi2Status)status,
                 category, message);
}

static void *allocate_fmi2(const GlueInstance *inst, size_t n, size_t size)
{
    return ((const Fmi2Instance *)inst)->cb.allocateMemory(n, size);
}

static void release_fmi2(const GlueInstance *inst, void *p)
{
    ((const Fmi2Instance *)inst)->cb.freeMemory(p);
}

/* The serialised layout's version is the last character: 2 added fmu_type. */
static const GlueFace FACE = {"fmi2", log_fmi2, allocate_fmi2, release_fmi2,
                              {'Q', 'U', 'A', 'D', 'F', 'M', 'U', '2'}};

/* Entry checks of a function for both interfaces, or for one. */
#define ENTER(c, fn, allowed) GLUE_ENTER_OR_RETURN(c, fn, allowed, GLUE_EITHER, fmi2Error)
#define ENTER_FOR(c, fn, allowed, type) GLUE_ENTER_OR_RETURN(c, fn, allowed, type, fmi2Error)

/* ---- inquiry, logging, life cycle ------------------------------------------------------- */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[])
{
    ENTER(c, "fmi2SetDebugLogging", PH_ANY_LIVE);
    return (fmi2Status)glue_set_debug_logging(GLUE(c), "fmi2SetDebugLogging", loggingOn,
                                              nCategories, categories);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Fmi2Instance *inst;
    char *name_copy;
    size_t len;
    const char *name = instanceName != NULL ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;

    if (functions == NULL || functions->allocateMemory == NULL ||
        functions->freeMemory == NULL)
        return NULL; /* no way to allocate, nor to say so reliably */

#define INSTANTIATE_FAIL(msg)                                                                \
    do {                                                                                     \
        if (functions->logger != NULL)                                                       \
            functions->logger(functions->componentEnvironment, name, fmi2Error,              \
                              "logStatusError", msg);                                        \
        return NULL;                                                                         \
    } while (0)

    if (instanceName == NULL || instanceName[0] == '\0')
        INSTANTIATE_FAIL("fmi2Instantiate: instanceName must be a non-empty string");
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)
        INSTANTIATE_FAIL("fmi2Instantiate: fmuType must be fmi2ModelExchange or "
                         "fmi2CoSimulation");
    if (fmuType == fmi2ModelExchange && !FMU_MODEL_EXCHANGE)
        INSTANTIATE_FAIL("fmi2Instantiate: this FMU offers co-simulation only "
                         "(fmuType must be fmi2CoSimulation)");
    if (fmuGUID == NULL || strcmp(fmuGUID, FMU_GUID) != 0)
        INSTANTIATE_FAIL("fmi2Instantiate: fmuGUID does not match this binary's "
                         "modelDescription.xml (" FMU_GUID ")");

    inst = (Fmi2Instance *)functions->allocateMemory(1, sizeof(Fmi2Instance));
    len = strlen(instanceName);
    if (inst == NULL) INSTANTIATE_FAIL("fmi2Instantiate: out of memory");
    name_copy = (char *)functions->allocateMemory(len + 1, 1);
    if (name_copy == NULL) {
        functions->freeMemory(inst);
        INSTANTIATE_FAIL("fmi2Instantiate: out of memory");
    }
#undef INSTANTIATE_FAIL
    memcpy(name_copy, instanceName, len + 1);
    inst->cb = *functions;
    glue_init(&inst->glue, &FACE, name_copy, (int)fmuType, loggingOn);
    glue_log(&inst->glue, GLUE_OK, FMU_LOG_CALLS, "fmi2Instantiate: %s instance \"%.80s\"",
             glue_type_name((int)fmuType), instanceName);
    return inst;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    Fmi2Instance *inst = (Fmi2Instance *)c;
    fmi2CallbackFreeMemory release;
    if (inst == NULL) return;
    glue_log(&inst->glue, GLUE_OK, FMU_LOG_CALLS, "fmi2FreeInstance");
    release = inst->cb.freeMemory;
    release(inst->glue.instance_name);
    release(inst);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; /* fixed-step RK4: the internal step sets the accuracy */
    (void)tolerance;
    ENTER(c, "fmi2SetupExperiment", PH_INSTANTIATED);
    return (fmi2Status)glue_setup_experiment(GLUE(c), "fmi2SetupExperiment", startTime,
                                             stopTimeDefined, stopTime);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER(c, "fmi2EnterInitializationMode", PH_INSTANTIATED);
    glue_enter_initialization_mode(GLUE(c));
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER(c, "fmi2ExitInitializationMode", PH_INIT);
    return (fmi2Status)glue_exit_initialization_mode(GLUE(c), "fmi2ExitInitializationMode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(c, "fmi2Terminate", PH_STEP_COMPLETE | PH_STEP_FAILED | PH_EVENT | PH_CONT);
    GLUE(c)->s.phase = PH_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER(c, "fmi2Reset", PH_ANY_LIVE);
    glue_reset(GLUE(c));
    return fmi2OK;
}

/* ---- getting and setting variables ---------------------------------------------------- */

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    ENTER(c, "fmi2GetReal", PH_READABLE);
    return (fmi2Status)glue_get_reals(GLUE(c), "fmi2GetReal", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Integer value[])
{
    ENTER(c, "fmi2GetInteger", PH_READABLE);
    return (fmi2Status)glue_get_integers(GLUE(c), "fmi2GetInteger", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Boolean value[])
{
    ENTER(c, "fmi2GetBoolean", PH_READABLE);
    return (fmi2Status)glue_no_variables(GLUE(c), "fmi2GetBoolean", "Boolean", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[],
                                     size_t nvr, fmi2String value[])
{
    ENTER(c, "fmi2GetString", PH_READABLE);
    return (fmi2Status)glue_no_variables(GLUE(c), "fmi2GetString", "String", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    ENTER(c, "fmi2SetReal", PH_INPUTS_SETTABLE);
    return (fmi2Status)glue_set_reals(GLUE(c), "fmi2SetReal", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Integer value[])
{
    ENTER(c, "fmi2SetInteger", PH_DISCRETE_SETTABLE);
    return (fmi2Status)glue_set_integers(GLUE(c), "fmi2SetInteger", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Boolean value[])
{
    ENTER(c, "fmi2SetBoolean", PH_DISCRETE_SETTABLE);
    return (fmi2Status)glue_no_variables(GLUE(c), "fmi2SetBoolean", "Boolean", vr, nvr, value);
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[],
                                     size_t nvr, const fmi2String value[])
{
    ENTER(c, "fmi2SetString", PH_DISCRETE_SETTABLE);
    return (fmi2Status)glue_no_variables(GLUE(c), "fmi2SetString", "String", vr, nvr, value);
}

/* ---- FMU states -------------------------------------------------------------------------- */

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER(c, "fmi2GetFMUstate", PH_ANY_LIVE);
    return (fmi2Status)glue_get_fmu_state(GLUE(c), "fmi2GetFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ENTER(c, "fmi2SetFMUstate", PH_ANY_LIVE);
    return (fmi2Status)glue_set_fmu_state(GLUE(c), "fmi2SetFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER(c, "fmi2FreeFMUstate", PH_ANY_LIVE);
    return (fmi2Status)glue_free_fmu_state(GLUE(c), "fmi2FreeFMUstate", FMUstate);
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate,
                                                  size_t *size)
{
    ENTER(c, "fmi2SerializedFMUstateSize", PH_ANY_LIVE);
    return (fmi2Status)glue_serialized_size_of(GLUE(c), "fmi2SerializedFMUstateSize", FMUstate,
                                               "FMUstate", size);
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size)
{
    ENTER(c, "fmi2SerializeFMUstate", PH_ANY_LIVE);
    return (fmi2Status)glue_serialize_fmu_state(GLUE(c), "fmi2SerializeFMUstate", FMUstate,
                                                (unsigned char *)serializedState, size);
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *FMUstate)
{
    ENTER(c, "fmi2DeSerializeFMUstate", PH_ANY_LIVE);
    return (fmi2Status)glue_deserialize_fmu_state(GLUE(c), "fmi2DeSerializeFMUstate",
                                                  (const unsigned char *)serializedState, size,
                                                  FMUstate);
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                    const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown,
                                                    const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[],
                                                    fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    ENTER(c, "fmi2GetDirectionalDerivative", PH_READABLE);
    return (fmi2Status)glue_fail(GLUE(c), "fmi2GetDirectionalDerivative: not provided "
                                 "(providesDirectionalDerivative = false)");
}

/* ---- co-simulation ------------------------------------------------------------------------ */

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[],
                                                   const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    ENTER_FOR(c, "fmi2SetRealInputDerivatives", PH_PRE_INIT | PH_STEP_COMPLETE, GLUE_CO_SIMULATION);
    return (fmi2Status)glue_fail(GLUE(c), "fmi2SetRealInputDerivatives: inputs are held "
                                 "constant over a step (canInterpolateInputs = false)");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c,
                                                    const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    ENTER_FOR(c, "fmi2GetRealOutputDerivatives",
              PH_STEP_COMPLETE | PH_STEP_FAILED | PH_STEP_CANCELED | PH_TERMINATED | PH_ERROR,
              GLUE_CO_SIMULATION);
    return (fmi2Status)glue_fail(GLUE(c), "fmi2GetRealOutputDerivatives: not provided "
                                 "(maxOutputDerivativeOrder = 0)");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_FOR(c, "fmi2DoStep", PH_STEP_COMPLETE, GLUE_CO_SIMULATION);
    return (fmi2Status)glue_do_step(GLUE(c), "fmi2DoStep", currentCommunicationPoint,
                                    communicationStepSize, NULL, NULL, NULL);
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER_FOR(c, "fmi2CancelStep", PH_ANY_LIVE, GLUE_CO_SIMULATION);
    return (fmi2Status)glue_fail(GLUE(c), "fmi2CancelStep: doStep never returns fmi2Pending "
                                 "(canRunAsynchronuously = false)");
}

#define PH_STATUS (PH_STEP_COMPLETE | PH_STEP_FAILED | PH_STEP_CANCELED | PH_TERMINATED)

/* A status kind the inquiry does not report: fmi2Discard, with a warning. */
static fmi2Status not_this_kind(fmi2Component c, const char *fn, const char *what, int kind)
{
    glue_log(GLUE(c), GLUE_DISCARD, FMU_LOG_STATUS_WARNING, "%s: status kind %d is not %s", fn,
             kind, what);
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s,
                                     fmi2Status *value)
{
    ENTER_FOR(c, "fmi2GetStatus", PH_STATUS, GLUE_CO_SIMULATION);
    if (value == NULL) return (fmi2Status)glue_fail(GLUE(c), "fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus) return not_this_kind(c, "fmi2GetStatus", "an fmi2Status", (int)s);
    *value = fmi2OK; /* doStep is synchronous: the last one has completed */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s,
                                         fmi2Real *value)
{
    ENTER_FOR(c, "fmi2GetRealStatus", PH_STATUS, GLUE_CO_SIMULATION);
    if (value == NULL) return (fmi2Status)glue_fail(GLUE(c), "fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime)
        return not_this_kind(c, "fmi2GetRealStatus", "a real status", (int)s);
    *value = GLUE(c)->s.time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Integer *value)
{
    (void)value;
    ENTER_FOR(c, "fmi2GetIntegerStatus", PH_STATUS, GLUE_CO_SIMULATION);
    return not_this_kind(c, "fmi2GetIntegerStatus", "an integer status", (int)s);
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Boolean *value)
{
    ENTER_FOR(c, "fmi2GetBooleanStatus", PH_STATUS, GLUE_CO_SIMULATION);
    if (value == NULL)
        return (fmi2Status)glue_fail(GLUE(c), "fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated)
        return not_this_kind(c, "fmi2GetBooleanStatus", "a boolean status", (int)s);
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                           fmi2String *value)
{
    ENTER_FOR(c, "fmi2GetStringStatus", PH_STATUS, GLUE_CO_SIMULATION);
    if (value == NULL)
        return (fmi2Status)glue_fail(GLUE(c), "fmi2GetStringStatus: value is NULL");
    if (s != fmi2PendingStatus)
        return not_this_kind(c, "fmi2GetStringStatus", "a string status", (int)s);
    *value = "no asynchronous step is pending";
    return fmi2OK;
}

/* ---- Model Exchange ------------------------------------------------------------------------
 * The importer integrates the 18 continuous states of quad_model.h (the paper's 13, the
 * four rotor speeds of the lag or the motors, and the battery's state of charge; the pack
 * running empty is not an event: its derivative just stops). There are no events: no event
 * indicators, no time events, and the model never changes its states at an event. The
 * quaternion's norm is left to drift with the importer's integrator; the physics and the
 * outputs use q/|q|, and the derivative pulls |q| back to 1 (quad_derivatives_any_norm). */

FMI2_Export fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ENTER_FOR(c, "fmi2EnterEventMode", PH_EVENT | PH_CONT, GLUE_MODEL_EXCHANGE);
    GLUE(c)->s.phase = PH_EVENT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    ENTER_FOR(c, "fmi2NewDiscreteStates", PH_EVENT, GLUE_MODEL_EXCHANGE);
    if (eventInfo == NULL)
        return (fmi2Status)glue_fail(GLUE(c), "fmi2NewDiscreteStates: eventInfo is NULL");
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ENTER_FOR(c, "fmi2EnterContinuousTimeMode", PH_EVENT, GLUE_MODEL_EXCHANGE);
    GLUE(c)->s.phase = PH_CONT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                                   fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER_FOR(c, "fmi2CompletedIntegratorStep", PH_CONT, GLUE_MODEL_EXCHANGE);
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi2Status)glue_fail(GLUE(c), "fmi2CompletedIntegratorStep: %s is NULL",
                                     enterEventMode == NULL ? "enterEventMode"
                                                            : "terminateSimulation");
    *enterEventMode = fmi2False; /* no step events: |q| needs no reset, see above */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ENTER_FOR(c, "fmi2SetTime", PH_EVENT | PH_CONT, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_set_time(GLUE(c), "fmi2SetTime", time);
}

FMI2_Export fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ENTER_FOR(c, "fmi2SetContinuousStates", PH_CONT, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_set_continuous_states(GLUE(c), "fmi2SetContinuousStates", x, nx);
}

FMI2_Export fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    ENTER_FOR(c, "fmi2GetDerivatives", PH_DERIVATIVES, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_get_derivatives(GLUE(c), "fmi2GetDerivatives", derivatives, nx);
}

FMI2_Export fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[],
                                              size_t ni)
{
    (void)eventIndicators;
    ENTER_FOR(c, "fmi2GetEventIndicators", PH_ME_EVAL, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_get_event_indicators(GLUE(c), "fmi2GetEventIndicators", ni);
}

FMI2_Export fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ENTER_FOR(c, "fmi2GetContinuousStates", PH_ME_EVAL, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_get_continuous_states(GLUE(c), "fmi2GetContinuousStates", x, nx);
}

FMI2_Export fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                                         size_t nx)
{
    ENTER_FOR(c, "fmi2GetNominalsOfContinuousStates", PH_NOMINALS, GLUE_MODEL_EXCHANGE);
    return (fmi2Status)glue_get_nominals(GLUE(c), "fmi2GetNominalsOfContinuousStates",
                                         x_nominal, nx);
}
