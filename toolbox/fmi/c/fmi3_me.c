/* FMI 3.0 model exchange for the toolbox's exported models: included by
 * fmi3_cs.c when the model has continuous states (model_config.h defines
 * TB_ME). As fmi2_me.c: the continuous states are reals TB_XC_INDEX, their
 * derivatives reals TB_DX_INDEX, computed by model_outputs; no event
 * indicators, no time events. */
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
        fmi3String resources, fmi3Boolean visible, fmi3Boolean loggingOn,
        fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)resources; (void)visible;
    return new_comp3(name, token, loggingOn, env, log, 1, "fmi3InstantiateModelExchange");
}

static Comp *me3(fmi3Instance c, const char *fn) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase == S_ERROR) return NULL;
    if (!cc->me) { fail3(cc, fmi3Error, fn, "instantiated for co-simulation"); return NULL; }
    return cc;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    return me3(c, "fmi3EnterEventMode") ? fmi3OK : fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
        fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
        fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
        fmi3Float64 *nextEventTime) {
    if (!me3(c, "fmi3UpdateDiscreteStates")) return fmi3Error;
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    return me3(c, "fmi3EnterContinuousTimeMode") ? fmi3OK : fmi3Error;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
        fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!me3(c, "fmi3CompletedIntegratorStep")) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    Comp *cc = me3(c, "fmi3SetTime");
    if (!cc) return fmi3Error;
    cc->m.time = time;
    cc->m.dirty = 1;
    return fmi3OK;
}

/* a TB_ status of a shared model-exchange call as the FMI status, logged */
static fmi3Status me_status3(Comp *cc, int s, const char *fn, const char *why) {
    return s > TB_WARNING ? fail3(cc, (fmi3Status)s, fn, why) : fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    Comp *cc = me3(c, "fmi3SetContinuousStates");
    const char *why = "";
    return cc ? me_status3(cc, tb_me_set_x(&cc->m, x, nx, &why), "fmi3SetContinuousStates",
                           why) : fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    Comp *cc = me3(c, "fmi3GetContinuousStates");
    const char *why = "";
    return cc ? me_status3(cc, tb_me_get_x(&cc->m, x, nx, &why), "fmi3GetContinuousStates",
                           why) : fmi3Error;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    Comp *cc = me3(c, "fmi3GetContinuousStateDerivatives");
    const char *why = "";
    return cc ? me_status3(cc, tb_me_get_dx(&cc->m, dx, nx, &why),
                           "fmi3GetContinuousStateDerivatives", why) : fmi3Error;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    (void)z;
    Comp *cc = me3(c, "fmi3GetEventIndicators");
    if (!cc) return fmi3Error;
    return n == 0 ? fmi3OK : fail3(cc, fmi3Error, "fmi3GetEventIndicators",
                                   "this FMU has no event indicators");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    if (!me3(c, "fmi3GetNominalsOfContinuousStates")) return fmi3Error;
    for (size_t k = 0; k < nx; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    if (!me3(c, "fmi3GetNumberOfEventIndicators")) return fmi3Error;
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    if (!me3(c, "fmi3GetNumberOfContinuousStates")) return fmi3Error;
    *n = TB_NXC;
    return fmi3OK;
}

/* directional derivatives of outputs and derivatives by states and inputs,
 * exact: the model's Jacobian (model_directional); scalars only */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
        size_t nSensitivity) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase == S_ERROR) return fmi3Error;
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return fail3(cc, fmi3Error, "fmi3GetDirectionalDerivative", "the variables are scalars: "
                     "one seed per known, one sensitivity per unknown");
    int s = model_directional(&cc->m, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
    return s > TB_WARNING ? fail3(cc, (fmi3Status)s, "fmi3GetDirectionalDerivative",
                                  cc->m.message) : fmi3OK;
}
