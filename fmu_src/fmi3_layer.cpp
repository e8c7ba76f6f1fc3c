// The FMI 3.0 entry points, once for every model (see fmi_model.hpp), beside the FMI 2.0 ones of
// fmi2_layer.cpp in the same binary: the same model code serves both standards.
//
// Co-Simulation for every model, Model Exchange for a model with kModel.model_exchange; no
// arrays, clocks, event mode in Co-Simulation, intermediate update or configuration mode. The
// state machine follows the FMI 3.0 standard (sections 3.2 and 4.2, the state tables of each
// interface type; the masks of kAllowed below): every call out of order, with a null array, a
// value count that is not one value per variable, an unknown or mistyped value reference, a
// non-finite Float64, an output to set, a fixed parameter after initialization or a foreign FMU
// state gets fmi3Error and a logged message naming the cause. An FMU state of this layer is not
// one of the FMI 2.0 layer (its layer version differs): the two are never mixed.
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <new>

#include "fmi3Functions.h"
#include "fmi_model.hpp"

namespace {

using quadfmi::Causality;
using quadfmi::kModel;
using quadfmi::Log;
using quadfmi::Status;
using quadfmi::VariableInfo;
using quadfmi::VarType;

// The states of FMI 3.0 that these interface types reach (no Configuration, Reconfiguration,
// IntermediateUpdate or ClockActivation mode).
enum Mode : std::uint32_t {
    kInstantiated = 1u << 0,
    kInitializationMode = 1u << 1,
    kEventMode = 1u << 2,           // Model Exchange only
    kContinuousTimeMode = 1u << 3,  // Model Exchange only
    kStepMode = 1u << 4,            // Co-Simulation only
    kTerminated = 1u << 5,
};
constexpr std::uint32_t kLastMode = kTerminated;

const char* mode_name(std::uint32_t m) {
    switch (m) {
    case kInstantiated: return "Instantiated";
    case kInitializationMode: return "InitializationMode";
    case kEventMode: return "EventMode";
    case kContinuousTimeMode: return "ContinuousTimeMode";
    case kStepMode: return "StepMode";
    case kTerminated: return "Terminated";
    default: return "?";
    }
}

enum InterfaceType : std::uint32_t { kModelExchange = 1, kCoSimulation = 2 };

constexpr std::uint32_t kAnyMode = (kLastMode << 1) - 1;
// fmi3GetFloat64 & co.: every state; in Instantiated only the start values of parameters and
// inputs (check_gettable)
constexpr std::uint32_t kGetMode = kAnyMode;
// fmi3GetDirectionalDerivative (standard: InitializationMode, EventMode, ContinuousTimeMode,
// StepMode, Terminated)
constexpr std::uint32_t kDerivativeMode = kAnyMode & ~kInstantiated;
// fmi3SetFloat64 (continuous inputs also in ContinuousTimeMode) and the other types
constexpr std::uint32_t kSetFloatMode = kInstantiated | kInitializationMode | kEventMode |
                                        kContinuousTimeMode | kStepMode | kTerminated;
constexpr std::uint32_t kSetDiscreteMode = kInstantiated | kInitializationMode | kEventMode |
                                           kStepMode | kTerminated;
constexpr std::uint32_t kBeforeInitialized = kInstantiated | kInitializationMode;
// fmi3GetContinuousStates & co.
constexpr std::uint32_t kMeGetMode = kInitializationMode | kEventMode | kContinuousTimeMode |
                                     kTerminated;

constexpr std::uint32_t kMagic = 0x51464d55u;  // "QFMU"
constexpr std::uint32_t kLayerVersion = 3;     // the FMI 2.0 layer's states are version 2

// The layer's part of an FMU state; the model's data follows at kDataOffset.
struct Header {
    std::uint32_t magic;
    std::uint32_t layer_version;
    char identifier[64];
    char token[64];
    std::uint64_t data_size;
    std::uint32_t data_version;
    std::uint32_t mode;
    std::uint32_t interface_type;  // kModelExchange or kCoSimulation: states do not cross types
    std::uint32_t terminate_requested;  // a discarded fmi3DoStep asked for fmi3Terminate
    double time;
};
constexpr std::size_t kDataOffset = (sizeof(Header) + 15) / 16 * 16;
std::size_t state_size() { return kDataOffset + kModel.data_size; }

void* data_of(Header* h) { return reinterpret_cast<char*>(h) + kDataOffset; }
const void* data_of(const Header* h) { return reinterpret_cast<const char*>(h) + kDataOffset; }

Header* new_state() { return static_cast<Header*>(std::calloc(1, state_size())); }

struct Instance {
    char name[128];
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    InterfaceType type;
    bool logging_on;
    Header* state;
    void* data() { return data_of(state); }
};

void set_defaults(Instance* c) {
    Header& h = *c->state;
    std::memset(c->state, 0, state_size());
    h.magic = kMagic;
    h.layer_version = kLayerVersion;
    std::strncpy(h.identifier, kModel.identifier, sizeof h.identifier - 1);
    std::strncpy(h.token, kModel.guid, sizeof h.token - 1);
    h.data_size = kModel.data_size;
    h.data_version = kModel.data_version;
    h.mode = kInstantiated;
    h.interface_type = c->type;
    quadfmi::model_reset(c->data());
}

// ---------------------------------------------------------------------------------------------
// logging: errors and discards are always reported, other categories only with logging on.
// FMI 3.0's logMessage takes the message as text (not a printf format, unlike FMI 2.0).

void vlog(const Instance* c, fmi3Status status, const char* function, const char* fmt, va_list ap) {
    if (!c || !c->log_message) return;
    if (status < fmi3Discard && !c->logging_on) return;
    char msg[1024];
    int k0 = function ? std::snprintf(msg, sizeof msg, "%s: ", function) : 0;
    if (k0 < 0) k0 = 0;
    std::vsnprintf(msg + k0, sizeof msg - static_cast<std::size_t>(k0), fmt, ap);
    const char* category = status == fmi3Error || status == fmi3Fatal ? "logStatusError"
                           : status == fmi3Discard                    ? "logStatusDiscard"
                                                                      : "logStatusWarning";
    c->log_message(c->environment, status, category, msg);
}

void logmsg(const Instance* c, fmi3Status status, const char* fmt, ...)
    __attribute__((format(printf, 3, 4)));
void logmsg(const Instance* c, fmi3Status status, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, nullptr, fmt, ap);
    va_end(ap);
}

