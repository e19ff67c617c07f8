/*
 * The glue's Model Exchange: time, continuous states, derivatives, nominals, event
 * indicators. Part of fmu_glue.c, which
 * includes it once, after the helpers it uses; apart only to keep each file short.
 */
#ifndef FMU_GLUE_ME_H
#define FMU_GLUE_ME_H

/* ---- Model Exchange ------------------------------------------------------------------------
 * The importer integrates the continuous states of the model. There are no events: no event
 * indicators, no time events, and the model never changes its states at an event. */

GlueStatus glue_set_time(GlueInstance *inst, const char *fn, double time)
{
    if (!isfinite(time)) return glue_fail(inst, "%s: time = %g is not finite", fn, time);
    /* The model is autonomous: time enters no equation, and an integrator may go back in it
     * to retry a step. */
    inst->s.time = time;
    return GLUE_OK;
}

/* nx must be the number of states and the array present. */
static GlueStatus check_state_array(GlueInstance *inst, const char *fn, const void *array,
                                    size_t n)
{
    if (n != FMU_NX)
        return glue_fail(inst, "%s: the array has %lu elements, this FMU has %lu", fn,
                         (unsigned long)n, (unsigned long)FMU_NX);
    if (n > 0 && array == NULL) return glue_fail(inst, "%s: the array is NULL", fn);
    return GLUE_OK;
}

GlueStatus glue_set_continuous_states(GlueInstance *inst, const char *fn, const double x[],
                                      size_t nx)
{
    size_t i;
    if (check_state_array(inst, fn, x, nx) != GLUE_OK) return GLUE_ERROR;
    /* Check everything first: a refused call changes nothing. */
    for (i = 0; i < nx; ++i)
        if (!isfinite(x[i]))
            return glue_fail(inst, "%s: %s = %g is not a finite number", fn,
                             FMU_REALS[FMU_STATE_REALS[i]].name, x[i]);
    if (!fmu_model_check_states(inst, fn, x)) return GLUE_ERROR;
    for (i = 0; i < nx; ++i) inst->s.x[i] = x[i];
    inst->outputs_valid = 0;
    return GLUE_OK;
}

GlueStatus glue_get_derivatives(GlueInstance *inst, const char *fn, double dx_out[], size_t nx)
{
    double dx[FMU_NX];
    size_t i;
    if (check_state_array(inst, fn, dx_out, nx) != GLUE_OK) return GLUE_ERROR;
    fmu_model_derivatives(inst, dx);
    for (i = 0; i < nx; ++i)
        if (!isfinite(dx[i]))
            return glue_fail(inst, "%s: the derivative of %s is %g: not finite at these states, "
                             "parameters and inputs", fn, FMU_REALS[FMU_STATE_REALS[i]].name,
                             dx[i]);
    for (i = 0; i < nx; ++i) dx_out[i] = dx[i];
    return GLUE_OK;
}

GlueStatus glue_get_continuous_states(GlueInstance *inst, const char *fn, double x[],
                                      size_t nx)
{
    size_t i;
    if (check_state_array(inst, fn, x, nx) != GLUE_OK) return GLUE_ERROR;
    for (i = 0; i < nx; ++i) x[i] = inst->s.x[i];
    return GLUE_OK;
}

GlueStatus glue_get_nominals(GlueInstance *inst, const char *fn, double nominal[], size_t nx)
{
    size_t i;
    if (check_state_array(inst, fn, nominal, nx) != GLUE_OK) return GLUE_ERROR;
    /* The table's nominals (model.toml): metres, metres per second, radians per second and a
     * unit quaternion are of order 1, the rotor speeds of order 1000 rpm. */
    for (i = 0; i < nx; ++i) nominal[i] = FMU_STATE_NOMINALS[i];
    return GLUE_OK;
}

GlueStatus glue_get_event_indicators(GlueInstance *inst, const char *fn, size_t ni)
{
    if (ni != 0)
        return glue_fail(inst, "%s: ni = %lu, this FMU has no event indicators "
                         "(numberOfEventIndicators = 0)", fn, (unsigned long)ni);
    return GLUE_OK;
}

#endif
