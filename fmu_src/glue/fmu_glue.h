/*
 * The part of the FMI glue that both versions of the standard share: the instance, its state
 * machine, the argument and value checks, logging and FMU state snapshots. It includes no
 * FMI header. Two thin faces put it behind an API: fmi2_glue.c (FMI 2.0) and fmi3_glue.c
 * (FMI 3.0); each exports the functions of its standard, checks the phase each function may
 * be called in, translates types and calls the functions here.
 *
 * The glue knows a model only through fmu_model.h: the variable table (generated from
 * model.toml), the model's derived data and a handful of hooks (refresh, outputs,
 * derivatives, sub-steps). A second model brings its own fmu_model.h and uses this glue and
 * both faces unchanged.
 */
#ifndef FMU_GLUE_H
#define FMU_GLUE_H

#include <stddef.h>

#include "fmu_model.h"

/* Whether the model offers Model Exchange; a model's fmu_model.h may say 0 (co-simulation
 * only, as the controller), and the faces then refuse a Model Exchange instance. */
#ifndef FMU_MODEL_EXCHANGE
#define FMU_MODEL_EXCHANGE 1
#endif

/* The status codes, numerically those of fmi2Status and fmi3Status. */
typedef enum { GLUE_OK = 0, GLUE_WARNING = 1, GLUE_DISCARD = 2, GLUE_ERROR = 3,
               GLUE_FATAL = 4 } GlueStatus;

/* The interface an instance was created for; numerically fmi2ModelExchange and
 * fmi2CoSimulation. */
enum { GLUE_MODEL_EXCHANGE = 0, GLUE_CO_SIMULATION = 1, GLUE_EITHER = -1 };

/* Phases of the state machines (FMI 2.0: sections 3.2.3 and 4.2.4; FMI 3.0: section 3.2),
 * as bits. Step phases occur only in co-simulation, event and continuous-time modes only in
 * Model Exchange; STEP_FAILED and STEP_CANCELED only in FMI 2.0, INTERMEDIATE (FMI 3.0's
 * Intermediate Update Mode, inside an intermediate-update callback) only in FMI 3.0. */
enum {
    PH_INSTANTIATED = 1 << 0,
    PH_INIT = 1 << 1,
    PH_STEP_COMPLETE = 1 << 2, /* FMI 3.0: Step Mode */
    PH_STEP_FAILED = 1 << 3,
    PH_STEP_CANCELED = 1 << 4,
    PH_TERMINATED = 1 << 5,
    PH_ERROR = 1 << 6,
    PH_FATAL = 1 << 7,
    PH_EVENT = 1 << 8,
    PH_CONT = 1 << 9,
    PH_INTERMEDIATE = 1 << 10
};

#define PH_ANY_LIVE (PH_INSTANTIATED | PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | \
                     PH_STEP_CANCELED | PH_TERMINATED | PH_ERROR | PH_EVENT | PH_CONT)
#define PH_PRE_INIT (PH_INSTANTIATED | PH_INIT)
#define PH_READABLE (PH_INIT | PH_STEP_COMPLETE | PH_STEP_FAILED | PH_STEP_CANCELED | \
                     PH_TERMINATED | PH_ERROR | PH_EVENT | PH_CONT)
/* Phases in which inputs may change: between steps, or while the importer integrates. */
#define PH_INPUTS_SETTABLE (PH_PRE_INIT | PH_STEP_COMPLETE | PH_EVENT | PH_CONT)
/* Discrete variables change only between steps or at events. */
#define PH_DISCRETE_SETTABLE (PH_PRE_INIT | PH_STEP_COMPLETE | PH_EVENT)
/* Model Exchange's evaluation phases; the derivatives from event mode on, the nominals from
 * instantiation (the same in FMI 2.0 and 3.0). */
#define PH_ME_EVAL (PH_INIT | PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)
#define PH_DERIVATIVES (PH_EVENT | PH_CONT | PH_TERMINATED | PH_ERROR)
#define PH_NOMINALS (PH_INSTANTIATED | PH_DERIVATIVES)

/* A face's entry check of function fn: the phase (allowed) and the interface (type, or
 * GLUE_EITHER), or return the face's error status. */
#define GLUE_ENTER_OR_RETURN(c, fn, allowed, type, error)                                   \
    do {                                                                                    \
        if (glue_enter((GlueInstance *)(c), fn, allowed, type) != GLUE_OK) return error;    \
    } while (0)

/* Everything an FMU state must restore: plain data, no pointers, so that a copy of its bytes
 * is a complete, serialisable snapshot. */
typedef struct {
    int fmu_type; /* GLUE_MODEL_EXCHANGE or GLUE_CO_SIMULATION */
    int phase;
    double start_time;
    double time;
    int stop_time_defined;
    double stop_time;
    double real[FMU_NUM_REALS];
    int integer[FMU_NUM_INTEGERS];
    double x[FMU_NX];
} GlueSnapshot;

typedef struct GlueInstance GlueInstance;

/* What a face gives the shared part. */
typedef struct {
    const char *prefix; /* "fmi2" or "fmi3": the functions' names in messages */
    /* Passes a finished message to the environment's logger. */
    void (*log)(const GlueInstance *inst, GlueStatus status, const char *category,
                const char *message);
    /* Memory for the instance and FMU states (calloc-like: zeroed). */
    void *(*allocate)(const GlueInstance *inst, size_t n, size_t size);
    void (*release)(const GlueInstance *inst, void *p);
    char serial_magic[8]; /* the first bytes of a serialised FMU state */
} GlueFace;