void model_log_sink(const void* instance, Status status, const char* function, const char* fmt,
                    va_list ap) {
    vlog(static_cast<const Instance*>(instance), status == Status::Error ? fmi3Error : fmi3Discard,
         function, fmt, ap);
}

Log model_log(const Instance* c, const char* function) {
    return Log(c, function, model_log_sink, c->name);
}

fmi3Status to_fmi3(Status s) {
    return s == Status::Ok ? fmi3OK : s == Status::Discard ? fmi3Discard : fmi3Error;
}

bool check_mode(Instance* c, const char* fn, std::uint32_t allowed) {
    if (c->state->mode & allowed) return true;
    char list[256] = "";
    for (std::uint32_t m = 1; m <= kLastMode; m <<= 1)
        if (allowed & m) {
            if (list[0]) std::strncat(list, ", ", sizeof list - std::strlen(list) - 1);
            std::strncat(list, mode_name(m), sizeof list - std::strlen(list) - 1);
        }
    logmsg(c, fmi3Error, "%s: call out of order: not allowed in state %s (allowed in: %s)", fn,
           mode_name(c->state->mode), list[0] ? list : "none: the call is never valid here");
    return false;
}

const char* type_name(std::uint32_t t) {
    return t == kCoSimulation ? "Co-Simulation" : "Model Exchange";
}

bool check_type(Instance* c, const char* fn, InterfaceType type) {
    if (c->type == type) return true;
    logmsg(c, fmi3Error, "%s is a %s function but this instance is %s", fn, type_name(type),
           type_name(c->type));
    return false;
}

// Common prologue: null instance, wrong interface type, wrong state.
#define ENTER(fn, allowed)                          \
    Instance* c = static_cast<Instance*>(instance); \
    if (!c) return fmi3Error;                       \
    if (!check_mode(c, fn, allowed)) return fmi3Error

#define ENTER_TYPED(fn, allowed, type)              \
    Instance* c = static_cast<Instance*>(instance); \
    if (!c) return fmi3Error;                       \
    if (!check_type(c, fn, type)) return fmi3Error; \
    if (!check_mode(c, fn, allowed)) return fmi3Error

// Scalar variables only: one value per value reference.
bool check_arrays(Instance* c, const char* fn, const void* vr, std::size_t nvr, const void* value,
                  std::size_t n_values) {
    if (nvr > 0 && (vr == nullptr || value == nullptr)) {
        logmsg(c, fmi3Error, "%s: null value-reference or value array for %zu variables", fn, nvr);
        return false;
    }
    if (n_values != nvr) {
        logmsg(c, fmi3Error,
               "%s: %zu values for %zu value references (every variable of %s is a scalar)", fn,
               n_values, nvr, kModel.identifier);
        return false;
    }
    return true;
}

// The FMI 3.0 type name of a model variable type (Integer variables are Int32).
const char* var_type_name(VarType t) {
    return t == VarType::Real ? "Float64" : t == VarType::Integer ? "Int32" : "Boolean";
}

