/* FMI 2.0 model exchange for the toolbox's exported models: included by
 * fmi2_cs.c when the model has continuous states (model_config.h defines
 * TB_ME). The continuous states are reals TB_XC_INDEX, their derivatives
 * reals TB_DX_INDEX, computed by model_outputs with the outputs. No event
 * indicators and no time events: the model is smooth between input
 * changes. */
static Comp *me_comp(fmi2Component c, const char *fn) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase == S_ERROR) return NULL;
    if (!cc->me) { fail2(cc, fmi2Error, fn, "instantiated for co-simulation"); return NULL; }
    return cc;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Comp *cc = me_comp(c, "fmi2SetTime");
    if (!cc) return fmi2Error;
    cc->m.time = time;
    cc->m.dirty = 1;
    return fmi2OK;
}

/* a TB_ status of a shared model-exchange call as the FMI status, logged */
static fmi2Status me_status2(Comp *cc, int s, const char *fn, const char *why) {
    return s > TB_WARNING ? fail2(cc, (fmi2Status)s, fn, why) : fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Comp *cc = me_comp(c, "fmi2SetContinuousStates");
    const char *why = "";
    return cc ? me_status2(cc, tb_me_set_x(&cc->m, x, nx, &why), "fmi2SetContinuousStates",
                           why) : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Comp *cc = me_comp(c, "fmi2GetContinuousStates");
    const char *why = "";
    return cc ? me_status2(cc, tb_me_get_x(&cc->m, x, nx, &why), "fmi2GetContinuousStates",
                           why) : fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Comp *cc = me_comp(c, "fmi2GetDerivatives");
    const char *why = "";
    return cc ? me_status2(cc, tb_me_get_dx(&cc->m, dx, nx, &why), "fmi2GetDerivatives", why)
              : fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t ni) {
    (void)z;
    Comp *cc = me_comp(c, "fmi2GetEventIndicators");
    if (!cc) return fmi2Error;
    return ni == 0 ? fmi2OK : fail2(cc, fmi2Error, "fmi2GetEventIndicators",
                                    "this FMU has no event indicators");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    Comp *cc = me_comp(c, "fmi2GetNominalsOfContinuousStates");
    if (!cc) return fmi2Error;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    return me_comp(c, "fmi2EnterEventMode") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!me_comp(c, "fmi2NewDiscreteStates")) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return me_comp(c, "fmi2EnterContinuousTimeMode") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!me_comp(c, "fmi2CompletedIntegratorStep")) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

/* directional derivatives of outputs and derivatives by states and inputs,
 * exact: the model's Jacobian (model_directional) */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase == S_ERROR) return fmi2Error;
    int s = model_directional(&cc->m, vUnknown, nUnknown, vKnown, nKnown, dvKnown, dvUnknown);
    return s > TB_WARNING ? fail2(cc, (fmi2Status)s, "fmi2GetDirectionalDerivative",
                                  cc->m.message) : fmi2OK;
}
