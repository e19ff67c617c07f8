/*
 * The hooks every model's binding implements for the shared FMI glue. Each model's
 * fmu_model.h includes it after its variables header (which build_fmu.py renders from the
 * model's table under the glue's names: FMU_REALS, fmu_real_index, ...) and the definition
 * of its FmuModelData.
 */
#ifndef FMU_HOOKS_H
#define FMU_HOOKS_H

#include <stddef.h>

/* The length of the glue's state vector (saved with an FMU state): the table's states, unless
 * the model's fmu_model.h says otherwise first (the estimator keeps its whole filter). */
#ifndef FMU_NX
#define FMU_NX FMU_NUM_STATES
#endif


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