bool lookup(Instance* c, const char* fn, unsigned vr, VarType type, VariableInfo* info) {
    if (!quadfmi::model_variable(vr, info)) {
        logmsg(c, fmi3Error, "%s: unknown value reference %u for a %s variable", fn, vr,
               var_type_name(type));
        return false;
    }
    if (info->type != type) {
        logmsg(c, fmi3Error, "%s: \"%s\" (vr %u) is a %s variable, not a %s one", fn, info->name,
               vr, var_type_name(info->type), var_type_name(type));
        return false;
    }
    return true;
}

// A get of vr: before fmi3EnterInitializationMode only parameters and inputs have values (their
// start values); the others are computed from them.
bool check_gettable(Instance* c, const char* fn, unsigned vr, VarType type) {
    VariableInfo info;
    if (!lookup(c, fn, vr, type, &info)) return false;
    if (c->state->mode == kInstantiated && info.causality != Causality::Parameter &&
        info.causality != Causality::Input) {
        logmsg(c, fmi3Error,
               "%s: \"%s\" (vr %u) is computed: before fmi3EnterInitializationMode only "
               "parameters and inputs can be read", fn, info.name, vr);
        return false;
    }
    return true;
}

bool check_settable(Instance* c, const char* fn, unsigned vr, VarType type, double value) {
    VariableInfo info;
    if (vr == quadfmi::kTimeValueReference) {
        logmsg(c, fmi3Error, "%s: \"time\" (vr %u) is the independent variable and cannot be set",
               fn, vr);
        return false;
    }
    if (!lookup(c, fn, vr, type, &info)) return false;
    if (!std::isfinite(value)) {
        logmsg(c, fmi3Error, "%s: non-finite value %g for \"%s\" (vr %u) rejected", fn, value,
               info.name, vr);
        return false;
    }
    if (info.causality == Causality::Output || info.causality == Causality::Local) {
        logmsg(c, fmi3Error, "%s: \"%s\" (vr %u) is not an input or a parameter and cannot be set",
               fn, info.name, vr);
        return false;
    }
    if (info.causality == Causality::Parameter && !(c->state->mode & kBeforeInitialized)) {
        logmsg(c, fmi3Error,
               "%s: parameter \"%s\" (vr %u) is fixed: it can only be set before "
               "fmi3ExitInitializationMode",
               fn, info.name, vr);
        return false;
    }
    return true;
}

template <typename T>
fmi3Status get_discrete(fmi3Instance instance, const char* fn, VarType type,
                        const fmi3ValueReference vr[], std::size_t nvr, T value[],
                        std::size_t n_values) {
    ENTER(fn, kGetMode);
    if (!check_arrays(c, fn, vr, nvr, value, n_values)) return fmi3Error;
    for (std::size_t i = 0; i < nvr; ++i) {
        if (!check_gettable(c, fn, vr[i], type)) return fmi3Error;
        const double v = quadfmi::model_get_discrete(c->data(), vr[i]);
        value[i] = type == VarType::Boolean ? static_cast<T>(v != 0.0) : static_cast<T>(v);
    }
    return fmi3OK;
}

template <typename T>
fmi3Status set_discrete(fmi3Instance instance, const char* fn, VarType type,
                        const fmi3ValueReference vr[], std::size_t nvr, const T value[],
                        std::size_t n_values) {
    ENTER(fn, kSetDiscreteMode);
    if (!check_arrays(c, fn, vr, nvr, value, n_values)) return fmi3Error;
    for (std::size_t i = 0; i < nvr; ++i) {
        const double v = type == VarType::Boolean ? (value[i] ? 1.0 : 0.0)
                                                  : static_cast<double>(value[i]);
        if (!check_settable(c, fn, vr[i], type, v)) return fmi3Error;  // values before i are set
        quadfmi::model_set(c->data(), vr[i], v);
    }
    return fmi3OK;
}

// A variable type no model has (Float32, Int8 ... UInt64, String, Binary, Clock): only the
// empty get/set succeeds.
fmi3Status no_variables(fmi3Instance instance, const char* fn, std::uint32_t allowed,
                        const char* type, const fmi3ValueReference vr[], std::size_t nvr,
                        const void* value, std::size_t n_values) {
    ENTER(fn, allowed);
    if (!check_arrays(c, fn, vr, nvr, value, n_values)) return fmi3Error;
    if (nvr > 0) {
        logmsg(c, fmi3Error, "%s: unknown value reference %u (%s has no %s variables)", fn, vr[0],
               kModel.identifier, type);
        return fmi3Error;
    }
    return fmi3OK;
}

