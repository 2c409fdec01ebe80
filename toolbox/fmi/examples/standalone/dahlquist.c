/* Dahlquist's test equation x' = -k x, x(0) = 1 (k = 1): x(t) = exp(-k t).
 * A stand-in for the Reference FMU of that name (same variables and
 * default experiment), for the accuracy of the variable-step solver. */
#include "tb_model.h"

typedef struct { double x, der_x, k; } Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F64, x, 1, -1, SET_INIT), VAR(2, T_F64, der_x, 1, -1, SET_NO),
    VAR(3, T_F64, k, 1, -1, SET_INIT),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a10}";
const double TB_CS_STEP = 1e-3;

#define M ((Model *)in->m)

void model_start(void *m) { Model *s = (Model *)m; s->x = 1; s->k = 1; }
int model_init(Inst *in) { (void)in; return 0; }
void model_outputs(Inst *in) { M->der_x = -M->k * M->x; }
size_t model_nx(Inst *in) { (void)in; return 1; }
void model_get_x(Inst *in, double *x) { x[0] = M->x; }
void model_set_x(Inst *in, const double *x) { M->x = x[0]; }
void model_derivatives(Inst *in, double *dx) { model_outputs(in); dx[0] = M->der_x; }
