/*
 * What every model gives the shared FMI glue, apart from its derived data: its variable table
 * (the QUAD_* header build_fmu.py renders from the model's table) under the glue's names, and
 * the declarations of the hooks its binding implements. Each model's fmu_model.h includes
 * it after its table and the definition of its FmuModelData.
 */
#ifndef FMU_HOOKS_H
#define FMU_HOOKS_H

#include <stddef.h>

#define FMU_GUID QUAD_GUID
#define FMU_NUM_REALS QUAD_NUM_REALS
#define FMU_NUM_INTEGERS QUAD_NUM_INTEGERS
#define FMU_NX QUAD_NUM_STATES
#define FMU_REALS QUAD_REALS
#define FMU_INTEGERS QUAD_INTEGERS
#define FMU_STATE_REALS QUAD_STATE_REALS
#define FMU_STATE_NOMINALS QUAD_STATE_NOMINALS
#define FMU_NUM_LOG_CATEGORIES QUAD_NUM_LOG_CATEGORIES
#define FMU_LOG_CATEGORY_NAMES QUAD_LOG_CATEGORY_NAMES
#define FMU_LOG_STATUS_ERROR QUAD_LOG_STATUS_ERROR
#define FMU_LOG_STATUS_WARNING QUAD_LOG_STATUS_WARNING
#define FMU_LOG_CALLS QUAD_LOG_CALLS
#define fmu_real_index quad_real_index
#define fmu_integer_index quad_integer_index
typedef QuadRealVariable FmuRealVariable;
typedef QuadIntegerVariable FmuIntegerVariable;


struct GlueInstance;

/* After any value changed: the derived data; before initialisation ends, also the state
 * (from the start values of the pose outputs). */
void fmu_model_refresh(struct GlueInstance *inst);
/* The outputs (and the states and derivatives as variables) into inst->s.real. */
void fmu_model_update_outputs(struct GlueInstance *inst);
/* The derivatives of the continuous states, as Model Exchange reports them. */
void fmu_model_derivatives(const struct GlueInstance *inst, double dx[]);
/* The model's checks at the end of initialisation (fn names the call in a refusal). */
int fmu_model_exit_initialization(struct GlueInstance *inst, const char *fn);
/* After initialisation (x_before NULL) and after a communication step from x_before: what
 * the model reports of the change (the battery running empty). */
void fmu_model_note_change(struct GlueInstance *inst, const double x_before[]);
/* A Model Exchange importer's states, checked before they are taken (0: refused). */
int fmu_model_check_states(struct GlueInstance *inst, const char *fn, const double x[]);
/* Whether a state vector can belong to this model (for FMU states read back). */
int fmu_model_states_are_valid(const double x[]);
/* Co-simulation: the number of internal sub-steps over H, and the longest sub-step. */
long fmu_model_substep_count(const struct GlueInstance *inst, double H, double *h_max);
/* Co-simulation: a whole communication step of length H, in place; and the same split
 * up, bit for bit: before the first sub-step, then one sub-step of length h. */
void fmu_model_integrate(const struct GlueInstance *inst, double x[], double H);
void fmu_model_begin_step(const struct GlueInstance *inst, double x[]);
void fmu_model_substep(const struct GlueInstance *inst, double x[], double h);
/* The inputs that a message about a failed step should name, as text. */
void fmu_model_describe_inputs(const struct GlueInstance *inst, char *buf, size_t size);

#endif
