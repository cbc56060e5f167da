/* FMI 2.0 Co-Simulation front end of an fxbench estimator FMU: one fmi2DoStep of the
 * sample time Ts is one update(U, i, w) of the estimator (fxb_estimator.h); the force
 * estimate Fx_hat computed from the inputs of the step is held from the end of that step.
 * Needs only libc and libm. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fxb_core.h"

typedef enum { FXB_INSTANTIATED, FXB_INIT, FXB_STEP, FXB_TERMINATED } FxbMode;

typedef struct {
    char *name;
    const fmi2CallbackFunctions *cb;
    int logging;
    FxbMode mode;
    FxbCore core;
} Fxb2;

static void fxb2_log(Fxb2 *w, fmi2Status s, const char *category, const char *fmt, ...) {
    char msg[1024];
    va_list ap;
    if (!w || !w->cb || !w->cb->logger) return;
    if (s < fmi2Warning && !w->logging) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* the message is passed as an argument: a '%' in it is not a format directive */
    w->cb->logger(w->cb->componentEnvironment, w->name, s, category, "%s", msg);
}

#define W2 ((Fxb2 *)c)
#define UNSUPPORTED2(what)                                                                    \
    do {                                                                                      \
        fxb2_log(W2, fmi2Error, "logStatusError", "%s is not supported by this FMU", what);   \
        return fmi2Error;                                                                     \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    W2->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Fxb2 *w;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation; (void)visible;
    if (!functions) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "this estimator FMU supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FXB_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "GUID does not match this FMU's model description");
        return NULL;
    }
    w = (Fxb2 *)calloc(1, sizeof *w);
    if (!w) return NULL;
    w->name = (char *)malloc(strlen(name) + 1);
    if (!w->name) {
        free(w);
        return NULL;
    }
    strcpy(w->name, name);
    w->cb = functions;
    w->logging = loggingOn ? 1 : 0;
    w->mode = FXB_INSTANTIATED;
    fxb_core_reset(&w->core);
    return w;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(W2->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi2Error;
    if (W2->mode != FXB_INSTANTIATED) {
        fxb2_log(W2, fmi2Error, "logStatusError", "fmi2SetupExperiment: wrong state");
        return fmi2Error;
    }
    W2->core.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    if (W2->mode != FXB_INSTANTIATED) {
        fxb2_log(W2, fmi2Error, "logStatusError", "fmi2EnterInitializationMode: wrong state");
        return fmi2Error;
    }
    W2->mode = FXB_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    if (W2->mode != FXB_INIT) {
        fxb2_log(W2, fmi2Error, "logStatusError", "fmi2ExitInitializationMode: wrong state");
        return fmi2Error;
    }
    fxb_kernel_reset(&W2->core.st, W2->core.p);
    W2->mode = FXB_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    W2->mode = FXB_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    fxb_core_reset(&W2->core);
    W2->mode = FXB_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    size_t k;
    if (!c) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (fxb_get_real(&W2->core, vr[k], W2->mode < FXB_STEP, &value[k]) != 0) {
            fxb2_log(W2, fmi2Error, "logStatusError",
                     "fmi2GetReal: no Real variable with value reference %u", (unsigned)vr[k]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    size_t k;
    if (!c) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int rc = fxb_set_real(&W2->core, vr[k], value[k]);
        if (rc != 0) {
            fxb2_log(W2, fmi2Error, "logStatusError", rc == -1
                     ? "fmi2SetReal: no Real variable with value reference %u"
                     : "fmi2SetReal: variable with value reference %u cannot be set",
                     (unsigned)vr[k]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)vr; (void)value;
    if (c && nvr == 0) return fmi2OK;
    UNSUPPORTED2("fmi2GetInteger (no Integer variables)");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr; (void)value;
    if (c && nvr == 0) return fmi2OK;
    UNSUPPORTED2("fmi2SetInteger (no Integer variables)");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    size_t k;
    int v;
    if (!c) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (fxb_get_bool(&W2->core, vr[k], &v) != 0) {
            fxb2_log(W2, fmi2Error, "logStatusError",
                     "fmi2GetBoolean: no Boolean variable with value reference %u",
                     (unsigned)vr[k]);
            return fmi2Error;
        }
        value[k] = v ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    size_t k;
    if (!c) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (fxb_set_bool(&W2->core, vr[k], value[k] ? 1 : 0) != 0) {
            fxb2_log(W2, fmi2Error, "logStatusError",
                     "fmi2SetBoolean: no Boolean variable with value reference %u",
                     (unsigned)vr[k]);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr; (void)value;
    if (c && nvr == 0) return fmi2OK;
    UNSUPPORTED2("fmi2GetString (no String variables)");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    if (c && nvr == 0) return fmi2OK;
    UNSUPPORTED2("fmi2SetString (no String variables)");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    void *copy;
    if (!c || !FMUstate) return fmi2Error;
    copy = fxb_state_get(&W2->core, *FMUstate);
    if (!copy) return fmi2Error;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c || fxb_state_set(&W2->core, FMUstate) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate && *FMUstate) {
        fxb_state_free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!c || !size) return fmi2Error;
    *size = fxb_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    if (!c || fxb_state_serialize(FMUstate, (unsigned char *)serializedState, size) != 0)
        return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    void *copy;
    if (!c || !FMUstate) return fmi2Error;
    copy = fxb_state_deserialize((const unsigned char *)serializedState, size);
    if (!copy) {
        fxb2_log(W2, fmi2Error, "logStatusError", "not a serialized state of this FMU");
        return fmi2Error;
    }
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    UNSUPPORTED2("fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    UNSUPPORTED2("fmi2SetRealInputDerivatives (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    UNSUPPORTED2("fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char msg[512];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (W2->mode != FXB_STEP) {
        fxb2_log(W2, fmi2Error, "logStatusError", "fmi2DoStep: not initialised");
        return fmi2Error;
    }
    if (fxb_do_step(&W2->core, currentCommunicationPoint, communicationStepSize, msg,
                    sizeof msg) != 0) {
        fxb2_log(W2, fmi2Error, "logStatusError", "fmi2DoStep: %s", msg);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    UNSUPPORTED2("fmi2CancelStep (doStep is synchronous)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2DoStepStatus) UNSUPPORTED2("fmi2GetStatus of this kind");
    *value = W2->core.failed ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) UNSUPPORTED2("fmi2GetRealStatus of this kind");
    *value = W2->core.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    UNSUPPORTED2("fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (!c || !value) return fmi2Error;
    if (s != fmi2Terminated) UNSUPPORTED2("fmi2GetBooleanStatus of this kind");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    UNSUPPORTED2("fmi2GetStringStatus");
}
