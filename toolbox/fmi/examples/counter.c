/* Integer and boolean ports: count increases by `increment` at every step
 * while `enable` is true; `parity` is true when count is odd. */
#include "fmu_model.h"

int model_initialize(ModelInstance *m) { m->i[V_count] = 0; return TB_OK; }
int model_outputs(ModelInstance *m) {
    m->b[V_parity] = (m->i[V_count] % 2) != 0;
    m->r[V_level] = 0.5 * m->i[V_count];
    return TB_OK;
}
int model_do_step(ModelInstance *m, double h) {
    (void)h;
    if (m->b[V_enable]) m->i[V_count] += m->i[V_increment];
    return TB_OK;
}
void model_terminate(ModelInstance *m) { (void)m; }
