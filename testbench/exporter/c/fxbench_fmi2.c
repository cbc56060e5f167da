/* FMI 2.0 Model Exchange + Co-Simulation wrapper around a casadi-generated FMI 3.0 model
 * (fxbench, testbench/exporter/fmi2.py).  The FMI 3 wrapper is compiled into this translation
 * unit with its functions renamed fxb3_fmi3... and hidden; the FMI 2 API is implemented on
 * top of it.  Co-simulation: Dormand-Prince 5(4) with adaptive steps, inputs held over the
 * communication step, state events located by step halving, time events hit exactly.
 * Needs only libc and libm.
 *
 * The model-specific constants come from fxbench_fmi2_config.h, written by the exporter:
 *   FXB_FMI3_WRAPPER  file name of the patched FMI 3 wrapper, "<id>_wrap.c"
 *   FXB_NX, FXB_NZ    numbers of continuous states and of event indicators
 *   FXB_GUID          the FMI 2 guid, equal to the FMI 3 instantiationToken */
#include "fxbench_fmi2_config.h"
#define FMI3_FUNCTION_PREFIX fxb3_
#include FXB_FMI3_WRAPPER

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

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

/* printf-style message to the host's logger */
static void fxb_log(Fxb *w, fmi2Status s, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    if (!w || !w->cb || !w->cb->logger) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    w->cb->logger(w->cb->componentEnvironment, w->name, s, s > fmi2Warning ? "logStatusError" : "logAll", "%s", msg);
}

static void fxb_log3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Fxb *w = (Fxb *)env;
    if (w && w->cb && w->cb->logger)
        w->cb->logger(w->cb->componentEnvironment, w->name, (fmi2Status)status, category ? category : "", "%s", message ? message : "");
}

#define S(x) ((fmi2Status)(x))
#define W ((Fxb *)c)
#define CHECK3(call, what) do { fmi3Status st_ = (call); if (st_ > fmi3Warning) { fxb_log(w, fmi2Error, what " failed at t = %.17g s", w->t); return fmi2Error; } } while (0)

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
    w->in = fxb3_fmi3InstantiateModelExchange(name, FXB_GUID, w->resources, visible ? fmi3True : fmi3False,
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
        if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s", w->t); return fmi2Error; }
        if (def) { w->next_defined = 1; w->next_time = next; }
        if (!need) break;
    }
    if (i == 1000) { fxb_log(w, fmi2Error, "event iteration did not converge at t = %.17g s", w->t); return fmi2Error; }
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
                fxb_log(w, fmi2Error, "fmi2DoStep: event indicators failed at t = %.17g s", w->t + h); return fmi2Error;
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
    if (!w->cs) { fxb_log(w, fmi2Error, "fmi2DoStep: instance was created for Model Exchange"); return fmi2Error; }
    if (!(h > 0)) { fxb_log(w, fmi2Error, "fmi2DoStep: step size must be positive, got %.17g s", h); return fmi2Error; }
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
            if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s", w->t); return fmi2Error; }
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
