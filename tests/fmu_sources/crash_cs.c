/* FMI 2.0 Co-Simulation test FMU "Crash": a first-order lag whose DoStep writes through a null
 * pointer once the time passes crash.t (default 0.02 s): a plant binary that segfaults, for
 * the tests of crash containment (fxbench check-fmu must report it, not die with it). */
#include <math.h>
#define NX 1
#define NZ 0
#define NR 3
#define MODEL_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f0c5}"
enum { U_IN = 0, Y = 1, T_CRASH = 2 };
#include "fmi2_common.h"
static const fmi2ValueReference model_state_vr[1] = { Y };
static void model_start(M *m) { m->r[U_IN] = 0.0; m->r[Y] = 0.0; m->r[T_CRASH] = 0.02; }
static void model_init(M *m) {}
static void model_outputs(M *m) {}
static void model_derivatives(M *m, double *dx) { dx[0] = m->r[U_IN] - m->r[Y]; }
static void model_event_indicators(M *m, double *z) {}
static int model_event(M *m) { return 0; }
static void model_do_step(M *m, double h) {
    volatile double *nowhere = NULL;
    if (m->time + h > m->r[T_CRASH]) *nowhere = 1.0;  /* the defect under test */
    m->r[Y] += h * (m->r[U_IN] - m->r[Y]);
}
