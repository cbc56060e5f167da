/* fxbench estimator FMUs: the instance core shared by the FMI 3 and FMI 2 front ends. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fxb_core.h"

static const double fxb_p_start[FXB_NP] = FXB_P_START;

void fxb_core_reset(FxbCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = FXB_MAGIC;
    memcpy(c->p, fxb_p_start, sizeof c->p);
    c->skip = FXB_SKIP_START;
    fxb_kernel_reset(&c->st, c->p);
}

int fxb_get_real(const FxbCore *c, unsigned int vr, int before_start, double *v) {
    if (vr == FXB_VR_TIME) *v = c->time;
    else if (vr >= FXB_VR_U && vr <= FXB_VR_W) *v = c->in[vr - FXB_VR_U];
    else if (vr == FXB_VR_FX) *v = before_start ? c->p[FXB_P_FX0] : c->st.fx;
    else if (vr == FXB_VR_TS) *v = FXB_TS;
    else if (vr >= FXB_VR_PAR && vr < FXB_VR_STATE) *v = c->p[vr - FXB_VR_PAR];
    else if (vr >= FXB_VR_STATE && vr < FXB_VR_END) *v = c->st.s[vr - FXB_VR_STATE];
    else return -1;
    return 0;
}

int fxb_set_real(FxbCore *c, unsigned int vr, double v) {
    if (vr >= FXB_VR_U && vr <= FXB_VR_W) c->in[vr - FXB_VR_U] = v;
    else if (vr >= FXB_VR_PAR && vr < FXB_VR_STATE) c->p[vr - FXB_VR_PAR] = v;
    else if (vr < FXB_VR_END && vr != FXB_VR_SKIP) return -2;
    else return -1;
    return 0;
}

int fxb_do_step(FxbCore *c, double t, double h, char *msg, size_t n) {
    double fx;
    int rc;
    if (c->failed) {
        snprintf(msg, n, "an earlier step failed; reset or free the instance");
        return -1;
    }
    if (!(fabs(h - FXB_TS) <= 1e-9 * FXB_TS)) {
        snprintf(msg, n, "communication step %.17g s differs from the estimator's sample time "
                 "%.17g s (the model is discrete for that sample time)", h, FXB_TS);
        return -1;
    }
    rc = fxb_kernel_step(&c->st, c->p, c->skip, c->in[0], c->in[1], c->in[2], &fx);
    if (rc == FXB_NONFINITE)
        snprintf(msg, n, "non-finite input sample at t = %.9g s: U = %g V, i = %g A, w = %g "
                 "rad/s (set skip_nonfinite = true to skip such samples)", t, c->in[0],
                 c->in[1], c->in[2]);
    else if (rc != 0)
        snprintf(msg, n, "the estimator diverged at t = %.9g s: its state overflowed (Inf/NaN) "
                 "although the inputs were finite (U = %g V, i = %g A, w = %g rad/s); the state "
                 "before this sample is kept", t, c->in[0], c->in[1], c->in[2]);
    if (rc != 0) {
        c->failed = 1;
        return -1;
    }
    c->time = t + h;
    return 0;
}


int fxb_get_bool(const FxbCore *c, unsigned int vr, int *v) {
    if (vr != FXB_VR_SKIP) return -1;
    *v = c->skip;
    return 0;
}

int fxb_set_bool(FxbCore *c, unsigned int vr, int v) {
    if (vr != FXB_VR_SKIP) return -1;
    c->skip = v ? 1 : 0;
    return 0;
}

void *fxb_state_get(const FxbCore *c, void *reuse) {
    FxbCore *copy = reuse ? (FxbCore *)reuse : (FxbCore *)malloc(sizeof *copy);
    if (copy) *copy = *c;
    return copy;
}

int fxb_state_set(FxbCore *c, const void *state) {
    const FxbCore *saved = (const FxbCore *)state;
    if (!saved || saved->magic != FXB_MAGIC) return -1;
    *c = *saved;
    return 0;
}

void fxb_state_free(void *state) { free(state); }

size_t fxb_state_size(void) { return sizeof(FxbCore); }

int fxb_state_serialize(const void *state, unsigned char *buf, size_t size) {
    if (!state || !buf || size < sizeof(FxbCore)) return -1;
    memcpy(buf, state, sizeof(FxbCore));
    return 0;
}

void *fxb_state_deserialize(const unsigned char *buf, size_t size) {
    FxbCore *copy;
    if (!buf || size != sizeof(FxbCore)) return NULL;
    copy = (FxbCore *)malloc(sizeof *copy);
    if (!copy) return NULL;
    memcpy(copy, buf, sizeof *copy);
    if (copy->magic != FXB_MAGIC) {
        free(copy);
        return NULL;
    }
    return copy;
}
