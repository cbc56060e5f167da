/* FMI 2.0 Co-Simulation front end of an fxbench estimator FMU: one fmi2DoStep of the
 * sample time Ts is one update(U, i, w) of the estimator (fxb_estimator.h); the force
 * estimate Fx_hat computed from the inputs of the step is held from the end of that step.
 * Needs only libc and libm. */
#include <string.h>

#include "fmi2Functions.h"

#define FXB_FRONT_FIELDS const fmi2CallbackFunctions *cb;
/* the message is passed as an argument: a '%' in it is not a format directive */
#define FXB_EMIT(w, msg)                                                                      \
    do {                                                                                      \
        if ((w)->cb && (w)->cb->logger)                                                       \
            (w)->cb->logger((w)->cb->componentEnvironment, (w)->name, fmi2Error,              \
                            "logStatusError", "%s", (msg));                                   \
    } while (0)
#define FXB_VR fmi2ValueReference
#define FXB_BOOL fmi2Boolean
#define FXB_TRUE fmi2True
#define FXB_FALSE fmi2False
#include "fxb_front.h"

#define W2 ((FxbInstance *)c)
#define ST2(rc) ((rc) == 0 ? fmi2OK : fmi2Error)
#define UNSUPPORTED2(what)                                                                    \
    do {                                                                                      \
        fxb_error(W2, "%s is not supported by this FMU", what);                              \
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
    FxbInstance *w;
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
    w = fxb_new(name, loggingOn);
    if (w) w->cb = functions;
    return w;
}

void fmi2FreeInstance(fmi2Component c) { fxb_free(W2); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c || fxb_in_mode(W2, FXB_INSTANTIATED, "fmi2SetupExperiment") != 0) return fmi2Error;
    W2->core.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c || fxb_in_mode(W2, FXB_INSTANTIATED, "fmi2EnterInitializationMode") != 0)
        return fmi2Error;
    W2->mode = FXB_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    return ST2(fxb_exit_init(W2, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    W2->mode = FXB_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    fxb_reset(W2);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    if (!c) return fmi2Error;
    return ST2(fxb_get_reals(W2, vr, nvr, value, "fmi2GetReal", "Real"));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    if (!c) return fmi2Error;
    return ST2(fxb_set_reals(W2, vr, nvr, value, "fmi2SetReal", "Real"));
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
    if (!c) return fmi2Error;
    return ST2(fxb_get_bools(W2, vr, nvr, value, "fmi2GetBoolean"));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    if (!c) return fmi2Error;
    return ST2(fxb_set_bools(W2, vr, nvr, value, "fmi2SetBoolean"));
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
    if (!c) return fmi2Error;
    return ST2(fxb_get_state(W2, FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c || fxb_state_set(&W2->core, FMUstate) != 0) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    fxb_free_state(FMUstate);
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
    if (!c) return fmi2Error;
    return ST2(fxb_deserialize(W2, (const unsigned char *)serializedState, size, FMUstate));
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
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    return ST2(fxb_step(W2, currentCommunicationPoint, communicationStepSize, "fmi2DoStep",
                        "not initialised"));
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
