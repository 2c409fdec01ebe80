/* FMI 3.0 co-simulation wrapper around a model written against fmu_model.h.
 * Generated stubs for the functions it does not support are appended by the
 * builder (they return fmi3Error, or NULL for the other instantiate calls). */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "fmi3Functions.h"
#include "fmu_common.c"

typedef enum { S_INSTANTIATED, S_INIT, S_STEP, S_TERMINATED, S_ERROR } Phase;

typedef struct {
    ModelInstance m;
    Phase phase;
    int logging;
    int me;                 /* instantiated for model exchange (TB_ME builds) */
    char *name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Comp;

static fmi3Status fail3(Comp *c, fmi3Status s, const char *fn, const char *why) {
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s", fn, why);
    if (c && c->log) c->log(c->env, s, "logStatusError", buf);
    if (s >= fmi3Error && c) c->phase = S_ERROR;
    return s;
}

const char* fmi3GetVersion(void) { return fmi3Version; }

/* an instance (co-simulation, or model exchange with me), its start values
 * loaded; NULL, logged, for a wrong token */
static Comp *new_comp3(fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                       fmi3InstanceEnvironment env, fmi3LogMessageCallback log, int me,
                       const char *fn) {
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        char buf[128];
        snprintf(buf, sizeof buf, "%s: wrong instantiation token", fn);
        if (log) log(env, fmi3Error, "logStatusError", buf);
        return NULL;
    }
    Comp *c = (Comp *)calloc(1, sizeof(Comp));
    if (!c) return NULL;
    c->name = strdup(name ? name : "");
    c->env = env;
    c->log = log;
    c->logging = loggingOn;
    c->me = me;
    tb_load_start(&c->m);
    c->phase = S_INSTANTIATED;
    return c;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)n; (void)cat;
    if (!c) return fmi3Error;
    ((Comp *)c)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
        fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
        fmi3Boolean earlyReturnAllowed, const fmi3ValueReference req[], size_t nReq,
        fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
        fmi3IntermediateUpdateCallback update) {
    (void)resources; (void)visible; (void)earlyReturnAllowed; (void)req; (void)nReq; (void)update;
    if (eventModeUsed) {
        if (log) log(env, fmi3Error, "logStatusError",
                     "fmi3InstantiateCoSimulation: event mode is not supported");
        return NULL;
    }
    return new_comp3(name, token, loggingOn, env, log, 0, "fmi3InstantiateCoSimulation");
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    Comp *cc = (Comp *)c;
    model_terminate(&cc->m);
    free(cc->name);
    free(cc);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
        fmi3Float64 start, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c) return fmi3Error;
    ((Comp *)c)->m.time = start;
    ((Comp *)c)->phase = S_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi3Error;
    int s = model_initialize(&cc->m);
    if (s > TB_WARNING) return fail3(cc, (fmi3Status)s, "fmi3ExitInitializationMode", cc->m.message);
    cc->m.dirty = 1;
    cc->phase = S_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) { return c ? fmi3OK : fmi3Error; }

fmi3Status fmi3Terminate(fmi3Instance c) {
    if (!c) return fmi3Error;
    ((Comp *)c)->phase = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    Comp *cc = (Comp *)c;
    if (!cc) return fmi3Error;
    tb_load_start(&cc->m);
    cc->phase = S_INSTANTIATED;
    return fmi3OK;
}

#define GETTER3(FN, T, KIND, ARR)                                                   \
fmi3Status FN(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T value[], size_t nv) {\
    Comp *cc = (Comp *)c;                                                           \
    if (!cc || cc->phase == S_ERROR) return fmi3Error;                              \
    if (nv != n) return fail3(cc, fmi3Error, #FN, "every variable is a scalar: nValues must equal nValueReferences"); \
    if (cc->phase == S_STEP || cc->phase == S_INIT) {                               \
        int s = tb_refresh(&cc->m);                                                 \
        if (s > TB_WARNING) return fail3(cc, (fmi3Status)s, #FN, cc->m.message);    \
    }                                                                               \
    if (KIND == 0) cc->m.r[TB_TIME_INDEX] = cc->m.time;                             \
    for (size_t k = 0; k < n; k++) {                                                \
        int idx = tb_index(vr[k], KIND);                                            \
        if (idx < 0) return fail3(cc, fmi3Error, #FN, "unknown value reference");   \
        value[k] = (T)cc->m.ARR[idx];                                               \
    }                                                                               \
    return fmi3OK;                                                                  \
}

#define SETTER3(FN, T, KIND, ARR, SETTABLE)                                         \
fmi3Status FN(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const T value[], size_t nv) {\
    Comp *cc = (Comp *)c;                                                           \
    if (!cc || cc->phase == S_ERROR) return fmi3Error;                              \
    if (nv != n) return fail3(cc, fmi3Error, #FN, "every variable is a scalar: nValues must equal nValueReferences"); \
    for (size_t k = 0; k < n; k++) {                                                \
        int idx = tb_index(vr[k], KIND);                                            \
        if (idx < 0) return fail3(cc, fmi3Error, #FN, "unknown value reference");   \
        if (cc->phase == S_STEP && !SETTABLE[idx])                                  \
            return fail3(cc, fmi3Error, #FN, "variable cannot be set after initialization"); \
        cc->m.ARR[idx] = value[k];                                                  \
    }                                                                               \
    cc->m.dirty = 1;                                                                \
    return fmi3OK;                                                                  \
}

GETTER3(fmi3GetFloat64, fmi3Float64, 0, r)
GETTER3(fmi3GetInt32, fmi3Int32, 1, i)
GETTER3(fmi3GetBoolean, fmi3Boolean, 2, b)
SETTER3(fmi3SetFloat64, fmi3Float64, 0, r, SETTABLE_R)
SETTER3(fmi3SetInt32, fmi3Int32, 1, i, SETTABLE_I)
SETTER3(fmi3SetBoolean, fmi3Boolean, 2, b, SETTABLE_B)

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *lastTime) {
    if (c && ((Comp *)c)->me)
        return fail3((Comp *)c, fmi3Error, "fmi3DoStep", "instantiated for model exchange: "
                     "there is no doStep");
    (void)noSetPrior;
    Comp *cc = (Comp *)c;
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (early) *early = fmi3False;
    if (!cc || cc->phase != S_STEP) return fail3(cc, fmi3Error, "fmi3DoStep", "not in step mode");
    const char *why = "";
    int s = tb_do_step(&cc->m, t, h, &why);
    if (lastTime) *lastTime = cc->m.time;
    return s > TB_WARNING ? fail3(cc, (fmi3Status)s, "fmi3DoStep", why) : fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    return c && !tb_state_get(&((Comp *)c)->m, state) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    return c && !tb_state_set(&((Comp *)c)->m, state) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    tb_state_free(state);
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)c; (void)state; *size = sizeof(ModelInstance); return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    (void)c;
    return tb_state_serialize(state, bytes, size) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    (void)c;
    return tb_state_deserialize(bytes, size, state) ? fmi3Error : fmi3OK;
}

#ifdef TB_ME
#include "fmi3_me.c.inc"
#endif
