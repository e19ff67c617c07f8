/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the estimator: its variable table
 * (est_variables.h, rendered by build_fmu.py from estimator.toml) under the glue's names, the
 * data derived from the variables' values, and the hooks of est_fmu.c. The glue finds it
 * on the estimator's include path (this folder) as fmu_model.h.
 */
#ifndef QUADESTIMATOR_FMU_MODEL_H
#define QUADESTIMATOR_FMU_MODEL_H

#include <stddef.h>

#include "ekf_core.h"
#include "est_variables.h"

/* Co-simulation only. The glue's state vector, saved with an FMU state, is the filter's whole
 * memory: EkfState's doubles (its estimate, covariance, the GNSS latency's history and its
 * counters), of which the table shows the time (memory.t) as its one discrete state. */
#define FMU_MODEL_EXCHANGE 0
/* Whose states a Model Exchange importer sets (glue/cosim_only.h refuses them). */
#define FMU_WITHOUT_STATES "the estimator has no continuous states"

/* Derived from the variables' values by fmu_model_refresh, never saved in an FMU state. */
typedef struct {
    EkfParams par;
} FmuModelData;

/* The state vector is EkfState, not the table's one row (fmu_hooks.h's default); the glue
 * uses the table's state rows only for Model Exchange, which this FMU does not offer. */
#define FMU_NX ((int)EKF_MEMORY_N)

#include "fmu_hooks.h"

#endif