struct GlueInstance {
    GlueSnapshot s;
    FmuModelData model; /* derived from s by fmu_model_refresh, never saved */
    int outputs_valid;
    const GlueFace *face;
    char *instance_name;
    int logging_on_at_instantiate;
    int log_on[FMU_NUM_LOG_CATEGORIES];
};

/* A face's instance begins with a GlueInstance and adds what its standard's environment
 * needs (callbacks). The face allocates it zeroed, with instance_name a copy it owns, and
 * calls glue_init, which sets the defaults. */
void glue_init(GlueInstance *inst, const GlueFace *face, char *instance_name, int fmu_type,
               int logging_on);

/* Logging. Formats, replaces '%' (the FMI 2.0 logger's message is a format string), and
 * passes the message on if its category is on. */
void glue_log(GlueInstance *inst, GlueStatus status, int category, const char *fmt, ...);
/* Logs the reason, moves the instance to the error phase as the standard requires after an
 * error, and returns GLUE_ERROR. */
GlueStatus glue_fail(GlueInstance *inst, const char *fmt, ...);
/* Whether every entry of a state vector of this model (FMU_NX) is finite. */
int glue_states_are_finite(const double x[]);
const char *glue_phase_name(int phase);
const char *glue_type_name(int fmu_type);

/* Entry of a function of one interface (GLUE_MODEL_EXCHANGE, GLUE_CO_SIMULATION) or of both
 * (GLUE_EITHER): the interface and state machine checks; logs the call. */
GlueStatus glue_enter(GlueInstance *inst, const char *fn, int allowed, int interface_type);

GlueStatus glue_set_debug_logging(GlueInstance *inst, const char *fn, int on, size_t n,
                                  const char *const categories[]);

/* Life cycle. */
GlueStatus glue_setup_experiment(GlueInstance *inst, const char *fn, double start_time,
                                 int stop_time_defined, double stop_time);
void glue_enter_initialization_mode(GlueInstance *inst);
GlueStatus glue_exit_initialization_mode(GlueInstance *inst, const char *fn);
void glue_reset(GlueInstance *inst);

/* Variables. n is the number of value references; a refused call changes nothing. */
GlueStatus glue_get_reals(GlueInstance *inst, const char *fn, const unsigned int vr[],
                          size_t n, double value[]);
GlueStatus glue_get_integers(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, int value[]);
GlueStatus glue_set_reals(GlueInstance *inst, const char *fn, const unsigned int vr[],
                          size_t n, const double value[]);
GlueStatus glue_set_integers(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, const int value[]);
/* A type of which the model has no variables: every value reference is unknown. */
GlueStatus glue_no_variables(GlueInstance *inst, const char *fn, const char *type,
                             const unsigned int vr[], size_t n, const void *value);
/* A NULL array with n > 0 is refused. */
GlueStatus glue_check_arrays(GlueInstance *inst, const char *fn, const unsigned int vr[],
                             size_t n, const void *value);

/* FMU states. */
GlueStatus glue_get_fmu_state(GlueInstance *inst, const char *fn, void **state);
GlueStatus glue_set_fmu_state(GlueInstance *inst, const char *fn, const void *state);
GlueStatus glue_free_fmu_state(GlueInstance *inst, const char *fn, void **state);
size_t glue_serialized_size(void);
/* The serialised size into *size; state_name is the face's spelling of the argument. */
GlueStatus glue_serialized_size_of(GlueInstance *inst, const char *fn, const void *state,
                                   const char *state_name, size_t *size);
GlueStatus glue_serialize_fmu_state(GlueInstance *inst, const char *fn, const void *state,
                                    unsigned char out[], size_t size);
GlueStatus glue_deserialize_fmu_state(GlueInstance *inst, const char *fn,
                                      const unsigned char in[], size_t size, void **state);

/* Model Exchange. */
GlueStatus glue_set_time(GlueInstance *inst, const char *fn, double time);
GlueStatus glue_set_continuous_states(GlueInstance *inst, const char *fn, const double x[],
                                      size_t nx);
GlueStatus glue_get_derivatives(GlueInstance *inst, const char *fn, double dx[], size_t nx);
GlueStatus glue_get_continuous_states(GlueInstance *inst, const char *fn, double x[],
                                      size_t nx);
GlueStatus glue_get_nominals(GlueInstance *inst, const char *fn, double nominal[], size_t nx);
GlueStatus glue_get_event_indicators(GlueInstance *inst, const char *fn, size_t ni);

/* Co-simulation. After each internal sub-step k of n (time t_k = tc + k H / n, t_n = tc + H
 * exactly), with the instance's state and time those of t_k, glue_do_step calls observe (if
 * not NULL); a non-zero return ends the step there. *t_end is the time reached. */
typedef int (*GlueSubstepObserver)(GlueInstance *inst, void *ctx, long k, long n, double t_k);
GlueStatus glue_do_step(GlueInstance *inst, const char *fn, double tc, double H,
                        GlueSubstepObserver observe, void *ctx, double *t_end);

#endif
