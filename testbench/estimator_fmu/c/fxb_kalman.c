/* Kalman filter with the force as a random-walk state, z = [i, w, Fx]: the recursion of
 * estimators.kalman.FxKalmanFilter.update, operation for operation, on the transition
 * F = [[Ad, Dd], [0, 1]], the input column [Bd; 0], diagonal process and measurement
 * covariances Q = diag(Qd), R = diag(Rd), and the covariance P kept as its upper triangle
 * (p00, p01, p02, p11, p12, p22).
 *
 * Measurement update with y = [i, w] (H = [I 0]):
 *   S = P[0:2, 0:2] + R,  K = P[:, 0:2] S^-1 (2x2 inverse in closed form),
 *   z = z + K (y - z[0:2]),  P = (I - K H) P (I - K H)^T + K R K^T (Joseph form).
 * Output Fx_hat = z[2].  Time update with U (when finite): z = F z + [Bd; 0] U, P = F P F^T + Q.
 * The first finite sample sets z[0:2] = y and P[0:2, 0:2] = R.  A non-finite sample is refused
 * (skip = 0) or skipped (skip = 1: no measurement update; the time update still runs when U is
 * finite).  The sums are those of the Python code in the same order; compiled without
 * floating-point contraction (gcc -std=c99, i.e. -ffp-contract=off) they give the same doubles. */
#include <math.h>

#include "fxb_estimator.h"

void fxb_kernel_reset(FxbState *st, const double *p) {
    double *z = st->s + FXB_S_Z, *pp = st->s + FXB_S_P;
    z[0] = 0.0;
    z[1] = 0.0;
    z[2] = p[FXB_P_FX0];
    pp[0] = 1.0; /* p00 */
    pp[1] = 0.0; /* p01 */
    pp[2] = 0.0; /* p02 */
    pp[3] = 1.0; /* p11 */
    pp[4] = 0.0; /* p12 */
    pp[5] = p[FXB_P_FX0_STD] * p[FXB_P_FX0_STD];
    st->fx = p[FXB_P_FX0];
    st->started = 0;
    st->n = 0;
    st->skipped = 0;
}

/* measurement update of z (3) and the triangle t (6) with y; returns the normalised
 * innovation squared (checked for overflow like the state) */
static double measure(double *z, double *t, double r0, double r1, double y0, double y1) {
    double p00 = t[0], p01 = t[1], p02 = t[2], p11 = t[3], p12 = t[4], p22 = t[5];
    double s00 = p00 + r0, s01 = p01, s11 = p11 + r1;
    double det = s00 * s11 - s01 * s01;
    double i00 = s11 / det, i01 = -s01 / det, i11 = s00 / det;
    double k00 = p00 * i00 + p01 * i01, k01 = p00 * i01 + p01 * i11;
    double k10 = p01 * i00 + p11 * i01, k11 = p01 * i01 + p11 * i11;
    double k20 = p02 * i00 + p12 * i01, k21 = p02 * i01 + p12 * i11;
    double n0 = y0 - z[0], n1 = y1 - z[1];
    double m00, m01, m02, m10, m11, m12, m20, m21, m22;
    double nis = n0 * (i00 * n0 + i01 * n1) + n1 * (i01 * n0 + i11 * n1);
    z[0] += k00 * n0 + k01 * n1;
    z[1] += k10 * n0 + k11 * n1;
    z[2] += k20 * n0 + k21 * n1;
    m00 = (1.0 - k00) * p00 - k01 * p01;
    m01 = (1.0 - k00) * p01 - k01 * p11;
    m02 = (1.0 - k00) * p02 - k01 * p12;
    m10 = -k10 * p00 + (1.0 - k11) * p01;
    m11 = -k10 * p01 + (1.0 - k11) * p11;
    m12 = -k10 * p02 + (1.0 - k11) * p12;
    m20 = -k20 * p00 - k21 * p01 + p02;
    m21 = -k20 * p01 - k21 * p11 + p12;
    m22 = -k20 * p02 - k21 * p12 + p22;
    t[0] = m00 * (1.0 - k00) - m01 * k01 + r0 * k00 * k00 + r1 * k01 * k01;
    t[1] = -m00 * k10 + m01 * (1.0 - k11) + r0 * k00 * k10 + r1 * k01 * k11;
    t[2] = -m00 * k20 - m01 * k21 + m02 + r0 * k00 * k20 + r1 * k01 * k21;
    t[3] = -m10 * k10 + m11 * (1.0 - k11) + r0 * k10 * k10 + r1 * k11 * k11;
    t[4] = -m10 * k20 - m11 * k21 + m12 + r0 * k10 * k20 + r1 * k11 * k21;
    t[5] = -m20 * k20 - m21 * k21 + m22 + r0 * k20 * k20 + r1 * k21 * k21;
    return nis;
}

