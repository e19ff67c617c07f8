/*
 * The hooks of a model without continuous states (co-simulation only: its fmu_model.h says
 * FMU_MODEL_EXCHANGE 0), written once for every such model: fmu_glue.c includes this file,
 * which is empty for the others. Its memory is the glue's state vector, but nothing integrates it, nothing
 * about it is reported after a step, and a Model Exchange importer's states are refused,
 * with FMU_WITHOUT_STATES (from fmu_model.h) saying whose they are not.
 */
#ifndef FMU_COSIM_ONLY_H
#define FMU_COSIM_ONLY_H
#if !FMU_MODEL_EXCHANGE

void fmu_model_derivatives(const GlueInstance *inst, double dx[])
{
    int i;
    (void)inst;
    for (i = 0; i < FMU_NX; ++i) dx[i] = 0.0;
}

void fmu_model_note_change(GlueInstance *inst, const double x_before[])
{
    (void)inst;
    (void)x_before;
}

int fmu_model_check_states(GlueInstance *inst, const char *fn, const double x[])
{
    (void)x;
    glue_fail(inst, "%s: " FMU_WITHOUT_STATES " (co-simulation only)", fn);
    return 0;
}

/* A model whose sub-step is a communication step of that length (its fmu_model.h defines
 * FMU_SUBSTEP_IS_A_STEP: the controller, the closed loop with its own clock): nothing to do
 * before the first, and each one fmu_model_integrate's. */
#ifdef FMU_SUBSTEP_IS_A_STEP
void fmu_model_begin_step(const GlueInstance *inst, double x[])
{
    (void)inst;
    (void)x;
}

void fmu_model_substep(const GlueInstance *inst, double x[], double h)
{
    fmu_model_integrate(inst, x, h);
}
#endif

#endif
#endif
