// The FMI 2.0 entry points, once for every model (see fmi_model.hpp).
//
// The state machine follows the FMI 2.0 standard (sections 3.2.3 and 4.2.4); every call out of
// order, with a null or too-short array, an unknown or mistyped value reference, a non-finite
// Real, an output to set, a fixed parameter after initialization or a foreign FMU state gets
// fmi2Error and a logged message naming the cause. No global mutable state: an instance owns
// its Instance object, whose `state` block (header + the model's data) is also the FMU state.
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "fmi2Functions.h"
#include "fmi_model.hpp"

namespace {

using quadfmi::Causality;
using quadfmi::kModel;
using quadfmi::Log;
using quadfmi::Status;
using quadfmi::VariableInfo;
using quadfmi::VarType;

enum Mode : std::uint32_t {
    kInstantiated = 1u << 0,
    kInitializationMode = 1u << 1,
    kEventMode = 1u << 2,
    kContinuousTimeMode = 1u << 3,
    kStepComplete = 1u << 4,
    kStepFailed = 1u << 5,
    kTerminated = 1u << 6,
    kError = 1u << 7,
};

const char* mode_name(std::uint32_t m) {
    switch (m) {
    case kInstantiated: return "Instantiated";
    case kInitializationMode: return "InitializationMode";
    case kEventMode: return "EventMode";
    case kContinuousTimeMode: return "ContinuousTimeMode";
    case kStepComplete: return "StepComplete";
    case kStepFailed: return "StepFailed";
    case kTerminated: return "Terminated";
    case kError: return "Error";
    default: return "?";
    }
}

constexpr std::uint32_t kAnyMode = kInstantiated | kInitializationMode | kEventMode |
                                   kContinuousTimeMode | kStepComplete | kStepFailed |
                                   kTerminated | kError;
constexpr std::uint32_t kGetMode = kAnyMode & ~kInstantiated;
constexpr std::uint32_t kBeforeInitialized = kInstantiated | kInitializationMode;

constexpr std::uint32_t kMagic = 0x51464d55u;  // "QFMU"
constexpr std::uint32_t kLayerVersion = 2;

// The layer's part of an FMU state; the model's data follows at kDataOffset. The identifier
// and GUID make a state of another FMU (or another build of this one) recognisable.
struct Header {
    std::uint32_t magic;
    std::uint32_t layer_version;
    char identifier[64];
    char guid[64];
    std::uint64_t data_size;
    std::uint32_t data_version;
    std::uint32_t mode;
    std::uint32_t fmu_type;  // fmi2ModelExchange or fmi2CoSimulation: states do not cross types
    std::uint32_t terminate_requested;
    double time;
    double last_successful_time;
};
constexpr std::size_t kDataOffset = (sizeof(Header) + 15) / 16 * 16;
std::size_t state_size() { return kDataOffset + kModel.data_size; }

void* data_of(Header* h) { return reinterpret_cast<char*>(h) + kDataOffset; }
const void* data_of(const Header* h) { return reinterpret_cast<const char*>(h) + kDataOffset; }

Header* new_state() { return static_cast<Header*>(std::calloc(1, state_size())); }

struct Instance {
    char name[128];
    fmi2CallbackFunctions cb;
    fmi2Type type;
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
    std::strncpy(h.guid, kModel.guid, sizeof h.guid - 1);
    h.data_size = kModel.data_size;
    h.data_version = kModel.data_version;
    h.mode = kInstantiated;
    h.fmu_type = static_cast<std::uint32_t>(c->type);
    quadfmi::model_reset(c->data());
}

// ---------------------------------------------------------------------------------------------
// logging: errors and discards are always reported, other categories only with logging on

void vlog(const Instance* c, fmi2Status status, const char* function, const char* fmt, va_list ap) {
    if (!c || !c->cb.logger) return;
    if (status < fmi2Discard && !c->logging_on) return;
    char raw[1024];
    int k0 = function ? std::snprintf(raw, sizeof raw, "%s: ", function) : 0;
    if (k0 < 0) k0 = 0;
    std::vsnprintf(raw + k0, sizeof raw - static_cast<std::size_t>(k0), fmt, ap);
    // the logger's message is a printf format: escape '%'
    char msg[2 * sizeof raw];
    std::size_t k = 0;
    for (const char* p = raw; *p && k + 2 < sizeof msg; ++p) {
        if (*p == '%') msg[k++] = '%';
        msg[k++] = *p;
    }
    msg[k] = '\0';
    const char* category = status == fmi2Error || status == fmi2Fatal ? "logStatusError"
                           : status == fmi2Discard                    ? "logStatusDiscard"
                                                                      : "logStatusWarning";
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, msg);
}

