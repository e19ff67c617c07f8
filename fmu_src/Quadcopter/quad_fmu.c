/*
 * The quadcopter behind the shared FMI glue: the hooks of fmu_model.h, which bind the
 * variable table (quadcopter_variables.h, from model.toml) to the model core (quad_model.h). No
 * FMI header: both faces, FMI 2.0 and FMI 3.0, reach the model through these.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"
#include "quad_binding.h"

static QuadFormulation formulation(const GlueInstance *inst)
{
    return (QuadFormulation)inst->s.integer[QI_formulation];
}

void fmu_model_refresh(GlueInstance *inst)
{
    const double *v = inst->s.real;
    const double n_rpm[4] = {v[QR_n1], v[QR_n2], v[QR_n3], v[QR_n4]};
    const double throttle[4] = {v[QR_throttle1], v[QR_throttle2], v[QR_throttle3],
                                v[QR_throttle4]};
    QuadParams *par = &inst->model.par;
    quad_params_from_variables(v, inst->s.integer, par);
    quad_controls(par, quad_motorised(par) ? throttle : n_rpm, &inst->model.controls);
    quad_disturbances_from_variables(v, &inst->model.controls);
    if (inst->s.phase & PH_PRE_INIT)
        quad_state_from_start_values(v, par, formulation(inst), &inst->model.controls,
                                     inst->s.x);
}

/* The derivatives of the state as Model Exchange reports them (any |q| > 0). */
void fmu_model_derivatives(const GlueInstance *inst, double dx[])
{
    quad_derivatives_any_norm(&inst->model.par, formulation(inst), &inst->model.controls,
                              inst->s.x, dx);
}

void fmu_model_update_outputs(GlueInstance *inst)
{
    double *v = inst->s.real;
    double x[QUAD_NX], dx[QUAD_NX];
    QuadOutputs o;
    int i;
    memcpy(x, inst->s.x, sizeof x);
    /* Under an external integrator |q| drifts: the outputs are those of the attitude q/|q|.
     * Co-simulation's own RK4 keeps |q| = 1 and its outputs use the state as it is, bit for
     * bit (the batch runner relies on that). */
    if (inst->s.fmu_type == GLUE_MODEL_EXCHANGE) quad_normalise_state(x);
    quad_outputs(&inst->model.par, formulation(inst), x, &inst->model.controls, &o);
    fmu_model_derivatives(inst, dx);
    for (i = 0; i < FMU_NUM_STATES; ++i) {
        v[FMU_STATE_REALS[i]] = inst->s.x[i];
        v[FMU_DERIVATIVE_REALS[i]] = dx[i];
    }
    quad_outputs_to_variables(&o, !(inst->s.phase & PH_PRE_INIT), v);
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    char why[300];
    if (quad_params_are_consistent(inst->s.real, &inst->model.par, why, sizeof why)) return 1;
    glue_fail(inst, "%s: %s", fn, why);
    return 0;
}

void fmu_model_note_change(GlueInstance *inst, const double x_before[])
{
    /* The pack running empty is logged once, when it happens. */
    if (!quad_motorised(&inst->model.par) ||
        (x_before != NULL && quad_battery_empty(x_before)) || !quad_battery_empty(inst->s.x))
        return;
    glue_log(inst, GLUE_WARNING, FMU_LOG_STATUS_WARNING,
             "the battery is empty at t = %.6g s (SoC = 0 of %g mAh): the ESCs cut the motors "
             "off and the rotors run down", inst->s.time, inst->s.real[QR_capacity]);
}

int fmu_model_check_states(GlueInstance *inst, const char *fn, const double x[])
{
    if (!quad_attitude_is_valid(x)) {
        glue_fail(inst, "%s: |q| = %g: the attitude quaternion (state.qw .. state.qz) must "
                  "have a norm in (1e-6, 1e6)", fn,
                  sqrt(x[QUAD_QW] * x[QUAD_QW] + x[QUAD_QX] * x[QUAD_QX] +
                       x[QUAD_QY] * x[QUAD_QY] + x[QUAD_QZ] * x[QUAD_QZ]));
        return 0;
    }
    return 1;
}

/* The same window as an importer's states must meet (fmu_model_check_states): a state read
 * back from an FMU state is held to it too. */
int fmu_model_states_are_valid(const double x[])
{
    return quad_state_is_finite(x) && quad_attitude_is_valid(x);
}

long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    *h_max = inst->s.real[QR_internal_step];
    return quad_substep_count(H, *h_max);
}

void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    quad_integrate(&inst->model.par, formulation(inst), &inst->model.controls, x, H,
                   inst->s.real[QR_internal_step]);
}

void fmu_model_begin_step(const GlueInstance *inst, double x[])
{
    quad_begin_integration(&inst->model.par, &inst->model.controls, x);
}

void fmu_model_substep(const GlueInstance *inst, double x[], double h)
{
    quad_substep(&inst->model.par, formulation(inst), &inst->model.controls, x, h);
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "n1..n4 = %g %g %g %g rpm", v[QR_n1], v[QR_n2], v[QR_n3], v[QR_n4]);
}
