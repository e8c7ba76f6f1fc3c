// FMI 2.0 state-machine test of one FMU binary of the shared layer (the plant, or a controller),
// meant to run under AddressSanitizer (with LeakSanitizer) and UndefinedBehaviorSanitizer:
// every FMI 2.0 function is called in every reachable state of each interface type the model
// offers (and with a null instance); the returned status must be the standard one. The table
// of allowed states below is written from the FMI 2.0 standard (sections 3.2.3 and 4.2.4),
// independently of the layer's own masks. Then null / too-short arrays, unknown and mistyped
// value references, foreign, garbage and crafted FMU states and bad instantiation arguments.
//
// Compiled once per model: with QUADFMI_TEST_PLANT against quad_variables.hpp, else against
// the controller's generated table QUADFMI_CONTROLLER_TABLE. The fixture below is all that
// differs. Prints "N passed, M failed" and exits non-zero on any failure.
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "fmi2Functions.h"

#ifdef QUADFMI_TEST_PLANT
#include "quad_variables.hpp"
#else
#include "controller_table.hpp"
#define QUADFMI_STRINGIFY2(x) #x
#define QUADFMI_STRINGIFY(x) QUADFMI_STRINGIFY2(x)
#include QUADFMI_STRINGIFY(QUADFMI_CONTROLLER_TABLE)
#endif

namespace fixture {
#ifdef QUADFMI_TEST_PLANT
using namespace quadplant;
const char* const kGuidString = kGuid;
constexpr bool kModelExchange = true;
const std::vector<fmi2ValueReference> kGetReals = {kVr_x, kVr_theta, kVr_ax, kVr_az, kVr_Ub, kVr_Omega1_sq,
                                                   kVr_m, kVr_max_substep, kVr_der_phi, kVr_der_r};
const std::vector<fmi2ValueReference> kBooleans = {kVr_rotor_mode};
const std::vector<fmi2ValueReference> kInputs = {kVr_Ub, kVr_Mz};
const std::vector<fmi2Real> kInputValues = {9.81, 0.0};
const fmi2ValueReference kOutput = kVr_x;
// before initialization: a pitch rate that reaches theta = pi/2 within the first step
void prepare_step_failure(fmi2Component c) {
    const fmi2ValueReference vr[2] = {kVr_theta0, kVr_q0};
    const fmi2Real v[2] = {1.5, 2.0};
    fmi2SetReal(c, vr, 2, v);
}
void provoke_step_failure(fmi2Component) {}
constexpr bool kCanFailStep = true;
#else
using namespace generated;
using quadfmi::Causality;
using quadfmi::VarType;
const char* const kGuidString = kGuid;
constexpr bool kModelExchange = false;
std::vector<fmi2ValueReference> select(VarType type, bool inputs_only, bool outputs_only) {
    std::vector<fmi2ValueReference> out;
    for (const auto& v : kVariables)
        if (v.type == type && (!inputs_only || v.causality == Causality::Input) &&
            (!outputs_only || v.causality == Causality::Output))
            out.push_back(v.vr);
    return out;
}
const std::vector<fmi2ValueReference> kGetReals = select(VarType::Real, false, false);
const std::vector<fmi2ValueReference> kBooleans = select(VarType::Boolean, false, false);
const std::vector<fmi2ValueReference> kInputs = select(VarType::Real, true, false);
const std::vector<fmi2Real> kInputValues(kInputs.size(), 0.25);
const fmi2ValueReference kOutput = select(VarType::Real, false, true).at(0);
void prepare_step_failure(fmi2Component) {}
// after initialization: inputs of alternating sign at the edge of the double range, so that the
// law's differences overflow and inf - inf makes a NaN; a supervisor's neighbour inside d*
// closing at an overflowing speed (its far neighbours take no part in the law)
void provoke_step_failure(fmi2Component c) {
    struct Named { const char* name; double value; };
    const Named close_neighbour[] = {{"x", 0.0}, {"y", 0.0}, {"z", 0.0}, {"n1_x", 1.0}, {"n1_y", 0.0},
                                     {"n1_z", 0.0}, {"vx", 1.7e308}, {"n1_vx", -1.7e308}};
    std::vector<fmi2Real> v(kInputs.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
        v[i] = i % 2 ? -1.7e308 : 1.7e308;
        for (const Named& n : close_neighbour)
            if (std::strcmp(kVariables[kInputs[i]].name, n.name) == 0) v[i] = n.value;
    }
    fmi2SetReal(c, kInputs.data(), kInputs.size(), v.data());
}
const bool kCanFailStep = !kInputs.empty();
#endif
}  // namespace fixture

