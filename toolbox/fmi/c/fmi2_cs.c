/* FMI 2.0 co-simulation wrapper around a model written against fmu_model.h.
 * Generated stubs for the functions it does not support are appended by the
 * builder (they return fmi2Error). */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "fmi2Functions.h"
#include "fmu_common.c"

typedef enum { S_INSTANTIATED, S_INIT, S_STEP, S_TERMINATED, S_ERROR } Phase;

typedef struct {
    ModelInstance m;
    Phase phase;
    int logging;
    int me;                 /* instantiated for model exchange (TB_ME builds) */
    char *name;
    fmi2CallbackFunctions cb;
} Comp;

static void logf2(Comp *c, fmi2Status s, const char *msg) {
    if (c && c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name ? c->name : "", s,
                     s >= fmi2Error ? "logStatusError" : "logAll", "%s", msg);
}

static fmi2Status fail2(Comp *c, fmi2Status s, const char *fn, const char *why) {
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s", fn, why);
    logf2(c, s, buf);
    if (s >= fmi2Error && c) c->phase = S_ERROR;
    return s;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)n; (void)cat;
    if (!c) return fmi2Error;
    ((Comp *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resources; (void)visible;
#ifdef TB_ME
    int type_ok = type == fmi2CoSimulation || type == fmi2ModelExchange;
#else
    int type_ok = type == fmi2CoSimulation;
#endif
    if (!type_ok || !guid || strcmp(guid, INSTANTIATION_TOKEN) != 0) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                       !type_ok ? "fmi2Instantiate: this FMU supports co-simulation only"
                                : "fmi2Instantiate: wrong GUID");
        return NULL;
    }
    Comp *c = (Comp *)calloc(1, sizeof(Comp));
    if (!c) return NULL;
    if (cb) c->cb = *cb;
    c->name = strdup(name ? name : "");
    c->logging = loggingOn;
    c->me = type == fmi2ModelExchange;
    tb_load_start(&c->m);
    c->phase = S_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    Comp *cc = (Comp *)c;
    model_terminate(&cc->m);
    free(cc->name);
    free(cc);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c) return fmi2Error;
    ((Comp *)c)->m.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    int s = model_initialize(&cc->m);
    if (s > TB_WARNING) return fail2(cc, (fmi2Status)s, "fmi2ExitInitializationMode", cc->m.message);
    cc->m.dirty = 1;
    cc->phase = S_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    ((Comp *)c)->phase = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi2Error;
    tb_load_start(&cc->m);
    cc->phase = S_INSTANTIATED;
    return fmi2OK;
}

#define GETTER(FN, T, KIND, ARR)                                                    \
fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) {\
    Comp *cc = (Comp *)c;                                                           \
    if (!cc || cc->phase == S_ERROR) return fmi2Error;                              \
    if (cc->phase == S_STEP || cc->phase == S_INIT) {                               \
        int s = tb_refresh(&cc->m);                                                 \
        if (s > TB_WARNING) return fail2(cc, (fmi2Status)s, #FN, cc->m.message);    \
    }                                                                               \
    if (KIND == 0) cc->m.r[TB_TIME_INDEX] = cc->m.time;                             \
    for (size_t k = 0; k < n; k++) {                                                \
        int idx = tb_index(vr[k], KIND);                                            \
        if (idx < 0) return fail2(cc, fmi2Error, #FN, "unknown value reference");   \
        value[k] = (T)cc->m.ARR[idx];                                               \
    }                                                                               \
    return fmi2OK;                                                                  \
}

#define SETTER(FN, T, KIND, ARR, SETTABLE)                                          \
fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T value[]) {\
    Comp *cc = (Comp *)c;                                                           \
    if (!cc || cc->phase == S_ERROR) return fmi2Error;                              \
    for (size_t k = 0; k < n; k++) {                                                \
        int idx = tb_index(vr[k], KIND);                                            \
        if (idx < 0) return fail2(cc, fmi2Error, #FN, "unknown value reference");   \
        if (cc->phase == S_STEP && !SETTABLE[idx])                                  \
            return fail2(cc, fmi2Error, #FN, "variable cannot be set after initialization"); \
        cc->m.ARR[idx] = value[k];                                                  \
    }                                                                               \
    cc->m.dirty = 1;                                                                \
    return fmi2OK;                                                                  \
}

GETTER(fmi2GetReal, fmi2Real, 0, r)
GETTER(fmi2GetInteger, fmi2Integer, 1, i)
GETTER(fmi2GetBoolean, fmi2Boolean, 2, b)
SETTER(fmi2SetReal, fmi2Real, 0, r, SETTABLE_R)
SETTER(fmi2SetInteger, fmi2Integer, 1, i, SETTABLE_I)
SETTER(fmi2SetBoolean, fmi2Boolean, 2, b, SETTABLE_B)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Comp *cc = (Comp *)c;
    if (!cc || cc->phase != S_STEP || cc->me)
        return fail2(cc, fmi2Error, "fmi2DoStep", cc && cc->me ? "instantiated for model "
                     "exchange: there is no doStep" : "not in step mode");
    const char *why = "";
    int s = tb_do_step(&cc->m, t, h, &why);
    return s > TB_WARNING ? fail2(cc, (fmi2Status)s, "fmi2DoStep", why) : fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Comp *cc = (Comp *)c;
    if (!cc || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = cc->m.time;
    return fmi2OK;
}

/* FMU state: a copy of the model instance */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return c && !tb_state_get(&((Comp *)c)->m, state) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return c && !tb_state_set(&((Comp *)c)->m, state) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    tb_state_free(state);
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state; *size = sizeof(ModelInstance); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c;
    return tb_state_serialize(state, bytes, size) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void)c;
    return tb_state_deserialize(bytes, size, state) ? fmi2Error : fmi2OK;
}

#ifdef TB_ME
#include "fmi2_me.c.inc"
#endif
