/* n first-order lags x' = u - x, y = k x, where n is a structural parameter
 * (the size of the arrays u, x and y). FMI 3.0 only. */
#include "tb_model.h"

#define MAXN 8
typedef struct { uint64_t n; double k, u[MAXN], x[MAXN], der_x[MAXN], y[MAXN]; } Model;

const TbVar TB_VARS[] = {
    VAR(1, T_U64, n, 1, -1, SET_CONFIG), VAR(2, T_F64, k, 1, -1, SET_ANY),
    VAR(3, T_F64, u, MAXN, 1, SET_ANY), VAR(4, T_F64, x, MAXN, 1, SET_INIT),
    VAR(5, T_F64, der_x, MAXN, 1, SET_NO), VAR(6, T_F64, y, MAXN, 1, SET_NO),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a05}";
const double TB_CS_STEP = 1e-3;

#define M ((Model *)in->m)
#define N (M->n > MAXN ? MAXN : (size_t)M->n)

void model_start(void *m) { Model *s = (Model *)m; s->n = 3; s->k = 2; }
int model_init(Inst *in) {
    if (M->n < 1 || M->n > MAXN) { snprintf(in->msg, sizeof in->msg, "n must be 1 to %d", MAXN); return 3; }
    return 0;
}
void model_outputs(Inst *in) {
    for (size_t i = 0; i < N; i++) { M->der_x[i] = M->u[i] - M->x[i]; M->y[i] = M->k * M->x[i]; }
}
size_t model_nx(Inst *in) { return N; }
void model_get_x(Inst *in, double *x) { for (size_t i = 0; i < N; i++) x[i] = M->x[i]; }
void model_set_x(Inst *in, const double *x) { for (size_t i = 0; i < N; i++) M->x[i] = x[i]; }
void model_derivatives(Inst *in, double *dx) { model_outputs(in); for (size_t i = 0; i < N; i++) dx[i] = M->der_x[i]; }

/* x' = u - x, y = k x: d der_x / d u = I, d der_x / d x = -I, d y / d x = k I,
 * d y / d u = 0, block by block over the arrays */
int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out) {
    size_t n = N, o = 0;
    for (size_t i = 0; i < nu; i++, o += n) {
        if (unknowns[i] != 5 && unknowns[i] != 6) {
            snprintf(in->msg, sizeof in->msg, "vr %u is not der(x) or y", unknowns[i]);
            return 1;
        }
        for (size_t e = 0; e < n; e++) out[o + e] = 0;
        for (size_t k = 0, s = 0; k < nk; k++, s += n) {
            double g;
            if (knowns[k] == 3) g = unknowns[i] == 5 ? 1.0 : 0.0;
            else if (knowns[k] == 4) g = unknowns[i] == 5 ? -1.0 : M->k;
            else { snprintf(in->msg, sizeof in->msg, "vr %u is not u or x", knowns[k]); return 1; }
            for (size_t e = 0; e < n; e++) out[o + e] += g * seed[s + e];
        }
    }
    return 0;
}
