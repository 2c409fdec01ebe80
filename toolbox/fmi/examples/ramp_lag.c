/* First-order lag T dy/dt = k u - y stepped exactly for an input that is
 * linear over the step, u(t_c + s) = u + s du (du from
 * fmi2SetRealInputDerivatives, 0 when none is set: the input held). For
 * the ramp response y(t) = k a (t - T (1 - e^(-t/T))) it is exact. */
#include <math.h>
#include "model_config.h"

int model_init(Inst *in) {
    if (!(M->r[V_T] > 0)) {
        snprintf(in->msg, sizeof in->msg, "parameter T = %g s must be positive", M->r[V_T]);
        return 1;
    }
    return 0;
}
int model_do_step(Inst *in, double h) {
    const double T = M->r[V_T], k = M->r[V_k], u = M->r[V_u];
    const double du = tb_input_derivative(in, TB_VR_R(V_u));
    const double e = exp(-h / T);
    /* y(h) for T y' = k (u + s du) - y: the particular k (u + du (s - T)) plus the decay */
    const double p0 = k * (u - du * T), p1 = k * (u + du * (h - T));
    M->r[V_y] = p1 + (M->r[V_y] - p0) * e;
    return TB_OK;
}
