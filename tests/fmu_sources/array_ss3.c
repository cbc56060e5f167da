/* FMI 3.0 Model Exchange + Co-Simulation test FMU "ArrayStateSpace" with array variables:
 *   dx/dt = A x + B u,  y = C x,   x: 3 states, u: 2 inputs, y: 2 outputs,
 * A (3x3), B (3x2), C (2x3) tunable array parameters, all arrays row-major.
 * Co-Simulation: classical RK4 with 200 equal substeps per communication step (inputs held),
 * accurate to far below the tests' tolerances for the eigenvalues of the default A
 * (-1 +- 2j, -3 1/s).  Every other FMI 3.0 function exists and returns fmi3Error. */
#include "fmi3_common.h"

#define TOKEN "{4f1b2c3d-5e6f-4a7b-8c9d-0e1f2a3b4c5d}"
#define NX 3
#define NU 2
#define NY 2
#define CS_SUBSTEPS 200
enum { VR_TIME = 0, VR_A, VR_B, VR_C, VR_U, VR_X, VR_DX, VR_Y, NVR };
static const size_t SIZE[NVR] = {1, NX * NX, NX * NU, NY * NX, NU, NX, NX, NY};

typedef struct {
    double t, A[NX * NX], B[NX * NU], C[NY * NX], u[NU], x[NX], dx[NX], y[NY];
    void *env; LogFn log;
} Inst;

static void logmsg(Inst *m, const char *msg) { if (m->log) m->log(m->env, ERROR, "error", msg); }

static void defaults(Inst *m) {
    static const double A[NX * NX] = {-1, 2, 0, -2, -1, 0, 0, 0, -3};
    static const double B[NX * NU] = {1, 0, 0, 0, 0, 1};
    static const double C[NY * NX] = {1, 0, 0, 0, 1, 1};
    static const double x0[NX] = {1, 0, -1};
    memcpy(m->A, A, sizeof A); memcpy(m->B, B, sizeof B); memcpy(m->C, C, sizeof C);
    memcpy(m->x, x0, sizeof x0); memset(m->u, 0, sizeof m->u); m->t = 0.0;
}

static void rhs(const Inst *m, const double *x, double *dx) {
    int i, j;
    for (i = 0; i < NX; i++) {
        double s = 0.0;
        for (j = 0; j < NX; j++) s += m->A[i * NX + j] * x[j];
        for (j = 0; j < NU; j++) s += m->B[i * NU + j] * m->u[j];
        dx[i] = s;
    }
}

static void evaluate(Inst *m) {
    int i, j;
    rhs(m, m->x, m->dx);
    for (i = 0; i < NY; i++) {
        double s = 0.0;
        for (j = 0; j < NX; j++) s += m->C[i * NX + j] * m->x[j];
        m->y[i] = s;
    }
}

static double *slot(Inst *m, fmi3ValueReference vr) {
    switch (vr) {
    case VR_TIME: return &m->t;
    case VR_A: return m->A;
    case VR_B: return m->B;
    case VR_C: return m->C;
    case VR_U: return m->u;
    case VR_X: return m->x;
    case VR_DX: return m->dx;
    case VR_Y: return m->y;
    default: return NULL;
    }
}

static void *instantiate(const char *token, void *env, LogFn log) {
    Inst *m;
    if (!token || strcmp(token, TOKEN) != 0) { if (log) log(env, ERROR, "error", "wrong instantiation token"); return NULL; }
    m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    m->env = env; m->log = log;
    defaults(m);
    return m;
}

EXPORT void *fmi3InstantiateModelExchange(const char *name, const char *token, const char *res,
        fmi3Boolean visible, fmi3Boolean logging, void *env, LogFn log) {
    return instantiate(token, env, log);
}
EXPORT void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res,
        fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean early,
        const fmi3ValueReference req[], size_t nreq, void *env, LogFn log, void *intermediate) {
    return instantiate(token, env, log);
}
EXPORT void *fmi3InstantiateScheduledExecution(void) { return NULL; }
EXPORT void fmi3FreeInstance(void *c) { free(c); }
EXPORT int fmi3EnterInitializationMode(void *c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 t1) {
    ((Inst *)c)->t = t0; return OK;
}
EXPORT int fmi3ExitInitializationMode(void *c) { evaluate((Inst *)c); return OK; }
EXPORT int fmi3EnterStepMode(void *c) { return OK; }
EXPORT int fmi3EnterEventMode(void *c) { return OK; }
EXPORT int fmi3EnterContinuousTimeMode(void *c) { return OK; }
EXPORT int fmi3Terminate(void *c) { return OK; }
EXPORT int fmi3Reset(void *c) { defaults((Inst *)c); return OK; }

