/*
 * fmi2_status_shim.c -- a thin FMI 2.0 Co-Simulation layer in front of pythonfmu's binary.
 *
 * pythonfmu 0.7.0 has no way to return fmi2Error from Python: every Python exception becomes
 * fmi2Fatal (and its fmi2FreeInstance then releases the instance's Python objects a second
 * time).  So the controller FMUs never raise: they log "invalid parameter: ..." (bad parameters
 * at initialization) or "invalid input: ..." (non-finite inputs, a failing law) with status
 * fmi2Error and return normally (doStep returns False -> fmi2Discard).  This shim forwards every
 * FMI call to the pythonfmu library shipped next to it (PYTHONFMU_LIBRARY in the same
 * binaries/<platform> folder) and, when such a message was logged during
 * fmi2ExitInitializationMode or fmi2DoStep, returns fmi2Error instead (and for "invalid call: ..."
 * logged by a get/set, which leaves the instance as it was); the instance then answers
 * fmi2Error to every call but the getters, fmi2Terminate, fmi2Reset and fmi2FreeInstance until
 * it is reset.  It also makes
 * sure error messages reach the importer's logger whatever loggingOn and the categories are
 * (pythonfmu drops all messages when loggingOn = fmi2False): the inner instance always logs
 * everything, and the shim filters what the importer asked for, errors always passing.
 *
 * No global mutable state except the lazily opened library handle (guarded by dlopen's own
 * reference counting; opening twice returns the same handle), released when this library is
 * unloaded (see releaseApi).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef PYTHONFMU_LIBRARY
#define PYTHONFMU_LIBRARY "pythonfmu-export.so"
#endif

#define PARAM_MARKER "invalid parameter:"
#define INPUT_MARKER "invalid input:"
#define CALL_MARKER "invalid call:"
#define MAX_CATEGORIES 16

typedef struct {
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} Api;

typedef struct {
    fmi2Component inner;
    const Api *api;
    fmi2CallbackFunctions callbacks;      /* handed to the inner instance */
    fmi2CallbackLogger userLogger;
    fmi2ComponentEnvironment userEnv;
    char *name;
    int loggingOn;                        /* the importer's wish */
    size_t nCategories;                   /* 0: all categories */
    char *categories[MAX_CATEGORIES];
    int paramError;                       /* an "invalid parameter/input" error was logged */
    int callError;                        /* an "invalid call" error was logged */
    int failed;                           /* in error state until fmi2Reset */
} Shim;

static Api api;
static int apiLoaded = 0;
static void *innerHandle = NULL;

/* Python hosts (fmpy) load this library while holding the GIL; native hosts (ecos, libcosim's
 * loader thread) do not, and there pythonfmu's guard may own the interpreter. */
static int hostOwnsPython = 0;

__attribute__((constructor)) static void detectPythonHost(void)
{
    int (*isInitialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    int (*gilHeld)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Check");
    hostOwnsPython = isInitialized && gilHeld && isInitialized() && gilHeld();
}

/* Unload pythonfmu's library together with this one.
 * pythonfmu keeps its interpreter guard in a static std::shared_ptr and resets it from an
 * __attribute__((destructor)) function. Unloaded by dlclose, that order is right; but a copy
 * still loaded at process exit (the first copy loaded in a process stays loaded: libstdc++'s
 * unique symbols make it NODELETE) has the shared_ptr's exit handler run first and the reset
 * then releases the freed control block a second time: "corrupted double-linked list" at exit in
 * about 40% of Python processes that ran a few co-simulations (seen here, and under valgrind).
 * In a Python host the guard is an empty holder, so emptying it now through pythonfmu's exported
 * finalizePythonInterpreter() makes both exit-time steps harmless. In a native host the guard
 * may own the interpreter, and pythonfmu's own teardown is left alone. */
__attribute__((destructor)) static void releaseApi(void)
{
    void (*finalize)(void);
    if (!innerHandle) return;
    finalize = hostOwnsPython ? (void (*)(void))dlsym(innerHandle, "finalizePythonInterpreter") : NULL;
    if (finalize) finalize();
    dlclose(innerHandle);
    innerHandle = NULL;
    apiLoaded = 0;
}

static int loadApi(void)
{
    Dl_info info;
    char path[4096];
    char *slash;
    void *h;
    if (apiLoaded) return 1;
    if (!dladdr((void *)&loadApi, &info) || !info.dli_fname) return 0;
    if (strlen(info.dli_fname) + strlen(PYTHONFMU_LIBRARY) + 2 > sizeof path) return 0;
    strcpy(path, info.dli_fname);
    slash = strrchr(path, '/');
    if (slash) slash[1] = '\0'; else path[0] = '\0';
    strcat(path, PYTHONFMU_LIBRARY);
    h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) return 0;
    innerHandle = h;
#define LOAD(f) if (!(api.f = (fmi2##f##TYPE *)dlsym(h, "fmi2" #f))) return 0;
    LOAD(GetTypesPlatform) LOAD(GetVersion) LOAD(SetDebugLogging) LOAD(Instantiate)
    LOAD(FreeInstance) LOAD(SetupExperiment) LOAD(EnterInitializationMode)
    LOAD(ExitInitializationMode) LOAD(Terminate) LOAD(Reset) LOAD(GetReal) LOAD(GetInteger)
    LOAD(GetBoolean) LOAD(GetString) LOAD(SetReal) LOAD(SetInteger) LOAD(SetBoolean)
    LOAD(SetString) LOAD(GetFMUstate) LOAD(SetFMUstate) LOAD(FreeFMUstate)
    LOAD(SerializedFMUstateSize) LOAD(SerializeFMUstate) LOAD(DeSerializeFMUstate)
    LOAD(GetDirectionalDerivative) LOAD(SetRealInputDerivatives) LOAD(GetRealOutputDerivatives)
    LOAD(DoStep) LOAD(CancelStep) LOAD(GetStatus) LOAD(GetRealStatus) LOAD(GetIntegerStatus)
    LOAD(GetBooleanStatus) LOAD(GetStringStatus)
#undef LOAD
    apiLoaded = 1;
    return 1;
}