namespace {

int g_pass = 0, g_fail = 0;
int g_logged = 0;

void logger(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String message, ...) {
    ++g_logged;
    if (std::getenv("QUADPLANT_TEST_VERBOSE")) std::fprintf(stderr, "  log: %s\n", message);
}
fmi2CallbackFunctions g_cb = {logger, std::calloc, std::free, nullptr, nullptr};

void check(bool ok, const std::string& what) {
    if (ok) {
        ++g_pass;
    } else {
        ++g_fail;
        std::fprintf(stderr, "FAIL: %s\n", what.c_str());
    }
}

const char* status_name(fmi2Status s) {
    static const char* names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= 5) ? names[s] : "?";
}

// states: I instantiated, N initialization mode, C step complete, F step failed,
// T terminated, E event mode, K continuous-time mode; X = null instance ("before instantiate")
enum State { X, I, N, C, F, T, E, K };
const char* state_name(State s) { return "XINCFTEK" + s; }

fmi2Component make(fmi2Type type, State target) {
    fmi2Component c = fmi2Instantiate("sm", type, fixture::kGuidString, "", &g_cb, fmi2False, fmi2False);
    if (!c || target == I) return c;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (target == F) fixture::prepare_step_failure(c);
    fmi2EnterInitializationMode(c);
    if (target == N) return c;
    fmi2ExitInitializationMode(c);
    if (target == C || target == E) return c;
    if (target == F) {  // a step the model cannot complete is discarded
        fixture::provoke_step_failure(c);
        const fmi2Status s = fmi2DoStep(c, 0.0, 0.1, fmi2True);
        check(s == fmi2Discard, "reaching StepFailed: doStep returns Discard");
        return c;
    }
    if (target == K) {
        fmi2EventInfo info;
        fmi2NewDiscreteStates(c, &info);
        fmi2EnterContinuousTimeMode(c);
        return c;
    }
    if (target == T) {
        fmi2Terminate(c);
        return c;
    }
    return c;
}

// an FMU state of the given type, taken in Instantiated from a helper instance
struct Helper {
    fmi2Component c = nullptr;
    fmi2FMUstate s = nullptr;
    explicit Helper(fmi2Type type) {
        c = fmi2Instantiate("helper", type, fixture::kGuidString, "", &g_cb, fmi2False, fmi2False);
        fmi2GetFMUstate(c, &s);
    }
    ~Helper() {
        if (s) fmi2FreeFMUstate(c, &s);
        fmi2FreeInstance(c);
    }
};

struct Fn {
    const char* name;
    int only;            // 0 both, 1 ME only, 2 CS only
    const char* me_ok;   // allowed ME states (letters)
    const char* cs_ok;   // allowed CS states
    fmi2Status ok_status;  // status when allowed
    std::function<fmi2Status(fmi2Component, fmi2Type)> call;
};

