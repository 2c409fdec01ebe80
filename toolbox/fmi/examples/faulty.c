/* y = t until fail_time, then doStep returns fail_status (2 discard, 3 error). */
#include "fmu_model.h"

int model_initialize(ModelInstance *m) { (void)m; return TB_OK; }
int model_outputs(ModelInstance *m) { m->r[V_y] = m->time; return TB_OK; }
int model_do_step(ModelInstance *m, double h) {
    (void)h;
    if (m->time >= m->r[V_fail_time] - 1e-12) {
        snprintf(m->message, sizeof m->message, "injected failure at t = %g s", m->time);
        return m->i[V_fail_status];
    }
    return TB_OK;
}
void model_terminate(ModelInstance *m) { (void)m; }
