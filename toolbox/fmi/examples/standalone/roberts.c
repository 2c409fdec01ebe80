/* Robertson's chemical kinetics, the classic stiff test problem:
 *   r1' = -0.04 r1 + 1e4 r2 r3
 *   r2' =  0.04 r1 - 1e4 r2 r3 - 3e7 r2^2
 *   r3' =  3e7 r2^2,      r(0) = (1, 0, 0)
 * (H. H. Robertson, 1966; E. Hairer, G. Wanner, Solving Ordinary
 * Differential Equations II, Sec. IV.1). A stand-in for the Reference FMU
 * of that name; r1 + r2 + r3 = 1 holds for all t. Model exchange only:
 * stiff, it is for an implicit solver (CVode), not a fixed step. */
#include "tb_model.h"

typedef struct { double r1, der_r1, r2, der_r2, r3, der_r3; } Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F64, r1, 1, -1, SET_INIT), VAR(2, T_F64, der_r1, 1, -1, SET_NO),
    VAR(3, T_F64, r2, 1, -1, SET_INIT), VAR(4, T_F64, der_r2, 1, -1, SET_NO),
    VAR(5, T_F64, r3, 1, -1, SET_INIT), VAR(6, T_F64, der_r3, 1, -1, SET_NO),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a11}";
const double TB_CS_STEP = 1e-6;

#define M ((Model *)in->m)

void model_start(void *m) { Model *s = (Model *)m; s->r1 = 1; s->r2 = 0; s->r3 = 0; }
int model_init(Inst *in) { (void)in; return 0; }
void model_outputs(Inst *in) {
    M->der_r1 = -0.04 * M->r1 + 1e4 * M->r2 * M->r3;
    M->der_r2 = 0.04 * M->r1 - 1e4 * M->r2 * M->r3 - 3e7 * M->r2 * M->r2;
    M->der_r3 = 3e7 * M->r2 * M->r2;
}
size_t model_nx(Inst *in) { (void)in; return 3; }
void model_get_x(Inst *in, double *x) { x[0] = M->r1; x[1] = M->r2; x[2] = M->r3; }
void model_set_x(Inst *in, const double *x) { M->r1 = x[0]; M->r2 = x[1]; M->r3 = x[2]; }
void model_derivatives(Inst *in, double *dx) {
    model_outputs(in); dx[0] = M->der_r1; dx[1] = M->der_r2; dx[2] = M->der_r3;
}
int model_interfaces(void) { return TB_ME; }
