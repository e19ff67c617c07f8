/*
 * The shared FMI glue (fmu_glue.h): instance, state machine transitions, argument and value
 * checks, logging, FMU states. Every instance is self-contained: there is no global state.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"

/* A doStep needing more sub-steps than this is refused rather than left to run for minutes. */
#define MAX_SUBSTEPS_PER_DO_STEP 100000000L

static int values_are_allowed(GlueInstance *inst, const char *fn, const char *whose);
static int first_non_finite_output(GlueInstance *inst);
static int initialised_instance_is_valid(GlueInstance *inst, const char *fn, const char *which);

/* ---- logging ------------------------------------------------------------------------- */

/* Errors and warnings always reach the logger, as in the FMI reference FMUs, so that any
 * importer shows the reason for a failed call; loggingOn and SetDebugLogging switch only the
 * other categories (the per-call trace). */
static int always_logged(int category)
{
    return category == FMU_LOG_STATUS_ERROR || category == FMU_LOG_STATUS_WARNING;
}

static void vlog(GlueInstance *inst, GlueStatus status, int category, const char *fmt,
                 va_list ap)
{
    char buf[1024];
    size_t i;
    if (inst == NULL) return;
    if (!always_logged(category) && !inst->log_on[category]) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    /* FMI 2.0's logger takes the message as a format string: no stray conversions. */
    for (i = 0; buf[i] != '\0'; ++i)
        if (buf[i] == '%') buf[i] = '?';
    inst->face->log(inst, status, FMU_LOG_CATEGORY_NAMES[category], buf);
}

void glue_log(GlueInstance *inst, GlueStatus status, int category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, status, category, fmt, ap);
    va_end(ap);
}

GlueStatus glue_fail(GlueInstance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, GLUE_ERROR, FMU_LOG_STATUS_ERROR, fmt, ap);
    va_end(ap);
    if (inst->s.phase != PH_FATAL) inst->s.phase = PH_ERROR;
    return GLUE_ERROR;
}

int glue_states_are_finite(const double x[])
{
    int i;
    for (i = 0; i < FMU_NX; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

const char *glue_phase_name(int phase)
{
    switch (phase) {
    case PH_INSTANTIATED: return "instantiated";
    case PH_INIT: return "initialization mode";
    case PH_STEP_COMPLETE: return "step complete";
    case PH_STEP_FAILED: return "step failed";
    case PH_STEP_CANCELED: return "step canceled";
    case PH_TERMINATED: return "terminated";
    case PH_ERROR: return "error";
    case PH_EVENT: return "event mode";
    case PH_CONT: return "continuous-time mode";
    case PH_INTERMEDIATE: return "intermediate update mode";
    default: return "fatal";
    }
}

const char *glue_type_name(int fmu_type)
{
    return fmu_type == GLUE_MODEL_EXCHANGE ? "Model Exchange" : "co-simulation";
}

GlueStatus glue_enter(GlueInstance *inst, const char *fn, int allowed, int interface_type)
{
    if (inst == NULL) return GLUE_ERROR;
    if (interface_type != GLUE_EITHER && inst->s.fmu_type != interface_type)
        return glue_fail(inst, "%s is a %s function; this instance was instantiated for %s",
                         fn, glue_type_name(interface_type), glue_type_name(inst->s.fmu_type));
    if (!(inst->s.phase & allowed))
        return glue_fail(inst, "%s may not be called in the %s state", fn,
                         glue_phase_name(inst->s.phase));
    glue_log(inst, GLUE_OK, FMU_LOG_CALLS, "%s", fn);
    return GLUE_OK;
}

GlueStatus glue_set_debug_logging(GlueInstance *inst, const char *fn, int on, size_t n,
                                  const char *const categories[])
{
    size_t i;
    int k;
    if (n == 0) {
        for (k = 0; k < FMU_NUM_LOG_CATEGORIES; ++k) inst->log_on[k] = on ? 1 : 0;
        return GLUE_OK;
    }
    if (categories == NULL) return glue_fail(inst, "%s: categories is NULL", fn);
    /* Check every name before changing any flag. */
    for (i = 0; i < n; ++i) {
        if (categories[i] == NULL)
            return glue_fail(inst, "%s: categories[%lu] is NULL", fn, (unsigned long)i);
        for (k = 0; k < FMU_NUM_LOG_CATEGORIES; ++k)
            if (strcmp(categories[i], FMU_LOG_CATEGORY_NAMES[k]) == 0) break;
        if (k == FMU_NUM_LOG_CATEGORIES)
            return glue_fail(inst, "%s: unknown log category \"%.80s\"", fn, categories[i]);
    }
    for (i = 0; i < n; ++i) {
        for (k = 0; k < FMU_NUM_LOG_CATEGORIES; ++k)
            if (strcmp(categories[i], FMU_LOG_CATEGORY_NAMES[k]) == 0) inst->log_on[k] = on ? 1 : 0;
    }
    return GLUE_OK;
}

/* ---- life cycle ---------------------------------------------------------------------------- */

static void refresh(GlueInstance *inst)
{
    fmu_model_refresh(inst);
    inst->outputs_valid = 0;
}

static void set_defaults(GlueInstance *inst, int fmu_type)
{
    int i;
    memset(&inst->s, 0, sizeof inst->s);
    inst->s.fmu_type = fmu_type;
    inst->s.phase = PH_INSTANTIATED;
    for (i = 0; i < FMU_NUM_REALS; ++i) inst->s.real[i] = FMU_REALS[i].start;
    for (i = 0; i < FMU_NUM_INTEGERS; ++i) inst->s.integer[i] = FMU_INTEGERS[i].start;
    for (i = 0; i < FMU_NUM_LOG_CATEGORIES; ++i)
        inst->log_on[i] = inst->logging_on_at_instantiate ? 1 : 0;
    refresh(inst);
}

void glue_init(GlueInstance *inst, const GlueFace *face, char *instance_name, int fmu_type,
               int logging_on)
{
    inst->face = face;
    inst->instance_name = instance_name;
    inst->logging_on_at_instantiate = logging_on ? 1 : 0;
    set_defaults(inst, fmu_type);
}

GlueStatus glue_setup_experiment(GlueInstance *inst, const char *fn, double start_time,
                                 int stop_time_defined, double stop_time)
{
    if (!isfinite(start_time))
        return glue_fail(inst, "%s: startTime = %g is not finite", fn, start_time);
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time))
        return glue_fail(inst, "%s: stopTime = %.17g must be finite and >= startTime = %.17g",
                         fn, stop_time, start_time);
    inst->s.start_time = start_time;
    inst->s.time = start_time;
    inst->s.stop_time_defined = stop_time_defined ? 1 : 0;
    inst->s.stop_time = stop_time;
    return GLUE_OK;
}

