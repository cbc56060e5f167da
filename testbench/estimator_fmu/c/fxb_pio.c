/* Proportional-integral force observer on a two-state discrete model x = [i, w] (C = I):
 * the recursion of estimators.observer.PIObserver.update, operation for operation.
 *
 *   e      = y - x_hat
 *   Fx_hat = q + Kp e
 *   x_hat  = Ad x_hat + Bd U + Dd Fx_hat + Kg e
 *   q      = q + Ki e
 *
 * The first finite sample takes x_hat = y.  A non-finite sample is refused (skip = 0) or
 * skipped (skip = 1: prediction x_hat = Ad x_hat + Bd U + Dd Fx_hat when U is finite, the
 * force estimate is held).  Sums are evaluated left to right as in the Python code; compiled
 * without floating-point contraction (gcc -std=c99, i.e. -ffp-contract=off) the finite-sample
 * path gives the same doubles as Python.  The skip path's prediction is a numpy matrix-vector product there,
 * which BLAS may evaluate with fused multiply-adds (a difference of rounding only). */
#include <math.h>

#include "fxb_estimator.h"

void fxb_kernel_reset(FxbState *st, const double *p) {
    st->s[FXB_S_XHAT] = 0.0;
    st->s[FXB_S_XHAT + 1] = 0.0;
    st->s[FXB_S_Q] = p[FXB_P_FX0];
    st->fx = p[FXB_P_FX0];
    st->started = 0;
    st->n = 0;
    st->skipped = 0;
}

static int skip_sample(FxbState *st, const double *p, double u) {
    const double *ad = p + FXB_P_AD, *bd = p + FXB_P_BD, *dd = p + FXB_P_DD;
    double *x = st->s + FXB_S_XHAT;
    if (isfinite(u) && st->started) {
        double n0 = (ad[0] * x[0] + ad[1] * x[1]) + bd[0] * u + dd[0] * st->fx;
        double n1 = (ad[2] * x[0] + ad[3] * x[1]) + bd[1] * u + dd[1] * st->fx;
        if (!(isfinite(n0) && isfinite(n1))) return FXB_DIVERGED;
        x[0] = n0;
        x[1] = n1;
    }
    st->n++;
    st->skipped++;
    return 0;
}

int fxb_kernel_step(FxbState *st, const double *p, int skip, double u, double y0, double y1,
                    double *fx_out) {
    const double *ad = p + FXB_P_AD, *bd = p + FXB_P_BD, *dd = p + FXB_P_DD, *kg = p + FXB_P_KG,
                 *ki = p + FXB_P_KI, *kp = p + FXB_P_KP;
    double *x = st->s + FXB_S_XHAT;
    double x0, x1, e0, e1, fx, n0, n1, q;
    int rc;
    if (!(isfinite(u) && isfinite(y0) && isfinite(y1))) {
        if (!skip) return FXB_NONFINITE;
        rc = skip_sample(st, p, u);
        *fx_out = st->fx;
        return rc;
    }
    x0 = st->started ? x[0] : y0;
    x1 = st->started ? x[1] : y1;
    e0 = y0 - x0;
    e1 = y1 - x1;
    fx = st->s[FXB_S_Q] + kp[0] * e0 + kp[1] * e1;
    n0 = ad[0] * x0 + ad[1] * x1 + bd[0] * u + dd[0] * fx + kg[0] * e0 + kg[1] * e1;
    n1 = ad[2] * x0 + ad[3] * x1 + bd[1] * u + dd[1] * fx + kg[2] * e0 + kg[3] * e1;
    q = st->s[FXB_S_Q] + ki[0] * e0 + ki[1] * e1;
    if (!(isfinite(fx) && isfinite(n0) && isfinite(n1) && isfinite(q))) return FXB_DIVERGED;
    st->n++;
    st->started = 1;
    x[0] = n0;
    x[1] = n1;
    st->s[FXB_S_Q] = q;
    st->fx = fx;
    *fx_out = fx;
    return 0;
}
