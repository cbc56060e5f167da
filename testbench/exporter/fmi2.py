"""FMI 2.0 (Model Exchange + Co-Simulation) from one of our casadi-exported FMI 3.0 ME FMUs.

The FMI 3.0 FMU carries its C sources: the casadi-generated model code ``<id>.c`` and the
(exporter-patched) FMI 3 wrapper ``<id>_wrap.c``.  :data:`WRAPPER_C`, written for fxbench,
compiles that wrapper in the same translation unit with its functions renamed
(``FMI3_FUNCTION_PREFIX``, hidden) and implements the FMI 2.0 API on top of it:

* Model Exchange maps one to one onto the FMI 3 functions (states, derivatives, event
  indicators, event iteration, directional derivatives);
* Co-Simulation ``fmi2DoStep`` integrates the model over the communication step with the
  inputs held, by an embedded **Dormand-Prince 5(4)** Runge-Kutta method with adaptive steps
  (error per step below ``rtol`` = the experiment tolerance, default 1e-6, absolute tolerance
  ``rtol * nominal``).  The stiff tire (eigenvalues near -1e4 1/s below 0.5 m/s) only limits
  the step to the stability bound of about 3.3 / |lambda| (0.3 ms, three steps per 1 ms
  sample); the error control keeps the solution accurate at any speed, and in C a step costs
  six model evaluations, so the stiffness costs microseconds, not accuracy.  State events are
  located by halving the step until the crossing lies within 1e-10 s; time events are hit
  exactly.

The binary links only libc and libm.  The FMU carries all its sources, so
``python -m fmpy compile`` rebuilds it.

API: :func:`fmi3_to_fmi2` (zipped FMU in, zipped FMU out), :func:`wrap_fmi3_tree`
(unzipped trees, used by :func:`testbench.exporter.export_model`) and :func:`ensure_fmi2`
(``fmu/fmi2/<name>.fmu``, rebuilt when its FMI 3 original changed: the fast lockstep path,
``Plant.from_fmu(ensure_fmi2(name), interface="cs")``).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

__all__ = ["fmi3_to_fmi2", "wrap_fmi3_tree", "ensure_fmi2", "Fmi2WrapError", "WRAPPER_FILE"]

WRAPPER_FILE = "fxbench_fmi2.c"
"""Name of the FMI 2 wrapper source inside the FMU's ``sources/``."""

PLATFORM = "linux64"  # FMI 2.0 platform folder of the binary built here


class Fmi2WrapError(RuntimeError):
    """The FMI 3 FMU cannot be turned into an FMI 2 FMU (input not as expected, compile error)."""


