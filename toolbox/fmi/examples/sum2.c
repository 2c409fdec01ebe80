/* Weighted sum with direct feedthrough: y = u1 + c u2 (c = -1: a
 * difference, the summing junction of a feedback loop). */
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = M->r[V_u1] + M->r[V_c] * M->r[V_u2]; }
int model_do_step(Inst *in, double h) { (void)in; (void)h; return TB_OK; }
