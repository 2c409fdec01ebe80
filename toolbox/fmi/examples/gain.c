/* Static gain with direct feedthrough: y = k u; its directional derivative
 * dy/du = k (co-simulation providesDirectionalDerivative). */
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = M->r[V_k] * M->r[V_u]; }
int model_do_step(Inst *in, double h) { (void)in; (void)h; return TB_OK; }

static int gain_jac(Inst *in, unsigned row, unsigned col, double *d) {
    if (row == TB_VR_R(V_y) && col == TB_VR_R(V_u)) { *d = M->r[V_k]; return 0; }
    snprintf(in->msg, sizeof in->msg, "d vr %u / d vr %u: only dy/du is provided", row, col);
    return 1;
}

int model_directional(Inst *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                      size_t nk, const double *seed, double *out) {
    return tb_directional(in, gain_jac, unknowns, nu, knowns, nk, seed, out);
}