void logmsg(const Instance* c, fmi2Status status, const char* fmt, ...)
    __attribute__((format(printf, 3, 4)));
void logmsg(const Instance* c, fmi2Status status, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, nullptr, fmt, ap);
    va_end(ap);
}

// The sink of the quadfmi::Log handed to the model functions.
void model_log_sink(const void* instance, Status status, const char* function, const char* fmt,
                    va_list ap) {
    vlog(static_cast<const Instance*>(instance), status == Status::Error ? fmi2Error : fmi2Discard,
         function, fmt, ap);
}

Log model_log(const Instance* c, const char* function) {
    return Log(c, function, model_log_sink, c->name);
}

fmi2Status to_fmi2(Status s) {
    return s == Status::Ok ? fmi2OK : s == Status::Discard ? fmi2Discard : fmi2Error;
}

bool check_mode(Instance* c, const char* fn, std::uint32_t allowed) {
    if (c->state->mode & allowed) return true;
    char list[256] = "";
    for (std::uint32_t m = 1; m <= kError; m <<= 1)
        if (allowed & m) {
            if (list[0]) std::strncat(list, ", ", sizeof list - std::strlen(list) - 1);
            std::strncat(list, mode_name(m), sizeof list - std::strlen(list) - 1);
        }
    logmsg(c, fmi2Error, "%s: call out of order: not allowed in state %s (allowed in: %s)", fn,
           mode_name(c->state->mode), list[0] ? list : "none: the call is never valid here");
    return false;
}

const char* type_name(fmi2Type t) {
    return t == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange";
}

bool check_type(Instance* c, const char* fn, fmi2Type type) {
    if (c->type == type) return true;
    logmsg(c, fmi2Error, "%s is a %s function but this instance is %s", fn, type_name(type),
           type_name(c->type));
    return false;
}

// Common prologue: null instance, wrong interface type, wrong state.
#define ENTER(fn, allowed)                           \
    Instance* c = static_cast<Instance*>(component); \
    if (!c) return fmi2Error;                        \
    if (!check_mode(c, fn, allowed)) return fmi2Error

#define ENTER_TYPED(fn, allowed, type)               \
    Instance* c = static_cast<Instance*>(component); \
    if (!c) return fmi2Error;                        \
    if (!check_type(c, fn, type)) return fmi2Error;  \
    if (!check_mode(c, fn, allowed)) return fmi2Error

bool check_array(Instance* c, const char* fn, const void* vr, std::size_t nvr, const void* value) {
    if (nvr > 0 && (vr == nullptr || value == nullptr)) {
        logmsg(c, fmi2Error, "%s: null value-reference or value array for %zu variables", fn, nvr);
        return false;
    }
    return true;
}

const char* var_type_name(VarType t) {
    return t == VarType::Real ? "Real" : t == VarType::Integer ? "Integer" : "Boolean";
}

// The variable behind vr when it exists and has the requested type; else logged, false.
bool lookup(Instance* c, const char* fn, unsigned vr, VarType type, VariableInfo* info) {
    if (!quadfmi::model_variable(vr, info)) {
        logmsg(c, fmi2Error, "%s: unknown value reference %u for a %s variable", fn, vr,
               var_type_name(type));
        return false;
    }
    if (info->type != type) {
        logmsg(c, fmi2Error, "%s: \"%s\" (vr %u) is a %s variable, not a %s one", fn, info->name,
               vr, var_type_name(info->type), var_type_name(type));
        return false;
    }
    return true;
}

