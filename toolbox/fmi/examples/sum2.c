/* Weighted sum with direct feedthrough: y = u1 + c u2 (c = -1: a
 * difference, the summing junction of a feedback loop); its directional
 * derivatives dy/du1 = 1, dy/du2 = c. */
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = M->r[V_u1] + M->r[V_c] * M->r[V_u2]; }
int model_do_step(Inst *in, double h) { (void)in; (void)h; return TB_OK; }

static int sum_jac(Inst *in, unsigned row, unsigned col, double *d) {
    if (row == TB_VR_R(V_y) && col == TB_VR_R(V_u1)) { *d = 1.0; return 0; }
    if (row == TB_VR_R(V_y) && col == TB_VR_R(V_u2)) { *d = M->r[V_c]; return 0; }
    snprintf(in->msg, sizeof in->msg, "d vr %u / d vr %u: only dy/du1, dy/du2", row, col);
    return 1;
}

int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out) {
    return tb_directional(in, sum_jac, unknowns, nu, knowns, nk, seed, out);
}
