/* y = t until fail_time, then doStep returns fail_status (2 discard, 3 error). */
#include "model_config.h"

void model_outputs(Inst *in) { M->r[V_y] = in->time; }
int model_do_step(Inst *in, double h) {
    (void)h;
    if (in->time >= M->r[V_fail_time] - 1e-12) {
        snprintf(in->msg, sizeof in->msg, "injected failure at t = %g s", in->time);
        return M->i[V_fail_status] == TB_DISCARD ? TB_DISCARD : TB_ERROR;
    }
    return TB_OK;
}
