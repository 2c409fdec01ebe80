/* Shared by tb_fmi2.c and tb_fmi3.c: variable access through the model's
 * table, the event iteration, the co-simulation step and the FMU state. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "tb_model.h"

/* Defaults for models without states, event indicators or events; a model
 * defines the ones it needs. */
__attribute__((weak)) int model_init(Inst *in) { (void)in; return 0; }
__attribute__((weak)) void model_outputs(Inst *in) { (void)in; }
__attribute__((weak)) size_t model_nx(Inst *in) { (void)in; return 0; }
__attribute__((weak)) size_t model_nz(Inst *in) { (void)in; return 0; }
__attribute__((weak)) void model_get_x(Inst *in, double *x) { (void)in; (void)x; }
__attribute__((weak)) void model_set_x(Inst *in, const double *x) { (void)in; (void)x; }
__attribute__((weak)) void model_derivatives(Inst *in, double *dx) { (void)in; (void)dx; }
__attribute__((weak)) void model_indicators(Inst *in, double *z) { (void)in; (void)z; }
__attribute__((weak)) int model_event(Inst *in) { (void)in; return 0; }
__attribute__((weak)) int model_step_event(Inst *in) { (void)in; return 0; }
__attribute__((weak)) int model_me_fault(Inst *in, int call) { (void)in; (void)call; return 0; }
__attribute__((weak)) int model_do_step(Inst *in, double h) { (void)in; (void)h; return TB_NO_STEP; }

double tb_input_derivative(const Inst *in, unsigned vr) {
    for (size_t k = 0; k < in->n_der; k++)
        if (in->der_vr[k] == vr) return in->der[k];
    return 0.0;
}
__attribute__((weak)) int model_interfaces(void) { return TB_ME | TB_CS; }
int tb_directional(Inst *in, TbJacobian jac, const unsigned *unknowns, size_t nu,
                   const unsigned *knowns, size_t nk, const double *seed, double *out) {
    for (size_t r = 0; r < nu; r++) {
        out[r] = 0;
        for (size_t k = 0; k < nk; k++) {
            double d;
            if (jac(in, unknowns[r], knowns[k], &d)) return 1;
            out[r] += d * seed[k];
        }
    }
    return 0;
}

__attribute__((weak)) int model_directional(Inst *in, const unsigned *unknowns, size_t nu,
                                            const unsigned *knowns, size_t nk,
                                            const double *seed, double *out) {
    (void)in; (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)out;
    return -1;
}

static size_t tb_type_size(TbType t) {
    switch (t) {
    case T_F64: case T_I64: case T_U64: case T_ENUM: return 8;
    case T_F32: case T_I32: case T_U32: return 4;
    case T_I16: case T_U16: return 2;
    case T_I8: case T_U8: return 1;
    case T_BOOL: return sizeof(bool);
    case T_STR: return sizeof(TbString);
    case T_BIN: return sizeof(TbBinary);
    }
    return 0;
}

static const TbVar *tb_find(unsigned vr) {
    for (size_t k = 0; k < TB_NVARS; k++)
        if (TB_VARS[k].vr == vr) return &TB_VARS[k];
    return NULL;
}

static void *tb_elem(Inst *in, const TbVar *v, size_t i) {
    return (char *)in->m + v->offset + i * tb_type_size(v->type);
}

/* an integer variable's value (for array dimensions) */
static int64_t tb_int(Inst *in, const TbVar *v) {
    void *p = tb_elem(in, v, 0);
    switch (v->type) {
    case T_I8: return *(int8_t *)p;  case T_U8: return *(uint8_t *)p;
    case T_I16: return *(int16_t *)p; case T_U16: return *(uint16_t *)p;
    case T_I32: return *(int32_t *)p; case T_U32: return *(uint32_t *)p;
    case T_I64: case T_ENUM: return *(int64_t *)p; case T_U64: return (int64_t)*(uint64_t *)p;
    default: return 0;
    }
}

static size_t tb_count(Inst *in, const TbVar *v) {
    if (v->count_vr < 0) return v->max_count;
    const TbVar *c = tb_find((unsigned)v->count_vr);
    int64_t n = c ? tb_int(in, c) : 0;
    return n < 0 ? 0 : (size_t)n > v->max_count ? v->max_count : (size_t)n;
}