/* values of the value references vr[0..n), each with all its elements, in nv values */
EXPORT int fmi3GetFloat64(void *c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst *m = (Inst *)c; size_t i, k = 0;
    evaluate(m);
    for (i = 0; i < n; i++) {
        double *p = slot(m, vr[i]);
        if (!p) { char b[96]; snprintf(b, sizeof b, "fmi3GetFloat64: unknown value reference %u", (unsigned)vr[i]); logmsg(m, b); return ERROR; }
        if (k + SIZE[vr[i]] > nv) { logmsg(m, "fmi3GetFloat64: nValues too small for the array sizes"); return ERROR; }
        memcpy(v + k, p, SIZE[vr[i]] * sizeof(double)); k += SIZE[vr[i]];
    }
    if (k != nv) { logmsg(m, "fmi3GetFloat64: nValues does not match the array sizes"); return ERROR; }
    return OK;
}
EXPORT int fmi3SetFloat64(void *c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst *m = (Inst *)c; size_t i, k = 0;
    for (i = 0; i < n; i++) {
        double *p = slot(m, vr[i]);
        if (!p || vr[i] == VR_TIME || vr[i] == VR_DX || vr[i] == VR_Y) { char b[96]; snprintf(b, sizeof b, "fmi3SetFloat64: cannot set value reference %u", (unsigned)vr[i]); logmsg(m, b); return ERROR; }
        if (k + SIZE[vr[i]] > nv) { logmsg(m, "fmi3SetFloat64: nValues too small for the array sizes"); return ERROR; }
        memcpy(p, v + k, SIZE[vr[i]] * sizeof(double)); k += SIZE[vr[i]];
    }
    if (k != nv) { logmsg(m, "fmi3SetFloat64: nValues does not match the array sizes"); return ERROR; }
    return OK;
}

/* Model Exchange */
EXPORT int fmi3SetTime(void *c, fmi3Float64 t) { ((Inst *)c)->t = t; return OK; }
EXPORT int fmi3SetContinuousStates(void *c, const fmi3Float64 x[], size_t n) {
    Inst *m = (Inst *)c;
    if (n != NX) { logmsg(m, "fmi3SetContinuousStates: expected 3 states"); return ERROR; }
    memcpy(m->x, x, sizeof m->x); return OK;
}
EXPORT int fmi3GetContinuousStates(void *c, fmi3Float64 x[], size_t n) {
    Inst *m = (Inst *)c;
    if (n != NX) { logmsg(m, "fmi3GetContinuousStates: expected 3 states"); return ERROR; }
    memcpy(x, m->x, sizeof m->x); return OK;
}
EXPORT int fmi3GetContinuousStateDerivatives(void *c, fmi3Float64 dx[], size_t n) {
    Inst *m = (Inst *)c;
    if (n != NX) { logmsg(m, "fmi3GetContinuousStateDerivatives: expected 3 states"); return ERROR; }
    rhs(m, m->x, dx); return OK;
}
EXPORT int fmi3GetNominalsOfContinuousStates(void *c, fmi3Float64 x[], size_t n) {
    size_t i; for (i = 0; i < n; i++) x[i] = 1.0; return OK;
}
EXPORT int fmi3GetEventIndicators(void *c, fmi3Float64 z[], size_t n) { return n == 0 ? OK : ERROR; }
EXPORT int fmi3GetNumberOfContinuousStates(void *c, size_t *n) { *n = NX; return OK; }
EXPORT int fmi3GetNumberOfEventIndicators(void *c, size_t *n) { *n = 0; return OK; }
EXPORT int fmi3CompletedIntegratorStep(void *c, fmi3Boolean ns, fmi3Boolean *enter, fmi3Boolean *term) {
    *enter = fmi3False; *term = fmi3False; return OK;
}
EXPORT int fmi3UpdateDiscreteStates(void *c, fmi3Boolean *need, fmi3Boolean *term, fmi3Boolean *nom,
        fmi3Boolean *val, fmi3Boolean *defined, fmi3Float64 *next) {
    *need = fmi3False; *term = fmi3False; *nom = fmi3False; *val = fmi3False; *defined = fmi3False; *next = 0.0;
    return OK;
}

/* Co-Simulation */
EXPORT int fmi3DoStep(void *c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean ns, fmi3Boolean *event,
                      fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    Inst *m = (Inst *)c;
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX], hs = h / CS_SUBSTEPS;
    int s, i;
    if (h <= 0) { logmsg(m, "fmi3DoStep: step size must be positive"); return ERROR; }
    for (s = 0; s < CS_SUBSTEPS; s++) {
        rhs(m, m->x, k1);
        for (i = 0; i < NX; i++) xs[i] = m->x[i] + 0.5 * hs * k1[i];
        rhs(m, xs, k2);
        for (i = 0; i < NX; i++) xs[i] = m->x[i] + 0.5 * hs * k2[i];
        rhs(m, xs, k3);
        for (i = 0; i < NX; i++) xs[i] = m->x[i] + hs * k3[i];
        rhs(m, xs, k4);
        for (i = 0; i < NX; i++) m->x[i] += hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    m->t = t + h;
    *event = fmi3False; *term = fmi3False; *early = fmi3False; *last = t + h;
    return OK;
}