void glue_enter_initialization_mode(GlueInstance *inst) { inst->s.phase = PH_INIT; }

GlueStatus glue_exit_initialization_mode(GlueInstance *inst, const char *fn)
{
    const int ready = inst->s.fmu_type == GLUE_MODEL_EXCHANGE ? PH_EVENT : PH_STEP_COMPLETE;
    if (!values_are_allowed(inst, fn, "")) return GLUE_ERROR;
    refresh(inst);
    /* Model Exchange continues in event mode (there are no events: the importer goes on to
     * continuous-time mode), co-simulation ready for the first step; the checks see the
     * instance as it will be, outputs and all. */
    inst->s.phase = ready;
    if (!initialised_instance_is_valid(inst, fn, "initial")) return GLUE_ERROR;
    fmu_model_note_change(inst, NULL);
    return GLUE_OK;
}

void glue_reset(GlueInstance *inst) { set_defaults(inst, inst->s.fmu_type); }

/* ---- getting and setting variables ---------------------------------------------------- */

GlueStatus glue_check_arrays(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, const void *value)
{
    if (n > 0 && vr == NULL)
        return glue_fail(inst, "%s: vr is NULL with nvr = %lu", fn, (unsigned long)n);
    if (n > 0 && value == NULL)
        return glue_fail(inst, "%s: value is NULL with nvr = %lu", fn, (unsigned long)n);
    return GLUE_OK;
}

static void update_outputs(GlueInstance *inst)
{
    if (inst->outputs_valid) return;
    fmu_model_update_outputs(inst);
    inst->outputs_valid = 1;
}

GlueStatus glue_get_reals(GlueInstance *inst, const char *fn, const unsigned int vr[],
                          size_t n, double value[])
{
    size_t i;
    if (glue_check_arrays(inst, fn, vr, n, value) != GLUE_OK) return GLUE_ERROR;
    for (i = 0; i < n; ++i)
        if (fmu_real_index(vr[i]) < 0)
            return glue_fail(inst, "%s: unknown value reference %u", fn, vr[i]);
    update_outputs(inst);
    /* Never a non-finite value with OK: in the error phase after a refused initialisation,
     * say, the outputs of the values refused may be inf or NaN. */
    for (i = 0; i < n; ++i) {
        const int k = fmu_real_index(vr[i]);
        if (!isfinite(inst->s.real[k]))
            return glue_fail(inst, "%s: %s = %g is not finite with the current parameters, "
                             "inputs and state", fn, FMU_REALS[k].name, inst->s.real[k]);
    }
    for (i = 0; i < n; ++i) value[i] = inst->s.real[fmu_real_index(vr[i])];
    return GLUE_OK;
}