std::vector<Fn> functions() {
    using fixture::kBooleans;
    using fixture::kGetReals;
    using fixture::kInputs;
    using fixture::kInputValues;
    static const fmi2ValueReference* real_vr = kGetReals.data();
    static const fmi2ValueReference* input_vr = kInputs.data();
    const int nreal = static_cast<int>(kGetReals.size());
    return {
        {"fmi2SetDebugLogging", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             const fmi2String cats[] = {"logStatusError"};
             return fmi2SetDebugLogging(c, fmi2True, 1, cats);
         }},
        {"fmi2SetupExperiment", 0, "I", "I", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2True, 10.0); }},
        {"fmi2EnterInitializationMode", 0, "I", "I", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2EnterInitializationMode(c); }},
        {"fmi2ExitInitializationMode", 0, "N", "N", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2ExitInitializationMode(c); }},
        {"fmi2Terminate", 0, "EK", "CF", fmi2OK, [](fmi2Component c, fmi2Type) { return fmi2Terminate(c); }},
        {"fmi2Reset", 0, "INEKT", "INCFT", fmi2OK, [](fmi2Component c, fmi2Type) { return fmi2Reset(c); }},
        {"fmi2GetReal", 0, "NEKT", "NCFT", fmi2OK,
         [nreal](fmi2Component c, fmi2Type) {
             std::vector<fmi2Real> v(nreal);
             const fmi2Status s = fmi2GetReal(c, real_vr, nreal, v.data());
             for (int i = 0; s == fmi2OK && i < nreal; ++i)
                 if (!std::isfinite(v[i])) return fmi2Fatal;  // never NaN
             return s;
         }},
        {"fmi2GetInteger", 0, "NEKT", "NCFT", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2GetInteger(c, nullptr, 0, nullptr); }},
        {"fmi2GetBoolean", 0, "NEKT", "NCFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             std::vector<fmi2Boolean> v(kBooleans.size());
             return fmi2GetBoolean(c, kBooleans.data(), kBooleans.size(), v.data());
         }},
        {"fmi2GetString", 0, "NEKT", "NCFT", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2GetString(c, nullptr, 0, nullptr); }},
        {"fmi2SetReal", 0, "INEK", "INC", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2SetReal(c, input_vr, kInputs.size(), kInputValues.data()); }},
        {"fmi2SetInteger", 0, "INE", "INC", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2SetInteger(c, nullptr, 0, nullptr); }},
        {"fmi2SetBoolean", 0, "INE", "INC", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2SetBoolean(c, nullptr, 0, nullptr); }},
        {"fmi2SetString", 0, "INE", "INC", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2SetString(c, nullptr, 0, nullptr); }},
        {"fmi2GetFMUstate", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2FMUstate s = nullptr;
             const fmi2Status st = fmi2GetFMUstate(c, &s);
             if (s) fmi2FreeFMUstate(c, &s);
             return st;
         }},
        {"fmi2SetFMUstate", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type type) {
             Helper h(type);
             return fmi2SetFMUstate(c, h.s);
         }},
        {"fmi2FreeFMUstate", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type type) {
             Helper h(type);
             const fmi2Status st = fmi2FreeFMUstate(c, &h.s);
             return st;  // on success h.s is null and the helper frees nothing more
         }},
        {"fmi2SerializedFMUstateSize", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type type) {
             Helper h(type);
             size_t n = 0;
             return fmi2SerializedFMUstateSize(c, h.s, &n);
         }},
        {"fmi2SerializeFMUstate", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type type) {
             Helper h(type);
             size_t n = 0;
             fmi2SerializedFMUstateSize(h.c, h.s, &n);
             std::vector<fmi2Byte> buf(n);
             return fmi2SerializeFMUstate(c, h.s, buf.data(), n);
         }},
        {"fmi2DeSerializeFMUstate", 0, "INEKT", "INCFT", fmi2OK,
         [](fmi2Component c, fmi2Type type) {
             Helper h(type);
             size_t n = 0;
             fmi2SerializedFMUstateSize(h.c, h.s, &n);
             std::vector<fmi2Byte> buf(n);
             fmi2SerializeFMUstate(h.c, h.s, buf.data(), n);
             fmi2FMUstate s = nullptr;
             const fmi2Status st = fmi2DeSerializeFMUstate(c, buf.data(), n, &s);
             if (s) fmi2FreeFMUstate(h.c, &s);
             return st;
         }},
        // not provided (providesDirectionalDerivative=false): fmi2Error wherever it is called
        {"fmi2GetDirectionalDerivative", 0, "NEKT", "NCFT", fmi2Error,
         [](fmi2Component c, fmi2Type) {
             const fmi2ValueReference u[1] = {fixture::kOutput}, k[1] = {fixture::kOutput};
             const fmi2Real dv[1] = {1.0};
             fmi2Real out[1];
             return fmi2GetDirectionalDerivative(c, u, 1, k, 1, dv, out);
         }},
        // Model Exchange
        {"fmi2EnterEventMode", 1, "EK", "", fmi2OK, [](fmi2Component c, fmi2Type) { return fmi2EnterEventMode(c); }},
        {"fmi2NewDiscreteStates", 1, "E", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2EventInfo info;
             return fmi2NewDiscreteStates(c, &info);
         }},
        {"fmi2EnterContinuousTimeMode", 1, "E", "", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2EnterContinuousTimeMode(c); }},
        {"fmi2CompletedIntegratorStep", 1, "K", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Boolean a, b;
             return fmi2CompletedIntegratorStep(c, fmi2True, &a, &b);
         }},
        {"fmi2SetTime", 1, "EK", "", fmi2OK, [](fmi2Component c, fmi2Type) { return fmi2SetTime(c, 0.5); }},
        {"fmi2SetContinuousStates", 1, "K", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Real x[12] = {0, 0, -5, 0, 0, 0, 0.1, 0.1, 0.1, 0, 0, 0};
             return fmi2SetContinuousStates(c, x, 12);
         }},
        {"fmi2GetEventIndicators", 1, "NEKT", "", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2GetEventIndicators(c, nullptr, 0); }},
        {"fmi2GetContinuousStates", 1, "NEKT", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Real x[12];
             return fmi2GetContinuousStates(c, x, 12);
         }},
        {"fmi2GetDerivatives", 1, "NEKT", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Real x[12];
             return fmi2GetDerivatives(c, x, 12);
         }},
        {"fmi2GetNominalsOfContinuousStates", 1, "IEKT", "", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Real x[12];
             return fmi2GetNominalsOfContinuousStates(c, x, 12);
         }},
        // Co-Simulation (input interpolation and output derivatives are not offered)
        {"fmi2SetRealInputDerivatives", 2, "", "INC", fmi2Error,
         [](fmi2Component c, fmi2Type) {
             const fmi2Integer order[1] = {1};
             const fmi2Real v[1] = {0.0};
             return fmi2SetRealInputDerivatives(c, &fixture::kOutput, 1, order, v);
         }},
        {"fmi2GetRealOutputDerivatives", 2, "", "CFT", fmi2Error,
         [](fmi2Component c, fmi2Type) {
             const fmi2Integer order[1] = {1};
             fmi2Real v[1];
             return fmi2GetRealOutputDerivatives(c, real_vr, 1, order, v);
         }},
        {"fmi2DoStep", 2, "", "C", fmi2OK,
         [](fmi2Component c, fmi2Type) { return fmi2DoStep(c, 0.0, 1e-3, fmi2True); }},
        {"fmi2CancelStep", 2, "", "", fmi2Error, [](fmi2Component c, fmi2Type) { return fmi2CancelStep(c); }},
        {"fmi2GetStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Status v;
             return fmi2GetStatus(c, fmi2DoStepStatus, &v);
         }},
        {"fmi2GetRealStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Real v;
             return fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &v);
         }},
        {"fmi2GetIntegerStatus", 2, "", "CFT", fmi2Discard,  // no Integer status kind exists
         [](fmi2Component c, fmi2Type) {
             fmi2Integer v;
             return fmi2GetIntegerStatus(c, fmi2LastSuccessfulTime, &v);
         }},
        {"fmi2GetBooleanStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, fmi2Type) {
             fmi2Boolean v;
             return fmi2GetBooleanStatus(c, fmi2Terminated, &v);
         }},
        {"fmi2GetStringStatus", 2, "", "CFT", fmi2Discard,  // no asynchronous step: nothing pending
         [](fmi2Component c, fmi2Type) {
             fmi2String v;
             return fmi2GetStringStatus(c, fmi2PendingStatus, &v);
         }},
    };
}