// A function of an FMI 3.0 feature this FMU does not have (its modelDescription.xml says so).
fmi3Status not_provided(fmi3Instance instance, const char* fn, std::uint32_t allowed,
                        const char* why) {
    ENTER(fn, allowed);
    logmsg(c, fmi3Error, "%s: not provided (%s)", fn, why);
    return fmi3Error;
}

// ---------------------------------------------------------------------------------------------
// FMU state

bool header_matches(const Header& h) {
    return h.magic == kMagic && h.layer_version == kLayerVersion &&
           std::strncmp(h.identifier, kModel.identifier, sizeof h.identifier) == 0 &&
           std::strncmp(h.token, kModel.guid, sizeof h.token) == 0 &&
           h.data_size == kModel.data_size && h.data_version == kModel.data_version;
}

const char* check_state(Instance* c, const char* fn, const Header* s, bool own_type) {
    if (!s) return "null FMU state";
    if (s->magic != kMagic) return "not an FMU state of this layer (foreign FMU state)";
    if (s->layer_version != kLayerVersion)
        return "an FMU state of another FMI version's layer (FMI 2.0 and 3.0 states do not mix)";
    if (!header_matches(*s)) {
        char id[65];
        std::memcpy(id, s->identifier, 64);
        id[64] = '\0';
        logmsg(c, fmi3Error, "%s: the FMU state belongs to \"%s\", not to this %s (token %s)", fn,
               id, kModel.identifier, kModel.guid);
        return "";
    }
    const std::uint32_t m = s->mode;
    if ((m & kAnyMode) == 0 || (m & (m - 1)) != 0) return "the FMU state's mode is not a state of the standard";
    if (s->interface_type != kModelExchange && s->interface_type != kCoSimulation)
        return "the FMU state's interface type is neither Model Exchange nor Co-Simulation";
    if (own_type && s->interface_type != c->type) {
        logmsg(c, fmi3Error, "%s: the FMU state belongs to a %s instance, this one is %s", fn,
               type_name(s->interface_type), type_name(c->type));
        return "";
    }
    const std::uint32_t type_modes = s->interface_type == kCoSimulation
                                         ? kBeforeInitialized | kStepMode | kTerminated
                                         : kBeforeInitialized | kEventMode | kContinuousTimeMode |
                                               kTerminated;
    if (!(m & type_modes)) return "the FMU state's mode is not a state of its interface type";
    if (!std::isfinite(s->time)) return "the FMU state's time is not finite";
    if (s->terminate_requested > 1) return "the FMU state's terminate flag is not 0 or 1";
    const Log log = model_log(c, fn);
    if (quadfmi::model_check_state(data_of(s), !(m & kBeforeInitialized), log) != Status::Ok)
        return "";  // the model logged why
    return nullptr;
}

bool check_state_slot(Instance* c, const char* fn, fmi3FMUState* slot) {
    if (!slot) {
        logmsg(c, fmi3Error, "%s: null FMUState pointer", fn);
        return false;
    }
    if (*slot && !header_matches(*static_cast<const Header*>(*slot))) {
        logmsg(c, fmi3Error, "%s: *FMUState is not a %s FMU state", fn, kModel.identifier);
        return false;
    }
    return true;
}

bool state_ok(Instance* c, const char* fn, const Header* s, bool own_type) {
    const char* why = check_state(c, fn, s, own_type);
    if (!why) return true;
    if (why[0]) logmsg(c, fmi3Error, "%s: %s", fn, why);
    return false;
}

// An array of exactly n_states entries.
bool check_states_array(Instance* c, const char* fn, const void* x, size_t nx, const char* what) {
    const size_t n = kModel.model_exchange->n_states;
    if (x && nx == n) return true;
    logmsg(c, fmi3Error, "%s: expected an array of %zu %s, got %zu%s", fn, n, what, nx,
           x ? "" : " (null)");
    return false;
}

// A null FMI 3.0 output argument.
bool check_outputs(Instance* c, const char* fn, std::initializer_list<const void*> outputs) {
    for (const void* p : outputs)
        if (!p) {
            logmsg(c, fmi3Error, "%s: null output argument", fn);
            return false;
        }
    return true;
}

