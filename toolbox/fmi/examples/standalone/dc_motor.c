/* A DC motor: L di/dt = V - R i - K w, J dw/dt = K i - b w (the
 * tutorial values R = 1 Ohm, L = 0.5 H, K = 0.01 N m/A, J = 0.01 kg m^2,
 * b = 0.1 N m s; University of Michigan, Control Tutorials for MATLAB and
 * Simulink, "DC Motor Speed: System Modeling"). Voltage in, speed and
 * current out: the plant of README "Your own plant", as an engineer would
 * get it from a modelling tool (FMI 2.0, model exchange and co-simulation). */
#include "tb_model.h"

typedef struct { double i, der_i, w, der_w, V, R, L, K, J, b; } Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F64, i, 1, -1, SET_INIT), VAR(2, T_F64, der_i, 1, -1, SET_NO),
    VAR(3, T_F64, w, 1, -1, SET_INIT), VAR(4, T_F64, der_w, 1, -1, SET_NO),
    VAR(5, T_F64, V, 1, -1, SET_ANY),
    VAR(6, T_F64, R, 1, -1, SET_INIT), VAR(7, T_F64, L, 1, -1, SET_INIT),
    VAR(8, T_F64, K, 1, -1, SET_INIT), VAR(9, T_F64, J, 1, -1, SET_INIT),
    VAR(10, T_F64, b, 1, -1, SET_INIT),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a07}";
const double TB_CS_STEP = 1e-5;     /* s: co-simulation's internal Euler step */

#define M ((Model *)in->m)

void model_start(void *m) {
    Model *s = (Model *)m;
    s->i = 0; s->w = 0; s->V = 0;
    s->R = 1.0; s->L = 0.5; s->K = 0.01; s->J = 0.01; s->b = 0.1;
}
int model_init(Inst *in) {
    if (M->L <= 0 || M->J <= 0) {
        snprintf(in->msg, sizeof in->msg, "L and J must be positive");
        return 1;
    }
    return 0;
}
void model_outputs(Inst *in) {
    M->der_i = (M->V - M->R * M->i - M->K * M->w) / M->L;
    M->der_w = (M->K * M->i - M->b * M->w) / M->J;
}
size_t model_nx(Inst *in) { (void)in; return 2; }
void model_get_x(Inst *in, double *x) { x[0] = M->i; x[1] = M->w; }
void model_set_x(Inst *in, const double *x) { M->i = x[0]; M->w = x[1]; }
void model_derivatives(Inst *in, double *dx) { model_outputs(in); dx[0] = M->der_i; dx[1] = M->der_w; }

/* the model is linear: d row / d col by value reference (states 1, 3; input 5) */
static int motor_jac(Inst *in, unsigned row, unsigned col, double *d) {
    if (col != 1 && col != 3 && col != 5) {
        snprintf(in->msg, sizeof in->msg, "vr %u is not a state or an input", col);
        return 1;
    }
    switch (row) {
    case 1: case 3: *d = row == col; return 0;                     /* outputs i, w */
    case 2: *d = col == 1 ? -M->R / M->L : col == 3 ? -M->K / M->L : 1 / M->L; return 0;
    case 4: *d = col == 1 ? M->K / M->J : col == 3 ? -M->b / M->J : 0; return 0;
    }
    snprintf(in->msg, sizeof in->msg, "vr %u is not a derivative or an output", row);
    return 1;
}

int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out) {
    return tb_directional(in, motor_jac, unknowns, nu, knowns, nk, seed, out);
}
