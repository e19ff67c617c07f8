/*
 * The quadcopter and its controller in one FMU, behind the shared FMI glue: the hooks of
 * fmu_model.h (closedloop_fmu_model.h in fmu_src/) over both cores, quad_model.h and
 * ctrl_core.h, with the bindings each FMU of its own uses (quad_binding.h, ctrl_binding.h).
 * No FMI header.
 *
 * The coupling is libcosim's with the two FMUs of QuadHover.ssp, step for step: over the
 * step from t_k the quadcopter flies the rotor speeds held from before; the controller
 * commits its memory at t_k from the state at t_k, and its answer to that state, evaluated
 * at t_k+1, is held over the next step. At the start the held rotor speeds are the
 * controller's answer to the start.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"
/* After the table: */
#include "ctrl_binding.h"
#include "quad_binding.h"

static QuadFormulation formulation(const GlueInstance *inst)
{
    return (QuadFormulation)inst->s.integer[QI_formulation];
}

/* The quadcopter's controls for the held rotor speeds and the disturbance inputs. */
static void controls(const GlueInstance *inst, const double x[], QuadControls *u)
{
    quad_controls(&inst->model.par, &x[CL_RPM], u);
    quad_disturbances_from_variables(inst->s.real, u);
}

/* The controller's input: the quadcopter's measured state as its outputs give it. */
static void measured(const GlueInstance *inst, const double x[], double y[CTRL_NX])
{
    QuadControls u;
    QuadOutputs o;
    controls(inst, x, &u);
    quad_outputs(&inst->model.par, formulation(inst), &x[CL_QUAD], &u, &o);
    y[CX_X] = o.X;
    y[CX_Y] = o.Y;
    y[CX_Z] = o.Z;
    y[CX_PHI] = o.phi;
    y[CX_THETA] = o.theta;
    y[CX_PSI] = o.psi;
    y[CX_XDOT] = o.Xdot;
    y[CX_YDOT] = o.Ydot;
    y[CX_ZDOT] = o.Zdot;
    y[CX_P] = o.p;
    y[CX_Q] = o.q;
    y[CX_R] = o.r;
}

static void setpoint(const GlueInstance *inst, double ref[4])
{
    const double *v = inst->s.real;
    ref[0] = v[QR_X_ref];
    ref[1] = v[QR_Y_ref];
    ref[2] = v[QR_Z_ref];
    ref[3] = v[QR_psi_ref];
}

/* The controller at time t for measured state y with the memory in x: rotor speeds n, and
 * the memory it leaves in *next. */
static void control(const GlueInstance *inst, const double x[], double t,
                    const double y[CTRL_NX], double n[4], CtrlMemory *next)
{
    double ref[4];
    CtrlMemory memory;
    setpoint(inst, ref);
    ctrl_memory_from_state(&x[CL_MEMORY], &memory);
    ctrl_evaluate(&inst->model.ctrl, &inst->model.gain, &memory, t, y, ref, n, NULL, next);
}

void fmu_model_refresh(GlueInstance *inst)
{
    FmuModelData *md = &inst->model;
    double *x = inst->s.x;
    quad_params_from_variables(inst->s.real, inst->s.integer, &md->par);
    ctrl_params_from_variables(inst->s.real, inst->s.integer, &md->ctrl);
    ctrl_update_gain(&md->ctrl, inst->s.real[QR_psi_ref], &md->gain, &md->designed_par,
                     &md->designed, &md->design_failed);
    if (inst->s.phase & PH_PRE_INIT) {
        /* A fresh start: the state from the pose's start values, the memory empty at the
         * start time, and the held rotor speeds the controller's answer to the start. */
        double y[CTRL_NX];
        CtrlMemory next;
        QuadControls u;
        int i;
        for (i = 0; i < 4; ++i) x[CL_RPM + i] = 0.0;
        controls(inst, x, &u);
        quad_state_from_start_values(inst->s.real, &md->par, formulation(inst), &u,
                                     &x[CL_QUAD]);
        x[CL_MEMORY] = x[CL_MEMORY + 1] = x[CL_MEMORY + 2] = 0.0;
        x[CL_MEMORY + 3] = inst->s.time;
        measured(inst, x, y);
        control(inst, x, inst->s.time, y, &x[CL_RPM], &next);
        controls(inst, x, &u);
        /* With the rotor speeds known, the rotor states (lag, motors) start at them. */
        quad_state_from_start_values(inst->s.real, &md->par, formulation(inst), &u,
                                     &x[CL_QUAD]);
    }
}