/* Check a list of value references of one type: every vr known, of type
 * `want` (or `alt`), and the values they hold adding up to nvalues.
 * Returns 0 or sets in->msg. */
static int tb_check(Inst *in, const unsigned vr[], size_t nvr, TbType want, TbType alt,
                    size_t nvalues, int setting, int mode) {
    size_t total = 0;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] == TB_TIME_VR && want == T_F64 && !setting) { total++; continue; }
        const TbVar *v = tb_find(vr[k]);
        if (!v) { snprintf(in->msg, sizeof in->msg, "unknown value reference %u", vr[k]); return -1; }
        if (v->type != want && v->type != alt) {
            snprintf(in->msg, sizeof in->msg, "value reference %u is not of the type of this call", vr[k]);
            return -1;
        }
        if (setting && v->settable == SET_DISCRETE && mode == TB_MODE_CONT) {
            snprintf(in->msg, sizeof in->msg, "value reference %u is a discrete variable: it "
                     "can only be set in Event Mode", vr[k]);
            return -1;
        }
        if (setting && v->settable == SET_CONFIG && mode != TB_MODE_CONFIG) {
            snprintf(in->msg, sizeof in->msg, "value reference %u is a structural parameter: "
                     "it can only be set in Configuration Mode", vr[k]);
            return -1;
        }
        if (setting && (v->settable == SET_NO || (v->settable == SET_INIT &&
                                                  mode != TB_MODE_SETUP && mode != TB_MODE_CONFIG))) {
            snprintf(in->msg, sizeof in->msg, "value reference %u cannot be set now", vr[k]);
            return -1;
        }
        total += tb_count(in, v);
    }
    if (total != nvalues) {
        snprintf(in->msg, sizeof in->msg, "%zu values given for variables holding %zu", nvalues, total);
        return -1;
    }
    return 0;
}

/* Copy values of same-sized types between the model and the caller's array.
 * `conv` handles the conversions of FMI 2 (int <-> bool, int <-> enum). */
static void tb_copy(Inst *in, const unsigned vr[], size_t nvr, void *values, size_t esize,
                    int setting) {
    char *out = (char *)values;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] == TB_TIME_VR && !setting) {
            memcpy(out, &in->time, sizeof(double));
            out += esize;
            continue;
        }
        const TbVar *v = tb_find(vr[k]);
        size_t n = tb_count(in, v);
        for (size_t i = 0; i < n; i++, out += esize) {
            void *p = tb_elem(in, v, i);
            if (tb_type_size(v->type) == esize) {
                if (setting) memcpy(p, out, esize); else memcpy(out, p, esize);
            } else if (v->type == T_BOOL) {          /* FMI 2 Boolean is an int */
                if (setting) *(bool *)p = *(int *)out != 0; else *(int *)out = *(bool *)p;
            } else if (v->type == T_ENUM) {          /* FMI 2 Integer of an enumeration */
                if (setting) *(int64_t *)p = *(int *)out; else *(int *)out = (int)*(int64_t *)p;
            }
        }
    }
    if (setting) in->outputs_stale = 1;
}

static void tb_refresh(Inst *in) {
    if (in->outputs_stale) { model_outputs(in); in->outputs_stale = 0; }
}

/* the resources folder from a file: URI (FMI 2) or a path (FMI 3) */
static void tb_set_resources(Inst *in, const char *where) {
    in->resources[0] = 0;
    if (!where) return;
    if (strncmp(where, "file://", 7) == 0) {
        where += 7;
        if (strncmp(where, "localhost", 9) == 0) where += 9;
    }
    size_t n = 0;
    for (const char *c = where; *c && n + 2 < sizeof in->resources; c++) {   /* %XX decoded */
        unsigned v;
        if (c[0] == '%' && c[1] && c[2] && sscanf(c + 1, "%2x", &v) == 1) { in->resources[n++] = (char)v; c += 2; }
        else in->resources[n++] = *c;
    }
    in->resources[n] = 0;
    if (n && in->resources[n - 1] != '/' && n + 1 < sizeof in->resources) strcat(in->resources, "/");
}

static void tb_reset(Inst *in) {
    memset(in->m, 0, TB_MODEL_SIZE);
    model_start(in->m);
    in->time = 0;
    in->next_event_defined = 0;
    in->terminate = 0;
    in->outputs_stale = 1;
    in->msg[0] = 0;
    in->n_der = 0;
}

