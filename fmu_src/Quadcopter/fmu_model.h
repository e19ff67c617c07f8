/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the quadcopter: its variable table
 * under the glue's names, the data derived from the variables' values, and the hooks that
 * bind the table to the model core (quad_model.h), implemented in quad_fmu.c. build_fmu.py
 * generates quadcopter_variables.h (the table) and quad_parameters.h (which rows are
 * QuadParams fields) from model.toml. The glue finds this file on the quadcopter's include
 * path (this folder) as fmu_model.h; every model's folder has its own, with the same names.
 */
#ifndef QUADCOPTER_FMU_MODEL_H
#define QUADCOPTER_FMU_MODEL_H

#include <stddef.h>

#include "quad_model.h"
#include "quad_parameters.h"
#include "quadcopter_variables.h"


/* The table's continuous states are the core's state vector, element for element. */
typedef char quad_states_are_the_core_state[FMU_NUM_STATES == QUAD_NX ? 1 : -1];

/* Derived from the variables' values by fmu_model_refresh, never saved in an FMU state. */
typedef struct {
    QuadParams par;
    QuadControls controls;
} FmuModelData;

#include "fmu_hooks.h"

#endif
