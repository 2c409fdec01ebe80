/* First-order lag: T dy/dt = k u - y, advanced exactly for the held input. */
#include <math.h>
#include "model_config.h"

int model_init(Inst *in) {
    if (!(M->r[V_T] > 0)) {
        snprintf(in->msg, sizeof in->msg, "parameter T = %g s must be positive", M->r[V_T]);
        return 1;
    }
    M->r[V_y] = M->r[V_y0];
    return 0;
}
int model_do_step(Inst *in, double h) {
    double target = M->r[V_k] * M->r[V_u];
    M->r[V_y] = target + (M->r[V_y] - target) * exp(-h / M->r[V_T]);
    return TB_OK;
}