/* One model event: discrete update, outputs refreshed. */
static int tb_event(Inst *in) {
    in->next_event_defined = 0;
    in->values_changed = 0;
    int s = model_event(in);
    in->outputs_stale = 1;
    return s;
}

/* Co-simulation: advance from in->time to tend, by the model's own step
 * when it has one, else with explicit Euler steps of at most TB_CS_STEP, time
 * events hit exactly, state events handled at the end of the internal step in
 * which an indicator changes sign.
 * Returns TB_OK, 1 when the model asked to terminate (in->time is then the
 * time of that event), or the model's TB_DISCARD / TB_ERROR. */
static int tb_cs_advance(Inst *in, double tend) {
    in->msg[0] = 0;
    int own = model_do_step(in, tend - in->time);
    if (own != TB_NO_STEP) {
        if (own >= TB_DISCARD) return own;
        in->time = tend;
        in->outputs_stale = 1;
        return in->terminate ? 1 : TB_OK;
    }
    size_t nx = model_nx(in), nz = model_nz(in);
    double x[TB_MAX_X], dx[TB_MAX_X], z0[TB_MAX_Z], z[TB_MAX_Z];
    double eps = 1e-12 * (1.0 + fabs(tend));
    if (nx > TB_MAX_X || nz > TB_MAX_Z) {
        snprintf(in->msg, sizeof in->msg, "too many states");
        return TB_ERROR;
    }
    if (nz) model_indicators(in, z0);
    while (in->time < tend - eps) {
        double tnext = in->time + TB_CS_STEP;
        if (tnext > tend - eps) tnext = tend;
        int time_event = in->next_event_defined && in->next_event <= tnext + eps;
        if (time_event) tnext = in->next_event;
        double h = tnext - in->time;
        if (nx) {
            model_get_x(in, x);
            model_derivatives(in, dx);
            for (size_t i = 0; i < nx; i++) x[i] += h * dx[i];
            model_set_x(in, x);
        }
        in->time = tnext;
        in->outputs_stale = 1;
        int state_event = 0;
        if (nz) {
            model_indicators(in, z);
            for (size_t i = 0; i < nz; i++)
                if ((z0[i] < 0 && z[i] >= 0) || (z0[i] > 0 && z[i] <= 0)) state_event = 1;
        }
        if (time_event || state_event) {
            if (tb_event(in)) return TB_ERROR;
            if (nz) model_indicators(in, z);
        }
        if (nz) memcpy(z0, z, nz * sizeof(double));
        if (in->terminate) return 1;
    }
    in->time = tend;
    return TB_OK;
}

/* FMU state (both wrappers): a snapshot of the instance's Inst, the model's
 * struct and the wrapper's phase and flag; the callbacks, names and
 * environment stay those of the instance a snapshot is set into. */
typedef struct { Inst in; int phase, flag; unsigned char m[]; } TbSnap;

static void *tb_snap_take(const Inst *in, int phase, int flag, void *reuse) {
    TbSnap *s = (TbSnap *)(reuse ? reuse : malloc(sizeof(TbSnap) + TB_MODEL_SIZE));
    if (!s) return NULL;
    s->in = *in;
    s->phase = phase;
    s->flag = flag;
    memcpy(s->m, in->m, TB_MODEL_SIZE);
    return s;
}

static void tb_snap_put(Inst *in, int *phase, int *flag, const void *state) {
    const TbSnap *s = (const TbSnap *)state;
    void *m = in->m;
    *in = s->in;
    in->m = m;
    memcpy(m, s->m, TB_MODEL_SIZE);
    *phase = s->phase;
    *flag = s->flag;
}

/* a snapshot as bytes (FMU state serialization): the snapshot itself, of a
 * fixed size; the pointer inside is never read back (tb_snap_put keeps the
 * instance's own) */
static size_t tb_snap_size(void) { return sizeof(TbSnap) + TB_MODEL_SIZE; }

static void *tb_snap_from_bytes(const void *bytes, size_t size) {
    if (size != tb_snap_size()) return NULL;
    void *s = malloc(size);
    if (s) memcpy(s, bytes, size);
    return s;
}
