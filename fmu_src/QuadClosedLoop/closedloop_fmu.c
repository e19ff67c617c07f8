/*
 * The quadcopter and its controller in one FMU, behind the shared FMI glue: the hooks of
 * fmu_model.h (this folder's) over both cores, quad_model.h and ctrl_core.h, with the bindings each FMU of its own uses (quad_binding.h, ctrl_binding.h).
 * No FMI header.
 *
 * The controller keeps its own sample clock, whatever communication step the importer takes:
 * it samples the quadcopter's state at t0 + k*controller_period (k counted, never
 * accumulated; t0 the start time) and its answer is held at once, with no further delay,
 * until the next sample. Between two samples the quadcopter flies in m equal RK4 sub-steps
 * of h = controller_period / m (m from internal_step), on a grid anchored at the samples;
 * a communication point that falls inside a sub-step splits it there. At communication
 * points on that grid the trajectory is therefore bit for bit the same whatever the step,
 * and the samples stay on their clock at any step. The FMU state holds the sample index k
 * beside the held rotor speeds, the quadcopter's state and the controller's memory.
 */
#include <limits.h>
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

/* The controller's sample clock and the sub-step grid between its samples. */
typedef struct {
    double t0, period;
    long m;   /* RK4 sub-steps per sample interval */
    double h; /* their length, period / m */
} SampleClock;

/* More sub-steps than any step may take (the glue refuses them), and still a long on every
 * platform: a count past it is not converted from a double, which could overflow. */
#define SUBSTEPS_PAST_ANY_STEP 1000000000L

static SampleClock sample_clock(const GlueInstance *inst)
{
    SampleClock c;
    c.t0 = inst->s.start_time;
    c.period = inst->s.real[QR_controller_period];
    c.m = c.period / inst->s.real[QR_internal_step] < (double)SUBSTEPS_PAST_ANY_STEP
              ? quad_substep_count(c.period, inst->s.real[QR_internal_step])
              : SUBSTEPS_PAST_ANY_STEP;
    c.h = c.period / (double)c.m;
    return c;
}

/* Sample k's time, from the count: no sum of periods to drift. */
static double sample_time(const SampleClock *c, double k) { return c->t0 + k * c->period; }

/* The end of sub-step i of the interval from sample k (i = m: the next sample). */
static double grid_time(const SampleClock *c, double k, long i)
{
    return i == c->m ? sample_time(c, k + 1) : sample_time(c, k) + (double)i * c->h;
}

/* How far apart two times may be and still be the same point of the grid: the rounding of a
 * master's t0 + k*H, never a noticeable part of a sub-step. */
static double grid_tolerance(const SampleClock *c, double t)
{
    return fmin(1e-9 * fmax(1.0, fabs(t)), 1e-3 * c->h);
}

/* Where t lies after sample *k: *i sub-steps of its interval done; returns 1 if t is at the
 * end of the i-th (on the grid), 0 if inside the next. A saved index that contradicts the
 * time (a state from elsewhere) gives way to the time's, so that no step can run away. */
static int grid_position(const SampleClock *c, double t, double tol, double *k, long *i)
{
    double steps;
    long n;
    if (!(t >= sample_time(c, *k) - tol && t <= sample_time(c, *k + 1) + tol))
        *k = fmax(floor((t - c->t0) / c->period), 0.0);
    steps = floor((t - sample_time(c, *k)) / c->h);
    n = steps < 0.0 ? 0 : (steps > (double)c->m ? c->m : (long)steps);
    if (n < c->m && t >= grid_time(c, *k, n + 1) - tol) {
        *i = n + 1;
        return 1;
    }
    *i = n;
    return t <= grid_time(c, *k, n) + tol;
}

/* The controller's sample k: it reads the state, commits its memory at the sample's time
 * and its rotor speeds are held from now on. */
