/* FMI 2.0 wrapper of a model (tb_model.h): model exchange and co-simulation.
 * The FMI functions it leaves out are generated as stubs returning fmi2Error. */
#include <stdio.h>
#include <stdarg.h>
#include "fmi2Functions.h"
#include "tb_common.c"

typedef enum { P_INSTANTIATED, P_INIT, P_EVENT, P_CONT, P_STEP, P_TERMINATED, P_ERROR } Phase;
#define MODE(cc) ((cc)->phase == P_INSTANTIATED || (cc)->phase == P_INIT ? TB_MODE_SETUP :   \
                  (cc)->phase == P_CONT ? TB_MODE_CONT : TB_MODE_RUN)

typedef struct {
    Inst in;
    fmi2Type type;
    Phase phase;
    int terminated;             /* co-simulation: the model asked to stop */
    fmi2CallbackFunctions cb;
    char name[128];
} Comp;

static fmi2Status fail2(Comp *c, fmi2Status s, const char *fn, const char *why) {
    if (c && c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, s, "logStatusError", "%s: %s", fn, why);
    if (c && s >= fmi2Error) c->phase = P_ERROR;
    return s;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)on; (void)n; (void)cat;
    return c ? fmi2OK : fmi2Error;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)visible; (void)logging;
    int want = type == fmi2ModelExchange ? TB_ME : TB_CS;
    if (!(model_interfaces() & want)) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error,
                                         "logStatusError", "fmi2Instantiate: this FMU supports "
                                         "%s only", want == TB_ME ? "co-simulation" : "model exchange");
        return NULL;
    }
    if (!guid || strcmp(guid, TB_TOKEN) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error,
                                         "logStatusError", "fmi2Instantiate: wrong GUID");
        return NULL;
    }
    Comp *c = (Comp *)calloc(1, sizeof(Comp));
    if (!c) return NULL;
    c->in.m = calloc(1, TB_MODEL_SIZE);
    if (!c->in.m) { free(c); return NULL; }
    if (cb) c->cb = *cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    c->type = type;
    tb_set_resources(&c->in, resources);
    tb_reset(&c->in);
    c->phase = P_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(((Comp *)c)->in.m);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c) return fmi2Error;
    ((Comp *)c)->in.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = P_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    if (model_init(&cc->in)) return fail2(cc, fmi2Error, "fmi2ExitInitializationMode", cc->in.msg);
    cc->in.outputs_stale = 1;
    cc->phase = cc->type == fmi2ModelExchange ? P_EVENT : P_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = P_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    tb_reset(&cc->in);
    cc->terminated = 0;
    cc->phase = P_INSTANTIATED;
    return fmi2OK;
}

