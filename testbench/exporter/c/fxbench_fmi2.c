/* FMI 2.0 Model Exchange + Co-Simulation wrapper around a casadi-generated FMI 3.0 model
 * (fxbench, testbench/exporter/fmi2.py).  The FMI 3 wrapper is compiled into this translation
 * unit with its functions renamed fxb3_fmi3... and hidden; the FMI 2 API is implemented on
 * top of it.  Co-simulation: Dormand-Prince 5(4) with adaptive steps (fxbench_dopri.h), inputs
 * held over the communication step, state events located by step halving, time events hit
 * exactly.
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

/* the integrator of the co-simulation interface; the patched FMI 3 wrapper of our own FMUs
 * has included it already, for the same model */
#ifndef FXB_DP_NX
#define FXB_DP_NX FXB_NX
#define FXB_DP_NZ FXB_NZ
#endif
#include "fxbench_dopri.h"
#if FXB_DP_NX != FXB_NX || FXB_DP_NZ != FXB_NZ
#error "fxbench_dopri.h was included for another number of states or event indicators"
#endif

typedef struct {
    fmi3Instance in;
    int cs;
    const fmi2CallbackFunctions *cb;
    char name[256];
    char resources[4096];
    fmi2Boolean tol_defined, stop_defined;
    fmi2Real tol, t_start, t_stop;
    int next_defined;
    double next_time;
    FxbDopri dp;  /* co-simulation: time, states, event indicators, step size, tolerances */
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
#define CHECK3(call, what) do { fmi3Status st_ = (call); if (st_ > fmi3Warning) { fxb_log(w, fmi2Error, what " failed at t = %.17g s", w->dp.t); return fmi2Error; } } while (0)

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
    w->dp.rtol = 1e-6;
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
    w->dp.t = t0;
    if (td && tol > 0) w->dp.rtol = tol;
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
        if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s", w->dp.t); return fmi2Error; }
        if (def) { w->next_defined = 1; w->next_time = next; }
        if (!need) break;
    }
    if (i == 1000) { fxb_log(w, fmi2Error, "event iteration did not converge at t = %.17g s", w->dp.t); return fmi2Error; }
    CHECK3(fxb3_fmi3EnterContinuousTimeMode(w->in), "fmi3EnterContinuousTimeMode");
    if (FXB_NX > 0) CHECK3(fxb3_fmi3GetContinuousStates(w->in, w->dp.x, FXB_NX), "fmi3GetContinuousStates");
    if (FXB_NZ > 0) CHECK3(fxb3_fmi3GetEventIndicators(w->in, w->dp.z, FXB_NZ), "fmi3GetEventIndicators");
    w->dp.fsal_ok = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Fxb *w = W;
    int i;
    CHECK3(fxb3_fmi3ExitInitializationMode(w->in), "fmi3ExitInitializationMode");
    if (!w->cs) return fmi2OK;  /* Model Exchange: the host runs the event iteration */
    if (FXB_NX > 0) {
        CHECK3(fxb3_fmi3GetNominalsOfContinuousStates(w->in, w->dp.atol, FXB_NX), "fmi3GetNominalsOfContinuousStates");
        for (i = 0; i < FXB_NX; i++) w->dp.atol[i] = w->dp.rtol * (w->dp.atol[i] > 0 ? w->dp.atol[i] : 1.0);
    }
    w->dp.t = w->t_start;
    w->dp.h = 0.0;
    return fxb_event_iteration(w, 0);
}

