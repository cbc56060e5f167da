/* fxbench estimator FMUs: what the FMI 3 and FMI 2 front ends (fxb_fmi3.c, fxb_fmi2.c) share
 * above the instance core (fxb_core.h): the instance (name, logging, mode, core), its creation,
 * error messages, the state checks of initialisation, the Real/Float64 and Boolean accessors
 * by value reference, FMU states and the communication step.  The front end maps the return
 * values (0: ok, -1: error, the message logged) to its status type.
 *
 * Define before including this file (all functions are static):
 *   FXB_FRONT_FIELDS  the members the front end's logger needs (its callbacks, environment)
 *   FXB_EMIT(w, msg)  pass the error message msg (a string, not a format) to w's logger
 *   FXB_VR            the value reference type
 *   FXB_BOOL, FXB_TRUE, FXB_FALSE   the Boolean type and its values
 * Needs only libc. */
#ifndef FXB_FRONT_H
#define FXB_FRONT_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fxb_core.h"

#if !defined(FXB_EMIT) || !defined(FXB_VR) || !defined(FXB_BOOL) || !defined(FXB_TRUE)
#error "define FXB_FRONT_FIELDS, FXB_EMIT, FXB_VR, FXB_BOOL, FXB_TRUE, FXB_FALSE before fxb_front.h"
#endif

typedef enum { FXB_INSTANTIATED, FXB_INIT, FXB_STEP, FXB_TERMINATED } FxbMode;

typedef struct {
    char *name;
    FXB_FRONT_FIELDS
    int logging;
    FxbMode mode;
    FxbCore core;
} FxbInstance;

/* an error message (errors are logged whether logging is on or not) */
static void fxb_error(FxbInstance *w, const char *fmt, ...) {
    char msg[1024];
    va_list ap;
    if (!w) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    FXB_EMIT(w, msg);
}

/* a new instance named name (NULL: ""), its core at the start values; NULL when out of
 * memory.  The front end fills its FXB_FRONT_FIELDS. */
static FxbInstance *fxb_new(const char *name, int logging) {
    FxbInstance *w;
    if (!name) name = "";
    w = (FxbInstance *)calloc(1, sizeof *w);
    if (!w) return NULL;
    w->name = (char *)malloc(strlen(name) + 1);
    if (!w->name) {
        free(w);
        return NULL;
    }
    strcpy(w->name, name);
    w->logging = logging ? 1 : 0;
    w->mode = FXB_INSTANTIATED;
    fxb_core_reset(&w->core);
    return w;
}

static void fxb_free(FxbInstance *w) {
    if (!w) return;
    free(w->name);
    free(w);
}

/* -1 with "<fn>: wrong state" unless w is in mode m */
static int fxb_in_mode(FxbInstance *w, FxbMode m, const char *fn) {
    if (w->mode == m) return 0;
    fxb_error(w, "%s: wrong state", fn);
    return -1;
}

/* the end of initialisation: the estimator starts from the parameters as set */
static int fxb_exit_init(FxbInstance *w, const char *fn) {
    if (fxb_in_mode(w, FXB_INIT, fn) != 0) return -1;
    fxb_kernel_reset(&w->core.st, w->core.p);
    w->mode = FXB_STEP;
    return 0;
}

static void fxb_reset(FxbInstance *w) {
    fxb_core_reset(&w->core);
    w->mode = FXB_INSTANTIATED;
}

/* real variables; fn and type name the function and the type in messages */
static int fxb_get_reals(FxbInstance *w, const FXB_VR vr[], size_t n, double v[],
                         const char *fn, const char *type) {
    size_t k;
    for (k = 0; k < n; k++)
        if (fxb_get_real(&w->core, vr[k], w->mode < FXB_STEP, &v[k]) != 0) {
            fxb_error(w, "%s: no %s variable with value reference %u", fn, type,
                      (unsigned)vr[k]);
            return -1;
        }
    return 0;
}

static int fxb_set_reals(FxbInstance *w, const FXB_VR vr[], size_t n, const double v[],
                         const char *fn, const char *type) {
    size_t k;
    for (k = 0; k < n; k++) {
        int rc = fxb_set_real(&w->core, vr[k], v[k]);
        if (rc != 0) {
            if (rc == -1)
                fxb_error(w, "%s: no %s variable with value reference %u", fn, type,
                          (unsigned)vr[k]);
            else
                fxb_error(w, "%s: variable with value reference %u cannot be set", fn,
                          (unsigned)vr[k]);
            return -1;
        }
    }
    return 0;
}

static int fxb_get_bools(FxbInstance *w, const FXB_VR vr[], size_t n, FXB_BOOL v[],
                         const char *fn) {
    size_t k;
    int b;
    for (k = 0; k < n; k++) {
        if (fxb_get_bool(&w->core, vr[k], &b) != 0) {
            fxb_error(w, "%s: no Boolean variable with value reference %u", fn,
                      (unsigned)vr[k]);
            return -1;
        }
        v[k] = b ? FXB_TRUE : FXB_FALSE;
    }
    return 0;
}

static int fxb_set_bools(FxbInstance *w, const FXB_VR vr[], size_t n, const FXB_BOOL v[],
                         const char *fn) {
    size_t k;
    for (k = 0; k < n; k++)
        if (fxb_set_bool(&w->core, vr[k], v[k] ? 1 : 0) != 0) {
            fxb_error(w, "%s: no Boolean variable with value reference %u", fn,
                      (unsigned)vr[k]);
            return -1;
        }
    return 0;
}

/* FMU states (FMI 2 fmi2FMUstate and FMI 3 fmi3FMUState are both void *) */
static int fxb_get_state(FxbInstance *w, void **state) {
    void *copy;
    if (!state) return -1;
    copy = fxb_state_get(&w->core, *state);
    if (!copy) return -1;
    *state = copy;
    return 0;
}

static void fxb_free_state(void **state) {
    if (state && *state) {
        fxb_state_free(*state);
        *state = NULL;
    }
}

static int fxb_deserialize(FxbInstance *w, const unsigned char *bytes, size_t size,
                           void **state) {
    void *copy;
    if (!state) return -1;
    copy = fxb_state_deserialize(bytes, size);
    if (!copy) {
        fxb_error(w, "not a serialized state of this FMU");
        return -1;
    }
    *state = copy;
    return 0;
}

/* one communication step (one sample); not_ready: the message outside step mode */
static int fxb_step(FxbInstance *w, double t, double h, const char *fn, const char *not_ready) {
    char msg[512];
    if (w->mode != FXB_STEP) {
        fxb_error(w, "%s: %s", fn, not_ready);
        return -1;
    }
    if (fxb_do_step(&w->core, t, h, msg, sizeof msg) != 0) {
        fxb_error(w, "%s: %s", fn, msg);
        return -1;
    }
    return 0;
}

#endif