static void shimLogger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                       fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char buf[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    int wanted = 0;
    size_t i;
    if (status == fmi2Error && (strstr(buf, PARAM_MARKER) || strstr(buf, INPUT_MARKER))) s->paramError = 1;
    if (status == fmi2Error && strstr(buf, CALL_MARKER)) s->callError = 1;
    if (status >= fmi2Error) wanted = 1;
    else if (s->loggingOn) {
        if (s->nCategories == 0) wanted = 1;
        for (i = 0; i < s->nCategories && !wanted; i++)
            if (category && strcmp(category, s->categories[i]) == 0) wanted = 1;
    }
    /* already formatted: passed as the message with no arguments, as pythonfmu itself does
       (fmpy's logger does not format) */
    if (s->userLogger && wanted)
        s->userLogger(s->userEnv, instanceName, status, category, buf);
}

static fmi2Status refuse(Shim *s, const char *what)
{
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s: the instance is in the error state (invalid parameter or "
             "input); call fmi2Reset or fmi2FreeInstance", s->name, what);
    if (s->userLogger) s->userLogger(s->userEnv, s->name, fmi2Error, "logStatusError", buf);
    return fmi2Error;
}

/* pythonfmu enters Python with PyGILState_Ensure and leaves with PyGILState_Release on every FMI
 * call. On an OS thread without a Python thread state (a native host's threads, libcosim's worker
 * threads) Ensure creates one, with an mmap'ed frame stack, and Release destroys it again: on
 * every call (measured: 24 mmap/munmap pairs per co-simulation step, libcosim twice as slow as
 * with the state kept). So once per thread the shim takes one use of the thread's state and
 * keeps it: Ensure (creates the state or counts one more use, takes the GIL), then
 * PyEval_SaveThread (releases the GIL, the state stays). Skipped while Python is not initialized
 * yet or while the calling thread holds the GIL. The kept state is not freed at thread exit. */
typedef int (*PyIntFn)(void);
typedef void *(*PyPtrFn)(void);
static __thread int threadStateKept = 0;

