/*
 * What the shared FMI glue (fmu_glue.h) needs to know of the closed loop: its table
 * (closedloop_variables.h, rendered from the composed table of closedloop.toml) under the
 * glue's names and the hooks of closedloop_fmu.c. The glue finds it on the closed loop's
 * include path (this folder) as fmu_model.h.
 */
#ifndef QUADCLOSEDLOOP_FMU_MODEL_H
#define QUADCLOSEDLOOP_FMU_MODEL_H

#include <stddef.h>

#include "ctrl_core.h"
#include "quad_model.h"
#include "quad_parameters.h"
#include "closedloop_variables.h"

/* Co-simulation only. What an FMU state saves beside the variables, the glue's state
 * vector: the rotor speeds held until the controller's next sample, the quadcopter's state,
 * the controller's memory and its clock's phase, in the table's order of their rows. */
#define FMU_MODEL_EXCHANGE 0
/* Whose states a Model Exchange importer sets (glue/cosim_only.h refuses them). */
#define FMU_WITHOUT_STATES "the closed loop has no continuous states"
/* Each sub-step the glue asks for is a step of that length (glue/cosim_only.h). */
#define FMU_SUBSTEP_IS_A_STEP

/* The layout of the saved state: held rpm, the quadcopter's state, the controller's memory,
 * the index of the controller's last sample. */
enum { CL_RPM = 0, CL_QUAD = 4, CL_MEMORY = CL_QUAD + QUAD_NX, CL_CLOCK = CL_MEMORY + 4,
       CL_NX = CL_CLOCK + 1 };
typedef char closed_loop_state_size[FMU_NUM_STATES == CL_NX ? 1 : -1];
typedef char closed_loop_rows_in_order[QR_n4 < QR_state_X && QR_state_SoC < QR_memory_integral_X
                                       && QR_memory_t_last < QR_clock_sample_index ? 1 : -1];

/* Derived from the variables' values by fmu_model_refresh, never saved in an FMU state. */
typedef struct {
    QuadParams par;
    CtrlParams ctrl;
    CtrlGain gain;
    CtrlParams designed_par; /* what the gain was designed for (with gain.psi) */
    int designed, design_failed;
} FmuModelData;

#include "fmu_hooks.h"

#endif