void state_matrix() {
    const std::vector<Fn> fns = functions();
    const std::vector<State> me_states = {X, I, N, E, K, T};
    std::vector<State> cs_states = {X, I, N, C, T};
    if (fixture::kCanFailStep) cs_states.push_back(F);
    std::vector<fmi2Type> types = {fmi2CoSimulation};
    if (fixture::kModelExchange) types.push_back(fmi2ModelExchange);
    for (fmi2Type type : types) {
        const bool me = type == fmi2ModelExchange;
        for (const Fn& f : fns) {
            for (State st : me ? me_states : cs_states) {
                fmi2Component c = st == X ? nullptr : make(type, st);
                if (st != X && !c) {
                    check(false, "instantiate");
                    continue;
                }
                const bool type_ok = f.only == 0 || (f.only == 1) == me;
                const char* allowed = me ? f.me_ok : f.cs_ok;
                const bool state_ok = st != X && std::strchr(allowed, *state_name(st)) != nullptr;
                const fmi2Status expected = (type_ok && state_ok) ? f.ok_status : fmi2Error;
                const int logged_before = g_logged;
                const fmi2Status got = f.call(c, type);
                char what[256];
                std::snprintf(what, sizeof what, "%s %s in state %s: expected %s, got %s", me ? "ME" : "CS",
                              f.name, state_name(st), status_name(expected), status_name(got));
                check(got == expected, what);
                if (got >= fmi2Discard && st != X) {
                    std::snprintf(what, sizeof what, "%s %s in state %s: a message is logged", me ? "ME" : "CS",
                                  f.name, state_name(st));
                    check(g_logged > logged_before, what);
                }
                fmi2FreeInstance(c);  // also in every state, and with nullptr
            }
        }
    }
}

