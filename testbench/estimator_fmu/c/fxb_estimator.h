/* fxbench estimator FMUs: the interface between an FMI front end (fxb_fmi3.c, fxb_fmi2.c) and
 * the estimator recursion (fxb_pio.c or fxb_kalman.c).
 *
 * fxb_config.h is written for each FMU by testbench/estimator_fmu/build.py: the kernel, the
 * sample time, the number of parameters and state entries, the offset of every named parameter
 * and state block in the arrays below (FXB_P_*, FXB_S_*), the start values and the
 * instantiation token.  It holds defines only. */
#ifndef FXB_ESTIMATOR_H
#define FXB_ESTIMATOR_H

#include "fxb_config.h"

/* value references, shared by the FMI 3 and FMI 2 model descriptions */
#define FXB_VR_TIME 0                           /* independent variable [s] */
#define FXB_VR_U 1                              /* input: measured voltage [V] */
#define FXB_VR_I 2                              /* input: measured current [A] */
#define FXB_VR_W 3                              /* input: measured wheel speed [rad/s] */
#define FXB_VR_FX 4                             /* output: force estimate Fx_hat [N] */
#define FXB_VR_TS 5                             /* constant: sample time [s] */
#define FXB_VR_SKIP 6                           /* Boolean parameter skip_nonfinite */
#define FXB_VR_PAR 7                            /* first real parameter */
#define FXB_VR_STATE (FXB_VR_PAR + FXB_NP)      /* first state entry (local) */
#define FXB_VR_END (FXB_VR_STATE + FXB_NS)      /* one past the last value reference */

#define FXB_NONFINITE (-1)
#define FXB_DIVERGED (-2)

/* state of one estimator instance */
typedef struct {
    double s[FXB_NS];   /* state entries, layout FXB_S_* */
    double fx;          /* last force estimate [N] */
    int started;        /* a finite sample has initialised the state */
    unsigned long n;    /* samples processed */
    unsigned long skipped;  /* non-finite samples skipped */
} FxbState;

/* Initial state from the parameters p (layout FXB_P_*). */
void fxb_kernel_reset(FxbState *st, const double *p);

/* One sample: measured voltage u [V], current i [A], wheel speed w [rad/s] -> *fx [N].
 * Returns 0; FXB_NONFINITE for a NaN/Inf sample when skip is 0; FXB_DIVERGED when the state
 * would overflow (Inf/NaN) from finite inputs.  On an error the state is left as it was. */
int fxb_kernel_step(FxbState *st, const double *p, int skip, double u, double i, double w,
                    double *fx);

#endif
