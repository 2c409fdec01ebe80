/* Mass-spring-damper: m x'' + c x' + k x = F, classical RK4 with n_sub
 * sub-steps per communication step. */
#include "model_config.h"

static void deriv(const Model *m, double x, double v, double *dx, double *dv) {
    *dx = v;
    *dv = (m->r[V_F] - m->r[V_c] * v - m->r[V_k] * x) / m->r[V_m];
}

int model_init(Inst *in) {
    if (!(M->r[V_m] > 0)) {
        snprintf(in->msg, sizeof in->msg, "mass m = %g kg must be positive", M->r[V_m]);
        return 1;
    }
    M->r[V_x] = M->r[V_x0];
    M->r[V_v] = M->r[V_v0];
    return 0;
}
int model_do_step(Inst *in, double h) {
    const Model *m = M;
    int n = m->i[V_n_sub] > 0 ? m->i[V_n_sub] : 1;
    double dt = h / n, x = m->r[V_x], v = m->r[V_v];
    for (int s = 0; s < n; s++) {
        double k1x, k1v, k2x, k2v, k3x, k3v, k4x, k4v;
        deriv(m, x, v, &k1x, &k1v);
        deriv(m, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, &k2x, &k2v);
        deriv(m, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, &k3x, &k3v);
        deriv(m, x + dt * k3x, v + dt * k3v, &k4x, &k4v);
        x += dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
        v += dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    }
    M->r[V_x] = x;
    M->r[V_v] = v;
    return TB_OK;
}
