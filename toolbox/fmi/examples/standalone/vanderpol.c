/* Van der Pol oscillator x0'' - mu (1 - x0^2) x0' + x0 = 0, smooth; the
 * Boolean `positive` (x0 > 0) changes only at step events, which
 * completedIntegratorStep requests when the sign of x0 has changed. */
#include "tb_model.h"

typedef struct { double x0, der_x0, x1, der_x1, mu; bool positive; } Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F64, x0, 1, -1, SET_INIT), VAR(2, T_F64, der_x0, 1, -1, SET_NO),
    VAR(3, T_F64, x1, 1, -1, SET_INIT), VAR(4, T_F64, der_x1, 1, -1, SET_NO),
    VAR(5, T_F64, mu, 1, -1, SET_INIT), VAR(6, T_BOOL, positive, 1, -1, SET_NO),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a02}";
const double TB_CS_STEP = 1e-3;

#define M ((Model *)in->m)

void model_start(void *m) { Model *s = (Model *)m; s->x0 = 2; s->x1 = 0; s->mu = 1; }
int model_init(Inst *in) { M->positive = M->x0 > 0; return 0; }
void model_outputs(Inst *in) {
    M->der_x0 = M->x1;
    M->der_x1 = M->mu * (1 - M->x0 * M->x0) * M->x1 - M->x0;
}
size_t model_nx(Inst *in) { (void)in; return 2; }
void model_get_x(Inst *in, double *x) { x[0] = M->x0; x[1] = M->x1; }
void model_set_x(Inst *in, const double *x) { M->x0 = x[0]; M->x1 = x[1]; }
void model_derivatives(Inst *in, double *dx) { model_outputs(in); dx[0] = M->der_x0; dx[1] = M->der_x1; }
int model_step_event(Inst *in) { return (M->x0 > 0) != M->positive; }
int model_event(Inst *in) { M->positive = M->x0 > 0; return 0; }

/* d row / d col of the variables by value reference: the Jacobian of the
 * derivatives (vr 2, 4) and of the outputs x0, x1 (vr 1, 3) by the states */
static int vdp_jac(Inst *in, unsigned row, unsigned col, double *d) {
    if (col != 1 && col != 3) { snprintf(in->msg, sizeof in->msg, "vr %u is not a state", col); return 1; }
    switch (row) {
    case 1: case 3: *d = row == col; return 0;
    case 2: *d = col == 3; return 0;
    case 4: *d = col == 1 ? -2 * M->mu * M->x0 * M->x1 - 1 : M->mu * (1 - M->x0 * M->x0); return 0;
    }
    snprintf(in->msg, sizeof in->msg, "vr %u is not a derivative or a continuous output", row);
    return 1;
}

int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out) {
    return tb_directional(in, vdp_jac, unknowns, nu, knowns, nk, seed, out);
}
