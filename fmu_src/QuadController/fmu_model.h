/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the controller: its variable table
 * (ctrl_variables.h, rendered by build_fmu.py from controller.toml) under the glue's names,
 * the data derived from the variables' values, and the hooks of ctrl_fmu.c. build_fmu.py
 * puts this file into the controller FMU's sources as the fmu_model.h the glue includes;
 * the quadcopter's fmu_model.h declares the same names.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

#include "ctrl_core.h"
#include "ctrl_variables.h"

/* Co-simulation only: the controller has no continuous states. Its memory (the three
 * integrals and the time of the last step) is the glue's state vector, saved with an FMU
 * state, in this layout: */
#define FMU_MODEL_EXCHANGE 0
enum { CM_INTEGRAL_X, CM_INTEGRAL_Y, CM_INTEGRAL_Z, CM_T_LAST, CM_N };
typedef char ctrl_memory_is_the_state[QUAD_NUM_STATES == CM_N ? 1 : -1];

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