// Deserializing `bytes` with one byte changed at `offset` must fail (and leave *out null).
void check_corrupted(fmi2Component c, std::vector<fmi2Byte> bytes, std::size_t offset, const char* what) {
    bytes[offset] ^= 0x5a;
    fmi2FMUstate t = nullptr;
    check(fmi2DeSerializeFMUstate(c, bytes.data(), bytes.size(), &t) == fmi2Error && t == nullptr, what);
    if (t) fmi2FreeFMUstate(c, &t);
}

// The offset of the first occurrence of the double `value` in bytes, or npos.
std::size_t find_double(const std::vector<fmi2Byte>& bytes, double value) {
    for (std::size_t k = 0; k + sizeof value <= bytes.size(); ++k)
        if (std::memcmp(bytes.data() + k, &value, sizeof value) == 0) return k;
    return std::string::npos;
}

void argument_checks() {
    using fixture::kInputs;
    fmi2Component cs = make(fmi2CoSimulation, C);
    const fmi2ValueReference* vr = fixture::kGetReals.data();
    fmi2Real v[2];
    fmi2Boolean b[2];
    check(fmi2GetReal(cs, nullptr, 2, v) == fmi2Error, "GetReal null vr");
    check(fmi2GetReal(cs, vr, 2, nullptr) == fmi2Error, "GetReal null value");
    check(fmi2SetReal(cs, nullptr, 1, v) == fmi2Error, "SetReal null vr");
    check(fmi2GetBoolean(cs, vr, 1, nullptr) == fmi2Error, "GetBoolean null value");
    check(fmi2GetReal(cs, vr, 0, nullptr) == fmi2OK, "GetReal of nothing");
    const fmi2ValueReference bad[1] = {12345};
    check(fmi2GetReal(cs, bad, 1, v) == fmi2Error, "GetReal unknown vr");
    check(fmi2SetReal(cs, bad, 1, v) == fmi2Error, "SetReal unknown vr");
    check(fmi2GetBoolean(cs, bad, 1, b) == fmi2Error, "GetBoolean unknown vr");
    check(fmi2SetBoolean(cs, bad, 1, b) == fmi2Error, "SetBoolean unknown vr");
    check(fmi2GetBoolean(cs, vr, 1, b) == fmi2Error, "GetBoolean of a Real");
    check(fmi2SetInteger(cs, &fixture::kOutput, 1, reinterpret_cast<fmi2Integer*>(b)) == fmi2Error,
          "SetInteger of a Real");
    if (!fixture::kBooleans.empty())
        check(fmi2GetReal(cs, fixture::kBooleans.data(), 1, v) == fmi2Error, "GetReal of a Boolean");
    const fmi2Real one = 1.0;
    check(fmi2SetReal(cs, &fixture::kOutput, 1, &one) == fmi2Error, "SetReal of an output");
    fmi2Integer iv[1];
    check(fmi2GetInteger(cs, bad, 1, iv) == fmi2Error, "GetInteger unknown vr");
    check(fmi2SetInteger(cs, bad, 1, iv) == fmi2Error, "SetInteger unknown vr");
    fmi2String sv[1] = {"x"};
    check(fmi2GetString(cs, bad, 1, sv) == fmi2Error, "GetString unknown vr");
    check(fmi2SetString(cs, bad, 1, sv) == fmi2Error, "SetString unknown vr");
    if (kInputs.size() >= 2) {
        const fmi2Real nan2[2] = {NAN, INFINITY};
        check(fmi2SetReal(cs, kInputs.data(), 2, nan2) == fmi2Error, "SetReal NaN input");
    }
    check(fmi2GetStatus(cs, fmi2DoStepStatus, nullptr) == fmi2Error, "GetStatus null");
    check(fmi2GetRealStatus(cs, fmi2LastSuccessfulTime, nullptr) == fmi2Error, "GetRealStatus null");
    check(fmi2GetFMUstate(cs, nullptr) == fmi2Error, "GetFMUstate null");
    check(fmi2SetFMUstate(cs, nullptr) == fmi2Error, "SetFMUstate null");
    check(fmi2FreeFMUstate(cs, nullptr) == fmi2Error, "FreeFMUstate null");
    fmi2FMUstate none = nullptr;
    check(fmi2FreeFMUstate(cs, &none) == fmi2OK, "FreeFMUstate of a null state is a no-op");
    size_t n = 0;
    check(fmi2SerializedFMUstateSize(cs, nullptr, &n) == fmi2Error, "SerializedFMUstateSize null state");
    // steps at the FMU's time only, with a positive finite h
    check(fmi2DoStep(cs, 0.0, 0.0, fmi2True) == fmi2Error, "doStep h = 0");
    check(fmi2DoStep(cs, 0.0, -1e-3, fmi2True) == fmi2Error, "doStep h < 0");
    check(fmi2DoStep(cs, 0.0, NAN, fmi2True) == fmi2Error, "doStep h = NaN");
    check(fmi2DoStep(cs, 0.5, 1e-3, fmi2True) == fmi2Error, "doStep at another time");
    check(fmi2DoStep(cs, NAN, 1e-3, fmi2True) == fmi2Error, "doStep at t = NaN");
    check(fmi2DoStep(cs, 0.0, 1e-3, fmi2True) == fmi2OK, "doStep");
    check(fmi2DoStep(cs, 1e-3, 1e-3, fmi2True) == fmi2OK, "doStep at the new time");
    // FMU states: too-short buffers, garbage bytes, a corrupted header, the other interface type
    check(fmi2SetReal(cs, kInputs.data(), kInputs.size(), fixture::kInputValues.data()) == fmi2OK, "SetReal inputs");
    fmi2FMUstate s = nullptr;
    check(fmi2GetFMUstate(cs, &s) == fmi2OK, "GetFMUstate");
    check(fmi2GetFMUstate(cs, &s) == fmi2OK, "GetFMUstate into an existing state (re-use)");
    check(fmi2SerializedFMUstateSize(cs, s, &n) == fmi2OK && n > 0, "SerializedFMUstateSize");
    std::vector<fmi2Byte> buf(n);
    check(fmi2SerializeFMUstate(cs, s, buf.data(), n - 1) == fmi2Error, "Serialize into a too-short buffer");
    check(fmi2SerializeFMUstate(cs, s, buf.data(), n) == fmi2OK, "Serialize");
    fmi2FMUstate t = nullptr;
    check(fmi2DeSerializeFMUstate(cs, buf.data(), n - 1, &t) == fmi2Error && t == nullptr,
          "DeSerialize too-short bytes");
    std::vector<fmi2Byte> junk(n, 0x5a);
    check(fmi2DeSerializeFMUstate(cs, junk.data(), n, &t) == fmi2Error && t == nullptr, "DeSerialize garbage");
    check_corrupted(cs, buf, 0, "DeSerialize with a wrong magic number");
    check_corrupted(cs, buf, 8, "DeSerialize a state of another model identifier");
    check_corrupted(cs, buf, 8 + 64 + 3, "DeSerialize a state of another GUID");
    check(fmi2DeSerializeFMUstate(cs, buf.data(), n, &t) == fmi2OK && t != nullptr, "DeSerialize");
    check(fmi2SetFMUstate(cs, t) == fmi2OK, "SetFMUstate");
    // a crafted body: a held input, a non-finite value where the FMU holds 0.25
    const std::size_t at = find_double(buf, 0.25);
    if (!kInputs.empty() && fixture::kInputValues[0] == 0.25) {
        check(at != std::string::npos, "the held input 0.25 is in the serialized state");
        if (at != std::string::npos) {
            std::vector<fmi2Byte> crafted = buf;
            const double nan = NAN;
            std::memcpy(crafted.data() + at, &nan, sizeof nan);
            fmi2FMUstate u = nullptr;
            check(fmi2DeSerializeFMUstate(cs, crafted.data(), n, &u) == fmi2Error && u == nullptr,
                  "DeSerialize a state whose input is NaN");
        }
    }
    if (fixture::kModelExchange) {
        fmi2Component me = make(fmi2ModelExchange, K);
        check(fmi2SetFMUstate(me, t) == fmi2Error, "a CS state set into an ME instance");
        fmi2FreeInstance(me);
    }
    fmi2FreeFMUstate(cs, &t);
    fmi2FreeFMUstate(cs, &s);
    check(s == nullptr, "FreeFMUstate nulls the pointer");
    // after fmi2Terminate: no more steps, no more sets
    check(fmi2Terminate(cs) == fmi2OK, "Terminate");
    check(fmi2DoStep(cs, 2e-3, 1e-3, fmi2True) == fmi2Error, "doStep after Terminate");
    check(fmi2SetReal(cs, kInputs.data(), kInputs.size(), fixture::kInputValues.data()) == fmi2Error,
          "SetReal after Terminate");
    check(fmi2Terminate(cs) == fmi2Error, "Terminate twice");
    fmi2FreeInstance(cs);
    if (!fixture::kModelExchange) {
        check(fmi2Instantiate("me", fmi2ModelExchange, fixture::kGuidString, "", &g_cb, 0, 0) == nullptr,
              "a Co-Simulation-only model refuses a Model Exchange instance");
        return;
    }
    fmi2Component me = make(fmi2ModelExchange, K);
    // Model Exchange arrays
    fmi2Real x[13] = {0};
    check(fmi2SetContinuousStates(me, x, 3) == fmi2Error, "SetContinuousStates too short");
    check(fmi2SetContinuousStates(me, nullptr, 12) == fmi2Error, "SetContinuousStates null");
    check(fmi2GetDerivatives(me, x, 11) == fmi2Error, "GetDerivatives too short");
    check(fmi2GetDerivatives(me, x, 13) == fmi2Error, "GetDerivatives wrong length");
    check(fmi2GetDerivatives(me, nullptr, 12) == fmi2Error, "GetDerivatives null");
    check(fmi2GetContinuousStates(me, x, 2) == fmi2Error, "GetContinuousStates too short");
    check(fmi2GetNominalsOfContinuousStates(me, x, 1) == fmi2Error, "GetNominals too short");
    check(fmi2GetEventIndicators(me, x, 1) == fmi2Error, "GetEventIndicators: there are none");
    fmi2Component ev = make(fmi2ModelExchange, E);
    check(fmi2NewDiscreteStates(ev, nullptr) == fmi2Error, "NewDiscreteStates null event info");
    fmi2FreeInstance(ev);
    fmi2Boolean a, bb;
    check(fmi2CompletedIntegratorStep(me, fmi2True, nullptr, &bb) == fmi2Error, "CompletedIntegratorStep null");
    check(fmi2CompletedIntegratorStep(me, fmi2True, &a, &bb) == fmi2OK, "CompletedIntegratorStep");
    const fmi2String unknown_cat[1] = {"noSuchCategory"};
    check(fmi2SetDebugLogging(me, fmi2True, 1, unknown_cat) == fmi2Error, "SetDebugLogging unknown category");
    check(fmi2SetDebugLogging(me, fmi2True, 1, nullptr) == fmi2Error, "SetDebugLogging null categories");
    check(fmi2SetTime(me, NAN) == fmi2Error, "SetTime NaN");
    fmi2FreeInstance(me);
}