#define ACCESS2(FN, CT, WANT, ALT, SETTING, CONSTQ)                                      \
fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, CONSTQ CT value[]) { \
    Comp *cc = (Comp *)c;                                                                \
    if (!cc || cc->phase == P_ERROR) return fmi2Error;                                   \
    if (tb_check(&cc->in, vr, n, WANT, ALT, tb_check_count(&cc->in, vr, n), SETTING,     \
                 MODE(cc)))                    \
        return fail2(cc, fmi2Error, #FN, cc->in.msg);                                    \
    if (!SETTING) tb_refresh(&cc->in);                                                   \
    tb_copy(&cc->in, vr, n, (void *)value, sizeof(CT), SETTING);                         \
    return fmi2OK;                                                                       \
}

/* FMI 2 has scalar variables only: the count is whatever the vrs hold */
static size_t tb_check_count(Inst *in, const unsigned vr[], size_t n) {
    size_t total = 0;
    for (size_t k = 0; k < n; k++) {
        const TbVar *v = tb_find(vr[k]);
        total += v ? tb_count(in, v) : 1;
    }
    return total;
}

ACCESS2(fmi2GetReal, fmi2Real, T_F64, T_F64, 0, )
ACCESS2(fmi2GetInteger, fmi2Integer, T_I32, T_ENUM, 0, )
ACCESS2(fmi2GetBoolean, fmi2Boolean, T_BOOL, T_BOOL, 0, )
ACCESS2(fmi2SetReal, fmi2Real, T_F64, T_F64, 1, const)
ACCESS2(fmi2SetInteger, fmi2Integer, T_I32, T_ENUM, 1, const)
ACCESS2(fmi2SetBoolean, fmi2Boolean, T_BOOL, T_BOOL, 1, const)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Comp *cc = (Comp *)c;
    if (!cc || tb_check(&cc->in, vr, n, T_STR, T_STR, n, 0, 1))
        return fail2(cc, fmi2Error, "fmi2GetString", cc ? cc->in.msg : "");
    tb_refresh(&cc->in);
    for (size_t k = 0; k < n; k++) value[k] = ((TbString *)tb_elem(&cc->in, tb_find(vr[k]), 0))->s;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Comp *cc = (Comp *)c;
    if (!cc || tb_check(&cc->in, vr, n, T_STR, T_STR, n, 1,
                        MODE(cc)))
        return fail2(cc, fmi2Error, "fmi2SetString", cc ? cc->in.msg : "");
    for (size_t k = 0; k < n; k++) {
        if (!value[k] || strlen(value[k]) >= TB_STR_LEN)
            return fail2(cc, fmi2Error, "fmi2SetString", "string missing or too long");
        strcpy(((TbString *)tb_elem(&cc->in, tb_find(vr[k]), 0))->s, value[k]);
    }
    cc->in.outputs_stale = 1;
    return fmi2OK;
}

/* ----------------------------------------------------------- model exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = P_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *ev) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase != P_EVENT) return fail2(cc, fmi2Error, "fmi2NewDiscreteStates", "not in event mode");
    if (tb_event(&cc->in)) return fail2(cc, fmi2Error, "fmi2NewDiscreteStates", cc->in.msg);
    ev->newDiscreteStatesNeeded = fmi2False;
    ev->terminateSimulation = cc->in.terminate ? fmi2True : fmi2False;
    ev->nominalsOfContinuousStatesChanged = fmi2False;
    ev->valuesOfContinuousStatesChanged = cc->in.values_changed ? fmi2True : fmi2False;
    ev->nextEventTimeDefined = cc->in.next_event_defined ? fmi2True : fmi2False;
    ev->nextEventTime = cc->in.next_event;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = P_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminate) {
    (void)noSetPrior;
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    *enterEventMode = model_step_event(&cc->in) ? fmi2True : fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    if (!c) return fmi2Error;
    ((Comp *)c)->in.time = t;
    ((Comp *)c)->in.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Comp *cc = (Comp *)c;
    if (!cc || nx != model_nx(&cc->in)) return fail2(cc, fmi2Error, "fmi2SetContinuousStates", "wrong nx");
    model_set_x(&cc->in, x);
    cc->in.outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Comp *cc = (Comp *)c;
    if (!cc || nx != model_nx(&cc->in)) return fail2(cc, fmi2Error, "fmi2GetContinuousStates", "wrong nx");
    if (model_me_fault(&cc->in, 1)) return fail2(cc, fmi2Error, "fmi2GetContinuousStates", cc->in.msg);
    model_get_x(&cc->in, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Comp *cc = (Comp *)c;
    if (!cc || nx != model_nx(&cc->in)) return fail2(cc, fmi2Error, "fmi2GetDerivatives", "wrong nx");
    if (model_me_fault(&cc->in, 2)) return fail2(cc, fmi2Error, "fmi2GetDerivatives", cc->in.msg);
    model_derivatives(&cc->in, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    Comp *cc = (Comp *)c;
    if (!cc || nz != model_nz(&cc->in)) return fail2(cc, fmi2Error, "fmi2GetEventIndicators", "wrong nz");
    if (model_me_fault(&cc->in, 3)) return fail2(cc, fmi2Error, "fmi2GetEventIndicators", cc->in.msg);
    model_indicators(&cc->in, z);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (!c) return fmi2Error;
    for (size_t i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------ co-simulation */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase != P_STEP) return fail2(cc, fmi2Error, "fmi2DoStep", "not in step mode");
    if (!(h > 0)) return fail2(cc, fmi2Error, "fmi2DoStep", "the step size must be positive");
    if (fabs(t - cc->in.time) > 1e-9 * (1.0 + fabs(t)))
        return fail2(cc, fmi2Error, "fmi2DoStep", "currentCommunicationPoint is not the FMU's time");
    int s = tb_cs_advance(&cc->in, t + h);
    cc->in.n_der = 0;                 /* input derivatives hold for one step */
    if (s == 1) {
        cc->terminated = 1;
        return fail2(cc, fmi2Discard, "fmi2DoStep", "the model asked to terminate the simulation");
    }
    if (s == TB_DISCARD) return fail2(cc, fmi2Discard, "fmi2DoStep", cc->in.msg);
    return s ? fail2(cc, fmi2Error, "fmi2DoStep", cc->in.msg) : fmi2OK;
}