GlueStatus glue_get_integers(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, int value[])
{
    size_t i;
    if (glue_check_arrays(inst, fn, vr, n, value) != GLUE_OK) return GLUE_ERROR;
    for (i = 0; i < n; ++i)
        if (fmu_integer_index(vr[i]) < 0)
            return glue_fail(inst, "%s: unknown value reference %u", fn, vr[i]);
    for (i = 0; i < n; ++i) value[i] = inst->s.integer[fmu_integer_index(vr[i])];
    return GLUE_OK;
}

GlueStatus glue_no_variables(GlueInstance *inst, const char *fn, const char *type,
                             const unsigned int vr[], size_t n, const void *value)
{
    if (glue_check_arrays(inst, fn, vr, n, value) != GLUE_OK) return GLUE_ERROR;
    if (n > 0)
        return glue_fail(inst, "%s: unknown value reference %u (this FMU has no %s variables)",
                         fn, vr[0], type);
    return GLUE_OK;
}

/* The one check of a value a variable may hold, for the setters, initialisation and a
 * restored FMU state: finite and inside the declared [min, max]. `whose` names where the value
 * comes from in the message ("" for a setter's argument). Logs the refusal and returns 0. */
static int real_is_allowed(GlueInstance *inst, const char *fn, const char *whose,
                           const FmuRealVariable *var, double value)
{
    if (!isfinite(value))
        glue_fail(inst, "%s: %s%s = %g is not a finite number", fn, whose, var->name, value);
    else if (var->has_min && (value < var->min || (var->min_exclusive && value == var->min)))
        glue_fail(inst, "%s: %s%s = %.17g is out of range: it must be %s %g %s", fn, whose,
                  var->name, value, var->min_exclusive ? ">" : ">=", var->min, var->unit);
    else if (var->has_max && value > var->max)
        glue_fail(inst, "%s: %s%s = %.17g is out of range: it must be <= %g %s", fn, whose,
                  var->name, value, var->max, var->unit);
    else
        return 1;
    return 0;
}

static int integer_is_allowed(GlueInstance *inst, const char *fn, const char *whose,
                              const FmuIntegerVariable *var, int value)
{
    if (value >= var->min && value <= var->max) return 1;
    glue_fail(inst, "%s: %s%s = %d is out of range: it must be in [%d, %d]", fn, whose,
              var->name, value, var->min, var->max);
    return 0;
}

/* Whether a variable's value is one a tool sets (and so one the declared range binds) in
 * this phase, rather than one the FMU computes: parameters, inputs, and the start values of
 * the pose outputs before initialisation ends. */
static int is_set_by_the_tool(const FmuRealVariable *var, int phase)
{
    return var->causality == FMU_CAUSALITY_PARAMETER || var->causality == FMU_CAUSALITY_INPUT ||
           (var->causality == FMU_CAUSALITY_OUTPUT && var->initial == FMU_INITIAL_EXACT &&
            (phase & PH_PRE_INIT));
}

/* Every value of the instance as the setters would check it (computed values: finite). */
static int values_are_allowed(GlueInstance *inst, const char *fn, const char *whose)
{
    int i;
    for (i = 0; i < FMU_NUM_REALS; ++i) {
        const FmuRealVariable *var = &FMU_REALS[i];
        const double value = inst->s.real[i];
        if (is_set_by_the_tool(var, inst->s.phase)) {
            if (!real_is_allowed(inst, fn, whose, var, value)) return 0;
        } else if (!isfinite(value)) {
            glue_fail(inst, "%s: %s%s = %g is not a finite number", fn, whose, var->name, value);
            return 0;
        }
    }
    for (i = 0; i < FMU_NUM_INTEGERS; ++i)
        if (!integer_is_allowed(inst, fn, whose, &FMU_INTEGERS[i], inst->s.integer[i]))
            return 0;
    return 1;
}

/* The first real whose computed value is not finite after the outputs were brought up to
 * date, or -1. */
static int first_non_finite_output(GlueInstance *inst)
{
    int i;
    update_outputs(inst);
    for (i = 0; i < FMU_NUM_REALS; ++i)
        if (!isfinite(inst->s.real[i])) return i;
    return -1;
}