void instantiate_checks() {
    const char* guid = fixture::kGuidString;
    check(fmi2Instantiate("x", fmi2CoSimulation, "{wrong}", "", &g_cb, 0, 0) == nullptr, "wrong GUID");
    check(fmi2Instantiate("x", fmi2CoSimulation, nullptr, "", &g_cb, 0, 0) == nullptr, "null GUID");
    check(fmi2Instantiate("x", fmi2CoSimulation, guid, "", nullptr, 0, 0) == nullptr, "null callbacks");
    fmi2CallbackFunctions no_logger = {nullptr, std::calloc, std::free, nullptr, nullptr};
    check(fmi2Instantiate("x", fmi2CoSimulation, guid, "", &no_logger, 0, 0) == nullptr, "null logger");
    check(fmi2Instantiate(nullptr, fmi2CoSimulation, guid, "", &g_cb, 0, 0) == nullptr, "null name");
    check(fmi2Instantiate("x", static_cast<fmi2Type>(7), guid, "", &g_cb, 0, 0) == nullptr, "bad type");
    // no resources are needed: a missing or odd resource location is no error
    for (const char* location : {static_cast<const char*>(nullptr), "", "file:///no/such/folder", "%%%"}) {
        fmi2Component c = fmi2Instantiate("x", fmi2CoSimulation, guid, location, &g_cb, 0, 0);
        check(c != nullptr, std::string("resource location ") + (location ? location : "(null)"));
        fmi2FreeInstance(c);
    }
    check(std::strcmp(fmi2GetVersion(), "2.0") == 0, "fmi2GetVersion");
    check(std::strcmp(fmi2GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform");
    // many instances, created and freed in any order
    std::vector<fmi2Component> many;
    for (int i = 0; i < 50; ++i)
        many.push_back(fmi2Instantiate(
            "m", i % 2 || !fixture::kModelExchange ? fmi2CoSimulation : fmi2ModelExchange, guid, "", &g_cb, 0, 0));
    for (int i = 0; i < 50; i += 2) fmi2FreeInstance(many[i]);
    for (int i = 1; i < 50; i += 2) fmi2FreeInstance(many[i]);
}

}  // namespace

int main() {
    state_matrix();
    argument_checks();
    instantiate_checks();
    std::printf("%d passed, %d failed\n", g_pass, g_fail);
    return g_fail == 0 ? 0 : 1;
}
