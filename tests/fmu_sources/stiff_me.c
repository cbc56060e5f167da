/* FMI 2.0 Model Exchange test FMU "StiffLinear":  x' = A x + B g u,  y = C x,
 * with A stiff (default eigenvalues -1e4 and -5 1/s) and a gain g that steps from 1 to 2 at
 * the time event t = t_switch. */
#define NX 2
#define NZ 0
#define NR 15
#define MODEL_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f002}"
enum { U = 0, X1, X2, DX1, DX2, Y, A11, A12, A21, A22, B1, B2, G, TSW, Y2 };
#include "fmi2_common.h"
static const fmi2ValueReference model_state_vr[2] = { X1, X2 };
static void model_start(M *m) {
    memset(m->r, 0, sizeof m->r);
    m->r[X1] = 1.0; m->r[X2] = -0.5;
    m->r[A11] = -1.0e4; m->r[A12] = 50.0; m->r[A21] = 20.0; m->r[A22] = -5.0;
    m->r[B1] = 1.0e4; m->r[B2] = 3.0; m->r[G] = 1.0; m->r[TSW] = 0.0205;
}
static void model_init(M *m) {
    m->r[G] = (m->time >= m->r[TSW]) ? 2.0 : 1.0;
    m->next_event_defined = m->time < m->r[TSW];
    m->next_event_time = m->r[TSW];
}
static void model_derivatives(M *m, double *dx) {
    double *r = m->r, gu = r[G] * r[U];
    dx[0] = r[A11] * r[X1] + r[A12] * r[X2] + r[B1] * gu;
    dx[1] = r[A21] * r[X1] + r[A22] * r[X2] + r[B2] * gu;
    r[DX1] = dx[0]; r[DX2] = dx[1];
}
static void model_outputs(M *m) { m->r[Y] = m->r[X1] + m->r[X2]; m->r[Y2] = m->r[X2]; }
static void model_event_indicators(M *m, double *z) {}
static int model_event(M *m) {
    if (m->next_event_defined && m->time >= m->r[TSW] - 1e-12) {
        m->r[G] = 2.0;
        m->next_event_defined = 0;
    }
    return 0;
}
static void model_do_step(M *m, double h) {}