Instance* instantiate(fmi3String instanceName, fmi3String token, InterfaceType type,
                      fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                      fmi3LogMessageCallback log_message, const char* fn) {
    auto fail = [&](const char* why) -> Instance* {
        if (log_message) {
            char msg[256];
            std::snprintf(msg, sizeof msg, "%s: %s", fn, why);
            log_message(environment, fmi3Error, "logStatusError", msg);
        }
        return nullptr;
    };
    if (!instanceName || !instanceName[0]) return fail("missing instance name");
    if (type == kModelExchange && !kModel.model_exchange)
        return fail("this FMU has no Model Exchange interface (Co-Simulation only)");
    if (!token || std::strcmp(token, kModel.guid) != 0)
        return fail("instantiationToken does not match this binary's modelDescription.xml");
    Instance* c = new (std::nothrow) Instance;
    if (!c) return fail("out of memory");
    c->state = new_state();
    if (!c->state) {
        delete c;
        return fail("out of memory");
    }
    std::memset(c->name, 0, sizeof c->name);
    std::strncpy(c->name, instanceName, sizeof c->name - 1);
    c->environment = environment;
    c->log_message = log_message;
    c->type = type;
    c->logging_on = loggingOn;
    set_defaults(c);
    return c;
}

}  // namespace

extern "C" {

// ---------------------------------------------------------------------------------------------
// common functions

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ENTER("fmi3SetDebugLogging", kAnyMode);
    if (nCategories > 0 && !categories) {
        logmsg(c, fmi3Error, "fmi3SetDebugLogging: null categories array");
        return fmi3Error;
    }
    for (size_t i = 0; i < nCategories; ++i) {
        const char* cat = categories[i];
        if (!cat || (std::strcmp(cat, "logStatusError") && std::strcmp(cat, "logStatusDiscard") &&
                     std::strcmp(cat, "logStatusWarning"))) {
            logmsg(c, fmi3Error, "fmi3SetDebugLogging: unknown log category \"%s\"", cat ? cat : "(null)");
            return fmi3Error;
        }
    }
    c->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String /*resourcePath: never read*/,
                                          fmi3Boolean /*visible*/, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return instantiate(instanceName, instantiationToken, kModelExchange, loggingOn,
                       instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String /*resourcePath*/, fmi3Boolean /*visible*/,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean /*earlyReturnAllowed: never returns early*/,
                                         const fmi3ValueReference /*requiredIntermediateVariables*/[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback /*intermediateUpdate*/) {
    const char* fn = "fmi3InstantiateCoSimulation";
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage) {
            char msg[256];
            std::snprintf(msg, sizeof msg, "%s: %s", fn,
                          eventModeUsed ? "eventModeUsed = true but the FMU has no event mode (hasEventMode=false)"
                                        : "intermediate variables requested but the FMU has none");
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", msg);
        }
        return nullptr;
    }
    return instantiate(instanceName, instantiationToken, kCoSimulation, loggingOn,
                       instanceEnvironment, logMessage, fn);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String /*instanceName*/, fmi3String /*token*/,
                                               fmi3String /*resourcePath*/, fmi3Boolean /*visible*/,
                                               fmi3Boolean /*loggingOn*/,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback, fmi3LockPreemptionCallback,
                                               fmi3UnlockPreemptionCallback) {
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution interface");
    return nullptr;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance* c = static_cast<Instance*>(instance);
    if (!c) return;
    std::free(c->state);
    delete c;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean /*toleranceDefined*/,
                                       fmi3Float64 /*tolerance*/, fmi3Float64 startTime,
                                       fmi3Boolean /*stopTimeDefined*/, fmi3Float64 /*stopTime*/) {
    ENTER("fmi3EnterInitializationMode", kInstantiated);
    if (!std::isfinite(startTime)) {
        logmsg(c, fmi3Error, "fmi3EnterInitializationMode: non-finite start time");
        return fmi3Error;
    }
    c->state->time = startTime;
    c->state->mode = kInitializationMode;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER("fmi3ExitInitializationMode", kInitializationMode);
    const Log log = model_log(c, "fmi3ExitInitializationMode");
    const Status st = quadfmi::model_initialize(c->data(), c->state->time, log);
    if (st != Status::Ok) return fmi3Error;  // stays in InitializationMode: parameters can be corrected
    c->state->mode = c->type == kCoSimulation ? kStepMode : kEventMode;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ENTER_TYPED("fmi3EnterEventMode", kContinuousTimeMode, kModelExchange);
    c->state->mode = kEventMode;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER("fmi3Terminate", kEventMode | kContinuousTimeMode | kStepMode);
    c->state->mode = kTerminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER("fmi3Reset", kAnyMode);
    set_defaults(c);
    return fmi3OK;
}

