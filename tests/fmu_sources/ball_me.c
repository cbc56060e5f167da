/* FMI 2.0 Model Exchange test FMU "Ball": h' = v, v' = -g; state event at h = 0 where
 * v := -e v (event indicator z = h). */
#define NX 2
#define NZ 1
#define NR 7
#define MODEL_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
enum { H = 0, V, DH, DV, G, E, HOUT };
#include "fmi2_common.h"
static const fmi2ValueReference model_state_vr[2] = { H, V };
static void model_start(M *m) { memset(m->r, 0, sizeof m->r); m->r[H] = 1.0; m->r[G] = 9.81; m->r[E] = 0.8; }
static void model_init(M *m) {}
static void model_derivatives(M *m, double *dx) { dx[0] = m->r[V]; dx[1] = -m->r[G]; m->r[DH] = dx[0]; m->r[DV] = dx[1]; }
static void model_outputs(M *m) { m->r[HOUT] = m->r[H]; }
static void model_event_indicators(M *m, double *z) { z[0] = m->r[H]; }
static int model_event(M *m) {
    if (m->r[H] <= 1e-9 && m->r[V] < 0) { m->r[V] = -m->r[E] * m->r[V]; m->r[H] = 0.0; return 1; }
    return 0;
}
static void model_do_step(M *m, double h) {}
