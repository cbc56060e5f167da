/* Dormand-Prince 5(4) with adaptive steps: the embedded integrator of the co-simulation
 * interfaces of fxbench's FMUs (fmi3DoStep of the patched FMI 3 wrapper, fxbench_fmi3_patch.c,
 * and fmi2DoStep of the FMI 2 wrapper, fxbench_fmi2.c).
 *
 * Error per step below 1 in the norm sqrt(mean((e_i / (atol_i + rtol max(|x_i|, |xn_i|)))^2)),
 * step size control h_new = h min(5, max(0.2, 0.9 err^-1/5)); inputs are held over a call of
 * fxb_dp_integrate.  State events: a sign change of an event indicator over an accepted step
 * halves the step until the crossing lies within 1e-10 s.
 *
 * Define FXB_DP_NX (number of states) and optionally FXB_DP_NZ (event indicators, default 0)
 * before including this file; all functions are static.  Needs libm only. */
#ifndef FXBENCH_DOPRI_H
#define FXBENCH_DOPRI_H

#include <math.h>
#include <stdio.h>

#ifndef FXB_DP_NX
#error "define FXB_DP_NX (the number of continuous states) before including fxbench_dopri.h"
#endif
#ifndef FXB_DP_NZ
#define FXB_DP_NZ 0
#endif
#define FXB_DP_AX (FXB_DP_NX > 0 ? FXB_DP_NX : 1)
#define FXB_DP_AZ (FXB_DP_NZ > 0 ? FXB_DP_NZ : 1)
/* most internal steps of one fxb_dp_integrate call (one communication step) */
#define FXB_DP_MAX_STEPS 1000000L

/* f(ctx, t, x, out): the state derivatives (or the event indicators) at (t, x); 0 when ok */
typedef int (*fxb_dp_fn)(void *ctx, double t, const double *x, double *out);

typedef struct {
    double t, h, rtol;        /* time [s], next step size [s] (0: choose), relative tolerance */
    int fsal_ok;              /* k[0] holds the derivative at (t, x) */
    long steps, rejected;     /* counters (accepted + rejected attempts, rejected) */
    double x[FXB_DP_AX], xn[FXB_DP_AX], xs[FXB_DP_AX], k[7][FXB_DP_AX], atol[FXB_DP_AX];
    double z[FXB_DP_AZ], zn[FXB_DP_AZ];
    fxb_dp_fn rhs, indicators; /* indicators may be NULL when FXB_DP_NZ == 0 */
    void *ctx;
    char error[256];          /* why fxb_dp_integrate failed */
} FxbDopri;

/* Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett & Wanner, Table II.5.2) */
static const double FXB_DP_C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double FXB_DP_A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* 5th minus 4th order weights: the error estimate */
static const double FXB_DP_E[7] = {35.0 / 384 - 5179.0 / 57600, 0.0, 500.0 / 1113 - 7571.0 / 16695,
                                   125.0 / 192 - 393.0 / 640, -2187.0 / 6784 + 92097.0 / 339200,
                                   11.0 / 84 - 187.0 / 2100, -1.0 / 40};

/* rtol and atol = rtol * nominal (a non-positive nominal counts as 1); forgets the step size */
static void fxb_dp_tolerances(FxbDopri *d, double rtol, const double *nominal) {
    int i;
    d->rtol = rtol;
    for (i = 0; i < FXB_DP_NX; i++)
        d->atol[i] = rtol * (nominal && nominal[i] > 0 ? nominal[i] : 1.0);
    d->h = 0.0;
    d->fsal_ok = 0;
}