// A set of vr to value: a Real must be finite, and the variable an input, or a parameter before
// initialization ends.
bool check_settable(Instance* c, const char* fn, unsigned vr, VarType type, double value) {
    VariableInfo info;
    if (!lookup(c, fn, vr, type, &info)) return false;
    if (!std::isfinite(value)) {
        logmsg(c, fmi2Error, "%s: non-finite value %g for \"%s\" (vr %u) rejected", fn, value,
               info.name, vr);
        return false;
    }
    if (info.causality == Causality::Output || info.causality == Causality::Local) {
        logmsg(c, fmi2Error, "%s: \"%s\" (vr %u) is not an input or a parameter and cannot be set",
               fn, info.name, vr);
        return false;
    }
    if (info.causality == Causality::Parameter && !(c->state->mode & kBeforeInitialized)) {
        logmsg(c, fmi2Error,
               "%s: parameter \"%s\" (vr %u) is fixed: it can only be set before "
               "fmi2ExitInitializationMode",
               fn, info.name, vr);
        return false;
    }
    return true;
}

template <typename T>
fmi2Status get_discrete(fmi2Component component, const char* fn, VarType type,
                        const fmi2ValueReference vr[], std::size_t nvr, T value[]) {
    ENTER(fn, kGetMode);
    if (!check_array(c, fn, vr, nvr, value)) return fmi2Error;
    for (std::size_t i = 0; i < nvr; ++i) {
        VariableInfo info;
        if (!lookup(c, fn, vr[i], type, &info)) return fmi2Error;
        const double v = quadfmi::model_get_discrete(c->data(), vr[i]);
        value[i] = type == VarType::Boolean ? static_cast<T>(v != 0.0 ? fmi2True : fmi2False)
                                            : static_cast<T>(v);
    }
    return fmi2OK;
}

template <typename T>
fmi2Status set_discrete(fmi2Component component, const char* fn, VarType type,
                        const fmi2ValueReference vr[], std::size_t nvr, const T value[]) {
    ENTER(fn, kInstantiated | kInitializationMode | kEventMode | kStepComplete);
    if (!check_array(c, fn, vr, nvr, value)) return fmi2Error;
    for (std::size_t i = 0; i < nvr; ++i) {
        const double v = type == VarType::Boolean ? (value[i] != fmi2False ? 1.0 : 0.0)
                                                  : static_cast<double>(value[i]);
        if (!check_settable(c, fn, vr[i], type, v)) return fmi2Error;  // values before i are set
        quadfmi::model_set(c->data(), vr[i], v);
    }
    return fmi2OK;
}

