/* Static gain with direct feedthrough: y = k u. */
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = M->r[V_k] * M->r[V_u]; }
int model_do_step(Inst *in, double h) { (void)in; (void)h; return TB_OK; }