void fmu_model_update_outputs(GlueInstance *inst)
{
    double *v = inst->s.real;
    QuadControls u;
    QuadOutputs o;
    int i;
    controls(inst, inst->s.x, &u);
    quad_outputs(&inst->model.par, formulation(inst), &inst->s.x[CL_QUAD], &u, &o);
    quad_outputs_to_variables(&o, !(inst->s.phase & PH_PRE_INIT), v);
    for (i = 0; i < QUAD_NUM_STATES; ++i) v[QUAD_STATE_REALS[i]] = inst->s.x[i];
}

void fmu_model_derivatives(const GlueInstance *inst, double dx[])
{
    int i;
    (void)inst;
    for (i = 0; i < FMU_NX; ++i) dx[i] = 0.0; /* no continuous states (co-simulation only) */
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    char why[300];
    if (!quad_params_are_consistent(inst->s.real, &inst->model.par, why, sizeof why) ||
        ctrl_design_refusal(&inst->model.ctrl, inst->model.design_failed, inst->s.real, why,
                            sizeof why)) {
        glue_fail(inst, "%s: %s", fn, why);
        return 0;
    }
    return 1;
}

void fmu_model_note_change(GlueInstance *inst, const double x_before[])
{
    (void)inst;
    (void)x_before;
}

int fmu_model_check_states(GlueInstance *inst, const char *fn, const double x[])
{
    (void)x;
    glue_fail(inst, "%s: the closed loop has no continuous states (co-simulation only)", fn);
    return 0;
}

int fmu_model_states_are_valid(const double x[])
{
    int i;
    for (i = 0; i < CL_NX; ++i)
        if (!isfinite(x[i])) return 0;
    return quad_attitude_is_valid(&x[CL_QUAD]);
}

long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    *h_max = inst->s.real[QR_internal_step];
    return quad_substep_count(H, *h_max);
}

void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    double y[CTRL_NX];
    CtrlMemory committed, next;
    QuadControls u;
    double unused[4];
    const double t = inst->s.time;
    measured(inst, x, y);
    /* The controller's step from t: its memory committed from the state at t. */
    control(inst, x, t, y, unused, &committed);
    ctrl_memory_to_state(&committed, &x[CL_MEMORY]);
    /* The quadcopter's step, on the rotor speeds held from before. */
    controls(inst, x, &u);
    quad_integrate(&inst->model.par, formulation(inst), &u, &x[CL_QUAD], H,
                   inst->s.real[QR_internal_step]);
    /* What the controller outputs at t + H, before it sees the new state. */
    control(inst, x, t + H, y, &x[CL_RPM], &next);
    if (inst->model.design_failed) x[CL_MEMORY + 3] = NAN;
}

void fmu_model_begin_step(const GlueInstance *inst, double x[])
{
    (void)inst;
    (void)x;
}

void fmu_model_substep(const GlueInstance *inst, double x[], double h)
{
    fmu_model_integrate(inst, x, h);
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "n1..n4 = %g %g %g %g rpm, X_ref Y_ref Z_ref = %g %g %g m, psi_ref = "
             "%g rad", inst->s.x[CL_RPM], inst->s.x[CL_RPM + 1], inst->s.x[CL_RPM + 2],
             inst->s.x[CL_RPM + 3], v[QR_X_ref], v[QR_Y_ref], v[QR_Z_ref], v[QR_psi_ref]);
}