fmi2Status fmi2Terminate(fmi2Component c) { return S(fxb3_fmi3Terminate(W->in)); }
fmi2Status fmi2Reset(fmi2Component c) {
    Fxb *w = W;
    w->dp.t = w->t_start; w->dp.h = 0.0; w->dp.fsal_ok = 0; w->next_defined = 0;
    return S(fxb3_fmi3Reset(w->in));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    return S(fxb3_fmi3GetFloat64(W->in, vr, n, v, n));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    W->dp.fsal_ok = 0;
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
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { W->dp.t = t; return S(fxb3_fmi3SetTime(W->in, t)); }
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
/* the model's derivatives and event indicators for the integrator of fxbench_dopri.h */
static int fxb2_rhs(void *ctx, double t, const double *x, double *dx) {
    Fxb *w = (Fxb *)ctx;
    if (fxb3_fmi3SetTime(w->in, t) > fmi3Warning) return 1;
    if (fxb3_fmi3SetContinuousStates(w->in, x, FXB_NX) > fmi3Warning) return 1;
    if (fxb3_fmi3GetContinuousStateDerivatives(w->in, dx, FXB_NX) > fmi3Warning) return 1;
    return 0;
}

static int fxb2_indicators(void *ctx, double t, const double *x, double *z) {
    Fxb *w = (Fxb *)ctx;
    if (fxb3_fmi3SetTime(w->in, t) > fmi3Warning) return 1;
    if (fxb3_fmi3SetContinuousStates(w->in, x, FXB_NX) > fmi3Warning) return 1;
    if (fxb3_fmi3GetEventIndicators(w->in, z, FXB_NZ) > fmi3Warning) return 1;
    return 0;
}

/* integrate from the current time to t_end (inputs held); stops early only at a located state
 * event; the FMU's time and states are left at the point reached */
static fmi2Status fxb_integrate(Fxb *w, double t_end, int *event) {
    FxbDopri *d = &w->dp;
    d->rhs = fxb2_rhs;
    d->indicators = FXB_NZ > 0 ? fxb2_indicators : NULL;
    d->ctx = w;
    if (fxb_dp_integrate(d, t_end, event)) {
        fxb_log(w, fmi2Error, "fmi2DoStep: %s", d->error);
        return fmi2Error;
    }
    if (fxb3_fmi3SetTime(w->in, d->t) > fmi3Warning) return fmi2Error;
    if (FXB_NX > 0 && fxb3_fmi3SetContinuousStates(w->in, d->x, FXB_NX) > fmi3Warning) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean ns) {
    Fxb *w = W;
    double t_end = t + h;
    if (!w->cs) { fxb_log(w, fmi2Error, "fmi2DoStep: instance was created for Model Exchange"); return fmi2Error; }
    if (!(h > 0)) { fxb_log(w, fmi2Error, "fmi2DoStep: step size must be positive, got %.17g s", h); return fmi2Error; }
    if (fabs(t - w->dp.t) > 1e-9 * fmax(1.0, fabs(t))) {
        fxb_log(w, fmi2Error, "fmi2DoStep: communication point %.17g s differs from the FMU time %.17g s", t, w->dp.t);
        return fmi2Error;
    }
    w->dp.t = t;
    w->dp.fsal_ok = 0;  /* inputs may have changed since the last step */
    while (w->dp.t < t_end) {
        int event = 0, time_event;
        double target = t_end;
        fmi2Status st;
        time_event = w->next_defined && w->next_time > w->dp.t && w->next_time <= t_end;
        if (time_event) target = w->next_time;
        st = fxb_integrate(w, target, &event);
        if (st != fmi2OK) return st;
        if (FXB_NX > 0) {
            fmi3Boolean enter = fmi3False, term = fmi3False;
            CHECK3(fxb3_fmi3CompletedIntegratorStep(w->in, fmi3True, &enter, &term), "fmi3CompletedIntegratorStep");
            if (term) { fxb_log(w, fmi2Error, "the model asked to terminate at t = %.17g s", w->dp.t); return fmi2Error; }
            if (enter) event = 1;
        }
        if (event || (time_event && w->dp.t >= target)) {
            st = fxb_event_iteration(w, 1);
            if (st != fmi2OK) return st;
        }
    }
    w->dp.t = t_end;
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
    if (k == fmi2LastSuccessfulTime) { *v = W->dp.t; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
