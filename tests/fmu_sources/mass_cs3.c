/* FMI 3.0 Co-Simulation test FMU "PointMass": m s'' = F, stepped exactly for a force held
 * over the step:  s += v h + F h^2 / (2 m),  v += F h / m.
 * Only the functions a co-simulation host calls are implemented; every other FMI 3.0
 * function exists (hosts look them up) and returns fmi3Error. */
#include "fmi3_common.h"

#define TOKEN "{8c4e810f-3df3-4a00-8276-176fa3c9f004}"
enum { TIME = 0, F = 1, S = 2, V = 3, MASS = 4, NR = 5 };

typedef struct { double r[NR]; void *env; LogFn log; } Inst;

static void logmsg(Inst *m, const char *msg) { if (m->log) m->log(m->env, ERROR, "error", msg); }

EXPORT void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res,
        fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean early,
        const fmi3ValueReference req[], size_t nreq, void *env, LogFn log, void *intermediate) {
    Inst *m;
    if (!token || strcmp(token, TOKEN) != 0) { if (log) log(env, ERROR, "error", "wrong instantiation token"); return NULL; }
    m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    m->env = env; m->log = log;
    m->r[S] = 0.0; m->r[V] = 1.0; m->r[MASS] = 2.0;
    return m;
}
EXPORT void *fmi3InstantiateModelExchange(void) { return NULL; }
EXPORT void *fmi3InstantiateScheduledExecution(void) { return NULL; }
EXPORT void fmi3FreeInstance(void *c) { free(c); }
EXPORT int fmi3EnterInitializationMode(void *c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 t1) {
    ((Inst *)c)->r[TIME] = t0; return OK;
}
EXPORT int fmi3ExitInitializationMode(void *c) { return OK; }
EXPORT int fmi3EnterStepMode(void *c) { return OK; }
EXPORT int fmi3Terminate(void *c) { return OK; }
EXPORT int fmi3Reset(void *c) { Inst *m = (Inst *)c; m->r[S] = 0.0; m->r[V] = 1.0; m->r[MASS] = 2.0; m->r[F] = 0.0; return OK; }
EXPORT int fmi3GetFloat64(void *c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst *m = (Inst *)c; size_t i;
    if (nv != n) { logmsg(m, "fmi3GetFloat64: arrays not supported"); return ERROR; }
    for (i = 0; i < n; i++) {
        if (vr[i] >= NR) { char b[96]; snprintf(b, sizeof b, "fmi3GetFloat64: unknown value reference %u", (unsigned)vr[i]); logmsg(m, b); return ERROR; }
        v[i] = m->r[vr[i]];
    }
    return OK;
}
EXPORT int fmi3SetFloat64(void *c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst *m = (Inst *)c; size_t i;
    if (nv != n) { logmsg(m, "fmi3SetFloat64: arrays not supported"); return ERROR; }
    for (i = 0; i < n; i++) {
        if (vr[i] == TIME || vr[i] >= NR) { char b[96]; snprintf(b, sizeof b, "fmi3SetFloat64: cannot set value reference %u", (unsigned)vr[i]); logmsg(m, b); return ERROR; }
        if (vr[i] == MASS && !(v[i] > 0)) { logmsg(m, "fmi3SetFloat64: body.m must be positive"); return ERROR; }
        m->r[vr[i]] = v[i];
    }
    return OK;
}
EXPORT int fmi3DoStep(void *c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean ns, fmi3Boolean *event,
                      fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    Inst *m = (Inst *)c;
    double a = m->r[F] / m->r[MASS];
    if (h <= 0) { logmsg(m, "fmi3DoStep: step size must be positive"); return ERROR; }
    m->r[S] += m->r[V] * h + 0.5 * a * h * h;
    m->r[V] += a * h;
    m->r[TIME] = t + h;
    *event = fmi3False; *term = fmi3False; *early = fmi3False; *last = t + h;
    return OK;
}

/* no Model Exchange interface */
UNSUPPORTED(fmi3CompletedIntegratorStep) UNSUPPORTED(fmi3EnterContinuousTimeMode)
UNSUPPORTED(fmi3EnterEventMode) UNSUPPORTED(fmi3GetContinuousStateDerivatives)
UNSUPPORTED(fmi3GetContinuousStates) UNSUPPORTED(fmi3GetEventIndicators)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates) UNSUPPORTED(fmi3GetNumberOfContinuousStates)
UNSUPPORTED(fmi3GetNumberOfEventIndicators) UNSUPPORTED(fmi3SetContinuousStates)
UNSUPPORTED(fmi3SetTime) UNSUPPORTED(fmi3UpdateDiscreteStates)