WRAPPER_C = r"""/* FMI 2.0 Model Exchange + Co-Simulation wrapper around a casadi-generated FMI 3.0 model
 * (fxbench, testbench/exporter/fmi2.py).  The FMI 3 wrapper is compiled into this translation
 * unit with its functions renamed fxb3_fmi3... and hidden; the FMI 2 API is implemented on
 * top of it.  Co-simulation: Dormand-Prince 5(4) with adaptive steps, inputs held over the
 * communication step, state events located by step halving, time events hit exactly.
 * Needs only libc and libm. */
#define FMI3_FUNCTION_PREFIX fxb3_
#include "@WRAP@"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

#define FXB_NX @NX@
#define FXB_NZ @NZ@
#define FXB_GUID "@GUID@"
#define FXB_TOKEN "@TOKEN@"
#define FXB_AX (FXB_NX > 0 ? FXB_NX : 1)
#define FXB_AZ (FXB_NZ > 0 ? FXB_NZ : 1)
#define FXB_MAX_STEPS 1000000L

typedef struct {
    fmi3Instance in;
    int cs;
    const fmi2CallbackFunctions *cb;
    char name[256];
    char resources[4096];
    fmi2Boolean tol_defined, stop_defined;
    fmi2Real tol, t_start, t_stop;
    double t, h, rtol;
    int fsal_ok;
    int next_defined;
    double next_time;
    long steps, rejected;
    double x[FXB_AX], xn[FXB_AX], xs[FXB_AX], k[7][FXB_AX], atol[FXB_AX];
    double z[FXB_AZ], zn[FXB_AZ];
} Fxb;

static void fxb_log(Fxb *w, fmi2Status s, const char *fmt, double a, double b) {
    char msg[512];
    if (!w || !w->cb || !w->cb->logger) return;
    snprintf(msg, sizeof msg, fmt, a, b);
    w->cb->logger(w->cb->componentEnvironment, w->name, s, s > fmi2Warning ? "logStatusError" : "logAll", "%s", msg);
}

static void fxb_log3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Fxb *w = (Fxb *)env;
    if (w && w->cb && w->cb->logger)
        w->cb->logger(w->cb->componentEnvironment, w->name, (fmi2Status)status, category ? category : "", "%s", message ? message : "");
}

#define S(x) ((fmi2Status)(x))
#define W ((Fxb *)c)
#define CHECK3(call, what) do { fmi3Status st_ = (call); if (st_ > fmi3Warning) { fxb_log(w, fmi2Error, what " failed at t = %.17g s%.0f", w->t, 0.0); return fmi2Error; } } while (0)

/* file URI -> path with trailing slash (FMI 3 resourcePath) */
static void fxb_uri_to_path(const char *uri, char *out, size_t n) {
    size_t j = 0;
    const char *p = uri ? uri : "";
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    }
    while (*p && j + 2 < n) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[j++] = (char)strtol(hex, NULL, 16);
            p += 3;
        } else {
            out[j++] = *p++;
        }
    }
    if (j == 0 || out[j - 1] != '/') out[j++] = '/';
    out[j] = 0;
}

/* ---------------------------------------------------------------- common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    return S(fxb3_fmi3SetDebugLogging(W->in, on ? fmi3True : fmi3False, n, (const fmi3String *)cat));
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Fxb *w;
    if (!guid || strcmp(guid, FXB_GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                                         "fmi2Instantiate: GUID %s does not match %s", guid ? guid : "(null)", FXB_GUID);
        return NULL;
    }
    w = (Fxb *)calloc(1, sizeof(Fxb));
    if (!w) return NULL;
    w->cb = cb;
    strncpy(w->name, name ? name : "", sizeof w->name - 1);
    w->cs = (type == fmi2CoSimulation);
    w->rtol = 1e-6;
    fxb_uri_to_path(resources, w->resources, sizeof w->resources);
    w->in = fxb3_fmi3InstantiateModelExchange(name, FXB_TOKEN, w->resources, visible ? fmi3True : fmi3False,
                                             logging ? fmi3True : fmi3False, (fmi3InstanceEnvironment)w, fxb_log3);
    if (!w->in) { free(w); return NULL; }
    return w;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    fxb3_fmi3FreeInstance(W->in);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    Fxb *w = W;
    w->tol_defined = td; w->tol = tol; w->t_start = t0; w->stop_defined = sd; w->t_stop = t1;
    w->t = t0;
    if (td && tol > 0) w->rtol = tol;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Fxb *w = W;
    return S(fxb3_fmi3EnterInitializationMode(w->in, w->tol_defined ? fmi3True : fmi3False, w->tol,
                                              w->t_start, w->stop_defined ? fmi3True : fmi3False, w->t_stop));
}

/* event mode -> discrete states settled -> continuous-time mode (used by co-simulation) */
static fmi2Status fxb_event_iteration(Fxb *w, int enter) {
    fmi3Boolean need, term, nom, val, def;
    fmi3Float64 next = 0.0;
    int i;
    if (enter) CHECK3(fxb3_fmi3EnterEventMode(w->in), "fmi3EnterEventMode");
    w->next_defined = 0;
    for (i = 0; i < 1000; i++) {
        need = term = nom = val = def = fmi3False;
        CHECK3(fxb3_fmi3UpdateDiscreteStates(w->in, &need, &term, &nom, &val, &def, &next), "fmi3UpdateDiscreteStates");
        if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s%.0f", w->t, 0.0); return fmi2Error; }
        if (def) { w->next_defined = 1; w->next_time = next; }
        if (!need) break;
    }
    if (i == 1000) { fxb_log(w, fmi2Error, "event iteration did not converge at t = %.17g s%.0f", w->t, 0.0); return fmi2Error; }
    CHECK3(fxb3_fmi3EnterContinuousTimeMode(w->in), "fmi3EnterContinuousTimeMode");
    if (FXB_NX > 0) CHECK3(fxb3_fmi3GetContinuousStates(w->in, w->x, FXB_NX), "fmi3GetContinuousStates");
    if (FXB_NZ > 0) CHECK3(fxb3_fmi3GetEventIndicators(w->in, w->z, FXB_NZ), "fmi3GetEventIndicators");
    w->fsal_ok = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Fxb *w = W;
    int i;
    CHECK3(fxb3_fmi3ExitInitializationMode(w->in), "fmi3ExitInitializationMode");
    if (!w->cs) return fmi2OK;  /* Model Exchange: the host runs the event iteration */
    if (FXB_NX > 0) {
        CHECK3(fxb3_fmi3GetNominalsOfContinuousStates(w->in, w->atol, FXB_NX), "fmi3GetNominalsOfContinuousStates");
        for (i = 0; i < FXB_NX; i++) w->atol[i] = w->rtol * (w->atol[i] > 0 ? w->atol[i] : 1.0);
    }
    w->t = w->t_start;
    w->h = 0.0;
    return fxb_event_iteration(w, 0);
}

fmi2Status fmi2Terminate(fmi2Component c) { return S(fxb3_fmi3Terminate(W->in)); }
fmi2Status fmi2Reset(fmi2Component c) {
    Fxb *w = W;
    w->t = w->t_start; w->h = 0.0; w->fsal_ok = 0; w->next_defined = 0;
    return S(fxb3_fmi3Reset(w->in));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    return S(fxb3_fmi3GetFloat64(W->in, vr, n, v, n));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    W->fsal_ok = 0;
    return S(fxb3_fmi3SetFloat64(W->in, vr, n, v, n));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    return S(fxb3_fmi3GetInt32(W->in, vr, n, v, n));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    return S(fxb3_fmi3SetInt32(W->in, vr, n, v, n));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        fmi3Boolean b = fmi3False;
        fmi3Status st = fxb3_fmi3GetBoolean(W->in, &vr[i], 1, &b, 1);
        if (st > fmi3Warning) return S(st);
        v[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        fmi3Boolean b = v[i] ? fmi3True : fmi3False;
        fmi3Status st = fxb3_fmi3SetBoolean(W->in, &vr[i], 1, &b, 1);
        if (st > fmi3Warning) return S(st);
    }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    return S(fxb3_fmi3GetString(W->in, vr, n, (fmi3String *)v, n));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    return S(fxb3_fmi3SetString(W->in, vr, n, (const fmi3String *)v, n));
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    return S(fxb3_fmi3GetDirectionalDerivative(W->in, vu, nu, vk, nk, dk, nk, du, nu));
}

/* ---------------------------------------------------------------- Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return S(fxb3_fmi3EnterEventMode(W->in)); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    fmi3Boolean need = fmi3False, term = fmi3False, nom = fmi3False, val = fmi3False, def = fmi3False;
    fmi3Float64 next = 0.0;
    fmi3Status st = fxb3_fmi3UpdateDiscreteStates(W->in, &need, &term, &nom, &val, &def, &next);
    e->newDiscreteStatesNeeded = need ? fmi2True : fmi2False;
    e->terminateSimulation = term ? fmi2True : fmi2False;
    e->nominalsOfContinuousStatesChanged = nom ? fmi2True : fmi2False;
    e->valuesOfContinuousStatesChanged = val ? fmi2True : fmi2False;
    e->nextEventTimeDefined = def ? fmi2True : fmi2False;
    e->nextEventTime = next;
    return S(st);
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return S(fxb3_fmi3EnterContinuousTimeMode(W->in)); }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean ns, fmi2Boolean *enter, fmi2Boolean *term) {
    fmi3Boolean e3 = fmi3False, t3 = fmi3False;
    fmi3Status st = fxb3_fmi3CompletedIntegratorStep(W->in, ns ? fmi3True : fmi3False, &e3, &t3);
    *enter = e3 ? fmi2True : fmi2False;
    *term = t3 ? fmi2True : fmi2False;
    return S(st);
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { W->t = t; return S(fxb3_fmi3SetTime(W->in, t)); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return S(fxb3_fmi3SetContinuousStates(W->in, x, nx));
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    return S(fxb3_fmi3GetContinuousStateDerivatives(W->in, dx, nx));
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if (nz == 0) return fmi2OK;  /* casadi's wrapper reports an error for an empty request */
    return S(fxb3_fmi3GetEventIndicators(W->in, z, nz));
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return S(fxb3_fmi3GetContinuousStates(W->in, x, nx));
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return S(fxb3_fmi3GetNominalsOfContinuousStates(W->in, x, nx));
}

/* ---------------------------------------------------------------- Co-Simulation */
/* Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett & Wanner, Table II.5.2) */
static const double DP_C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double DP_A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* 5th minus 4th order weights: the error estimate */
static const double DP_E[7] = {35.0 / 384 - 5179.0 / 57600, 0.0, 500.0 / 1113 - 7571.0 / 16695,
                               125.0 / 192 - 393.0 / 640, -2187.0 / 6784 + 92097.0 / 339200,
                               11.0 / 84 - 187.0 / 2100, -1.0 / 40};

static int fxb_f(Fxb *w, double t, const double *x, double *dx) {
    if (fxb3_fmi3SetTime(w->in, t) > fmi3Warning) return 1;
    if (fxb3_fmi3SetContinuousStates(w->in, x, FXB_NX) > fmi3Warning) return 1;
    if (fxb3_fmi3GetContinuousStateDerivatives(w->in, dx, FXB_NX) > fmi3Warning) return 1;
    return 0;
}

/* one Dormand-Prince step of size h from (w->t, w->x) into w->xn; returns the error norm, or -1 */
static double fxb_dp_step(Fxb *w, double h) {
    int s, j, i;
    double err = 0.0;
    if (!w->fsal_ok) {
        if (fxb_f(w, w->t, w->x, w->k[0])) return -1.0;
        w->fsal_ok = 1;
    }
    for (s = 1; s < 7; s++) {
        for (i = 0; i < FXB_NX; i++) {
            double acc = w->x[i];
            for (j = 0; j < s; j++) acc += h * DP_A[s][j] * w->k[j][i];
            w->xs[i] = acc;
        }
        if (fxb_f(w, w->t + DP_C[s] * h, w->xs, w->k[s])) return -1.0;
    }
    for (i = 0; i < FXB_NX; i++) {
        double e = 0.0, sc;
        w->xn[i] = w->xs[i];  /* stage 7 is evaluated at the 5th-order solution (FSAL) */
        for (j = 0; j < 7; j++) e += DP_E[j] * w->k[j][i];
        e *= h;
        sc = w->atol[i] + w->rtol * fmax(fabs(w->x[i]), fabs(w->xn[i]));
        err += (e / sc) * (e / sc);
    }
    return FXB_NX > 0 ? sqrt(err / FXB_NX) : 0.0;
}

static int fxb_crossed(Fxb *w) {
    int i;
    for (i = 0; i < FXB_NZ; i++)
        if ((w->z[i] > 0) != (w->zn[i] > 0)) return 1;
    return 0;
}

/* integrate from w->t to t_end (inputs held); stops early only at a located state event */
static fmi2Status fxb_integrate(Fxb *w, double t_end, int *event) {
    double h, err, fac;
    int i;
    *event = 0;
    h = w->h > 0 ? w->h : fmin(1e-5, t_end - w->t);
    while (w->t < t_end) {
        double rest = t_end - w->t;
        int last = 0;
        if (h >= rest * (1.0 - 1e-12)) { h = rest; last = 1; }
        if (w->steps++ > FXB_MAX_STEPS) { fxb_log(w, fmi2Error, "fmi2DoStep: more than 1e6 steps before t = %.17g s (step %.3g s)", w->t, h); return fmi2Error; }
        err = fxb_dp_step(w, h);
        if (err < 0) { fxb_log(w, fmi2Error, "fmi2DoStep: model evaluation failed at t = %.17g s (step %.3g s)", w->t, h); return fmi2Error; }
        if (!(err <= 1.0)) {  /* reject (also NaN) */
            w->rejected++;
            fac = (err == err) ? fmax(0.2, 0.9 * pow(err, -0.2)) : 0.2;
            h *= fac;
            if (h < 1e-14 * fmax(1.0, fabs(w->t))) { fxb_log(w, fmi2Error, "fmi2DoStep: step size underflow at t = %.17g s (%.3g s)", w->t, h); return fmi2Error; }
            continue;
        }
        if (FXB_NZ > 0) {
            if (fxb3_fmi3SetTime(w->in, w->t + h) > fmi3Warning || fxb3_fmi3SetContinuousStates(w->in, w->xn, FXB_NX) > fmi3Warning
                || fxb3_fmi3GetEventIndicators(w->in, w->zn, FXB_NZ) > fmi3Warning) {
                fxb_log(w, fmi2Error, "fmi2DoStep: event indicators failed at t = %.17g s%.0f", w->t + h, 0.0); return fmi2Error;
            }
            if (fxb_crossed(w) && h > 1e-10) { h *= 0.5; continue; }  /* locate the crossing */
            if (fxb_crossed(w)) *event = 1;
            for (i = 0; i < FXB_NZ; i++) w->z[i] = w->zn[i];
        }
        /* accept: the last stage derivative belongs to the new point (FSAL) */
        w->t = last ? t_end : w->t + h;
        for (i = 0; i < FXB_NX; i++) { w->x[i] = w->xn[i]; w->k[0][i] = w->k[6][i]; }
        fac = err > 0 ? fmin(5.0, fmax(0.2, 0.9 * pow(err, -0.2))) : 5.0;
        if (!last) w->h = h * fac; else if (h * fac > w->h) w->h = h * fac;
        h = w->h;
        if (*event) break;
    }
    if (fxb3_fmi3SetTime(w->in, w->t) > fmi3Warning) return fmi2Error;
    if (FXB_NX > 0 && fxb3_fmi3SetContinuousStates(w->in, w->x, FXB_NX) > fmi3Warning) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean ns) {
    Fxb *w = W;
    double t_end = t + h;
    if (!w->cs) { fxb_log(w, fmi2Error, "fmi2DoStep: instance was created for Model Exchange%.0f%.0f", 0.0, 0.0); return fmi2Error; }
    if (!(h > 0)) { fxb_log(w, fmi2Error, "fmi2DoStep: step size must be positive, got %.17g s%.0f", h, 0.0); return fmi2Error; }
    if (fabs(t - w->t) > 1e-9 * fmax(1.0, fabs(t))) {
        fxb_log(w, fmi2Error, "fmi2DoStep: communication point %.17g s differs from the FMU time %.17g s", t, w->t);
        return fmi2Error;
    }
    w->t = t;
    w->fsal_ok = 0;  /* inputs may have changed since the last step */
    while (w->t < t_end) {
        int event = 0, time_event;
        double target = t_end;
        fmi2Status st;
        time_event = w->next_defined && w->next_time > w->t && w->next_time <= t_end;
        if (time_event) target = w->next_time;
        st = fxb_integrate(w, target, &event);
        if (st != fmi2OK) return st;
        if (FXB_NX > 0) {
            fmi3Boolean enter = fmi3False, term = fmi3False;
            CHECK3(fxb3_fmi3CompletedIntegratorStep(w->in, fmi3True, &enter, &term), "fmi3CompletedIntegratorStep");
            if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s%.0f", w->t, 0.0); return fmi2Error; }
            if (enter) event = 1;
        }
        if (event || (time_event && w->t >= target)) {
            st = fxb_event_iteration(w, 1);
            if (st != fmi2OK) return st;
        }
    }
    w->t = t_end;
    return fmi2OK;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    if (k == fmi2DoStepStatus) { *v = fmi2OK; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k == fmi2LastSuccessfulTime) { *v = W->t; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
"""

