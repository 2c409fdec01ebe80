/* First-order lag: T dy/dt = k u - y, advanced exactly for the held input. */
#include <math.h>
#include "fmu_model.h"

int model_initialize(ModelInstance *m) {
    if (!(m->r[V_T] > 0)) {
        snprintf(m->message, sizeof m->message, "parameter T = %g s must be positive", m->r[V_T]);
        return TB_ERROR;
    }
    m->r[V_y] = m->r[V_y0];
    return TB_OK;
}
int model_outputs(ModelInstance *m) { (void)m; return TB_OK; }
int model_do_step(ModelInstance *m, double h) {
    double target = m->r[V_k] * m->r[V_u];
    m->r[V_y] = target + (m->r[V_y] - target) * exp(-h / m->r[V_T]);
    return TB_OK;
}
void model_terminate(ModelInstance *m) { (void)m; }
