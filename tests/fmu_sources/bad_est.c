/* FMI 2.0 Co-Simulation test FMU "BadEstimator": a linear "force estimate"
 *   force = c_volt * volt + c_amp * amp + c_speed * speed   (inputs held over the step)
 * that misbehaves on purpose from fault_after seconds after its start, on the wheel
 * fault_wheel (0 every instance, 1..4 the instance whose name ends in _FL, _FR, _RL, _RR):
 *   fault_mode 0 none, 1 segmentation fault, 2 fmi2DoStep returns fmi2Error, 3 NaN output,
 *   4 hangs (busy loop), 5 exit(7) from inside the FMU.
 * Variable names deliberately differ from the testbench signal names. Like the other test
 * FMUs it shares no code with the exporter's wrapper (see fmi2_common.h): the FMI 2.0 stubs
 * both spell alike are the standard's API. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_stubs.h"

#define GUID "{5b1f0a6e-2c4d-4e8f-9a0b-bad0e571a7e0}"
enum { VOLT, AMP, SPEED, FORCE, C_VOLT, C_AMP, C_SPEED, FAULT_AFTER, NR };
enum { FAULT_MODE, FAULT_WHEEL, NI };

typedef struct {
    double r[NR];
    int i[NI];
    double t;
    char name[128];
    const fmi2CallbackFunctions *cb;
} M;

static void start(M *m) {
    memset(m->r, 0, sizeof m->r);
    m->r[C_VOLT] = 1.0; m->r[C_AMP] = 2.0; m->r[C_SPEED] = -3.0; m->r[FAULT_AFTER] = 1e300;
    m->i[FAULT_MODE] = 0; m->i[FAULT_WHEEL] = 0;
}

static int faulty(const M *m) {
    static const char *suffix[] = {"", "_FL", "_FR", "_RL", "_RR"};
    size_t n = strlen(m->name);
    int w = m->i[FAULT_WHEEL];
    if (m->i[FAULT_MODE] == 0 || m->t < m->r[FAULT_AFTER] - 1e-12) return 0;
    if (w == 0) return 1;
    if (w < 0 || w > 4 || n < 3) return 0;
    return strcmp(m->name + n - 3, suffix[w]) == 0;
}


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, GUID) != 0) return NULL;
    m = (M *)calloc(1, sizeof *m);
    if (!m) return NULL;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
    m->cb = cb;
    start(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) { ((M *)c)->t = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { start((M *)c); ((M *)c)->t = 0.0; return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= NR) return fmi2Error;
        v[k] = ((M *)c)->r[vr[k]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= NR || vr[k] == FORCE) return fmi2Error;
        ((M *)c)->r[vr[k]] = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] < 100 || vr[k] >= 100 + NI) return fmi2Error;
        v[k] = ((M *)c)->i[vr[k] - 100];
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] < 100 || vr[k] >= 100 + NI) return fmi2Error;
        ((M *)c)->i[vr[k] - 100] = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean ns) {
    M *m = (M *)c;
    volatile int *nowhere = NULL;
    m->t = t;
    m->r[FORCE] = m->r[C_VOLT] * m->r[VOLT] + m->r[C_AMP] * m->r[AMP] + m->r[C_SPEED] * m->r[SPEED];
    if (faulty(m)) {
        switch (m->i[FAULT_MODE]) {
        case 1: *nowhere = 1; break;  /* segmentation fault */
        case 2:
            if (m->cb && m->cb->logger)
                m->cb->logger(m->cb->componentEnvironment, m->name, fmi2Error, "logStatusError",
                              "BadEstimator: failing on purpose at t = %g s", t);
            return fmi2Error;
        case 3: m->r[FORCE] = NAN; break;
        case 4: for (;;) { } /* hangs */
        case 5: exit(7);
        }
    }
    m->t = t + h;
    return fmi2OK;
}
