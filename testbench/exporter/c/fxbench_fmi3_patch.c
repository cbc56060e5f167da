/* fxbench additions to the FMI 3.0 wrapper that casadi 3.8 generates (<id>_wrap.c).
 *
 * Not compiled on its own: the exporter's patches (testbench/exporter/patches.py) include it
 * into <id>_wrap.c just before casadi's evaluate(), after the memory structure and the value
 * reference tables.  The model-specific constants come from fxbench_fmi3_config.h, written
 * by the exporter:
 *   FXB_TOKEN        instantiationToken of the model description
 *   FXB_X_NOMINAL    nominal value of each continuous state, in state order
 *   FXB_N_INIT       number of states whose initial value is computed from the parameters
 *   FXB_INIT_VR      their value references (when FXB_N_INIT > 0)
 *   FXB_INIT_HEADER  header of the generated initial-value function (when FXB_N_INIT > 0)
 *   FXB_INIT(suffix) its name with suffix, e.g. FXB_INIT(_SZ_ARG)
 * The integrator of fmi3DoStep (fxbench_dopri.h) is included with the memory structure.
 */
#include <stdio.h>
#include <string.h>

#if FXB_N_INIT > 0
#include FXB_INIT_HEADER
static const fmi3ValueReference fxb_init_vr[FXB_N_INIT] = {FXB_INIT_VR};
#endif

int evaluate(casadi_fmi_memory* m);

/* An unknown value reference is logged and refused (casadi indexes its tables unchecked). */
static fmi3Status fxb_error(casadi_fmi_memory* m, const char* function, fmi3ValueReference vr) {
  char msg[160];
  if (m && m->fxb_log) {
    snprintf(msg, sizeof msg, "%s: invalid value reference %u (time is 0, variables 1..%d)",
             function, (unsigned)vr, N_VAR - 1);
    m->fxb_log(m->fxb_env, fmi3Error, "logStatusError", msg);
  }
  return fmi3Error;
}

/* Nominal values of the continuous states (casadi reports all ones). */
static const double fxb_x_nominal[N_X > 0 ? N_X : 1] = {FXB_X_NOMINAL};

#if FXB_N_INIT > 0
/* Initial values of the calculated states from the current parameters. */
static int fxb_initialize(casadi_fmi_memory* m) {
  const double* arg[FXB_INIT(_SZ_ARG) > 0 ? FXB_INIT(_SZ_ARG) : 1];
  double* res[FXB_INIT(_SZ_RES) > 0 ? FXB_INIT(_SZ_RES) : 1];
  casadi_int iw[FXB_INIT(_SZ_IW) > 0 ? FXB_INIT(_SZ_IW) : 1];
  double w[FXB_INIT(_SZ_W) > 0 ? FXB_INIT(_SZ_W) : 1];
  double x0[FXB_N_INIT];
  size_t i;
  int mem, flag;
  for (i = 0; i < N_P; ++i) m->p[i] = m->v[p_vr[i]];
  arg[0] = m->p;
  res[0] = x0;
  mem = FXB_INIT(_checkout)();
  flag = FXB_INIT()(arg, res, iw, w, mem);
  FXB_INIT(_release)(mem);
  if (flag) return flag;
  for (i = 0; i < FXB_N_INIT; ++i) m->v[fxb_init_vr[i]] = x0[i];
  return 0;
}
#endif

/* the derivatives at (t, x) for the integrator (fxbench_dopri.h) */
static int fxb3_rhs(void *ctx, double t, const double *x, double *dx) {
  casadi_fmi_memory* m = (casadi_fmi_memory*)ctx;
  size_t i;
  m->t = t;
  for (i = 0; i < N_X; ++i) m->v[x_vr[i]] = x[i];
  if (evaluate(m)) return 1;
  for (i = 0; i < N_X; ++i) dx[i] = m->xdot[i];
  return 0;
}

/* fmi3DoStep: the model advanced over the communication step with the inputs held, by the
 * Dormand-Prince 5(4) method with adaptive steps (error per step below the experiment
 * tolerance, default 1e-6; absolute tolerance rtol * nominal). */
static fmi3Status fxb_do_step(casadi_fmi_memory* m, fmi3Float64 currentCommunicationPoint,
                              fmi3Float64 communicationStepSize, fmi3Boolean* eventHandlingNeeded,
                              fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn,
                              fmi3Float64* lastSuccessfulTime) {
  FxbDopri* d = &m->fxb_dp;
  double tol;
  size_t i;
  int event = 0, failed;
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  tol = 1e-9 * (1.0 + (currentCommunicationPoint < 0 ? -currentCommunicationPoint
                                                     : currentCommunicationPoint));
  if (!(communicationStepSize > 0.0) || currentCommunicationPoint - m->t > tol
      || m->t - currentCommunicationPoint > tol) {
    if (m->fxb_log) m->fxb_log(m->fxb_env, fmi3Error, "logStatusError",
        "fmi3DoStep: step size must be > 0 and the communication point the current time");
    if (lastSuccessfulTime) *lastSuccessfulTime = m->t;
    return fmi3Error;
  }
  d->rhs = fxb3_rhs;
  d->indicators = 0;
  d->ctx = m;
  d->t = currentCommunicationPoint;
  d->fsal_ok = 0;  /* the inputs may have changed since the last step */
  for (i = 0; i < N_X; ++i) d->x[i] = m->v[x_vr[i]];
  failed = fxb_dp_integrate(d, currentCommunicationPoint + communicationStepSize, &event);
  for (i = 0; i < N_X; ++i) m->v[x_vr[i]] = d->x[i];
  m->t = failed ? d->t : currentCommunicationPoint + communicationStepSize;
  m->up_to_date = 0;
  if (lastSuccessfulTime) *lastSuccessfulTime = m->t;
  if (failed) {
    if (m->fxb_log) {
      char msg[320];
      snprintf(msg, sizeof msg, "fmi3DoStep: %s", d->error);
      m->fxb_log(m->fxb_env, fmi3Error, "logStatusError", msg);
    }
    return fmi3Error;
  }
  return fmi3OK;
}

/* Co-Simulation tolerances: rtol (the experiment tolerance when given, else 1e-6) and
 * atol = rtol * nominal; called when leaving initialization mode */
static void fxb_cs_tolerances(casadi_fmi_memory* m) {
  fxb_dp_tolerances(&m->fxb_dp, m->fxb_rtol > 0 ? m->fxb_rtol : 1e-6, fxb_x_nominal);
}
