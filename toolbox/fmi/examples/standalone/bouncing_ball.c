/* A ball bouncing on the floor: a state event at every impact (indicator h),
 * and a clock-like time event every `tick` s that counts `ticks`. */
#include <math.h>
#include "tb_model.h"

typedef struct {
    double h, der_h, v, der_v, g, e, v_min, tick, next_tick;
    int32_t ticks;
    bool resting;
} Model;

const TbVar TB_VARS[] = {
    VAR(1, T_F64, h, 1, -1, SET_INIT), VAR(2, T_F64, der_h, 1, -1, SET_NO),
    VAR(3, T_F64, v, 1, -1, SET_INIT), VAR(4, T_F64, der_v, 1, -1, SET_NO),
    VAR(5, T_F64, g, 1, -1, SET_INIT), VAR(6, T_F64, e, 1, -1, SET_ANY),
    VAR(7, T_F64, v_min, 1, -1, SET_INIT), VAR(8, T_F64, tick, 1, -1, SET_INIT),
    VAR(9, T_I32, ticks, 1, -1, SET_NO),
};
MODEL_SIZE
const char *TB_TOKEN = "{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a01}";
const double TB_CS_STEP = 1e-3;

#define M ((Model *)in->m)

void model_start(void *m) {
    Model *s = (Model *)m;
    s->h = 1; s->v = 0; s->g = 9.81; s->e = 0.7; s->v_min = 0.1; s->tick = 0.137;
}
int model_init(Inst *in) {
    M->next_tick = in->time + M->tick;
    in->next_event_defined = 1;
    in->next_event = M->next_tick;
    return 0;
}
void model_outputs(Inst *in) {
    M->der_h = M->v;
    M->der_v = M->resting ? 0.0 : -M->g;
}
size_t model_nx(Inst *in) { (void)in; return 2; }
size_t model_nz(Inst *in) { (void)in; return 1; }
void model_get_x(Inst *in, double *x) { x[0] = M->h; x[1] = M->v; }
void model_set_x(Inst *in, const double *x) { M->h = x[0]; M->v = x[1]; }
void model_derivatives(Inst *in, double *dx) { model_outputs(in); dx[0] = M->der_h; dx[1] = M->der_v; }
void model_indicators(Inst *in, double *z) { z[0] = M->h; }
int model_event(Inst *in) {
    if (M->h <= 0 && M->v < 0) {            /* impact */
        M->h = 0;
        M->v = -M->e * M->v;
        if (M->v < M->v_min) { M->v = 0; M->resting = true; }
        in->values_changed = 1;
    }
    if (in->time >= M->next_tick - 1e-9 * (1.0 + fabs(in->time))) {
        M->ticks += 1;
        M->next_tick += M->tick;
    }
    in->next_event_defined = 1;
    in->next_event = M->next_tick;
    return 0;
}
