/*
 * The glue's FMU states: saving, restoring, serialising and checking them (FMI 2.0,
 * 2.1.8; FMI 3.0, 2.2.6). Part of fmu_glue.c, which
 * includes it once, after the helpers it uses; apart only to keep each file short.
 */
#ifndef FMU_GLUE_STATES_H
#define FMU_GLUE_STATES_H

/* ---- FMU states -------------------------------------------------------------------------- */
/* Whether the bytes can be an FMU state at all: its interface, a phase a state may be saved
 * in for that interface, finite times. What its values may be is restore_checked's. */
static int snapshot_is_valid(const GlueSnapshot *s)
{
    if (s->fmu_type != GLUE_MODEL_EXCHANGE && s->fmu_type != GLUE_CO_SIMULATION) return 0;
    switch (s->phase) {
    case PH_INSTANTIATED: case PH_INIT: case PH_TERMINATED: case PH_ERROR: break;
    case PH_STEP_COMPLETE: case PH_STEP_FAILED: case PH_STEP_CANCELED:
        if (s->fmu_type != GLUE_CO_SIMULATION) return 0;
        break;
    case PH_EVENT: case PH_CONT:
        if (s->fmu_type != GLUE_MODEL_EXCHANGE) return 0;
        break;
    default: return 0;
    }
    return isfinite(s->start_time) && isfinite(s->time) &&
           (!s->stop_time_defined || isfinite(s->stop_time));
}

GlueStatus glue_get_fmu_state(GlueInstance *inst, const char *fn, void **state)
{
    GlueSnapshot *copy;
    if (state == NULL) return glue_fail(inst, "%s: FMUstate is NULL", fn);
    copy = (GlueSnapshot *)*state;
    if (copy == NULL) {
        copy = (GlueSnapshot *)inst->face->allocate(inst, 1, sizeof(GlueSnapshot));
        if (copy == NULL) return glue_fail(inst, "%s: out of memory", fn);
    }
    *copy = inst->s;
    *state = copy;
    return GLUE_OK;
}

/* Whether an FMU state passes the checks its values would meet on their way in: those of the
 * setters, and for an initialised instance those of initialisation (the model's own checks,
 * a valid state, finite outputs). The checks run on the instance itself, with the state in
 * it; `keep` says whether it stays there if it passes. A refused state leaves the instance's
 * own state in place (in the error phase, as after any refused call). */
static int restore_checked(GlueInstance *inst, const char *fn, const GlueSnapshot *snap,
                           int keep)
{
    const GlueSnapshot kept = inst->s;
    const int initialised = !(snap->phase & (PH_PRE_INIT | PH_ERROR));
    int ok;
    inst->s = *snap;
    refresh(inst);
    ok = values_are_allowed(inst, fn, "the FMU state's ") &&
         (initialised ? initialised_instance_is_valid(inst, fn, "restored")
                      : states_are_valid(inst, fn, "restored"));
    if (ok && keep) return 1;
    inst->s = kept;
    refresh(inst);
    if (!ok && inst->s.phase != PH_FATAL) inst->s.phase = PH_ERROR;
    return ok;
}

GlueStatus glue_set_fmu_state(GlueInstance *inst, const char *fn, const void *state)
{
    const GlueSnapshot *snap = (const GlueSnapshot *)state;
    if (state == NULL) return glue_fail(inst, "%s: FMUstate is NULL", fn);
    if (!snapshot_is_valid(snap))
        return glue_fail(inst, "%s: FMUstate is not a state of this FMU", fn);
    if (snap->fmu_type != inst->s.fmu_type)
        return glue_fail(inst, "%s: the state was saved by a %s instance, this is a %s "
                         "instance", fn, glue_type_name(snap->fmu_type),
                         glue_type_name(inst->s.fmu_type));
    return restore_checked(inst, fn, snap, 1) ? GLUE_OK : GLUE_ERROR;
}

GlueStatus glue_free_fmu_state(GlueInstance *inst, const char *fn, void **state)
{
    if (state == NULL) return glue_fail(inst, "%s: FMUstate is NULL", fn);
    if (*state != NULL) inst->face->release(inst, *state);
    *state = NULL;
    return GLUE_OK;
}

/* The serialised layout: the face's magic (its standard and the layout's version), then a
 * GlueSnapshot. */
size_t glue_serialized_size(void) { return 8 + sizeof(GlueSnapshot); }

GlueStatus glue_serialized_size_of(GlueInstance *inst, const char *fn, const void *state,
                                   const char *state_name, size_t *size)
{
    if (state == NULL || size == NULL)
        return glue_fail(inst, "%s: %s is NULL", fn, state == NULL ? state_name : "size");
    *size = glue_serialized_size();
    return GLUE_OK;
}

GlueStatus glue_serialize_fmu_state(GlueInstance *inst, const char *fn, const void *state,
                                    unsigned char out[], size_t size)
{
    if (state == NULL || out == NULL)
        return glue_fail(inst, "%s: %s is NULL", fn,
                         state == NULL ? "FMUstate" : "serializedState");
    if (size != glue_serialized_size())
        return glue_fail(inst, "%s: size = %lu, expected %lu", fn, (unsigned long)size,
                         (unsigned long)glue_serialized_size());
    memcpy(out, inst->face->serial_magic, 8);
    memcpy(out + 8, state, sizeof(GlueSnapshot));
    return GLUE_OK;
}

GlueStatus glue_deserialize_fmu_state(GlueInstance *inst, const char *fn,
                                      const unsigned char in[], size_t size, void **state)
{
    GlueSnapshot snap;
    if (in == NULL || state == NULL)
        return glue_fail(inst, "%s: %s is NULL", fn,
                         in == NULL ? "serializedState" : "FMUstate");
    if (size != glue_serialized_size() || memcmp(in, inst->face->serial_magic, 8) != 0)
        return glue_fail(inst, "%s: the %lu bytes are not a state serialised by this FMU", fn,
                         (unsigned long)size);
    memcpy(&snap, in + 8, sizeof snap);
    if (!snapshot_is_valid(&snap))
        return glue_fail(inst, "%s: the serialised state is corrupt", fn);
    if (!restore_checked(inst, fn, &snap, 0)) return GLUE_ERROR;
    if (*state == NULL) {
        *state = inst->face->allocate(inst, 1, sizeof(GlueSnapshot));
        if (*state == NULL) return glue_fail(inst, "%s: out of memory", fn);
    }
    *(GlueSnapshot *)*state = snap;
    return GLUE_OK;
}

#endif
