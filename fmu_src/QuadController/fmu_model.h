/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the controller: its variable table
 * (ctrl_variables.h, rendered by build_fmu.py from controller.toml) under the glue's names,
 * the data derived from the variables' values, and the hooks of ctrl_fmu.c. The glue finds it
 * on the controller's include path (this folder) as fmu_model.h; every model's declares the
 * same names.
 */
#ifndef QUADCONTROLLER_FMU_MODEL_H
#define QUADCONTROLLER_FMU_MODEL_H

#include <stddef.h>

#include "ctrl_core.h"
#include "ctrl_variables.h"

/* Co-simulation only: the controller has no continuous states. Its memory (the three
 * integrals and the time of the last step) is the glue's state vector, saved with an FMU
 * state, in this layout: */
#define FMU_MODEL_EXCHANGE 0
/* Whose states a Model Exchange importer sets (glue/cosim_only.h refuses them). */
#define FMU_WITHOUT_STATES "the controller has no continuous states"
/* Each sub-step the glue asks for is a step of that length (glue/cosim_only.h). */
#define FMU_SUBSTEP_IS_A_STEP
enum { CM_INTEGRAL_X, CM_INTEGRAL_Y, CM_INTEGRAL_Z, CM_T_LAST, CM_N };
typedef char ctrl_memory_is_the_state[FMU_NUM_STATES == CM_N ? 1 : -1];

/* Derived from the variables' values by fmu_model_refresh, never saved in an FMU state. */
typedef struct {
    CtrlParams par;
    CtrlGain gain;
    /* The parameters and yaw the gain was designed for, so that a new value of an input
     * that does not change them costs no Riccati solve; design_failed if the last failed. */
    CtrlParams designed_par;
    int designed, design_failed;
} FmuModelData;

#include "fmu_hooks.h"

#endif
