/* FMI 2.0 Co-Simulation test FMU "Lag": first-order lag  tau * y' = K * u - y,
 * stepped exactly (zero-order-hold input):  y(t+h) = y e + K u (1 - e),  e = exp(-h / tau).
 * Variable names deliberately differ from the testbench signal names. */
#include <math.h>
#define NX 1
#define NZ 0
#define NR 4
#define MODEL_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f001}"
enum { U_IN = 0, Y = 1, TAU = 2, K = 3 };
#include "fmi2_common.h"
static const fmi2ValueReference model_state_vr[1] = { Y };
static void model_start(M *m) { m->r[U_IN] = 0.0; m->r[Y] = 0.5; m->r[TAU] = 0.05; m->r[K] = 2.0; }
static void model_init(M *m) {}
static void model_outputs(M *m) {}
static void model_derivatives(M *m, double *dx) { dx[0] = (m->r[K] * m->r[U_IN] - m->r[Y]) / m->r[TAU]; }
static void model_event_indicators(M *m, double *z) {}
static int model_event(M *m) { return 0; }
static void model_do_step(M *m, double h) {
    double e = exp(-h / m->r[TAU]);
    m->r[Y] = m->r[Y] * e + m->r[K] * m->r[U_IN] * (1.0 - e);
}