// No model has String variables: only the empty get/set succeeds.
fmi2Status no_strings(fmi2Component component, const char* fn, std::uint32_t allowed,
                      const fmi2ValueReference vr[], std::size_t nvr, const void* value) {
    ENTER(fn, allowed);
    if (!check_array(c, fn, vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        logmsg(c, fmi2Error, "%s: unknown value reference %u (%s has no String variables)", fn, vr[0],
               kModel.identifier);
        return fmi2Error;
    }
    return fmi2OK;
}

// ---------------------------------------------------------------------------------------------
// FMU state

bool header_matches(const Header& h) {
    return h.magic == kMagic && h.layer_version == kLayerVersion &&
           std::strncmp(h.identifier, kModel.identifier, sizeof h.identifier) == 0 &&
           std::strncmp(h.guid, kModel.guid, sizeof h.guid) == 0 &&
           h.data_size == kModel.data_size && h.data_version == kModel.data_version;
}

// What is wrong with a state handed to this instance (nullptr: nothing). `own_type` requires
// the state to come from an instance of this interface type.
const char* check_state(Instance* c, const char* fn, const Header* s, bool own_type) {
    if (!s) return "null FMU state";
    if (s->magic != kMagic) return "not an FMU state of this layer (foreign FMU state)";
    if (!header_matches(*s)) {
        char id[65];
        std::memcpy(id, s->identifier, 64);
        id[64] = '\0';
        logmsg(c, fmi2Error, "%s: the FMU state belongs to \"%s\", not to this %s (GUID %s)", fn, id,
               kModel.identifier, kModel.guid);
        return "";
    }
    const std::uint32_t m = s->mode;
    if ((m & kAnyMode) == 0 || (m & (m - 1)) != 0) return "the FMU state's mode is not a state of the standard";
    if (s->fmu_type != fmi2ModelExchange && s->fmu_type != fmi2CoSimulation)
        return "the FMU state's interface type is neither Model Exchange nor Co-Simulation";
    if (own_type && s->fmu_type != static_cast<std::uint32_t>(c->type)) {
        logmsg(c, fmi2Error, "%s: the FMU state belongs to a %s instance, this one is %s", fn,
               type_name(static_cast<fmi2Type>(s->fmu_type)), type_name(c->type));
        return "";
    }
    if (!std::isfinite(s->time) || !std::isfinite(s->last_successful_time))
        return "the FMU state's time is not finite";
    if (s->terminate_requested > 1) return "the FMU state's terminate flag is not 0 or 1";
    const Log log = model_log(c, fn);
    if (quadfmi::model_check_state(data_of(s), !(m & kBeforeInitialized), log) != Status::Ok)
        return "";  // the model logged why
    return nullptr;
}

// The FMUstate argument of Get/Free/DeSerialize: a pointer to null or to a state of this model.
bool check_state_slot(Instance* c, const char* fn, fmi2FMUstate* slot) {
    if (!slot) {
        logmsg(c, fmi2Error, "%s: null FMUstate pointer", fn);
        return false;
    }
    if (*slot && !header_matches(*static_cast<const Header*>(*slot))) {
        logmsg(c, fmi2Error, "%s: *FMUstate is not a %s FMU state", fn, kModel.identifier);
        return false;
    }
    return true;
}

bool state_ok(Instance* c, const char* fn, const Header* s, bool own_type) {
    const char* why = check_state(c, fn, s, own_type);
    if (!why) return true;
    if (why[0]) logmsg(c, fmi2Error, "%s: %s", fn, why);
    return false;
}

// ---------------------------------------------------------------------------------------------
// Co-Simulation status getters: each offers one status kind (or none)

constexpr int kNoStatusKind = -1;

template <typename T, typename Get>
fmi2Status get_status(fmi2Component component, const char* fn, fmi2StatusKind kind, T* value,
                      int offered, Get get) {
    ENTER_TYPED(fn, kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    if (static_cast<int>(kind) != offered) {
        logmsg(c, fmi2Discard, "%s: status kind %d not available", fn, static_cast<int>(kind));
        return fmi2Discard;
    }
    if (!value) {
        logmsg(c, fmi2Error, "%s: null value pointer", fn);
        return fmi2Error;
    }
    *value = get(c);
    return fmi2OK;
}

// ---------------------------------------------------------------------------------------------
// Model Exchange arrays

constexpr std::uint32_t kMeGetMode = kInitializationMode | kEventMode | kContinuousTimeMode |
                                     kTerminated | kError;

// An array of exactly n_states entries.
bool check_states_array(Instance* c, const char* fn, const void* x, size_t nx, const char* what) {
    const size_t n = kModel.model_exchange->n_states;
    if (x && nx == n) return true;
    logmsg(c, fmi2Error, "%s: expected an array of %zu %s, got %zu%s", fn, n, what, nx,
           x ? "" : " (null)");
    return false;
}

}  // namespace

extern "C" {

// ---------------------------------------------------------------------------------------------
// common functions

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String /*fmuResourceLocation: not needed, never read*/,
                              const fmi2CallbackFunctions* functions, fmi2Boolean /*visible*/,
                              fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return nullptr;  // nobody to tell
    auto fail = [&](const char* why) -> fmi2Component {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                          fmi2Error, "logStatusError", why);
        return nullptr;
    };
    if (!instanceName || !instanceName[0]) return fail("fmi2Instantiate: missing instance name");
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)
        return fail("fmi2Instantiate: unknown fmuType");
    if (fmuType == fmi2ModelExchange && !kModel.model_exchange)
        return fail("fmi2Instantiate: this FMU has no Model Exchange interface (Co-Simulation only)");
    if (!fmuGUID || std::strcmp(fmuGUID, kModel.guid) != 0)
        return fail("fmi2Instantiate: GUID does not match this binary's modelDescription.xml");
    Instance* c = new (std::nothrow) Instance;
    if (!c) return fail("fmi2Instantiate: out of memory");
    c->state = new_state();
    if (!c->state) {
        delete c;
        return fail("fmi2Instantiate: out of memory");
    }
    std::memset(c->name, 0, sizeof c->name);
    std::strncpy(c->name, instanceName, sizeof c->name - 1);
    c->cb = *functions;
    c->type = fmuType;
    c->logging_on = loggingOn != fmi2False;
    set_defaults(c);
    return c;
}