// ---------------------------------------------------------------------------------------------
// getting and setting variable values

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    ENTER("fmi3GetFloat64", kGetMode);
    if (!check_arrays(c, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    bool has_time = false;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == quadfmi::kTimeValueReference) {
            has_time = true;
            continue;
        }
        if (!check_gettable(c, "fmi3GetFloat64", vr[i], VarType::Real)) return fmi3Error;
    }
    const Log log = model_log(c, "fmi3GetFloat64");
    if (!has_time) return to_fmi3(quadfmi::model_get_real(c->data(), vr, nvr, values, log));
    for (size_t i = 0; i < nvr; ++i) {  // the independent variable among the model's
        if (vr[i] == quadfmi::kTimeValueReference) {
            values[i] = c->state->time;
            continue;
        }
        const Status st = quadfmi::model_get_real(c->data(), &vr[i], 1, &values[i], log);
        if (st != Status::Ok) return to_fmi3(st);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    ENTER("fmi3SetFloat64", kSetFloatMode);
    if (!check_arrays(c, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (!check_settable(c, "fmi3SetFloat64", vr[i], VarType::Real, values[i]))
            return fmi3Error;  // the values before i are set, the rest are not
        quadfmi::model_set(c->data(), vr[i], values[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    return get_discrete(instance, "fmi3GetInt32", VarType::Integer, vr, nvr, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    return set_discrete(instance, "fmi3SetInt32", VarType::Integer, vr, nvr, values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    return get_discrete(instance, "fmi3GetBoolean", VarType::Boolean, vr, nvr, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    return set_discrete(instance, "fmi3SetBoolean", VarType::Boolean, vr, nvr, values, nValues);
}

// the types no model has
#define NO_VARIABLES(Type, CType)                                                                   \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                             CType values[], size_t nValues) {                                      \
        return no_variables(instance, "fmi3Get" #Type, kGetMode, #Type, vr, nvr, values, nValues);  \
    }                                                                                               \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                             const CType values[], size_t nValues) {                                \
        return no_variables(instance, "fmi3Set" #Type, kSetDiscreteMode, #Type, vr, nvr, values,    \
                            nValues);                                                               \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)
#undef NO_VARIABLES

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables(instance, "fmi3GetBinary", kGetMode, "Binary", vr, nvr, values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables(instance, "fmi3SetBinary", kSetDiscreteMode, "Binary", vr, nvr, values, nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    return no_variables(instance, "fmi3GetClock", kGetMode, "Clock", vr, nvr, values, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    return no_variables(instance, "fmi3SetClock", kSetDiscreteMode, "Clock", vr, nvr, values, nvr);
}

// ---------------------------------------------------------------------------------------------
// variable dependencies, partial derivatives, configuration mode, clocks: not provided

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference,
                                               size_t*) {
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies", kAnyMode,
                        "the dependencies are in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference, size_t[],
                                       fmi3ValueReference[], size_t[], fmi3DependencyKind[],
                                       size_t) {
    return not_provided(instance, "fmi3GetVariableDependencies", kAnyMode,
                        "the dependencies are in modelDescription.xml only");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                        const fmi3ValueReference[], size_t, const fmi3Float64[],
                                        size_t, fmi3Float64[], size_t) {
    return not_provided(instance, "fmi3GetDirectionalDerivative", kDerivativeMode,
                        "providesDirectionalDerivatives=false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3ValueReference[], size_t, const fmi3Float64[],
                                    size_t, fmi3Float64[], size_t) {
    return not_provided(instance, "fmi3GetAdjointDerivative", kDerivativeMode,
                        "providesAdjointDerivatives=false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode", kAnyMode,
                        "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    // only in ConfigurationMode or ReconfigurationMode, which are never entered
    return not_provided(instance, "fmi3ExitConfigurationMode", 0u, "no configuration mode");
}

#define NO_CLOCKS(signature, name)                                                   \
    fmi3Status signature {                                                           \
        return not_provided(instance, name, kAnyMode, "the FMU has no clocks");       \
    }
NO_CLOCKS(fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                 fmi3Float64[], fmi3IntervalQualifier[]),
          "fmi3GetIntervalDecimal")
NO_CLOCKS(fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  fmi3UInt64[], fmi3UInt64[], fmi3IntervalQualifier[]),
          "fmi3GetIntervalFraction")
NO_CLOCKS(fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Float64[]),
          "fmi3GetShiftDecimal")
NO_CLOCKS(fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               fmi3UInt64[], fmi3UInt64[]),
          "fmi3GetShiftFraction")
NO_CLOCKS(fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                 const fmi3Float64[]),
          "fmi3SetIntervalDecimal")
NO_CLOCKS(fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  const fmi3UInt64[], const fmi3UInt64[]),
          "fmi3SetIntervalFraction")
NO_CLOCKS(fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                              const fmi3Float64[]),
          "fmi3SetShiftDecimal")
NO_CLOCKS(fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               const fmi3UInt64[], const fmi3UInt64[]),
          "fmi3SetShiftFraction")
NO_CLOCKS(fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference, fmi3Float64),
          "fmi3ActivateModelPartition")
#undef NO_CLOCKS