_FMI3_VAR_TAGS = {
    "Float64": "Real", "Float32": "Real", "Int32": "Integer", "Int64": "Integer",
    "Int16": "Integer", "Int8": "Integer", "UInt32": "Integer", "UInt16": "Integer",
    "UInt8": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
    "Enumeration": "Enumeration",
}
_REAL_ATTRS = ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity", "min",
               "max", "nominal", "unbounded", "start", "reinit")
_INT_ATTRS = ("declaredType", "quantity", "min", "max", "start")


def _fail(path: Path, msg: str) -> Fmi2WrapError:
    return Fmi2WrapError(f"{path}: {msg}")


def _convert_description(md3: Path, model_id: str, sources: list[str]) -> tuple[bytes, int, int, str]:
    """FMI 3 modelDescription.xml -> FMI 2 text; returns (xml, nx, nz, token)."""
    try:
        root = ET.parse(md3).getroot()
    except ET.ParseError as exc:
        raise _fail(md3, f"cannot parse: {exc}") from None
    if root.get("fmiVersion") != "3.0" or root.find("ModelExchange") is None:
        raise _fail(md3, "expected an FMI 3.0 Model Exchange model description")
    token = root.get("instantiationToken") or ""
    me3 = root.find("ModelExchange")

    out = ET.Element("fmiModelDescription")
    out.set("fmiVersion", "2.0")
    for key in ("modelName", "description", "author", "version", "copyright", "license",
                "generationTool", "generationDateAndTime", "variableNamingConvention"):
        if root.get(key) is not None:
            out.set(key, root.get(key))
    out.set("guid", token)
    tool = root.get("generationTool")
    out.set("generationTool", (tool + " + " if tool else "") + "fxbench FMI 2.0 wrapper")
    structure = root.find("ModelStructure")
    n_z = len(structure.findall("EventIndicator")) if structure is not None else 0
    out.set("numberOfEventIndicators", str(n_z))

    def iface(tag: str, extra: dict[str, str]) -> None:
        el = ET.SubElement(out, tag, modelIdentifier=model_id, **extra)
        if me3.get("providesDirectionalDerivatives") == "true":
            el.set("providesDirectionalDerivative", "true")
        files = ET.SubElement(el, "SourceFiles")
        for s in sources:
            ET.SubElement(files, "File", name=s)

    iface("ModelExchange", {"completedIntegratorStepNotNeeded": "true"})
    iface("CoSimulation", {"canHandleVariableCommunicationStepSize": "true"})

    units = root.find("UnitDefinitions")
    if units is not None:
        out.append(units)
    types3 = root.find("TypeDefinitions")
    if types3 is not None:
        types2 = ET.SubElement(out, "TypeDefinitions")
        for t in types3:
            base = _FMI3_VAR_TAGS.get(t.tag.replace("Type", ""))
            if base is None:
                raise _fail(md3, f"type definition <{t.tag}> has no FMI 2.0 equivalent")
            st = ET.SubElement(types2, "SimpleType", name=t.get("name"))
            if t.get("description"):
                st.set("description", t.get("description"))
            inner = ET.SubElement(st, base)
            for k, v in t.attrib.items():
                if k not in ("name", "description"):
                    inner.set(k, v)
    cats = root.find("LogCategories")
    if cats is not None:
        out.append(cats)
    de = root.find("DefaultExperiment")
    if de is not None:
        out.append(de)

    # variables: FMI 2 refers to them by 1-based index, FMI 3 by value reference
    vars3 = [v for v in root.find("ModelVariables") if v.get("causality") != "independent"]
    index_of_vr: dict[tuple[str, str], int] = {}
    plain_index: dict[str, int] = {}
    mv = ET.SubElement(out, "ModelVariables")
    n_x = 0
    for i, v in enumerate(vars3, start=1):
        base = _FMI3_VAR_TAGS.get(v.tag)
        if base is None:
            raise _fail(md3, f"variable {v.get('name')!r} of type {v.tag} has no FMI 2.0 equivalent")
        if v.find("Dimension") is not None:
            raise _fail(md3, f"array variable {v.get('name')!r} is not supported in FMI 2.0")
        sv = ET.SubElement(mv, "ScalarVariable", name=v.get("name"),
                           valueReference=v.get("valueReference"))
        for key in ("description", "causality", "variability", "initial"):
            if v.get(key) is not None:
                sv.set(key, v.get(key))
        child = ET.SubElement(sv, base)
        for key in (_REAL_ATTRS if base == "Real" else _INT_ATTRS if base == "Integer" else ("start",)):
            if v.get(key) is not None:
                value = v.get(key)
                if base == "Boolean" and key == "start":
                    value = "true" if value in ("true", "1") else "false"
                child.set(key, value)
        if v.get("derivative") is not None:
            child.set("derivative", v.get("derivative"))  # remapped below
            n_x += 1
        index_of_vr[(base, v.get("valueReference"))] = i
        plain_index.setdefault(v.get("valueReference"), i)
    for sv in mv:
        real = sv.find("Real")
        if real is not None and real.get("derivative") is not None:
            state_vr = real.get("derivative")
            if ("Real", state_vr) not in index_of_vr:
                raise _fail(md3, f"derivative {sv.get('name')!r} refers to unknown value reference {state_vr}")
            real.set("derivative", str(index_of_vr[("Real", state_vr)]))

    def unknowns(tag3: str, tag2: str) -> None:
        els = structure.findall(tag3) if structure is not None else []
        group = ET.SubElement(ms, tag2)
        rows = []
        for el in els:
            idx = plain_index.get(el.get("valueReference"))
            if idx is None:
                raise _fail(md3, f"<{tag3}> refers to unknown value reference {el.get('valueReference')}")
            unk = ET.Element("Unknown", index=str(idx))
            deps = el.get("dependencies")
            if deps is not None:
                mapped = [str(plain_index[d]) for d in deps.split() if d in plain_index]
                unk.set("dependencies", " ".join(mapped))
            rows.append((idx, unk))
        for _, unk in sorted(rows, key=lambda r: r[0]):
            group.append(unk)

    ms = ET.SubElement(out, "ModelStructure")
    unknowns("Output", "Outputs")
    unknowns("ContinuousStateDerivative", "Derivatives")
    unknowns("InitialUnknown", "InitialUnknowns")
    for group in list(ms):
        if len(group) == 0:
            ms.remove(group)
    ET.indent(out, space="  ")
    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(out, encoding="utf-8")
    return xml, n_x, n_z, token


