/* Static gain with direct feedthrough: y = k u. */
#include "fmu_model.h"

int model_initialize(ModelInstance *m) { (void)m; return TB_OK; }
int model_outputs(ModelInstance *m) { m->r[V_y] = m->r[V_k] * m->r[V_u]; return TB_OK; }
int model_do_step(ModelInstance *m, double h) { (void)m; (void)h; return TB_OK; }
void model_terminate(ModelInstance *m) { (void)m; }
