/* fxbench estimator FMUs: what the FMI 3 and FMI 2 front ends share: one estimator instance
 * (parameters, inputs, state), reading and writing its variables by value reference, and the
 * communication step of one sample (fxb_core.c). */
#ifndef FXB_CORE_H
#define FXB_CORE_H

#include <stddef.h>

#include "fxb_estimator.h"

/* what is saved and restored as the FMU state */
typedef struct {
    unsigned int magic;
    double time;
    double in[3];           /* U, i, w */
    double p[FXB_NP];
    int skip;
    int failed;             /* a step failed: only reset or free are accepted */
    FxbState st;
} FxbCore;

#define FXB_MAGIC 0x46584245u  /* "FXBE" */

/* parameters at their start values, initial state */
void fxb_core_reset(FxbCore *c);

/* real variable of value reference vr -> *v; returns 0, or -1 when there is no such real
 * variable.  before_start: during initialisation Fx_hat is the parameter fx0. */
int fxb_get_real(const FxbCore *c, unsigned int vr, int before_start, double *v);

/* set a real variable; returns 0, -1 (no such real variable) or -2 (not settable) */
int fxb_set_real(FxbCore *c, unsigned int vr, double v);

/* the Boolean variable skip_nonfinite: 0, or -1 when vr is not a Boolean variable */
int fxb_get_bool(const FxbCore *c, unsigned int vr, int *v);
int fxb_set_bool(FxbCore *c, unsigned int vr, int v);

/* One communication step from t of size h = one sample; on failure returns -1 with the
 * reason in msg. */
int fxb_do_step(FxbCore *c, double t, double h, char *msg, size_t n);

/* FMU states: copies of the core.  fxb_state_get fills reuse (or a new copy when NULL) and
 * returns it (NULL when out of memory); fxb_state_set returns -1 for a pointer that is not a
 * state of this FMU; fxb_state_deserialize returns NULL for bytes that are not one. */
void *fxb_state_get(const FxbCore *c, void *reuse);
int fxb_state_set(FxbCore *c, const void *state);
void fxb_state_free(void *state);
size_t fxb_state_size(void);
int fxb_state_serialize(const void *state, unsigned char *buf, size_t size);
void *fxb_state_deserialize(const unsigned char *buf, size_t size);

#endif