// ---------------------------------------------------------------------------------------------
// FMU state: a copy of the instance's state block (header + model data)

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    ENTER("fmi3GetFMUState", kAnyMode);
    if (!check_state_slot(c, "fmi3GetFMUState", FMUState)) return fmi3Error;
    Header* saved = *FMUState ? static_cast<Header*>(*FMUState) : new_state();
    if (!saved) {
        logmsg(c, fmi3Error, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    std::memcpy(saved, c->state, state_size());
    *FMUState = saved;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER("fmi3SetFMUState", kAnyMode);
    const Header* saved = static_cast<const Header*>(FMUState);
    if (!state_ok(c, "fmi3SetFMUState", saved, true)) return fmi3Error;
    std::memcpy(c->state, saved, state_size());
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    ENTER("fmi3FreeFMUState", kAnyMode);
    if (!check_state_slot(c, "fmi3FreeFMUState", FMUState)) return fmi3Error;
    std::free(*FMUState);
    *FMUState = nullptr;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    ENTER("fmi3SerializedFMUStateSize", kAnyMode);
    if (!FMUState || !size) {
        logmsg(c, fmi3Error, "fmi3SerializedFMUStateSize: null argument");
        return fmi3Error;
    }
    *size = state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    ENTER("fmi3SerializeFMUState", kAnyMode);
    const Header* saved = static_cast<const Header*>(FMUState);
    if (!saved || !serializedState || !header_matches(*saved)) {
        logmsg(c, fmi3Error, "fmi3SerializeFMUState: null argument or foreign FMU state");
        return fmi3Error;
    }
    if (size < state_size()) {
        logmsg(c, fmi3Error, "fmi3SerializeFMUState: buffer of %zu bytes is too small (%zu needed)",
               size, state_size());
        return fmi3Error;
    }
    std::memcpy(serializedState, saved, state_size());
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState* FMUState) {
    ENTER("fmi3DeserializeFMUState", kAnyMode);
    if (!serializedState) {
        logmsg(c, fmi3Error, "fmi3DeserializeFMUState: null serializedState");
        return fmi3Error;
    }
    if (!check_state_slot(c, "fmi3DeserializeFMUState", FMUState)) return fmi3Error;
    if (size != state_size()) {
        logmsg(c, fmi3Error, "fmi3DeserializeFMUState: %zu bytes is not a %s FMU state (%zu expected)",
               size, kModel.identifier, state_size());
        return fmi3Error;
    }
    Header* tmp = new_state();
    if (!tmp) {
        logmsg(c, fmi3Error, "fmi3DeserializeFMUState: out of memory");
        return fmi3Error;
    }
    std::memcpy(tmp, serializedState, size);
    if (!state_ok(c, "fmi3DeserializeFMUState", tmp, false)) {
        std::free(tmp);
        return fmi3Error;
    }
    Header* saved = static_cast<Header*>(*FMUState);
    if (saved) {
        std::memcpy(saved, tmp, size);
        std::free(tmp);
    } else {
        *FMUState = tmp;
    }
    return fmi3OK;
}

// ---------------------------------------------------------------------------------------------
// event mode (Model Exchange only: Co-Simulation instances have no event mode)

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(instance, "fmi3EvaluateDiscreteStates", kAnyMode,
                        "providesEvaluateDiscreteStates=false: there are no discrete states");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    ENTER_TYPED("fmi3UpdateDiscreteStates", kEventMode, kModelExchange);
    if (!check_outputs(c, "fmi3UpdateDiscreteStates",
                       {discreteStatesNeedUpdate, terminateSimulation,
                        nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged,
                        nextEventTimeDefined, nextEventTime}))
        return fmi3Error;
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

// ---------------------------------------------------------------------------------------------
// Model Exchange (only instances of a model with kModel.model_exchange exist with this type)

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ENTER_TYPED("fmi3EnterContinuousTimeMode", kEventMode, kModelExchange);
    c->state->mode = kContinuousTimeMode;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    ENTER_TYPED("fmi3CompletedIntegratorStep", kContinuousTimeMode, kModelExchange);
    if (!check_outputs(c, "fmi3CompletedIntegratorStep", {enterEventMode, terminateSimulation}))
        return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    const Log log = model_log(c, "fmi3CompletedIntegratorStep");
    if (kModel.model_exchange->completed_integrator_step(c->data(), log) != Status::Ok) {
        *terminateSimulation = fmi3True;
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ENTER_TYPED("fmi3SetTime", kEventMode | kContinuousTimeMode, kModelExchange);
    if (!std::isfinite(time)) {
        logmsg(c, fmi3Error, "fmi3SetTime: non-finite time");
        return fmi3Error;
    }
    c->state->time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    ENTER_TYPED("fmi3SetContinuousStates", kContinuousTimeMode, kModelExchange);
    if (!check_states_array(c, "fmi3SetContinuousStates", x, nx, "states")) return fmi3Error;
    for (size_t i = 0; i < nx; ++i)
        if (!std::isfinite(x[i])) {
            VariableInfo info;
            quadfmi::model_variable(kModel.model_exchange->state_vr[i], &info);
            logmsg(c, fmi3Error, "fmi3SetContinuousStates: non-finite value for state \"%s\" rejected",
                   info.name);
            return fmi3Error;
        }
    kModel.model_exchange->set_states(c->data(), x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nx) {
    ENTER_TYPED("fmi3GetContinuousStateDerivatives", kMeGetMode, kModelExchange);
    if (!check_states_array(c, "fmi3GetContinuousStateDerivatives", derivatives, nx, "derivatives"))
        return fmi3Error;
    const Log log = model_log(c, "fmi3GetContinuousStateDerivatives");
    return to_fmi3(kModel.model_exchange->get_derivatives(c->data(), derivatives, log));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 /*eventIndicators*/[], size_t ni) {
    ENTER_TYPED("fmi3GetEventIndicators", kMeGetMode, kModelExchange);
    if (ni != 0) {
        logmsg(c, fmi3Error, "fmi3GetEventIndicators: %s has 0 event indicators, %zu requested",
               kModel.identifier, ni);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    ENTER_TYPED("fmi3GetContinuousStates", kMeGetMode, kModelExchange);
    if (!check_states_array(c, "fmi3GetContinuousStates", x, nx, "states")) return fmi3Error;
    kModel.model_exchange->get_states(c->data(), x);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    ENTER_TYPED("fmi3GetNominalsOfContinuousStates", kMeGetMode, kModelExchange);
    if (!check_states_array(c, "fmi3GetNominalsOfContinuousStates", nominals, nx, "nominals"))
        return fmi3Error;
    for (size_t i = 0; i < nx; ++i) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    ENTER_TYPED("fmi3GetNumberOfEventIndicators", kAnyMode, kModelExchange);
    if (!check_outputs(c, "fmi3GetNumberOfEventIndicators", {nEventIndicators})) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    ENTER_TYPED("fmi3GetNumberOfContinuousStates", kAnyMode, kModelExchange);
    if (!check_outputs(c, "fmi3GetNumberOfContinuousStates", {nContinuousStates})) return fmi3Error;
    *nContinuousStates = kModel.model_exchange->n_states;
    return fmi3OK;
}

// ---------------------------------------------------------------------------------------------
// Co-Simulation

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    // leaves event mode, which a Co-Simulation instance of this FMU never enters
    ENTER_TYPED("fmi3EnterStepMode", 0u, kCoSimulation);
    return fmi3Error;  // not reached: check_mode refuses every state
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3Int32[], fmi3Float64[], size_t) {
    ENTER_TYPED("fmi3GetOutputDerivatives", kStepMode | kTerminated, kCoSimulation);
    logmsg(c, fmi3Error, "fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    ENTER_TYPED("fmi3DoStep", kStepMode, kCoSimulation);
    if (!check_outputs(c, "fmi3DoStep",
                       {eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime}))
        return fmi3Error;
    Header& s = *c->state;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = s.terminate_requested ? fmi3True : fmi3False;
    *lastSuccessfulTime = s.time;
    if (s.terminate_requested) {
        logmsg(c, fmi3Error,
               "fmi3DoStep: the previous step was discarded with terminateSimulation = true at "
               "t = %.17g: only fmi3Terminate, fmi3Reset or fmi3SetFMUState continue", s.time);
        return fmi3Error;
    }
    if (!std::isfinite(h) || !(h > 0.0)) {
        logmsg(c, fmi3Error, "fmi3DoStep: communication step size h = %g must be positive and finite", h);
        return fmi3Error;
    }
    if (!std::isfinite(t) || std::fabs(t - s.time) > 1e-9 * (1.0 + std::fabs(s.time))) {
        logmsg(c, fmi3Error,
               "fmi3DoStep: communication point t = %.17g does not match the FMU's time %.17g", t, s.time);
        return fmi3Error;
    }
    const Log log = model_log(c, "fmi3DoStep");
    double reached = t;
    const Status st = quadfmi::model_step(c->data(), t, h, &reached, log);
    if (st == Status::Error) return fmi3Error;  // refused: nothing changed
    if (st == Status::Discard) {
        // the model got to `reached` and cannot go on: the importer must terminate
        s.time = reached;
        s.terminate_requested = 1;
        *terminateSimulation = fmi3True;
        *lastSuccessfulTime = reached;
        return fmi3Discard;
    }
    s.time = t + h;
    *lastSuccessfulTime = s.time;
    return fmi3OK;
}

}  // extern "C"
