/* Value access shared by the FMI 2.0 and FMI 3.0 wrappers. Included by them. */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include <math.h>
#include "fmu_model.h"

static const double START_R[NR > 0 ? NR : 1] = START_R_VALUES;
static const int START_I[NI > 0 ? NI : 1] = START_I_VALUES;
static const int START_B[NB > 0 ? NB : 1] = START_B_VALUES;
/* 1 where a variable may be set in step mode (inputs, tunable parameters) */
static const unsigned char SETTABLE_R[NR > 0 ? NR : 1] = SETTABLE_R_VALUES;
static const unsigned char SETTABLE_I[NI > 0 ? NI : 1] = SETTABLE_I_VALUES;
static const unsigned char SETTABLE_B[NB > 0 ? NB : 1] = SETTABLE_B_VALUES;

static void tb_load_start(ModelInstance *m) {
    memset(m, 0, sizeof(*m));
    if (NR > 0) memcpy(m->r, START_R, sizeof(double) * NR);
    if (NI > 0) memcpy(m->i, START_I, sizeof(int) * NI);
    if (NB > 0) memcpy(m->b, START_B, sizeof(int) * NB);
    m->dirty = 1;
}

/* index of vr in array kind 0 (r), 1 (i), 2 (b), or -1 */
static int tb_index(unsigned int vr, int kind) {
    long off = kind == 0 ? 0 : kind == 1 ? NR : NR + NI;
    long n = kind == 0 ? NR : kind == 1 ? NI : NB;
    long k = (long)vr - off;
    return (k >= 0 && k < n) ? (int)k : -1;
}

static int tb_refresh(ModelInstance *m) {
    if (m->dirty) {
        int s = model_outputs(m);
        if (s > TB_WARNING) return s;
        m->dirty = 0;
    }
    return TB_OK;
}

/* One communication step from t to t + h: checks, the model's step, the
 * clock. Returns a TB_ status; *why says what failed. */
static int tb_do_step(ModelInstance *m, double t, double h, const char **why) {
    if (!(h > 0)) { *why = "communication step size must be positive"; return TB_ERROR; }
    if (fabs(t - m->time) > 1e-9 * (1.0 + fabs(t))) {
        *why = "currentCommunicationPoint is not the FMU's time";
        return TB_ERROR;
    }
    m->message[0] = 0;
    int s = model_do_step(m, h);
    if (s > TB_WARNING) { *why = m->message; return s; }
    m->time = t + h;
    m->dirty = 1;
    return TB_OK;
}

/* FMU state: a copy of the model instance (shared by both wrappers; 0 = ok) */
static int tb_state_get(const ModelInstance *m, void **state) {
    if (*state == NULL) *state = malloc(sizeof(ModelInstance));
    if (*state == NULL) return -1;
    memcpy(*state, m, sizeof(ModelInstance));
    return 0;
}
static int tb_state_set(ModelInstance *m, const void *state) {
    if (!state) return -1;
    memcpy(m, state, sizeof(ModelInstance));
    return 0;
}
static void tb_state_free(void **state) {
    if (state && *state) { free(*state); *state = NULL; }
}
static int tb_state_serialize(const void *state, void *bytes, size_t size) {
    if (!state || size < sizeof(ModelInstance)) return -1;
    memcpy(bytes, state, sizeof(ModelInstance));
    return 0;
}
static int tb_state_deserialize(const void *bytes, size_t size, void **state) {
    if (size != sizeof(ModelInstance)) return -1;
    return tb_state_get((const ModelInstance *)bytes, state);
}

#ifdef TB_ME
/* Model exchange (both wrappers): the continuous states are reals TB_XC_INDEX,
 * their derivatives reals TB_DX_INDEX, computed by model_outputs. Each returns
 * a TB_ status; *why says what failed. */
static const int TB_XC[TB_NXC > 0 ? TB_NXC : 1] = TB_XC_INDEX;
static const int TB_DX[TB_NXC > 0 ? TB_NXC : 1] = TB_DX_INDEX;

static int tb_me_count(size_t nx, const char **why) {
    if (nx == TB_NXC) return TB_OK;
    *why = "wrong number of states";
    return TB_ERROR;
}
static int tb_me_set_x(ModelInstance *m, const double *x, size_t nx, const char **why) {
    if (tb_me_count(nx, why)) return TB_ERROR;
    for (size_t k = 0; k < nx; k++) m->r[TB_XC[k]] = x[k];
    m->dirty = 1;
    return TB_OK;
}
static int tb_me_get_x(const ModelInstance *m, double *x, size_t nx, const char **why) {
    if (tb_me_count(nx, why)) return TB_ERROR;
    for (size_t k = 0; k < nx; k++) x[k] = m->r[TB_XC[k]];
    return TB_OK;
}
static int tb_me_get_dx(ModelInstance *m, double *dx, size_t nx, const char **why) {
    if (tb_me_count(nx, why)) return TB_ERROR;
    int s = tb_refresh(m);
    if (s > TB_WARNING) { *why = m->message; return s; }
    for (size_t k = 0; k < nx; k++) dx[k] = m->r[TB_DX[k]];
    return TB_OK;
}
#endif