/* one step of size h from (d->t, d->x) into d->xn; returns the error norm, or -1 */
static double fxb_dp_step(FxbDopri *d, double h) {
    int s, j, i;
    double err = 0.0;
    if (!d->fsal_ok) {
        if (d->rhs(d->ctx, d->t, d->x, d->k[0])) return -1.0;
        d->fsal_ok = 1;
    }
    for (s = 1; s < 7; s++) {
        for (i = 0; i < FXB_DP_NX; i++) {
            double acc = d->x[i];
            for (j = 0; j < s; j++) acc += h * FXB_DP_A[s][j] * d->k[j][i];
            d->xs[i] = acc;
        }
        if (d->rhs(d->ctx, d->t + FXB_DP_C[s] * h, d->xs, d->k[s])) return -1.0;
    }
    for (i = 0; i < FXB_DP_NX; i++) {
        double e = 0.0, sc;
        d->xn[i] = d->xs[i];  /* stage 7 is evaluated at the 5th-order solution (FSAL) */
        for (j = 0; j < 7; j++) e += FXB_DP_E[j] * d->k[j][i];
        e *= h;
        sc = d->atol[i] + d->rtol * fmax(fabs(d->x[i]), fabs(d->xn[i]));
        err += (e / sc) * (e / sc);
    }
    return FXB_DP_NX > 0 ? sqrt(err / FXB_DP_NX) : 0.0;
}

static int fxb_dp_crossed(const FxbDopri *d) {
    int i;
    for (i = 0; i < FXB_DP_NZ; i++)
        if ((d->z[i] > 0) != (d->zn[i] > 0)) return 1;
    return 0;
}

/* integrate from d->t to t_end (inputs held); stops early only at a located state event
 * (*event = 1).  Returns 0, or -1 with the reason in d->error. */
static int fxb_dp_integrate(FxbDopri *d, double t_end, int *event) {
    double h, err, fac;
    long steps = 0;
    int i;
    *event = 0;
    h = d->h > 0 ? d->h : fmin(1e-5, t_end - d->t);
    while (d->t < t_end) {
        double rest = t_end - d->t;
        int last = 0;
        if (h >= rest * (1.0 - 1e-12)) { h = rest; last = 1; }
        if (steps++ > FXB_DP_MAX_STEPS) {
            snprintf(d->error, sizeof d->error, "more than %ld internal steps before t = %.17g s (step %.3g s)",
                     FXB_DP_MAX_STEPS, d->t, h);
            return -1;
        }
        d->steps++;
        err = fxb_dp_step(d, h);
        if (err < 0) {
            snprintf(d->error, sizeof d->error, "model evaluation failed at t = %.17g s (step %.3g s)", d->t, h);
            return -1;
        }
        if (!(err <= 1.0)) {  /* reject (also NaN) */
            d->rejected++;
            fac = (err == err) ? fmax(0.2, 0.9 * pow(err, -0.2)) : 0.2;
            h *= fac;
            if (h < 1e-14 * fmax(1.0, fabs(d->t))) {
                snprintf(d->error, sizeof d->error, "step size underflow at t = %.17g s (%.3g s)", d->t, h);
                return -1;
            }
            continue;
        }
        if (FXB_DP_NZ > 0 && d->indicators) {
            if (d->indicators(d->ctx, d->t + h, d->xn, d->zn)) {
                snprintf(d->error, sizeof d->error, "event indicators failed at t = %.17g s", d->t + h);
                return -1;
            }
            if (fxb_dp_crossed(d) && h > 1e-10) { h *= 0.5; continue; }  /* locate the crossing */
            if (fxb_dp_crossed(d)) *event = 1;
            for (i = 0; i < FXB_DP_NZ; i++) d->z[i] = d->zn[i];
        }
        /* accept: the last stage derivative belongs to the new point (FSAL) */
        d->t = last ? t_end : d->t + h;
        for (i = 0; i < FXB_DP_NX; i++) { d->x[i] = d->xn[i]; d->k[0][i] = d->k[6][i]; }
        fac = err > 0 ? fmin(5.0, fmax(0.2, 0.9 * pow(err, -0.2))) : 5.0;
        if (!last) d->h = h * fac; else if (h * fac > d->h) d->h = h * fac;
        h = d->h;
        if (*event) break;
    }
    return 0;
}

#endif /* FXBENCH_DOPRI_H */