/* time update of z and t with U */
static void predict(double *z, double *t, const double *p, double u) {
    const double *ad = p + FXB_P_AD, *bd = p + FXB_P_BD, *dd = p + FXB_P_DD, *q = p + FXB_P_QD;
    double a00 = ad[0], a01 = ad[1], a10 = ad[2], a11 = ad[3], d0 = dd[0], d1 = dd[1];
    double p00 = t[0], p01 = t[1], p02 = t[2], p11 = t[3], p12 = t[4], p22 = t[5];
    double z0 = z[0], z1 = z[1], z2 = z[2];
    double t00 = a00 * p00 + a01 * p01 + d0 * p02;
    double t01 = a00 * p01 + a01 * p11 + d0 * p12;
    double t02 = a00 * p02 + a01 * p12 + d0 * p22;
    double t10 = a10 * p00 + a11 * p01 + d1 * p02;
    double t11 = a10 * p01 + a11 * p11 + d1 * p12;
    double t12 = a10 * p02 + a11 * p12 + d1 * p22;
    z[0] = a00 * z0 + a01 * z1 + d0 * z2 + bd[0] * u;
    z[1] = a10 * z0 + a11 * z1 + d1 * z2 + bd[1] * u;
    t[0] = t00 * a00 + t01 * a01 + t02 * d0 + q[0];
    t[1] = t00 * a10 + t01 * a11 + t02 * d1;
    t[2] = t02;
    t[3] = t10 * a10 + t11 * a11 + t12 * d1 + q[1];
    t[4] = t12;
    t[5] = p22 + q[2];
}

int fxb_kernel_step(FxbState *st, const double *p, int skip, double u, double y0, double y1,
                    double *fx_out) {
    const double *r = p + FXB_P_RD;
    int finite_u = isfinite(u);
    int finite = finite_u && isfinite(y0) && isfinite(y1);
    int k;
    double z[3], t[6], fx, nis = 0.0;
    if (!finite && !skip) return FXB_NONFINITE;
    for (k = 0; k < 3; k++) z[k] = st->s[FXB_S_Z + k];
    for (k = 0; k < 6; k++) t[k] = st->s[FXB_S_P + k];
    if (finite && !st->started) {
        z[0] = y0;
        z[1] = y1;
        t[0] = r[0];
        t[1] = 0.0;
        t[3] = r[1];
    } else if (finite) {
        nis = measure(z, t, r[0], r[1], y0, y1);
    }
    fx = z[2];
    if (finite_u) {
        predict(z, t, p, u);
        if (!(isfinite(z[0]) && isfinite(z[1]) && isfinite(z[2]) && isfinite(t[0]) &&
              isfinite(t[3]) && isfinite(t[5]) && isfinite(nis)))
            return FXB_DIVERGED;
    }
    st->n++;
    if (!finite) st->skipped++;
    else st->started = 1;
    for (k = 0; k < 3; k++) st->s[FXB_S_Z + k] = z[k];
    for (k = 0; k < 6; k++) st->s[FXB_S_P + k] = t[k];
    st->fx = fx;
    *fx_out = fx;
    return 0;
}