static int states_are_valid(GlueInstance *inst, const char *fn, const char *which)
{
    if (fmu_model_states_are_valid(inst->s.x)) return 1;
    glue_fail(inst, "%s: the %s state is not finite, or its attitude quaternion has no norm in "
              "(1e-6, 1e6)", fn, which);
    return 0;
}

/* After initialisation (or restoring a state of an initialised instance): the model's own
 * checks of its parameters, the state, and every output finite. Logs the refusal. */
static int initialised_instance_is_valid(GlueInstance *inst, const char *fn, const char *which)
{
    int bad;
    if (!fmu_model_exit_initialization(inst, fn) || !states_are_valid(inst, fn, which))
        return 0;
    bad = first_non_finite_output(inst);
    if (bad < 0) return 1;
    glue_fail(inst, "%s: %s = %g in the %s state is not finite with these parameters and "
              "inputs", fn, FMU_REALS[bad].name, inst->s.real[bad], which);
    return 0;
}

/* Whether a variable of this causality and initial may be set in the current phase: if not,
 * logs the reason and returns 0. */
static int settable(GlueInstance *inst, const char *fn, const char *name, int causality,
                    int initial)
{
    const int phase = inst->s.phase;
    const char *p = inst->face->prefix;
    const char *fmt = NULL;
    switch (causality) {
    case FMU_CAUSALITY_INPUT:
        if (!(phase & PH_INPUTS_SETTABLE))
            fmt = "%s: %s cannot be set in the %s state: inputs can be set only before "
                  "initialisation, after a completed step, or in event or continuous-time "
                  "mode%.0s";
        break;
    case FMU_CAUSALITY_PARAMETER:
        if (!(phase & PH_PRE_INIT))
            fmt = "%s: %s cannot be set in the %s state: it is a fixed parameter: set it "
                  "before %sExitInitializationMode";
        break;
    case FMU_CAUSALITY_LOCAL:
        fmt = "%s: %s cannot be set in the %s state: it is a continuous state or derivative, "
              "computed by the FMU (an importer sets the states with %sSetContinuousStates)";
        break;
    default:
        if (initial != FMU_INITIAL_EXACT)
            fmt = "%s: %s cannot be set in the %s state: it is a calculated output%.0s";
        else if (!(phase & PH_PRE_INIT))
            fmt = "%s: %s cannot be set in the %s state: it is an output: its start value (the "
                  "initial condition) can be set only before %sExitInitializationMode";
    }
    if (fmt == NULL) return 1;
    glue_fail(inst, fmt, fn, name, glue_phase_name(phase), p);
    return 0;
}

GlueStatus glue_set_reals(GlueInstance *inst, const char *fn, const unsigned int vr[],
                          size_t n, const double value[])
{
    size_t i;
    if (glue_check_arrays(inst, fn, vr, n, value) != GLUE_OK) return GLUE_ERROR;
    /* Check all values first: a refused call changes nothing. */
    for (i = 0; i < n; ++i) {
        const int k = fmu_real_index(vr[i]);
        const FmuRealVariable *var;
        if (k < 0) return glue_fail(inst, "%s: unknown value reference %u", fn, vr[i]);
        var = &FMU_REALS[k];
        if (!settable(inst, fn, var->name, var->causality, var->initial) ||
            !real_is_allowed(inst, fn, "", var, value[i]))
            return GLUE_ERROR;
    }
    for (i = 0; i < n; ++i) inst->s.real[fmu_real_index(vr[i])] = value[i];
    refresh(inst);
    return GLUE_OK;
}

GlueStatus glue_set_integers(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, const int value[])
{
    size_t i;
    if (glue_check_arrays(inst, fn, vr, n, value) != GLUE_OK) return GLUE_ERROR;
    for (i = 0; i < n; ++i) {
        const int k = fmu_integer_index(vr[i]);
        const FmuIntegerVariable *var;
        if (k < 0) return glue_fail(inst, "%s: unknown value reference %u", fn, vr[i]);
        var = &FMU_INTEGERS[k];
        if (!settable(inst, fn, var->name, var->causality, var->initial) ||
            !integer_is_allowed(inst, fn, "", var, value[i]))
            return GLUE_ERROR;
    }
    for (i = 0; i < n; ++i) inst->s.integer[fmu_integer_index(vr[i])] = value[i];
    refresh(inst);
    return GLUE_OK;
}

#include "fmu_glue_states.h" /* FMU states */
#include "fmu_glue_me.h"     /* Model Exchange */

/* ---- co-simulation ------------------------------------------------------------------------ */

