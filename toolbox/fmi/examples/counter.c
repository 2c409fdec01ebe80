/* Integer and boolean ports: count increases by `increment` at every step
 * while `enable` is true; `parity` is true when count is odd. */
#include "model_config.h"

int model_init(Inst *in) { M->i[V_count] = 0; return 0; }
void model_outputs(Inst *in) {
    M->b[V_parity] = (M->i[V_count] % 2) != 0;
    M->r[V_level] = 0.5 * M->i[V_count];
}
int model_do_step(Inst *in, double h) {
    (void)h;
    if (M->b[V_enable]) M->i[V_count] += M->i[V_increment];
    return TB_OK;
}
