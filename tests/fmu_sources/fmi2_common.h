/* Minimal FMI 2.0 (Model Exchange + Co-Simulation) scaffolding for the fxbench test FMUs.
 *
 * A model file defines NX (states), NZ (event indicators), NR (real variables, value
 * references 0..NR-1), MODEL_IDENTIFIER, MODEL_GUID, and the functions
 *   model_start(M*)            start values of all reals
 *   model_init(M*)             called on exitInitializationMode (may set next_event_time)
 *   model_derivatives(M*, dx)  dx[i] = der(state i)
 *   model_state_vr[NX]         value references of the states
 *   model_event_indicators(M*, z)   (if NZ > 0)
 *   model_event(M*)            discrete update at an event; returns 1 if states changed
 *   model_do_step(M*, h)       co-simulation step of length h from M->time
 *   model_outputs(M*)          compute outputs from states and inputs (before every get)
 * and then includes this file (which includes fmi2_stubs.h, the functions every FMI 2 test
 * FMU shares).  Written for the tests; no dependency beyond libc/libm.
 * Deliberately independent of the exporter's wrapper (testbench/exporter/c/fxbench_fmi2.c):
 * these FMUs stand for third-party FMUs the runtime must load, so they share no code with the
 * product; what the two spell alike (the FMI 2.0 functions every FMU must export, such as the
 * FMU-state stubs that return fmi2Error) is the standard's API, not logic to fold.
 */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "fmi2Functions.h"
#include "fmi2_stubs.h"

typedef struct M {
    double r[NR];
    double time;
    int is_cs;
    int initialized;
    int next_event_defined;
    double next_event_time;
    const fmi2CallbackFunctions *cb;
    char name[128];
} M;

static void model_start(M *m);
static void model_init(M *m);
static void model_derivatives(M *m, double *dx);
static void model_event_indicators(M *m, double *z);
static int model_event(M *m);
static void model_do_step(M *m, double h);
static void model_outputs(M *m);
static const fmi2ValueReference model_state_vr[NX > 0 ? NX : 1];

static void logmsg(M *m, fmi2Status s, const char *msg) {
    if (m && m->cb && m->cb->logger) m->cb->logger(m->cb->componentEnvironment, m->name, s, "error", "%s", msg);
}

#define CHECK_VR(m, vr, fn) if ((vr) >= NR) { char b[160]; snprintf(b, sizeof b, fn ": unknown value reference %u", (unsigned)(vr)); logmsg(m, fmi2Error, b); return fmi2Error; }


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    M *m;
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "error", "wrong GUID %s", guid ? guid : "(null)");
        return NULL;
    }
    m = (M *)calloc(1, sizeof(M));
    if (!m) return NULL;
    m->cb = cb;
    strncpy(m->name, name ? name : "", sizeof m->name - 1);
    m->is_cs = (type == fmi2CoSimulation);
    model_start(m);
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    ((M *)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    M *m = (M *)c; m->initialized = 1; model_init(m); return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    M *m = (M *)c; double t = m->time; model_start(m); m->time = t; m->initialized = 0;
    m->next_event_defined = 0; return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    M *m = (M *)c; size_t i;
    model_outputs(m);
    for (i = 0; i < n; i++) { CHECK_VR(m, vr[i], "fmi2GetReal"); v[i] = m->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) { CHECK_VR(m, vr[i], "fmi2SetReal"); m->r[vr[i]] = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }

/* Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    M *m = (M *)c;
    int changed = m->initialized > 1 ? model_event(m) : 0;
    if (m->initialized == 1) m->initialized = 2;  /* the initial event iteration */
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    e->nextEventTimeDefined = m->next_event_defined ? fmi2True : fmi2False;
    e->nextEventTime = m->next_event_time;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean ns, fmi2Boolean *enter, fmi2Boolean *term) {
    *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((M *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    M *m = (M *)c; size_t i;
    if (nx != NX) { logmsg(m, fmi2Error, "fmi2SetContinuousStates: wrong nx"); return fmi2Error; }
    for (i = 0; i < nx; i++) m->r[model_state_vr[i]] = x[i];
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    M *m = (M *)c; size_t i;
    if (nx != NX) { logmsg(m, fmi2Error, "fmi2GetContinuousStates: wrong nx"); return fmi2Error; }
    for (i = 0; i < nx; i++) x[i] = m->r[model_state_vr[i]];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    M *m = (M *)c;
    if (nx != NX) { logmsg(m, fmi2Error, "fmi2GetDerivatives: wrong nx"); return fmi2Error; }
    model_derivatives(m, dx); return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    M *m = (M *)c;
    if (nz != NZ) { logmsg(m, fmi2Error, "fmi2GetEventIndicators: wrong nz"); return fmi2Error; }
    if (NZ) model_event_indicators(m, z);
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    size_t i; for (i = 0; i < nx; i++) x[i] = 1.0; return fmi2OK;
}

/* Co-Simulation */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean ns) {
    M *m = (M *)c;
    if (h <= 0) { logmsg(m, fmi2Error, "fmi2DoStep: step size must be positive"); return fmi2Error; }
    m->time = t;
    model_do_step(m, h);
    m->time = t + h;
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k == fmi2LastSuccessfulTime) { *v = ((M *)c)->time; return fmi2OK; } return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