/* first derivatives of real inputs for the coming step (a model that
 * interpolates its inputs reads them with tb_input_derivative) */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase == P_ERROR) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        const TbVar *v = tb_find(vr[k]);
        if (!v || v->type != T_F64 || v->settable != SET_ANY)
            return fail2(cc, fmi2Error, "fmi2SetRealInputDerivatives",
                         "a value reference that is not a real input");
        if (order[k] != 1)
            return fail2(cc, fmi2Error, "fmi2SetRealInputDerivatives",
                         "only first derivatives (order 1) are taken");
        size_t at = 0;
        while (at < cc->in.n_der && cc->in.der_vr[at] != vr[k]) at++;
        if (at == TB_MAX_DER)
            return fail2(cc, fmi2Error, "fmi2SetRealInputDerivatives", "too many inputs");
        cc->in.der_vr[at] = vr[k];
        cc->in.der[at] = value[k];
        if (at == cc->in.n_der) cc->in.n_der++;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Comp *cc = (Comp *)c;
    if (!cc || s != fmi2Terminated) return fmi2Discard;
    *value = cc->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Comp *cc = (Comp *)c;
    if (!cc || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = cc->in.time;
    return fmi2OK;
}

/* FMU state: tb_snap_take / tb_snap_put (tb_common.c) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Comp *cc = (Comp *)c;
    if (!cc || !state) return fmi2Error;
    void *s = tb_snap_take(&cc->in, (int)cc->phase, cc->terminated, *state);
    if (!s) return fail2(cc, fmi2Error, "fmi2GetFMUstate", "out of memory");
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    if (!state) return fail2(cc, fmi2Error, "fmi2SetFMUstate", "no FMU state given");
    int phase;
    tb_snap_put(&cc->in, &phase, &cc->terminated, state);
    cc->phase = (Phase)phase;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (state && *state) { free(*state); *state = NULL; }
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    if (!c || !state) return fmi2Error;
    *size = tb_snap_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    Comp *cc = (Comp *)c;
    if (!cc || !state) return fmi2Error;
    if (size != tb_snap_size())
        return fail2(cc, fmi2Error, "fmi2SerializeFMUstate", "size is not fmi2SerializedFMUstateSize");
    memcpy(bytes, state, size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    Comp *cc = (Comp *)c;
    if (!cc || !state) return fmi2Error;
    void *s = tb_snap_from_bytes(bytes, size);
    if (!s) return fail2(cc, fmi2Error, "fmi2DeSerializeFMUstate",
                         "these bytes are not a serialized state of this FMU");
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
        size_t nUnknown, const fmi2ValueReference vKnown[], size_t nKnown,
        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    model_outputs(&cc->in);
    int r = model_directional(&cc->in, vUnknown, nUnknown, vKnown, nKnown, dvKnown, dvUnknown);
    if (r < 0)
        return fail2(cc, fmi2Error, "fmi2GetDirectionalDerivative",
                     "this model provides no directional derivatives");
    if (r > 0) return fail2(cc, fmi2Error, "fmi2GetDirectionalDerivative", cc->in.msg);
    return fmi2OK;
}