static void keepThreadState(void)
{
    static PyIntFn isInitialized, gilHeld, ensure;
    static PyPtrFn saveThread;
    if (threadStateKept) return;
    if (!ensure) {
        isInitialized = (PyIntFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
        gilHeld = (PyIntFn)dlsym(RTLD_DEFAULT, "PyGILState_Check");
        saveThread = (PyPtrFn)dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
        ensure = (PyIntFn)dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    }
    if (!ensure || !isInitialized || !gilHeld || !saveThread || !isInitialized() || gilHeld()) return;
    threadStateKept = 1;
    (void)ensure();
    (void)saveThread();
}

#define S ((Shim *)c)
#define GUARD(what) keepThreadState(); if (S->failed) return refuse(S, what);

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Shim *s;
    if (!loadApi()) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "cannot load " PYTHONFMU_LIBRARY);
        return NULL;
    }
    s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->api = &api;
    s->name = strdup(instanceName ? instanceName : "");
    s->loggingOn = loggingOn;
    if (functions) {
        s->callbacks = *functions;
        s->userLogger = functions->logger;
        s->userEnv = functions->componentEnvironment;
    }
    s->callbacks.logger = shimLogger;
    s->callbacks.componentEnvironment = s;
    s->inner = api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->callbacks,
                               visible, fmi2True);
    if (!s->inner) {
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

static void clearCategories(Shim *s)
{
    size_t i;
    for (i = 0; i < s->nCategories; i++) free(s->categories[i]);
    s->nCategories = 0;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    S->api->FreeInstance(S->inner);
    clearCategories(S);
    free(S->name);
    free(S);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[])
{
    size_t i;
    S->loggingOn = loggingOn;
    clearCategories(S);
    for (i = 0; i < n && i < MAX_CATEGORIES; i++)
        if (categories[i]) S->categories[S->nCategories++] = strdup(categories[i]);
    /* the inner instance logs everything; the shim filters (see shimLogger) */
    return S->api->SetDebugLogging(S->inner, fmi2True, 0, NULL);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    GUARD("fmi2SetupExperiment")
    return S->api->SetupExperiment(S->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    GUARD("fmi2EnterInitializationMode")
    return S->api->EnterInitializationMode(S->inner);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    fmi2Status st;
    GUARD("fmi2ExitInitializationMode")
    S->paramError = 0;
    st = S->api->ExitInitializationMode(S->inner);
    if (S->paramError && st < fmi2Error) {
        S->failed = 1;
        return fmi2Error;
    }
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c) { return S->api->Terminate(S->inner); }

fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status st = S->api->Reset(S->inner);
    if (st <= fmi2Warning) {
        S->failed = 0;
        S->paramError = 0;
    }
    return st;
}

/* a call the Python side rejected ("invalid call": unknown or mistyped value reference, setting
   an output or a fixed parameter after initialization) returns fmi2Error; nothing was changed */
static fmi2Status checkCall(Shim *s, fmi2Status st)
{
    if (s->callError && st < fmi2Error) st = fmi2Error;
    s->callError = 0;
    return st;
}

/* getters stay available in the error state (to inquire the held outputs), setters do not */
#define GET(Name, T) \
fmi2Status fmi2##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) \
{ keepThreadState(); S->callError = 0; return checkCall(S, S->api->Name(S->inner, vr, nvr, value)); }
GET(GetReal, fmi2Real)
GET(GetInteger, fmi2Integer)
GET(GetBoolean, fmi2Boolean)
GET(GetString, fmi2String)
#undef GET
#define GETSET(Name, T) \
fmi2Status fmi2##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) \
{ GUARD("fmi2" #Name) S->callError = 0; return checkCall(S, S->api->Name(S->inner, vr, nvr, value)); }
GETSET(SetReal, const fmi2Real)
GETSET(SetInteger, const fmi2Integer)
GETSET(SetBoolean, const fmi2Boolean)
GETSET(SetString, const fmi2String)
#undef GETSET

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{ GUARD("fmi2GetFMUstate") return S->api->GetFMUstate(S->inner, state); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{ GUARD("fmi2SetFMUstate") return S->api->SetFMUstate(S->inner, state); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{ return S->api->FreeFMUstate(S->inner, state); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{ GUARD("fmi2SerializedFMUstateSize") return S->api->SerializedFMUstateSize(S->inner, state, size); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{ GUARD("fmi2SerializeFMUstate") return S->api->SerializeFMUstate(S->inner, state, bytes, size); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{ GUARD("fmi2DeSerializeFMUstate") return S->api->DeSerializeFMUstate(S->inner, bytes, size, state); }

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[])
{ GUARD("fmi2GetDirectionalDerivative") return S->api->GetDirectionalDerivative(S->inner, vu, nu, vk, nk, dvk, dvu); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{ GUARD("fmi2SetRealInputDerivatives") return S->api->SetRealInputDerivatives(S->inner, vr, nvr, order, value); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{ GUARD("fmi2GetRealOutputDerivatives") return S->api->GetRealOutputDerivatives(S->inner, vr, nvr, order, value); }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    fmi2Status st;
    GUARD("fmi2DoStep")
    S->paramError = 0;
    st = S->api->DoStep(S->inner, t, h, noSetPrior);
    if (S->paramError && st < fmi2Error) {
        S->failed = 1;
        return fmi2Error;
    }
    return st;
}
fmi2Status fmi2CancelStep(fmi2Component c) { GUARD("fmi2CancelStep") return S->api->CancelStep(S->inner); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ GUARD("fmi2GetStatus") return S->api->GetStatus(S->inner, s, value); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{ GUARD("fmi2GetRealStatus") return S->api->GetRealStatus(S->inner, s, value); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ GUARD("fmi2GetIntegerStatus") return S->api->GetIntegerStatus(S->inner, s, value); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ GUARD("fmi2GetBooleanStatus") return S->api->GetBooleanStatus(S->inner, s, value); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ GUARD("fmi2GetStringStatus") return S->api->GetStringStatus(S->inner, s, value); }
