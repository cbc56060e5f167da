/* FMI 3.0 scaffolding shared by the fxbench FMI 3 test FMUs (array_ss3.c, mass_cs3.c).
 *
 * Defines EXPORT, the status codes, the logger type and UNSUPPORTED(name) (an exported
 * function that returns fmi3Error), then defines fmi3GetVersion, fmi3SetDebugLogging and, as
 * UNSUPPORTED, every FMI 3.0 function that neither a Model Exchange nor a Co-Simulation
 * instance of these FMUs implements (hosts look them all up).  A model file includes this
 * first and adds UNSUPPORTED(...) for the interface functions it leaves out.
 * Written for the tests; no dependency beyond libc.
 */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "fmi3PlatformTypes.h"

#define EXPORT __attribute__((visibility("default")))
typedef enum { OK = 0, WARNING, DISCARD, ERROR, FATAL } Status;
typedef void (*LogFn)(void *env, int status, const char *category, const char *message);
#define UNSUPPORTED(name) EXPORT int name(void) { return ERROR; }

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }
EXPORT int fmi3SetDebugLogging(void *c, fmi3Boolean on, size_t n, const char *const cat[]) { return OK; }

UNSUPPORTED(fmi3ActivateModelPartition) UNSUPPORTED(fmi3DeserializeFMUState)
UNSUPPORTED(fmi3EnterConfigurationMode) UNSUPPORTED(fmi3EvaluateDiscreteStates)
UNSUPPORTED(fmi3ExitConfigurationMode) UNSUPPORTED(fmi3FreeFMUState)
UNSUPPORTED(fmi3GetAdjointDerivative) UNSUPPORTED(fmi3GetBinary) UNSUPPORTED(fmi3GetBoolean)
UNSUPPORTED(fmi3GetClock) UNSUPPORTED(fmi3GetDirectionalDerivative) UNSUPPORTED(fmi3GetFMUState)
UNSUPPORTED(fmi3GetFloat32) UNSUPPORTED(fmi3GetInt16) UNSUPPORTED(fmi3GetInt32)
UNSUPPORTED(fmi3GetInt64) UNSUPPORTED(fmi3GetInt8) UNSUPPORTED(fmi3GetIntervalDecimal)
UNSUPPORTED(fmi3GetIntervalFraction) UNSUPPORTED(fmi3GetNumberOfVariableDependencies)
UNSUPPORTED(fmi3GetOutputDerivatives) UNSUPPORTED(fmi3GetShiftDecimal)
UNSUPPORTED(fmi3GetShiftFraction) UNSUPPORTED(fmi3GetString) UNSUPPORTED(fmi3GetUInt16)
UNSUPPORTED(fmi3GetUInt32) UNSUPPORTED(fmi3GetUInt64) UNSUPPORTED(fmi3GetUInt8)
UNSUPPORTED(fmi3GetVariableDependencies) UNSUPPORTED(fmi3SerializeFMUState)
UNSUPPORTED(fmi3SerializedFMUStateSize) UNSUPPORTED(fmi3SetBinary) UNSUPPORTED(fmi3SetBoolean)
UNSUPPORTED(fmi3SetClock) UNSUPPORTED(fmi3SetFMUState) UNSUPPORTED(fmi3SetFloat32)
UNSUPPORTED(fmi3SetInt16) UNSUPPORTED(fmi3SetInt32) UNSUPPORTED(fmi3SetInt64)
UNSUPPORTED(fmi3SetInt8) UNSUPPORTED(fmi3SetIntervalDecimal) UNSUPPORTED(fmi3SetIntervalFraction)
UNSUPPORTED(fmi3SetShiftDecimal) UNSUPPORTED(fmi3SetShiftFraction) UNSUPPORTED(fmi3SetString)
UNSUPPORTED(fmi3SetUInt16) UNSUPPORTED(fmi3SetUInt32) UNSUPPORTED(fmi3SetUInt64)
UNSUPPORTED(fmi3SetUInt8)