static void take_sample(const GlueInstance *inst, const SampleClock *c, double x[], double k)
{
    double y[CTRL_NX];
    CtrlMemory next;
    measured(inst, x, y);
    control(inst, x, sample_time(c, k), y, &x[CL_RPM], &next);
    ctrl_memory_to_state(&next, &x[CL_MEMORY]);
    x[CL_CLOCK] = k;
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
         * start time, and the held rotor speeds the controller's answer to the start (its
         * sample 0). */
        const SampleClock c = sample_clock(inst);
        QuadControls u;
        int i;
        for (i = 0; i < 4; ++i) x[CL_RPM + i] = 0.0;
        controls(inst, x, &u);
        quad_state_from_start_values(inst->s.real, &md->par, formulation(inst), &u,
                                     &x[CL_QUAD]);
        x[CL_MEMORY] = x[CL_MEMORY + 1] = x[CL_MEMORY + 2] = 0.0;
        x[CL_MEMORY + 3] = inst->s.time;
        take_sample(inst, &c, x, 0.0);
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
    for (i = 0; i < FMU_NUM_STATES; ++i) v[FMU_STATE_REALS[i]] = inst->s.x[i];
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    {
        /* The grid's times must resolve its sub-steps where the run starts. */
        const SampleClock c = sample_clock(inst);
        const double t0 = c.t0;
        if (!(fabs(((t0 + c.h) - t0) - c.h) <= 1e-4 * c.h)) {
            glue_fail(inst, "%s: controller_period = %g s (RK4 sub-steps of %g s) is finer "
                      "than times near startTime = %.17g s can resolve", fn, c.period, c.h,
                      t0);
            return 0;
        }
    }
    char why[300];
    if (!quad_params_are_consistent(inst->s.real, &inst->model.par, why, sizeof why) ||
        ctrl_design_refusal(&inst->model.ctrl, inst->model.design_failed, inst->s.real, why,
                            sizeof why)) {
        glue_fail(inst, "%s: %s", fn, why);
        return 0;
    }
    return 1;
}

int fmu_model_states_are_valid(const double x[])
{
    if (!glue_states_are_finite(x)) return 0;
    /* The clock's index is a count, exact in a double below 2^53. */
    if (!(x[CL_CLOCK] >= 0.0 && x[CL_CLOCK] < 9007199254740992.0 &&
          x[CL_CLOCK] == floor(x[CL_CLOCK])))
        return 0;
    return quad_attitude_is_valid(&x[CL_QUAD]);
}

long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    const SampleClock c = sample_clock(inst);
    *h_max = c.h;
    if (!(H / c.h < (double)SUBSTEPS_PAST_ANY_STEP)) return LONG_MAX;
    /* The grid's sub-steps, a piece of one at each end of an off-grid step, and one for
     * the count's rounding (quad_substep_count may round a ratio just past n down to n). */
    return quad_substep_count(H, c.h) + 3;
}

void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    const SampleClock c = sample_clock(inst);
    const double t_end = inst->s.time + H, tol = grid_tolerance(&c, t_end);
    double t = inst->s.time, k = x[CL_CLOCK], h_max;
    /* What the glue allowed: a grid the clock's times cannot resolve (a period below their
     * rounding) would otherwise never reach t_end. */
    long left = fmu_model_substep_count(inst, H, &h_max), i;
    int on_grid = grid_position(&c, t, tol, &k, &i);
    QuadControls u;
    if (inst->model.design_failed) { /* no gain for the new psi_ref: the glue refuses */
        x[CL_MEMORY + 3] = NAN;
        return;
    }
    controls(inst, x, &u);
    quad_begin_integration(&inst->model.par, &u, &x[CL_QUAD]);
    for (; left > 0; --left) {
        double t_next;
        if (i == c.m) { /* the next sample is due */
            k += 1.0;
            take_sample(inst, &c, x, k);
            t = sample_time(&c, k);
            i = 0;
            on_grid = 1;
            controls(inst, x, &u);
            quad_begin_integration(&inst->model.par, &u, &x[CL_QUAD]);
        }
        t_next = grid_time(&c, k, i + 1);
        if (t_next > t_end + tol) {
            /* The step ends inside this sub-step: fly the piece up to it. */
            if (t_end - t > tol)
                quad_substep(&inst->model.par, formulation(inst), &u, &x[CL_QUAD], t_end - t);
            return;
        }
        /* A whole sub-step of the grid, or what is left of one the last step split. */
        quad_substep(&inst->model.par, formulation(inst), &u, &x[CL_QUAD],
                     on_grid ? c.h : t_next - t);
        t = t_next;
        ++i;
        on_grid = 1;
    }
    /* Not at t_end: a step the glue must refuse, not a state to report. */
    x[CL_QUAD + QUAD_X] = NAN;
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "n1..n4 = %g %g %g %g rpm, X_ref Y_ref Z_ref = %g %g %g m, psi_ref = "
             "%g rad", inst->s.x[CL_RPM], inst->s.x[CL_RPM + 1], inst->s.x[CL_RPM + 2],
             inst->s.x[CL_RPM + 3], v[QR_X_ref], v[QR_Y_ref], v[QR_Z_ref], v[QR_psi_ref]);
}
