/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the sensors: their variable table
 * (sens_variables.h, rendered by build_fmu.py from sensors.toml) under the glue's names, the
 * data derived from the variables' values, and the hooks of sensors_fmu.c. The glue finds it
 * on the sensors' include path (this folder) as fmu_model.h.
 */
#ifndef QUADSENSORS_FMU_MODEL_H
#define QUADSENSORS_FMU_MODEL_H

#include <stddef.h>

#include "sens_variables.h"
#include "sensors_core.h"

/* Co-simulation only. The sensors' memory (sensors_core.h's SM_ layout) is the glue's state
 * vector, saved with an FMU state; the table's memory rows are it, element for element. */
#define FMU_MODEL_EXCHANGE 0
/* Whose states a Model Exchange importer sets (glue/cosim_only.h refuses them). */
#define FMU_WITHOUT_STATES "the sensors have no continuous states"
typedef char sensors_memory_is_the_state[FMU_NUM_STATES == SENS_NMEM ? 1 : -1];

/* Derived from the variables' values by fmu_model_refresh, never saved in an FMU state. */
typedef struct {
    SensParams par;
    SensDerived derived;
} FmuModelData;

#include "fmu_hooks.h"

#endif