void fmi2FreeInstance(fmi2Component component) {
    Instance* c = static_cast<Instance*>(component);
    if (!c) return;
    std::free(c->state);
    delete c;
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER("fmi2SetDebugLogging", kAnyMode);
    if (nCategories > 0 && !categories) {
        logmsg(c, fmi2Error, "fmi2SetDebugLogging: null categories array");
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; ++i) {
        const char* cat = categories[i];
        if (!cat || (std::strcmp(cat, "logStatusError") && std::strcmp(cat, "logStatusDiscard") &&
                     std::strcmp(cat, "logStatusWarning"))) {
            logmsg(c, fmi2Error, "fmi2SetDebugLogging: unknown log category \"%s\"", cat ? cat : "(null)");
            return fmi2Error;
        }
    }
    c->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean /*toleranceDefined*/,
                               fmi2Real /*tolerance*/, fmi2Real startTime,
                               fmi2Boolean /*stopTimeDefined*/, fmi2Real /*stopTime*/) {
    ENTER("fmi2SetupExperiment", kInstantiated);
    if (!std::isfinite(startTime)) {
        logmsg(c, fmi2Error, "fmi2SetupExperiment: non-finite start time");
        return fmi2Error;
    }
    c->state->time = startTime;
    c->state->last_successful_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    ENTER("fmi2EnterInitializationMode", kInstantiated);
    c->state->mode = kInitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    ENTER("fmi2ExitInitializationMode", kInitializationMode);
    const Log log = model_log(c, "fmi2ExitInitializationMode");
    const Status st = quadfmi::model_initialize(c->data(), c->state->time, log);
    if (st != Status::Ok) return fmi2Error;  // stays in InitializationMode: parameters can be corrected
    c->state->mode = c->type == fmi2CoSimulation ? kStepComplete : kEventMode;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component) {
    ENTER("fmi2Terminate", kEventMode | kContinuousTimeMode | kStepComplete | kStepFailed);
    c->state->mode = kTerminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component) {
    ENTER("fmi2Reset", kAnyMode);
    set_defaults(c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    ENTER("fmi2GetReal", kGetMode);
    if (!check_array(c, "fmi2GetReal", vr, nvr, value)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    for (size_t i = 0; i < nvr; ++i) {
        VariableInfo info;
        if (!lookup(c, "fmi2GetReal", vr[i], VarType::Real, &info)) return fmi2Error;
    }
    const Log log = model_log(c, "fmi2GetReal");
    return to_fmi2(quadfmi::model_get_real(c->data(), vr, nvr, value, log));
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return get_discrete(component, "fmi2GetInteger", VarType::Integer, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return get_discrete(component, "fmi2GetBoolean", VarType::Boolean, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    return no_strings(component, "fmi2GetString", kGetMode, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    ENTER("fmi2SetReal", kInstantiated | kInitializationMode | kEventMode | kContinuousTimeMode |
                             kStepComplete);
    if (!check_array(c, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (!check_settable(c, "fmi2SetReal", vr[i], VarType::Real, value[i]))
            return fmi2Error;  // the values before i are set, the rest are not
        quadfmi::model_set(c->data(), vr[i], value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return set_discrete(component, "fmi2SetInteger", VarType::Integer, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return set_discrete(component, "fmi2SetBoolean", VarType::Boolean, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return no_strings(component, "fmi2SetString", kInstantiated | kInitializationMode | kEventMode | kStepComplete,
                      vr, nvr, value);
}

// ---------------------------------------------------------------------------------------------
// FMU state: a copy of the instance's state block (header + model data)

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    ENTER("fmi2GetFMUstate", kAnyMode);
    if (!check_state_slot(c, "fmi2GetFMUstate", FMUstate)) return fmi2Error;
    Header* saved = *FMUstate ? static_cast<Header*>(*FMUstate) : new_state();
    if (!saved) {
        logmsg(c, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    std::memcpy(saved, c->state, state_size());
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", kAnyMode);
    const Header* saved = static_cast<const Header*>(FMUstate);
    if (!state_ok(c, "fmi2SetFMUstate", saved, true)) return fmi2Error;
    std::memcpy(c->state, saved, state_size());
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    ENTER("fmi2FreeFMUstate", kAnyMode);
    if (!check_state_slot(c, "fmi2FreeFMUstate", FMUstate)) return fmi2Error;
    std::free(*FMUstate);
    *FMUstate = nullptr;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                      size_t* size) {
    ENTER("fmi2SerializedFMUstateSize", kAnyMode);
    if (!FMUstate || !size) {
        logmsg(c, fmi2Error, "fmi2SerializedFMUstateSize: null argument");
        return fmi2Error;
    }
    *size = state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    ENTER("fmi2SerializeFMUstate", kAnyMode);
    const Header* saved = static_cast<const Header*>(FMUstate);
    if (!saved || !serializedState || !header_matches(*saved)) {
        logmsg(c, fmi2Error, "fmi2SerializeFMUstate: null argument or foreign FMU state");
        return fmi2Error;
    }
    if (size < state_size()) {
        logmsg(c, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes is too small (%zu needed)",
               size, state_size());
        return fmi2Error;
    }
    std::memcpy(serializedState, saved, state_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    ENTER("fmi2DeSerializeFMUstate", kAnyMode);
    if (!serializedState) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: null serializedState");
        return fmi2Error;
    }
    if (!check_state_slot(c, "fmi2DeSerializeFMUstate", FMUstate)) return fmi2Error;
    if (size != state_size()) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes is not a %s FMU state (%zu expected)",
               size, kModel.identifier, state_size());
        return fmi2Error;
    }
    Header* tmp = new_state();
    if (!tmp) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    std::memcpy(tmp, serializedState, size);
    if (!state_ok(c, "fmi2DeSerializeFMUstate", tmp, false)) {
        std::free(tmp);
        return fmi2Error;
    }
    Header* saved = static_cast<Header*>(*FMUstate);
    if (saved) {
        std::memcpy(saved, tmp, size);
        std::free(tmp);
    } else {
        *FMUstate = tmp;
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference[],
                                        size_t, const fmi2ValueReference[], size_t,
                                        const fmi2Real[], fmi2Real[]) {
    ENTER("fmi2GetDirectionalDerivative", kGetMode);
    logmsg(c, fmi2Error, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

// ---------------------------------------------------------------------------------------------
// Model Exchange (only instances of a model with kModel.model_exchange exist with this type)

fmi2Status fmi2EnterEventMode(fmi2Component component) {
    ENTER_TYPED("fmi2EnterEventMode", kEventMode | kContinuousTimeMode, fmi2ModelExchange);
    c->state->mode = kEventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo* info) {
    ENTER_TYPED("fmi2NewDiscreteStates", kEventMode, fmi2ModelExchange);
    if (!info) {
        logmsg(c, fmi2Error, "fmi2NewDiscreteStates: null fmi2EventInfo pointer");
        return fmi2Error;
    }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component) {
    ENTER_TYPED("fmi2EnterContinuousTimeMode", kEventMode, fmi2ModelExchange);
    c->state->mode = kContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    ENTER_TYPED("fmi2CompletedIntegratorStep", kContinuousTimeMode, fmi2ModelExchange);
    if (!enterEventMode || !terminateSimulation) {
        logmsg(c, fmi2Error, "fmi2CompletedIntegratorStep: null output pointer");
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    const Log log = model_log(c, "fmi2CompletedIntegratorStep");
    if (kModel.model_exchange->completed_integrator_step(c->data(), log) != Status::Ok) {
        *terminateSimulation = fmi2True;
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time) {
    ENTER_TYPED("fmi2SetTime", kEventMode | kContinuousTimeMode, fmi2ModelExchange);
    if (!std::isfinite(time)) {
        logmsg(c, fmi2Error, "fmi2SetTime: non-finite time");
        return fmi2Error;
    }
    c->state->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx) {
    ENTER_TYPED("fmi2SetContinuousStates", kContinuousTimeMode, fmi2ModelExchange);
    if (!check_states_array(c, "fmi2SetContinuousStates", x, nx, "states")) return fmi2Error;
    for (size_t i = 0; i < nx; ++i)
        if (!std::isfinite(x[i])) {
            VariableInfo info;
            quadfmi::model_variable(kModel.model_exchange->state_vr[i], &info);
            logmsg(c, fmi2Error, "fmi2SetContinuousStates: non-finite value for state \"%s\" rejected",
                   info.name);
            return fmi2Error;
        }
    kModel.model_exchange->set_states(c->data(), x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx) {
    ENTER_TYPED("fmi2GetDerivatives", kMeGetMode, fmi2ModelExchange);
    if (!check_states_array(c, "fmi2GetDerivatives", derivatives, nx, "derivatives")) return fmi2Error;
    const Log log = model_log(c, "fmi2GetDerivatives");
    return to_fmi2(kModel.model_exchange->get_derivatives(c->data(), derivatives, log));
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real /*eventIndicators*/[], size_t ni) {
    ENTER_TYPED("fmi2GetEventIndicators", kMeGetMode, fmi2ModelExchange);
    if (ni != 0) {
        logmsg(c, fmi2Error, "fmi2GetEventIndicators: %s has 0 event indicators, %zu requested",
               kModel.identifier, ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx) {
    ENTER_TYPED("fmi2GetContinuousStates", kMeGetMode, fmi2ModelExchange);
    if (!check_states_array(c, "fmi2GetContinuousStates", x, nx, "states")) return fmi2Error;
    kModel.model_exchange->get_states(c->data(), x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx) {
    ENTER_TYPED("fmi2GetNominalsOfContinuousStates",
                kInstantiated | kEventMode | kContinuousTimeMode | kTerminated | kError,
                fmi2ModelExchange);
    if (!check_states_array(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx, "nominals"))
        return fmi2Error;
    for (size_t i = 0; i < nx; ++i) x_nominal[i] = 1.0;
    return fmi2OK;
}

// ---------------------------------------------------------------------------------------------
// Co-Simulation

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference[], size_t,
                                       const fmi2Integer[], const fmi2Real[]) {
    ENTER_TYPED("fmi2SetRealInputDerivatives", kInstantiated | kInitializationMode | kStepComplete,
                fmi2CoSimulation);
    logmsg(c, fmi2Error, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference[], size_t,
                                        const fmi2Integer[], fmi2Real[]) {
    ENTER_TYPED("fmi2GetRealOutputDerivatives", kStepComplete | kStepFailed | kTerminated | kError,
                fmi2CoSimulation);
    logmsg(c, fmi2Error, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h,
                      fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/) {
    ENTER_TYPED("fmi2DoStep", kStepComplete, fmi2CoSimulation);
    Header& s = *c->state;
    if (!std::isfinite(h) || !(h > 0.0)) {
        logmsg(c, fmi2Error, "fmi2DoStep: communication step size h = %g must be positive and finite", h);
        return fmi2Error;
    }
    if (!std::isfinite(t) || std::fabs(t - s.time) > 1e-9 * (1.0 + std::fabs(s.time))) {
        logmsg(c, fmi2Error,
               "fmi2DoStep: communication point t = %.17g does not match the FMU's time %.17g", t, s.time);
        return fmi2Error;
    }
    const Log log = model_log(c, "fmi2DoStep");
    double reached = t;
    const Status st = quadfmi::model_step(c->data(), t, h, &reached, log);
    if (st == Status::Error) return fmi2Error;  // refused: nothing changed
    if (st == Status::Discard) {
        s.time = reached;
        s.last_successful_time = reached;
        s.terminate_requested = 1;
        s.mode = kStepFailed;
        return fmi2Discard;
    }
    s.time = t + h;
    s.last_successful_time = s.time;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    ENTER_TYPED("fmi2CancelStep", 0u, fmi2CoSimulation);  // only in StepInProgress: never here
    logmsg(c, fmi2Error, "fmi2CancelStep: fmi2DoStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status* value) {
    return get_status(component, "fmi2GetStatus", s, value, fmi2DoStepStatus,
                      [](const Instance* c) { return c->state->mode == kStepFailed ? fmi2Discard : fmi2OK; });
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real* value) {
    return get_status(component, "fmi2GetRealStatus", s, value, fmi2LastSuccessfulTime,
                      [](const Instance* c) { return c->state->last_successful_time; });
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer* value) {
    return get_status(component, "fmi2GetIntegerStatus", s, value, kNoStatusKind,
                      [](const Instance*) { return fmi2Integer{0}; });
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean* value) {
    return get_status(component, "fmi2GetBooleanStatus", s, value, fmi2Terminated,
                      [](const Instance* c) { return c->state->terminate_requested ? fmi2True : fmi2False; });
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String* value) {
    // fmi2PendingStatus is defined for an asynchronous doStep only: there is none
    return get_status(component, "fmi2GetStringStatus", s, value, kNoStatusKind,
                      [](const Instance*) { return fmi2String{nullptr}; });
}

}  // extern "C"
