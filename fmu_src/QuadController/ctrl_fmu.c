/*
 * The controller behind the shared FMI glue: the hooks of fmu_model.h (this folder's), which
 * bind the variable table (ctrl_variables.h, from controller.toml) to the controller core
 * (ctrl_core.h). No FMI header.
 *
 * The outputs n1..n4 are the control law evaluated at the instance's time with the inputs
 * as they are now (direct feedthrough). A communication step from tc commits what the
 * evaluation at tc remembers (the PID's integrals, the time of the sample) and nothing else:
 * the controller has no dynamics between communication points.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"
/* After the table: */
#include "ctrl_binding.h"

static void measured(const GlueInstance *inst, double x[CTRL_NX], double ref[4])
{
    const double *v = inst->s.real;
    const int in[CTRL_NX] = {QR_X, QR_Y, QR_Z, QR_phi, QR_theta, QR_psi,
                             QR_Xdot, QR_Ydot, QR_Zdot, QR_p, QR_q, QR_r};
    int i;
    for (i = 0; i < CTRL_NX; ++i) x[i] = v[in[i]];
    ref[0] = v[QR_X_ref];
    ref[1] = v[QR_Y_ref];
    ref[2] = v[QR_Z_ref];
    ref[3] = v[QR_psi_ref];
}

void fmu_model_refresh(GlueInstance *inst)
{
    FmuModelData *md = &inst->model;
    ctrl_params_from_variables(inst->s.real, inst->s.integer, &md->par);
    ctrl_update_gain(&md->par, inst->s.real[QR_psi_ref], &md->gain, &md->designed_par,
                     &md->designed, &md->design_failed);
    /* Before initialisation ends, the memory is that of a fresh start at the start time. */
    if (inst->s.phase & PH_PRE_INIT) {
        inst->s.x[CM_INTEGRAL_X] = inst->s.x[CM_INTEGRAL_Y] = inst->s.x[CM_INTEGRAL_Z] = 0.0;
        inst->s.x[CM_T_LAST] = inst->s.time;
    }
}

/* The law at the instance's time and inputs: rotor speeds, and the memory it leaves. */
static void evaluate(const GlueInstance *inst, double n[4], CtrlMemory *next)
{
    double x[CTRL_NX], ref[4];
    CtrlMemory memory;
    measured(inst, x, ref);
    ctrl_memory_from_state(inst->s.x, &memory);
    ctrl_evaluate(&inst->model.par, &inst->model.gain, &memory, inst->s.time, x, ref, n, NULL,
                  next);
}

void fmu_model_update_outputs(GlueInstance *inst)
{
    double *v = inst->s.real, n[4];
    CtrlMemory next;
    int i;
    evaluate(inst, n, &next);
    v[QR_n1] = n[0];
    v[QR_n2] = n[1];
    v[QR_n3] = n[2];
    v[QR_n4] = n[3];
    for (i = 0; i < FMU_NUM_STATES; ++i) v[FMU_STATE_REALS[i]] = inst->s.x[i];
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    char why[300];
    if (ctrl_design_refusal(&inst->model.par, inst->model.design_failed, inst->s.real, why,
                            sizeof why)) {
        glue_fail(inst, "%s: %s", fn, why);
        return 0;
    }
    return 1;
}

int fmu_model_states_are_valid(const double x[]) { return glue_states_are_finite(x); }

long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    (void)inst;
    *h_max = H;
    return 1; /* one sample per communication step */
}

/* A communication step from the instance's time: the memory after the evaluation there. A
 * gain that could not be designed for a new psi_ref leaves a non-finite memory, which the
 * glue refuses as a failed step naming the inputs. */
void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    double n[4];
    CtrlMemory next;
    (void)H;
    evaluate(inst, n, &next);
    ctrl_memory_to_state(&next, x);
    if (inst->model.design_failed) x[CM_T_LAST] = NAN;
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "X_ref Y_ref Z_ref = %g %g %g m, psi_ref = %g rad%s", v[QR_X_ref],
             v[QR_Y_ref], v[QR_Z_ref], v[QR_psi_ref],
             inst->model.design_failed ? " (no LQR gain for this psi_ref)" : "");
}
