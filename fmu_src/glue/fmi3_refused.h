/*
 * The FMI 3.0 functions this FMU does not provide, each refusing with fmi3Error and a message
 * saying why (REFUSE, fmi3_glue.c): directional and adjoint derivatives, configuration mode,
 * clocks' intervals and shifts, Scheduled Execution. Part of fmi3_glue.c, which includes it
 * once, after REFUSE; apart only to keep each file short.
 */
#ifndef FMI3_REFUSED_H
#define FMI3_REFUSED_H

FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c,
                                                    const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns,
                                                    const fmi3ValueReference knowns[],
                                                    size_t nKnowns, const fmi3Float64 seed[],
                                                    size_t nSeed, fmi3Float64 sensitivity[],
                                                    size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    REFUSE(c, "fmi3GetDirectionalDerivative", "not provided "
           "(providesDirectionalDerivatives = false)");
}

FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance c,
                                                const fmi3ValueReference unknowns[],
                                                size_t nUnknowns,
                                                const fmi3ValueReference knowns[],
                                                size_t nKnowns, const fmi3Float64 seed[],
                                                size_t nSeed, fmi3Float64 sensitivity[],
                                                size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    REFUSE(c, "fmi3GetAdjointDerivative", "not provided (providesAdjointDerivatives = false)");
}

#define NO_STRUCTURAL "this FMU has no structural parameters, so it has no configuration mode"

FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    REFUSE(c, "fmi3EnterConfigurationMode", NO_STRUCTURAL);
}

FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    REFUSE(c, "fmi3ExitConfigurationMode", NO_STRUCTURAL);
}

FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                              size_t nvr, fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    REFUSE(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                               size_t nvr, fmi3UInt64 counters[],
                                               fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    REFUSE(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                           size_t nvr, fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    REFUSE(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                            size_t nvr, fmi3UInt64 counters[],
                                            fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    REFUSE(c, "fmi3GetShiftFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                              size_t nvr, const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    REFUSE(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                               size_t nvr, const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    REFUSE(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    REFUSE(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                            size_t nvr, const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    REFUSE(c, "fmi3SetShiftFraction", NO_CLOCKS);
}

FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    REFUSE(c, "fmi3EvaluateDiscreteStates", "not provided (providesEvaluateDiscreteStates = "
           "false: the model has no discrete states)");
}

FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance c,
                                                  fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    REFUSE(c, "fmi3ActivateModelPartition", "this FMU offers no Scheduled Execution");
}

#endif