def _build_sources(fmu_tree: Path, model_c: Path) -> list[str]:
    """C files of the FMI 3 build (``sources/buildDescription.xml``, else every ``.c``)."""
    bd = fmu_tree / "sources" / "buildDescription.xml"
    if bd.is_file():
        try:
            names = [el.get("name") for el in ET.parse(bd).getroot().iter("SourceFile")]
        except ET.ParseError as exc:
            raise _fail(bd, f"cannot parse: {exc}") from None
        missing = [n for n in names if not (fmu_tree / "sources" / n).is_file()]
        if missing:
            raise _fail(bd, f"lists missing source file(s) {', '.join(missing)}")
        if names:
            return names
    return sorted(f.name for f in (fmu_tree / "sources").glob("*.c"))


def _compile(src: Path, sources: list[str], binary: Path) -> None:
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    binary.parent.mkdir(parents=True, exist_ok=True)
    compile_units = [s for s in sources]
    cmd = ["gcc", "-std=c99", "-O2", "-shared", "-fPIC", "-fvisibility=hidden",
           f"-I{headers}", f"-I{src}", *[str(src / s) for s in compile_units],
           "-o", str(binary), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except FileNotFoundError:
        raise Fmi2WrapError("gcc not found: the FMI 2.0 wrapper is compiled with gcc") from None
    if proc.returncode != 0:
        raise Fmi2WrapError(f"compiling the FMI 2.0 wrapper failed:\n{proc.stderr[-4000:]}")


def wrap_fmi3_tree(fmu_tree: Path, out_dir: Path, model_identifier: str | None = None,
                   metadata: dict | None = None) -> Path:
    """Build the unzipped FMI 2.0 ME+CS FMU tree ``out_dir`` from an unzipped FMI 3.0 tree.

    Parameters
    ----------
    fmu_tree : Path
        Unzipped casadi FMI 3.0 Model Exchange FMU with ``sources/<id>.c`` and
        ``sources/<id>_wrap.c``.
    out_dir : Path
        Folder to create (replaced if it exists).
    model_identifier : str, optional
        Model identifier (default: the one of the FMI 3 FMU).
    metadata : dict, optional
        Written to ``resources/fxbench.json`` (default: the FMI 3 FMU's record, if any, with
        ``fmi_version`` set to ``"2.0"``).

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    Fmi2WrapError
        Missing sources, an FMI 3 construct without FMI 2 equivalent, a compile error.
    """
    fmu_tree, out_dir = Path(fmu_tree), Path(out_dir)
    md3 = fmu_tree / "modelDescription.xml"
    if not md3.is_file():
        raise _fail(fmu_tree, "has no modelDescription.xml")
    root = ET.parse(md3).getroot()
    me = root.find("ModelExchange")
    model_id = model_identifier or (me.get("modelIdentifier") if me is not None else None)
    if not model_id:
        raise _fail(md3, "no Model Exchange modelIdentifier")
    src3 = fmu_tree / "sources"
    model_c, wrap_c = src3 / f"{model_id}.c", src3 / f"{model_id}_wrap.c"
    for f in (model_c, wrap_c):
        if not f.is_file():
            raise _fail(fmu_tree, f"has no sources/{f.name} (casadi-exported FMU with sources expected)")

    shutil.rmtree(out_dir, ignore_errors=True)
    (out_dir / "sources").mkdir(parents=True)
    for f in src3.iterdir():
        if f.suffix in (".c", ".h"):
            shutil.copy(f, out_dir / "sources" / f.name)
    sources = [WRAPPER_FILE] + [f for f in _build_sources(fmu_tree, model_c) if f != wrap_c.name]
    xml, n_x, n_z, token = _convert_description(md3, model_id, sources)
    wrapper = (WRAPPER_C.replace("@WRAP@", wrap_c.name).replace("@NX@", str(n_x))
               .replace("@NZ@", str(n_z)).replace("@GUID@", token).replace("@TOKEN@", token))
    (out_dir / "sources" / WRAPPER_FILE).write_text(wrapper)
    (out_dir / "modelDescription.xml").write_bytes(xml)

    if (fmu_tree / "resources").is_dir():
        shutil.copytree(fmu_tree / "resources", out_dir / "resources")
    meta_path = out_dir / "resources" / "fxbench.json"
    if metadata is None and meta_path.is_file():
        try:
            metadata = dict(json.loads(meta_path.read_text()), fmi_version="2.0")
        except json.JSONDecodeError:
            metadata = None
    if metadata is not None:
        meta_path.parent.mkdir(exist_ok=True)
        meta_path.write_text(json.dumps(metadata, indent=2, sort_keys=True))

    _compile(out_dir / "sources", sources, out_dir / "binaries" / PLATFORM / f"{model_id}.so")
    return out_dir


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _wrapped_from(fmu: Path) -> str | None:
    try:
        with zipfile.ZipFile(fmu) as zf:
            meta = json.loads(zf.read("resources/fxbench.json"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None
    value = meta.get("wrapped_fmi3_sha256") if isinstance(meta, dict) else None
    return value if isinstance(value, str) else None


def fmi3_to_fmi2(fmi3_fmu: Path, out: Path) -> Path:
    """Turn one of our casadi FMI 3.0 ME FMUs into an FMI 2.0 ME + CS FMU at ``out``.

    Parameters
    ----------
    fmi3_fmu : Path
        The FMI 3.0 ``.fmu`` (with its C sources).
    out : Path
        The FMI 2.0 ``.fmu`` to write (atomically).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    Fmi2WrapError
        See :func:`wrap_fmi3_tree`; also for a file that is not a zip archive.
    """
    fmi3_fmu, out = Path(fmi3_fmu), Path(out)
    if not zipfile.is_zipfile(fmi3_fmu):
        raise _fail(fmi3_fmu, "not an FMU (not a zip archive)")
    with tempfile.TemporaryDirectory(prefix="fxbench-fmi2-") as tmp:
        tree3 = Path(tmp) / "fmi3"
        with zipfile.ZipFile(fmi3_fmu) as zf:
            zf.extractall(tree3)
        meta_path = tree3 / "resources" / "fxbench.json"
        metadata = None
        if meta_path.is_file():
            try:
                metadata = json.loads(meta_path.read_text())
            except json.JSONDecodeError:
                metadata = None
        if isinstance(metadata, dict):
            metadata = dict(metadata, fmi_version="2.0", wrapped_fmi3_sha256=_sha256(fmi3_fmu))
        else:
            metadata = None
        tree2 = wrap_fmi3_tree(tree3, Path(tmp) / "fmi2", metadata=metadata)
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(tree2.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(tree2).as_posix())
        partial.replace(out)
    return out


def ensure_fmi2(name: str, fmu_dir: Path | str | None = None,
                modelica_dir: Path | str | None = None) -> Path:
    """Path of ``<fmu_dir>/fmi2/<name>.fmu``, the FMI 2.0 ME+CS twin of ``<fmu_dir>/<name>.fmu``.

    The FMI 3.0 FMU comes from :func:`testbench.exporter.ensure_fmu` (exported first if missing
    or stale); the FMI 2.0 one is rebuilt when it is missing or was wrapped from another FMI 3.0
    file (SHA-256 recorded in its ``resources/fxbench.json``).  Safe to call from several
    processes at once (file lock).

    Returns
    -------
    Path
        The FMI 2.0 FMU; step it fast with ``Plant.from_fmu(path, interface="cs")``.
    """
    import fcntl

    from .api import ensure_fmu

    src = Path(ensure_fmu(name, fmu_dir, modelica_dir))
    out = src.parent / "fmi2" / f"{name}.fmu"
    digest = _sha256(src)
    if out.is_file() and _wrapped_from(out) == digest:
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (out.is_file() and _wrapped_from(out) == digest):
                fmi3_to_fmi2(src, out)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return out
