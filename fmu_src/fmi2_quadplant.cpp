// FMI 2.0 entry points of QuadPlant (Co-Simulation and Model Exchange in one binary).
//
// A thin layer over quad_model.hpp: value references, the FMI state machine, FMU state
// get/set/serialize, and argument checks. No global mutable state: everything an instance
// needs lives in its Instance object; the FMU state is the trivially copyable Data struct.
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <new>
#include <type_traits>

#include "fmi2Functions.h"
#include "quad_model.hpp"
#include "quad_variables.hpp"

namespace {

using namespace quadplant;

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
constexpr std::uint32_t kGetMode = kInitializationMode | kEventMode | kContinuousTimeMode |
                                   kStepComplete | kStepFailed | kTerminated | kError;

constexpr int kNumParams = sizeof(kRealParameters) / sizeof(kRealParameters[0]);
constexpr std::uint32_t kMagic = 0x51504c54u;  // "QPLT"
constexpr std::uint32_t kStateVersion = 1;

// Everything that makes up the FMU state: trivially copyable, serialized as raw bytes.
struct Data {
    std::uint32_t magic;
    std::uint32_t version;
    std::uint32_t mode;
    std::uint32_t fmu_type;  // fmi2ModelExchange or fmi2CoSimulation: states do not cross types
    std::uint32_t rotor_mode;
    double time;
    double last_successful_time;
    double s[quad::kStates];      // x .. r
    double wrench[4];             // Ub, Mx, My, Mz
    double omega_sq[4];           // Omega1_sq .. Omega4_sq
    double par[kNumParams];       // in the order of kRealParameters
    // derived at fmi2ExitInitializationMode (params_ready), fixed afterwards
    std::uint32_t params_ready;
    std::uint32_t terminate_requested;
    double J[9];
    double Jinv[9];
    double H[16];
};
static_assert(std::is_trivially_copyable<Data>::value, "Data must be trivially copyable");

struct Instance {
    char name[128];
    fmi2CallbackFunctions cb;
    fmi2Type type;
    bool logging_on;
    Data d;
};

int param_index(unsigned vr) {
    for (int i = 0; i < kNumParams; ++i)
        if (kRealParameters[i].vr == vr) return i;
    return -1;
}
double& P(Instance* c, unsigned vr) { return c->d.par[param_index(vr)]; }

void set_defaults(Instance* c) {
    Data& d = c->d;
    std::memset(&d, 0, sizeof d);
    d.magic = kMagic;
    d.version = kStateVersion;
    d.mode = kInstantiated;
    d.fmu_type = static_cast<std::uint32_t>(c->type);
    d.rotor_mode = kRotorModeStart ? 1u : 0u;
    for (int i = 0; i < kNumParams; ++i) d.par[i] = kRealParameters[i].start;
    for (int i = 0; i < quad::kStates; ++i) d.s[i] = d.par[param_index(kVrInitial + i)];
}

// ---------------------------------------------------------------------------------------------
// logging: errors and discards are always reported, other categories only with logging on

void logmsg(Instance* c, fmi2Status status, const char* fmt, ...) {
    if (!c || !c->cb.logger) return;
    if (status < fmi2Discard && !c->logging_on) return;
    char raw[640];
    va_list ap;
    va_start(ap, fmt);
    std::vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    // the logger's message is a printf format: escape '%'
    char msg[1300];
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

bool check_mode(Instance* c, const char* fn, std::uint32_t allowed) {
    if (c->d.mode & allowed) return true;
    char list[256] = "";
    for (std::uint32_t m = 1; m <= kError; m <<= 1)
        if (allowed & m) {
            if (list[0]) std::strncat(list, ", ", sizeof list - std::strlen(list) - 1);
            std::strncat(list, mode_name(m), sizeof list - std::strlen(list) - 1);
        }
    logmsg(c, fmi2Error, "%s: call out of order: not allowed in state %s (allowed in: %s)", fn,
        mode_name(c->d.mode), list);
    return false;
}

bool check_type(Instance* c, const char* fn, fmi2Type type) {
    if (c->type == type) return true;
    logmsg(c, fmi2Error, "%s is a %s function but this instance is %s", fn,
        type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange",
        c->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    return false;
}

// Common prologue: null instance, wrong interface type, wrong state.
#define ENTER(fn, allowed)                                        \
    Instance* c = static_cast<Instance*>(component);              \
    if (!c) return fmi2Error;                                     \
    if (!check_mode(c, fn, allowed)) return fmi2Error

#define ENTER_TYPED(fn, allowed, type)                            \
    Instance* c = static_cast<Instance*>(component);              \
    if (!c) return fmi2Error;                                     \
    if (!check_type(c, fn, type)) return fmi2Error;               \
    if (!check_mode(c, fn, allowed)) return fmi2Error

bool check_array(Instance* c, const char* fn, const void* vr, std::size_t nvr, const void* value) {
    if (nvr > 0 && (vr == nullptr || value == nullptr)) {
        logmsg(c, fmi2Error, "%s: null value-reference or value array for %zu variables", fn, nvr);
        return false;
    }
    return true;
}

// ---------------------------------------------------------------------------------------------
// model glue

// Parameters as the model wants them; nullptr on success, else what is wrong.
const char* current_params(Instance* c, quad::Params* p) {
    const Data& d = c->d;
    if (d.params_ready) {
        p->m = d.par[param_index(kVr_m)];
        p->g = d.par[param_index(kVr_g)];
        p->J = Eigen::Map<const quad::Mat3>(d.J);
        p->Jinv = Eigen::Map<const quad::Mat3>(d.Jinv);
        return nullptr;
    }
    Instance* k = c;
    return quad::make_params(P(k, kVr_m), P(k, kVr_Jxx), P(k, kVr_Jyy), P(k, kVr_Jzz),
                             P(k, kVr_Jxy), P(k, kVr_Jxz), P(k, kVr_Jyz), P(k, kVr_g), p);
}

quad::Wrench current_wrench(Instance* c) {
    const Data& d = c->d;
    if (d.rotor_mode) {
        quad::Mat4 H;
        if (d.params_ready)
            H = Eigen::Map<const quad::Mat4>(d.H);
        else
            H = quad::rotor_map(P(c, kVr_l), P(c, kVr_b), P(c, kVr_d));
        return quad::rotor_wrench(H, Eigen::Map<const quad::Vec4>(d.omega_sq));
    }
    quad::Wrench w;
    w.Ub = d.wrench[0];
    w.M = quad::Vec3(d.wrench[1], d.wrench[2], d.wrench[3]);
    return w;
}

quad::State current_state(const Instance* c) { return Eigen::Map<const quad::State>(c->d.s); }

// Derivatives at the current state and inputs. fmi2Error for bad parameters, fmi2Discard at
// the pitch singularity; *out untouched then.
fmi2Status compute_derivatives(Instance* c, const char* fn, quad::State* out) {
    quad::Params p;
    if (const char* why = current_params(c, &p)) {
        logmsg(c, fmi2Error, "%s: cannot evaluate the model: %s", fn, why);
        return fmi2Error;
    }
    const quad::State s = current_state(c);
    if (!quad::pitch_regular(s(quad::THETA))) {
        logmsg(c, fmi2Discard,
            "%s: pitch theta = %.17g reached the singularity of L(xi) at theta = +-pi/2", fn,
            s(quad::THETA));
        return fmi2Discard;
    }
    const quad::State ds = quad::derivatives(p, s, current_wrench(c));
    if (!ds.allFinite()) {
        logmsg(c, fmi2Discard, "%s: the derivatives are not finite at this state", fn);
        return fmi2Discard;
    }
    *out = ds;
    return fmi2OK;
}

// Check all parameters and cache J, J^-1, H. fmi2OK or fmi2Error with the reason logged.
fmi2Status validate_and_freeze(Instance* c, const char* fn) {
    quad::Params p;
    if (const char* why = current_params(c, &p)) {
        logmsg(c, fmi2Error, "%s: %s (m = %g, Jxx = %g, Jyy = %g, Jzz = %g, Jxy = %g, Jxz = %g, Jyz = %g, g = %g)",
            fn, why, P(c, kVr_m), P(c, kVr_Jxx), P(c, kVr_Jyy), P(c, kVr_Jzz), P(c, kVr_Jxy),
            P(c, kVr_Jxz), P(c, kVr_Jyz), P(c, kVr_g));
        return fmi2Error;
    }
    const double hmax = P(c, kVr_max_substep);
    if (!(hmax > 0.0) || !std::isfinite(hmax)) {
        logmsg(c, fmi2Error, "%s: max_substep = %g must be positive and finite", fn, hmax);
        return fmi2Error;
    }
    if (c->d.rotor_mode) {
        const double l = P(c, kVr_l), b = P(c, kVr_b), dd = P(c, kVr_d);
        if (!(l > 0.0) || !(b > 0.0) || !(dd > 0.0)) {
            logmsg(c, fmi2Error,
                "%s: rotor mode needs l > 0, b > 0, d > 0 for a nonsingular H of eq. (5) (l = %g, b = %g, d = %g)",
                fn, l, b, dd);
            return fmi2Error;
        }
    }
    const double theta0 = c->d.s[quad::THETA];
    if (!quad::pitch_regular(theta0)) {
        logmsg(c, fmi2Error,
            "%s: initial pitch theta0 = %.17g is at or beyond the singularity of L(xi) at theta = +-pi/2",
            fn, theta0);
        return fmi2Error;
    }
    Data& d = c->d;
    Eigen::Map<quad::Mat3> J(d.J), Jinv(d.Jinv);
    Eigen::Map<quad::Mat4> H(d.H);
    J = p.J;
    Jinv = p.Jinv;
    H = quad::rotor_map(P(c, kVr_l), P(c, kVr_b), P(c, kVr_d));
    d.params_ready = 1;
    return fmi2OK;
}

bool is_input(unsigned vr) { return vr >= kVrWrench && vr < kVrRotors + 4; }

// The derivatives at the current state and inputs, evaluated at most once per fmi2GetReal call.
struct DerivativeCache {
    bool evaluated = false;
    fmi2Status status = fmi2OK;
    quad::State ds;
};

fmi2Status get_real(Instance* c, const char* fn, unsigned vr, double* value, DerivativeCache* cache) {
    if (vr < kVrStates + quad::kStates) {
        *value = c->d.s[vr];
        return fmi2OK;
    }
    const bool accel = vr >= kVrAccel && vr < kVrAccel + 3;
    const bool deriv = vr >= kVrDerivatives && vr < kVrDerivatives + quad::kStates;
    if (accel || deriv) {
        if (!cache->evaluated) {
            cache->status = compute_derivatives(c, fn, &cache->ds);
            cache->evaluated = true;
        }
        if (cache->status != fmi2OK) return cache->status;
        *value = accel ? cache->ds(quad::VX + (vr - kVrAccel)) : cache->ds(vr - kVrDerivatives);
        return fmi2OK;
    }
    if (vr >= kVrWrench && vr < kVrWrench + 4) {
        *value = c->d.wrench[vr - kVrWrench];
        return fmi2OK;
    }
    if (vr >= kVrRotors && vr < kVrRotors + 4) {
        *value = c->d.omega_sq[vr - kVrRotors];
        return fmi2OK;
    }
    const int pi = param_index(vr);
    if (pi >= 0) {
        *value = c->d.par[pi];
        return fmi2OK;
    }
    logmsg(c, fmi2Error, "%s: unknown value reference %u for a Real variable", fn, vr);
    return fmi2Error;
}

fmi2Status set_real(Instance* c, const char* fn, unsigned vr, double value) {
    const char* name = real_name(vr);
    if (!name) {
        logmsg(c, fmi2Error, "%s: unknown value reference %u for a Real variable", fn, vr);
        return fmi2Error;
    }
    if (!std::isfinite(value)) {
        logmsg(c, fmi2Error, "%s: non-finite value %g for \"%s\" (vr %u) rejected", fn, value, name, vr);
        return fmi2Error;
    }
    if (is_input(vr)) {
        if (vr < kVrRotors)
            c->d.wrench[vr - kVrWrench] = value;
        else
            c->d.omega_sq[vr - kVrRotors] = value;
        return fmi2OK;
    }
    const int pi = param_index(vr);
    if (pi < 0) {
        logmsg(c, fmi2Error, "%s: \"%s\" (vr %u) is not an input or a parameter and cannot be set", fn,
            name, vr);
        return fmi2Error;
    }
    if (!(c->d.mode & (kInstantiated | kInitializationMode))) {
        logmsg(c, fmi2Error,
            "%s: parameter \"%s\" (vr %u) is fixed: it can only be set before fmi2ExitInitializationMode",
            fn, name, vr);
        return fmi2Error;
    }
    c->d.par[pi] = value;
    if (vr >= kVrInitial && vr < kVrInitial + quad::kStates) c->d.s[vr - kVrInitial] = value;
    return fmi2OK;
}

}  // namespace

extern "C" {

// ---------------------------------------------------------------------------------------------
// common functions

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String /*fmuResourceLocation*/,
                              const fmi2CallbackFunctions* functions, fmi2Boolean /*visible*/,
                              fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return nullptr;  // nobody to tell
    auto fail = [&](const char* why) -> fmi2Component {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                          fmi2Error, "logStatusError", why);
        return nullptr;
    };
    if (!instanceName || !instanceName[0])
        return fail("fmi2Instantiate: missing instance name");
    if (fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange)
        return fail("fmi2Instantiate: unknown fmuType");
    if (!fmuGUID || std::strcmp(fmuGUID, kGuid) != 0)
        return fail("fmi2Instantiate: GUID does not match this binary's modelDescription.xml");
    Instance* c = new (std::nothrow) Instance;
    if (!c) return fail("fmi2Instantiate: out of memory");
    std::memset(c->name, 0, sizeof c->name);
    std::strncpy(c->name, instanceName, sizeof c->name - 1);
    c->cb = *functions;
    c->type = fmuType;
    c->logging_on = loggingOn != fmi2False;
    set_defaults(c);
    return c;
}

void fmi2FreeInstance(fmi2Component component) { delete static_cast<Instance*>(component); }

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
    c->d.time = startTime;
    c->d.last_successful_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    ENTER("fmi2EnterInitializationMode", kInstantiated);
    c->d.mode = kInitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    ENTER("fmi2ExitInitializationMode", kInitializationMode);
    const fmi2Status st = validate_and_freeze(c, "fmi2ExitInitializationMode");
    if (st != fmi2OK) return st;  // stays in InitializationMode: parameters can be corrected
    c->d.mode = c->type == fmi2CoSimulation ? kStepComplete : kEventMode;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component) {
    ENTER("fmi2Terminate", kEventMode | kContinuousTimeMode | kStepComplete | kStepFailed);
    c->d.mode = kTerminated;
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
    fmi2Status worst = fmi2OK;
    DerivativeCache cache;
    for (size_t i = 0; i < nvr; ++i) {
        const fmi2Status st = get_real(c, "fmi2GetReal", vr[i], &value[i], &cache);
        if (st > worst) worst = st;
        if (st == fmi2Error) return st;
    }
    return worst;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    ENTER("fmi2GetInteger", kGetMode);
    if (!check_array(c, "fmi2GetInteger", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        logmsg(c, fmi2Error, "fmi2GetInteger: unknown value reference %u (QuadPlant has no Integer variables)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    ENTER("fmi2GetBoolean", kGetMode);
    if (!check_array(c, "fmi2GetBoolean", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] != kVr_rotor_mode) {
            logmsg(c, fmi2Error, "fmi2GetBoolean: unknown value reference %u for a Boolean variable", vr[i]);
            return fmi2Error;
        }
        value[i] = c->d.rotor_mode ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    ENTER("fmi2GetString", kGetMode);
    if (!check_array(c, "fmi2GetString", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        logmsg(c, fmi2Error, "fmi2GetString: unknown value reference %u (QuadPlant has no String variables)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    ENTER("fmi2SetReal", kInstantiated | kInitializationMode | kEventMode | kContinuousTimeMode |
                             kStepComplete);
    if (!check_array(c, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        const fmi2Status st = set_real(c, "fmi2SetReal", vr[i], value[i]);
        if (st != fmi2OK) return st;  // the values before i are set, the rest are not
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    ENTER("fmi2SetInteger", kInstantiated | kInitializationMode | kEventMode | kStepComplete);
    if (!check_array(c, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        logmsg(c, fmi2Error, "fmi2SetInteger: unknown value reference %u (QuadPlant has no Integer variables)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    ENTER("fmi2SetBoolean", kInstantiated | kInitializationMode | kEventMode | kStepComplete);
    if (!check_array(c, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] != kVr_rotor_mode) {
            logmsg(c, fmi2Error, "fmi2SetBoolean: unknown value reference %u for a Boolean variable", vr[i]);
            return fmi2Error;
        }
        if (!(c->d.mode & (kInstantiated | kInitializationMode))) {
            logmsg(c, fmi2Error,
                "fmi2SetBoolean: parameter \"rotor_mode\" is fixed: it can only be set before fmi2ExitInitializationMode");
            return fmi2Error;
        }
        c->d.rotor_mode = value[i] != fmi2False ? 1u : 0u;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    ENTER("fmi2SetString", kInstantiated | kInitializationMode | kEventMode | kStepComplete);
    if (!check_array(c, "fmi2SetString", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        logmsg(c, fmi2Error, "fmi2SetString: unknown value reference %u (QuadPlant has no String variables)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

// ---------------------------------------------------------------------------------------------
// FMU state

constexpr std::uint32_t kStateModes = kAnyMode;  // FMU state functions: any state after instantiation

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    ENTER("fmi2GetFMUstate", kStateModes);
    if (!FMUstate) {
        logmsg(c, fmi2Error, "fmi2GetFMUstate: null FMUstate pointer");
        return fmi2Error;
    }
    Data* saved = static_cast<Data*>(*FMUstate);
    if (!saved) {
        saved = new (std::nothrow) Data;
        if (!saved) {
            logmsg(c, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    } else if (saved->magic != kMagic) {
        logmsg(c, fmi2Error, "fmi2GetFMUstate: *FMUstate is not a QuadPlant FMU state");
        return fmi2Error;
    }
    std::memcpy(saved, &c->d, sizeof(Data));
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", kStateModes);
    const Data* saved = static_cast<const Data*>(FMUstate);
    if (!saved || saved->magic != kMagic || saved->version != kStateVersion) {
        logmsg(c, fmi2Error, "fmi2SetFMUstate: null or foreign FMU state");
        return fmi2Error;
    }
    if (saved->fmu_type != static_cast<std::uint32_t>(c->type)) {
        logmsg(c, fmi2Error, "fmi2SetFMUstate: the FMU state belongs to a %s instance, this one is %s",
               saved->fmu_type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange",
               c->type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return fmi2Error;
    }
    std::memcpy(&c->d, saved, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    ENTER("fmi2FreeFMUstate", kStateModes);
    if (!FMUstate) {
        logmsg(c, fmi2Error, "fmi2FreeFMUstate: null FMUstate pointer");
        return fmi2Error;
    }
    delete static_cast<Data*>(*FMUstate);
    *FMUstate = nullptr;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                      size_t* size) {
    ENTER("fmi2SerializedFMUstateSize", kStateModes);
    if (!FMUstate || !size) {
        logmsg(c, fmi2Error, "fmi2SerializedFMUstateSize: null argument");
        return fmi2Error;
    }
    *size = sizeof(Data);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    ENTER("fmi2SerializeFMUstate", kStateModes);
    const Data* saved = static_cast<const Data*>(FMUstate);
    if (!saved || !serializedState || saved->magic != kMagic) {
        logmsg(c, fmi2Error, "fmi2SerializeFMUstate: null argument or foreign FMU state");
        return fmi2Error;
    }
    if (size < sizeof(Data)) {
        logmsg(c, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes is too small (%zu needed)", size,
            sizeof(Data));
        return fmi2Error;
    }
    std::memcpy(serializedState, saved, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    ENTER("fmi2DeSerializeFMUstate", kStateModes);
    if (!serializedState || !FMUstate) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: null argument");
        return fmi2Error;
    }
    Data tmp;
    if (size != sizeof(Data)) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes is not a QuadPlant FMU state (%zu expected)",
            size, sizeof(Data));
        return fmi2Error;
    }
    std::memcpy(&tmp, serializedState, sizeof(Data));
    if (tmp.magic != kMagic || tmp.version != kStateVersion || (tmp.mode & kAnyMode) == 0 ||
        (tmp.fmu_type != fmi2ModelExchange && tmp.fmu_type != fmi2CoSimulation) ||
        (tmp.mode & (tmp.mode - 1)) != 0) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: the bytes are not a QuadPlant FMU state of this version");
        return fmi2Error;
    }
    Data* saved = static_cast<Data*>(*FMUstate);
    if (!saved) saved = new (std::nothrow) Data;
    if (!saved) {
        logmsg(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    std::memcpy(saved, &tmp, sizeof(Data));
    *FMUstate = saved;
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
// Model Exchange

fmi2Status fmi2EnterEventMode(fmi2Component component) {
    ENTER_TYPED("fmi2EnterEventMode", kEventMode | kContinuousTimeMode, fmi2ModelExchange);
    c->d.mode = kEventMode;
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
    c->d.mode = kContinuousTimeMode;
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
    if (!quad::pitch_regular(c->d.s[quad::THETA])) {
        logmsg(c, fmi2Error,
            "fmi2CompletedIntegratorStep: pitch theta = %.17g reached the singularity of L(xi) at theta = +-pi/2",
            c->d.s[quad::THETA]);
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
    c->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component component, const fmi2Real x[], size_t nx) {
    ENTER_TYPED("fmi2SetContinuousStates", kContinuousTimeMode, fmi2ModelExchange);
    if (!x || nx != static_cast<size_t>(quad::kStates)) {
        logmsg(c, fmi2Error, "fmi2SetContinuousStates: expected an array of %d states, got %zu%s",
            quad::kStates, nx, x ? "" : " (null)");
        return fmi2Error;
    }
    for (size_t i = 0; i < nx; ++i)
        if (!std::isfinite(x[i])) {
            logmsg(c, fmi2Error, "fmi2SetContinuousStates: non-finite value for state \"%s\" rejected",
                real_name(kVrStates + i));
            return fmi2Error;
        }
    std::memcpy(c->d.s, x, sizeof c->d.s);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component component, fmi2Real derivatives[], size_t nx) {
    ENTER_TYPED("fmi2GetDerivatives",
                kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated | kError,
                fmi2ModelExchange);
    if (!derivatives || nx != static_cast<size_t>(quad::kStates)) {
        logmsg(c, fmi2Error, "fmi2GetDerivatives: expected an array of %d derivatives, got %zu%s",
            quad::kStates, nx, derivatives ? "" : " (null)");
        return fmi2Error;
    }
    quad::State ds;
    const fmi2Status st = compute_derivatives(c, "fmi2GetDerivatives", &ds);
    if (st != fmi2OK) return st;
    Eigen::Map<quad::State> out(derivatives);
    out = ds;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component component, fmi2Real /*eventIndicators*/[], size_t ni) {
    ENTER_TYPED("fmi2GetEventIndicators",
                kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated | kError,
                fmi2ModelExchange);
    if (ni != 0) {
        logmsg(c, fmi2Error, "fmi2GetEventIndicators: QuadPlant has 0 event indicators, %zu requested", ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component component, fmi2Real x[], size_t nx) {
    ENTER_TYPED("fmi2GetContinuousStates",
                kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated | kError,
                fmi2ModelExchange);
    if (!x || nx != static_cast<size_t>(quad::kStates)) {
        logmsg(c, fmi2Error, "fmi2GetContinuousStates: expected an array of %d states, got %zu%s",
            quad::kStates, nx, x ? "" : " (null)");
        return fmi2Error;
    }
    std::memcpy(x, c->d.s, sizeof c->d.s);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx) {
    ENTER_TYPED("fmi2GetNominalsOfContinuousStates",
                kInstantiated | kEventMode | kContinuousTimeMode | kTerminated | kError,
                fmi2ModelExchange);
    if (!x_nominal || nx != static_cast<size_t>(quad::kStates)) {
        logmsg(c, fmi2Error, "fmi2GetNominalsOfContinuousStates: expected an array of %d, got %zu%s",
            quad::kStates, nx, x_nominal ? "" : " (null)");
        return fmi2Error;
    }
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
    Data& d = c->d;
    if (!std::isfinite(h) || !(h > 0.0)) {
        logmsg(c, fmi2Error, "fmi2DoStep: communication step size h = %g must be positive and finite", h);
        return fmi2Error;
    }
    if (!std::isfinite(t) || std::fabs(t - d.time) > 1e-9 * (1.0 + std::fabs(d.time))) {
        logmsg(c, fmi2Error,
            "fmi2DoStep: communication point t = %.17g does not match the FMU's time %.17g", t, d.time);
        return fmi2Error;
    }
    quad::Params p;
    current_params(c, &p);  // frozen and valid after fmi2ExitInitializationMode
    quad::State s = current_state(c);
    const double hmax = d.par[param_index(kVr_max_substep)];
    const long n = quad::substeps(h, hmax);
    long done = 0;
    const quad::StepStatus st = quad::integrate(p, s, current_wrench(c), h, hmax, &done);
    Eigen::Map<quad::State> stored(d.s);
    stored = s;
    if (st != quad::StepStatus::Ok) {
        const double reached = t + h * static_cast<double>(done) / static_cast<double>(n);
        d.time = reached;
        d.last_successful_time = reached;
        d.terminate_requested = 1;
        d.mode = kStepFailed;
        if (st == quad::StepStatus::Singular)
            logmsg(c, fmi2Discard,
                "fmi2DoStep: pitch theta reached the singularity of L(xi) at theta = +-pi/2 "
                "(theta = %.17g at t = %.17g); step discarded after %ld of %ld substeps",
                d.s[quad::THETA], reached, done, n);
        else
            logmsg(c, fmi2Discard,
                "fmi2DoStep: the state became non-finite after t = %.17g; step discarded after %ld of %ld substeps",
                reached, done, n);
        return fmi2Discard;
    }
    d.time = t + h;
    d.last_successful_time = d.time;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    ENTER_TYPED("fmi2CancelStep", 0u, fmi2CoSimulation);  // only in StepInProgress: never here
    logmsg(c, fmi2Error, "fmi2CancelStep: fmi2DoStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status* value) {
    ENTER_TYPED("fmi2GetStatus", kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    if (!value) {
        logmsg(c, fmi2Error, "fmi2GetStatus: null value pointer");
        return fmi2Error;
    }
    if (s == fmi2DoStepStatus) {
        *value = c->d.mode == kStepFailed ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    logmsg(c, fmi2Discard, "fmi2GetStatus: status kind %d not available", static_cast<int>(s));
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real* value) {
    ENTER_TYPED("fmi2GetRealStatus", kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    if (!value) {
        logmsg(c, fmi2Error, "fmi2GetRealStatus: null value pointer");
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = c->d.last_successful_time;
        return fmi2OK;
    }
    logmsg(c, fmi2Discard, "fmi2GetRealStatus: status kind %d not available", static_cast<int>(s));
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer* value) {
    ENTER_TYPED("fmi2GetIntegerStatus", kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    (void)value;
    logmsg(c, fmi2Discard, "fmi2GetIntegerStatus: status kind %d not available", static_cast<int>(s));
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean* value) {
    ENTER_TYPED("fmi2GetBooleanStatus", kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    if (!value) {
        logmsg(c, fmi2Error, "fmi2GetBooleanStatus: null value pointer");
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = c->d.terminate_requested ? fmi2True : fmi2False;
        return fmi2OK;
    }
    logmsg(c, fmi2Discard, "fmi2GetBooleanStatus: status kind %d not available", static_cast<int>(s));
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String* value) {
    ENTER_TYPED("fmi2GetStringStatus", kStepComplete | kStepFailed | kTerminated, fmi2CoSimulation);
    (void)value;
    logmsg(c, fmi2Discard, "fmi2GetStringStatus: status kind %d not available", static_cast<int>(s));
    return fmi2Discard;
}

}  // extern "C"
