/* Van der Pol oscillator: x0' = x1, x1' = mu (1 - x0^2) x1 - x0, RK4 with
 * n_sub sub-steps per communication step. */
#include "model_config.h"

static void deriv(double mu, const double *x, double *dx) {
    dx[0] = x[1];
    dx[1] = mu * (1.0 - x[0] * x[0]) * x[1] - x[0];
}

int model_do_step(Inst *in, double h) {
    int n = M->i[V_n_sub] > 0 ? M->i[V_n_sub] : 1;
    double dt = h / n, mu = M->r[V_mu];
    double x[2] = {M->r[V_x0], M->r[V_x1]}, k1[2], k2[2], k3[2], k4[2], t[2];
    for (int s = 0; s < n; s++) {
        deriv(mu, x, k1);
        for (int j = 0; j < 2; j++) t[j] = x[j] + 0.5 * dt * k1[j];
        deriv(mu, t, k2);
        for (int j = 0; j < 2; j++) t[j] = x[j] + 0.5 * dt * k2[j];
        deriv(mu, t, k3);
        for (int j = 0; j < 2; j++) t[j] = x[j] + dt * k3[j];
        deriv(mu, t, k4);
        for (int j = 0; j < 2; j++) x[j] += dt / 6.0 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    M->r[V_x0] = x[0];
    M->r[V_x1] = x[1];
    return TB_OK;
}