/* A step whose state became non-finite: nothing of it is kept. */
static GlueStatus step_failed(GlueInstance *inst, const char *fn, double tc)
{
    char inputs[200];
    inst->s.time = tc;
    inst->outputs_valid = 0;
    fmu_model_describe_inputs(inst, inputs, sizeof inputs);
    return glue_fail(inst, "%s: the state became non-finite in the step from t = %.17g with %s; "
                     "the step was not taken", fn, tc, inputs);
}

GlueStatus glue_do_step(GlueInstance *inst, const char *fn, double tc, double H,
                        GlueSubstepObserver observe, void *ctx, double *t_end)
{
    double x[FMU_NX], x_start[FMU_NX], tol, h_max, h = 0.0;
    long n, k;
    int stop = 0, bad;
    if (!isfinite(tc))
        return glue_fail(inst, "%s: currentCommunicationPoint = %g is not finite", fn, tc);
    if (!(isfinite(H) && H > 0.0))
        return glue_fail(inst, "%s: communicationStepSize = %g must be > 0 and finite", fn, H);
    /* Masters compute communication points as t0 + k*h, which may differ from this
     * instance's t + h in the last bits. */
    tol = 1e-9 * fmax(1.0, fabs(inst->s.time));
    if (fabs(tc - inst->s.time) > tol)
        return glue_fail(inst, "%s: currentCommunicationPoint = %.17g does not match the "
                         "instance's time %.17g", fn, tc, inst->s.time);
    if (inst->s.stop_time_defined && tc + H > inst->s.stop_time + tol)
        return glue_fail(inst, "%s: the step to %.17g goes past stopTime = %.17g", fn, tc + H,
                         inst->s.stop_time);
    n = fmu_model_substep_count(inst, H, &h_max);
    memcpy(x_start, inst->s.x, sizeof x_start);
    /* The count saturates rather than wraps (phys_substep_count), so a huge H lands here;
     * the number of sub-steps is reported as H / h_max, which a long may not hold. */
    if (n > MAX_SUBSTEPS_PER_DO_STEP)
        return glue_fail(inst, "%s: communicationStepSize = %g s would need %.15g RK4 sub-steps "
                         "of internal_step = %g s (at most %ld per call: docs/fmu-robustness.md, "
                         "\"What a step costs\")", fn, H, ceil(H / h_max), h_max,
                         MAX_SUBSTEPS_PER_DO_STEP);

    memcpy(x, inst->s.x, sizeof x);
    if (observe == NULL) {
        /* Nobody watches the sub-steps: the core integrates the whole step at once. */
        fmu_model_integrate(inst, x, H);
        k = n + 1;
        if (!fmu_model_states_are_valid(x)) return step_failed(inst, fn, tc);
    } else {
        /* The same arithmetic, sub-step by sub-step: bit for bit the same state at t + H. */
        h = H / (double)n;
        fmu_model_begin_step(inst, x);
        for (k = 1; k <= n && !stop; ++k) {
            fmu_model_substep(inst, x, h);
            /* The observer never sees a non-finite state. */
            if (!fmu_model_states_are_valid(x)) {
                memcpy(inst->s.x, x_start, sizeof x);
                return step_failed(inst, fn, tc);
            }
            /* The observer sees the instance at the sub-step's end. */
            memcpy(inst->s.x, x, sizeof x);
            inst->s.time = k == n ? tc + H : tc + (double)k * h;
            inst->outputs_valid = 0;
            stop = observe(inst, ctx, k, n, inst->s.time);
            if (inst->s.phase & (PH_ERROR | PH_FATAL)) return GLUE_ERROR;
        }
    }
    memcpy(inst->s.x, x, sizeof x);
    inst->s.time = k > n ? tc + H : tc + (double)(k - 1) * h;
    inst->outputs_valid = 0;
    /* A finite state can still give outputs that are not (an overflowing force, say): such a
     * step is not taken either. */
    bad = first_non_finite_output(inst);
    if (bad >= 0) {
        const double value = inst->s.real[bad];
        memcpy(inst->s.x, x_start, sizeof x);
        inst->s.time = tc;
        inst->outputs_valid = 0;
        return glue_fail(inst, "%s: %s = %g at the end of the step from t = %.17g is not "
                         "finite; the step was not taken", fn, FMU_REALS[bad].name, value, tc);
    }
    fmu_model_note_change(inst, x_start);
    if (t_end != NULL) *t_end = inst->s.time;
    return GLUE_OK;
}

#include "cosim_only.h" /* the hooks of a model without continuous states, if it is one */
