// The harness of the FMI 2.0 and 3.0 state-machine tests (fmi2_state_machine_test.cpp,
// fmi3_state_machine_test.cpp) of one FMU binary of the shared core (the plant, or a
// controller), meant to run under AddressSanitizer (with LeakSanitizer) and
// UndefinedBehaviorSanitizer. Written once over an Api: the test of each version fills one with
// its standard's functions (adapted to neutral signatures where the two differ) and adds the
// rows and checks only its standard has.
//
// The state matrix calls every function in every reachable state of each interface type the
// model offers (and with a null instance); the returned status must be the standard one. The
// allowed states of each row are written from the standards (FMI 2.0 sections 3.2.3 and 4.2.4,
// FMI 3.0 sections 3.2 and 4.2), independently of the layers' own masks; a row present in both
// standards carries both tables. Then null / too-short arrays, unknown, mistyped and fixed
// value references, bad steps, foreign, garbage and crafted FMU states, Model Exchange arrays
// and many instances.
//
// Compiled once per model: with QUADFMI_TEST_PLANT against quad_variables.hpp, else against
// the controller's generated table QUADFMI_CONTROLLER_TABLE; the fixture below is all that
// differs. run() prints "N passed, M failed" and returns non-zero on any failure.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#ifdef QUADFMI_TEST_PLANT
#include "quad_variables.hpp"
#else
#include "controller_table.hpp"
#define QUADFMI_STRINGIFY2(x) #x
#define QUADFMI_STRINGIFY(x) QUADFMI_STRINGIFY2(x)
#include QUADFMI_STRINGIFY(QUADFMI_CONTROLLER_TABLE)
#endif

namespace fixture {
using Vrs = std::vector<unsigned>;
#ifdef QUADFMI_TEST_PLANT
using namespace quadplant;
constexpr bool kModelExchange = true;
const Vrs kGetReals = {kVr_x, kVr_theta, kVr_ax, kVr_az, kVr_Ub, kVr_Omega1_sq,
                       kVr_m, kVr_max_substep, kVr_der_phi, kVr_der_r};
const Vrs kRealParameters = {kVr_m, kVr_Jxx, kVr_max_substep};
const Vrs kBooleans = {kVr_rotor_mode};
const Vrs kBooleanParameters = {kVr_rotor_mode};
const Vrs kInputs = {kVr_Ub, kVr_Mz};
const std::vector<double> kInputValues = {9.81, 0.0};
const unsigned kOutput = kVr_x;
// before initialization: a pitch rate that reaches theta = pi/2 within the first step
const Vrs kFailingStepStart = {kVr_theta0, kVr_q0};
const std::vector<double> kFailingStepStartValues = {1.5, 2.0};
std::vector<double> failing_step_inputs() { return {}; }
constexpr bool kCanFailStep = true;
#else
using namespace generated;
using quadfmi::Causality;
using quadfmi::VarType;
constexpr bool kModelExchange = false;
Vrs select(VarType type, bool any_causality, Causality causality = Causality::Input) {
    Vrs out;
    for (const auto& v : kVariables)
        if (v.type == type && (any_causality || v.causality == causality)) out.push_back(v.vr);
    return out;
}
const Vrs kGetReals = select(VarType::Real, true);
const Vrs kRealParameters = select(VarType::Real, false, Causality::Parameter);
const Vrs kBooleans = select(VarType::Boolean, true);
const Vrs kBooleanParameters = select(VarType::Boolean, false, Causality::Parameter);
const Vrs kInputs = select(VarType::Real, false, Causality::Input);
const std::vector<double> kInputValues(kInputs.size(), 0.25);
const unsigned kOutput = select(VarType::Real, false, Causality::Output).at(0);
const Vrs kFailingStepStart = {};
const std::vector<double> kFailingStepStartValues = {};
// after initialization: inputs of alternating sign at the edge of the double range, so that the
// law's differences overflow and inf - inf makes a NaN; a supervisor's neighbour inside d*
// closing at an overflowing speed (its far neighbours take no part in the law)
std::vector<double> failing_step_inputs() {
    struct Named { const char* name; double value; };
    const Named close_neighbour[] = {{"x", 0.0}, {"y", 0.0}, {"z", 0.0}, {"n1_x", 1.0}, {"n1_y", 0.0},
                                     {"n1_z", 0.0}, {"vx", 1.7e308}, {"n1_vx", -1.7e308}};
    std::vector<double> v(kInputs.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
        v[i] = i % 2 ? -1.7e308 : 1.7e308;
        for (const Named& n : close_neighbour)
            if (std::strcmp(kVariables[kInputs[i]].name, n.name) == 0) v[i] = n.value;
    }
    return v;
}
const bool kCanFailStep = !kInputs.empty();
#endif
constexpr unsigned kTime = quadfmi::kTimeValueReference;
}  // namespace fixture

namespace harness {

int g_pass = 0, g_fail = 0;
int g_logged = 0;

void count_log(const char* message) {
    ++g_logged;
    if (std::getenv("QUADPLANT_TEST_VERBOSE")) std::fprintf(stderr, "  log: %s\n", message);
}

void check(bool ok, const std::string& what) {
    if (ok) {
        ++g_pass;
    } else {
        ++g_fail;
        std::fprintf(stderr, "FAIL: %s\n", what.c_str());
    }
}

enum Type { CoSimulation, ModelExchange };
// I Instantiated, N InitializationMode, S step mode (FMI 2.0 StepComplete), F after a discarded
// step (FMI 2.0 StepFailed, FMI 3.0 StepMode with terminateSimulation), T Terminated,
// E EventMode, K ContinuousTimeMode; X = null instance ("before instantiate")
enum State { X, I, N, S, F, T, E, K };

// One standard's functions, in neutral signatures (Status: fmi2Status / fmi3Status).
template <typename Status_, typename Byte_>
struct Api {
    using Status = Status_;
    using Byte = Byte_;
    using Instance = void*;
    int version;
    const char* state_letters;  // the letter of each State in this standard's tables
    Status ok, discard, error, fatal;
    const char* const* status_names;
    int n_status_names;
    Instance (*instantiate)(Type type, const char* name);
    Instance (*make)(Type type, State target);
    void (*free_instance)(Instance);
    Status (*set_debug_logging)(Instance, std::size_t n, const char* const categories[]);
    Status (*enter_initialization)(Instance);
    Status (*exit_initialization)(Instance);
    Status (*terminate)(Instance);
    Status (*reset)(Instance);
    Status (*get_reals)(Instance, const unsigned vr[], std::size_t n, double v[]);
    Status (*set_reals)(Instance, const unsigned vr[], std::size_t n, const double v[]);
    Status (*get_integers)(Instance, const unsigned vr[], std::size_t n, int v[]);
    Status (*set_integers)(Instance, const unsigned vr[], std::size_t n, const int v[]);
    Status (*get_booleans)(Instance, const unsigned vr[], std::size_t n, bool v[]);
    Status (*set_booleans)(Instance, const unsigned vr[], std::size_t n, const bool v[]);
    Status (*get_strings)(Instance, const unsigned vr[], std::size_t n, const char* v[]);
    Status (*set_strings)(Instance, const unsigned vr[], std::size_t n, const char* const v[]);
    Status (*get_state)(Instance, void** state);
    Status (*set_state)(Instance, void* state);
    Status (*free_state)(Instance, void** state);
    Status (*state_size)(Instance, void* state, std::size_t* n);
    Status (*serialize)(Instance, void* state, Byte bytes[], std::size_t n);
    Status (*deserialize)(Instance, const Byte bytes[], std::size_t n, void** state);
    Status (*directional_derivative)(Instance, unsigned unknown, unsigned known);
    Status (*enter_event_mode)(Instance);
    Status (*update_discrete_states)(Instance);
    Status (*enter_continuous_time_mode)(Instance);
    Status (*completed_integrator_step)(Instance);
    Status (*set_time)(Instance, double t);
    Status (*set_continuous_states)(Instance, const double x[], std::size_t n);
    Status (*get_continuous_states)(Instance, double x[], std::size_t n);
    Status (*get_derivatives)(Instance, double dx[], std::size_t n);
    Status (*get_nominals)(Instance, double x[], std::size_t n);
    Status (*get_event_indicators)(Instance, double z[], std::size_t n);
    Status (*do_step)(Instance, double t, double h);

    const char* status_name(Status s) const {
        return (s >= 0 && s < n_status_names) ? status_names[s] : "?";
    }
    const char* state_name(State s) const { return state_letters + s; }
};

template <typename A>
struct Fn {
    const char* name;
    int only;              // 0 both, 1 ME only, 2 CS only
    const char* me_ok;     // allowed ME states (letters)
    const char* cs_ok;     // allowed CS states
    typename A::Status ok_status;  // status when allowed
    std::function<typename A::Status(void*, Type)> call;
};

// The allowed states of a function in FMI 2.0's and FMI 3.0's tables.
struct Allowed {
    const char* me2;
    const char* cs2;
    const char* me3;
    const char* cs3;
};

template <typename A>
Fn<A> row(const A& api, const char* name, int only, Allowed allowed, typename A::Status ok_status,
          std::function<typename A::Status(void*, Type)> call) {
    const bool v2 = api.version == 2;
    return {name, only, v2 ? allowed.me2 : allowed.me3, v2 ? allowed.cs2 : allowed.cs3, ok_status, call};
}

// an FMU state of the given type, taken in Instantiated from a helper instance
template <typename A>
struct Helper {
    const A& api;
    void* c = nullptr;
    void* s = nullptr;
    Helper(const A& a, Type type) : api(a) {
        c = api.instantiate(type, "helper");
        api.get_state(c, &s);
    }
    ~Helper() {
        if (s) api.free_state(c, &s);
        api.free_instance(c);
    }
    std::vector<typename A::Byte> bytes() const {
        std::size_t n = 0;
        api.state_size(c, s, &n);
        std::vector<typename A::Byte> buf(n);
        api.serialize(c, s, buf.data(), n);
        return buf;
    }
};

// The rows of the functions both standards have (their names without the fmi2/fmi3 prefix).
template <typename A>
std::vector<Fn<A>> common_rows(const A& api) {
    using fixture::kGetReals;
    using fixture::kInputs;
    const char* all_me = "INEKT";
    const char* all_cs2 = "INCFT";
    const char* all_cs3 = "INSDT";
    const Allowed everywhere = {all_me, all_cs2, all_me, all_cs3};
    const auto ok = api.ok;
    return {
        row(api, "SetDebugLogging", 0, everywhere, ok, [&api](void* c, Type) {
            const char* const cats[] = {"logStatusError"};
            return api.set_debug_logging(c, 1, cats);
        }),
        row(api, "EnterInitializationMode", 0, {"I", "I", "I", "I"}, ok,
            [&api](void* c, Type) { return api.enter_initialization(c); }),
        row(api, "ExitInitializationMode", 0, {"N", "N", "N", "N"}, ok,
            [&api](void* c, Type) { return api.exit_initialization(c); }),
        row(api, "Terminate", 0, {"EK", "CF", "EK", "SD"}, ok, [&api](void* c, Type) { return api.terminate(c); }),
        row(api, "Reset", 0, everywhere, ok, [&api](void* c, Type) { return api.reset(c); }),
        // outputs and computed variables: from InitializationMode on, never NaN
        row(api, "GetReal", 0, {"NEKT", "NCFT", "NEKT", "NSDT"}, ok, [&api](void* c, Type) {
            std::vector<double> v(kGetReals.size());
            const auto s = api.get_reals(c, kGetReals.data(), v.size(), v.data());
            for (std::size_t i = 0; s == api.ok && i < v.size(); ++i)
                if (!std::isfinite(v[i])) return api.fatal;
            return s;
        }),
        // continuous inputs: FMI 3.0 also in ContinuousTimeMode and Terminated
        row(api, "SetReal", 0, {"INEK", "INC", all_me, all_cs3}, ok, [&api](void* c, Type) {
            return api.set_reals(c, kInputs.data(), kInputs.size(), fixture::kInputValues.data());
        }),
        row(api, "GetInteger", 0, {"NEKT", "NCFT", all_me, all_cs3}, ok,
            [&api](void* c, Type) { return api.get_integers(c, nullptr, 0, nullptr); }),
        row(api, "SetInteger", 0, {"INE", "INC", "INET", all_cs3}, ok,
            [&api](void* c, Type) { return api.set_integers(c, nullptr, 0, nullptr); }),
        row(api, "SetBoolean", 0, {"INE", "INC", "INET", all_cs3}, ok,
            [&api](void* c, Type) { return api.set_booleans(c, nullptr, 0, nullptr); }),
        row(api, "GetString", 0, {"NEKT", "NCFT", all_me, all_cs3}, ok,
            [&api](void* c, Type) { return api.get_strings(c, nullptr, 0, nullptr); }),
        row(api, "SetString", 0, {"INE", "INC", "INET", all_cs3}, ok,
            [&api](void* c, Type) { return api.set_strings(c, nullptr, 0, nullptr); }),
        // FMU state: every state
        row(api, "GetFMUState", 0, everywhere, ok, [&api](void* c, Type) {
            void* s = nullptr;
            const auto st = api.get_state(c, &s);
            if (s) api.free_state(c, &s);
            return st;
        }),
        row(api, "SetFMUState", 0, everywhere, ok, [&api](void* c, Type type) {
            Helper<A> h(api, type);
            return api.set_state(c, h.s);
        }),
        row(api, "FreeFMUState", 0, everywhere, ok, [&api](void* c, Type type) {
            Helper<A> h(api, type);
            return api.free_state(c, &h.s);  // on success h.s is null and the helper frees nothing more
        }),
        row(api, "SerializedFMUStateSize", 0, everywhere, ok, [&api](void* c, Type type) {
            Helper<A> h(api, type);
            std::size_t n = 0;
            return api.state_size(c, h.s, &n);
        }),
        row(api, "SerializeFMUState", 0, everywhere, ok, [&api](void* c, Type type) {
            Helper<A> h(api, type);
            std::vector<typename A::Byte> buf(h.bytes().size());
            return api.serialize(c, h.s, buf.data(), buf.size());
        }),
        row(api, "DeserializeFMUState", 0, everywhere, ok, [&api](void* c, Type type) {
            Helper<A> h(api, type);
            const std::vector<typename A::Byte> buf = h.bytes();
            void* s = nullptr;
            const auto st = api.deserialize(c, buf.data(), buf.size(), &s);
            if (s) api.free_state(h.c, &s);
            return st;
        }),
        // not provided (providesDirectionalDerivative(s)=false): an error wherever it is called
        row(api, "GetDirectionalDerivative", 0, everywhere, api.error, [&api](void* c, Type) {
            return api.directional_derivative(c, fixture::kOutput, fixture::kOutput);
        }),
        // Model Exchange
        row(api, "EnterEventMode", 1, {"EK", "", "K", ""}, ok, [&api](void* c, Type) { return api.enter_event_mode(c); }),
        row(api, "UpdateDiscreteStates", 1, {"E", "", "E", ""}, ok,
            [&api](void* c, Type) { return api.update_discrete_states(c); }),
        row(api, "EnterContinuousTimeMode", 1, {"E", "", "E", ""}, ok,
            [&api](void* c, Type) { return api.enter_continuous_time_mode(c); }),
        row(api, "CompletedIntegratorStep", 1, {"K", "", "K", ""}, ok,
            [&api](void* c, Type) { return api.completed_integrator_step(c); }),
        row(api, "SetTime", 1, {"EK", "", "EK", ""}, ok, [&api](void* c, Type) { return api.set_time(c, 0.5); }),
        row(api, "SetContinuousStates", 1, {"K", "", "K", ""}, ok, [&api](void* c, Type) {
            const double x[12] = {0, 0, -5, 0, 0, 0, 0.1, 0.1, 0.1, 0, 0, 0};
            return api.set_continuous_states(c, x, 12);
        }),
        row(api, "GetEventIndicators", 1, {"NEKT", "", "NEKT", ""}, ok,
            [&api](void* c, Type) { return api.get_event_indicators(c, nullptr, 0); }),
        row(api, "GetContinuousStates", 1, {"NEKT", "", "NEKT", ""}, ok, [&api](void* c, Type) {
            double x[12];
            return api.get_continuous_states(c, x, 12);
        }),
        row(api, "GetDerivatives", 1, {"NEKT", "", "NEKT", ""}, ok, [&api](void* c, Type) {
            double x[12];
            return api.get_derivatives(c, x, 12);
        }),
        row(api, "GetNominalsOfContinuousStates", 1, {"IEKT", "", "NEKT", ""}, ok, [&api](void* c, Type) {
            double x[12];
            return api.get_nominals(c, x, 12);
        }),
        // Co-Simulation: after a discarded step only Terminate goes on
        row(api, "DoStep", 2, {"", "C", "", "S"}, ok, [&api](void* c, Type) { return api.do_step(c, 0.0, 1e-3); }),
    };
}

template <typename A>
void state_matrix(const A& api, const std::vector<Fn<A>>& fns) {
    using namespace fixture;
    const std::vector<State> me_states = {X, I, N, E, K, T};
    std::vector<State> cs_states = {X, I, N, S, T};
    if (kCanFailStep) cs_states.push_back(F);
    std::vector<Type> types = {CoSimulation};
    if (kModelExchange) types.push_back(ModelExchange);
    for (Type type : types) {
        const bool me = type == ModelExchange;
        for (const Fn<A>& f : fns) {
            for (State st : me ? me_states : cs_states) {
                void* c = st == X ? nullptr : api.make(type, st);
                if (st != X && !c) {
                    check(false, "instantiate");
                    continue;
                }
                const bool type_ok = f.only == 0 || (f.only == 1) == me;
                const char* allowed = me ? f.me_ok : f.cs_ok;
                const bool state_ok = st != X && std::strchr(allowed, *api.state_name(st)) != nullptr;
                const auto expected = (type_ok && state_ok) ? f.ok_status : api.error;
                const int logged_before = g_logged;
                const auto got = f.call(c, type);
                char what[256];
                std::snprintf(what, sizeof what, "FMI %d %s %s in state %s: expected %s, got %s", api.version,
                              me ? "ME" : "CS", f.name, api.state_name(st), api.status_name(expected),
                              api.status_name(got));
                check(got == expected, what);
                if (got >= api.discard && st != X) {
                    std::snprintf(what, sizeof what, "FMI %d %s %s in state %s: a message is logged",
                                  api.version, me ? "ME" : "CS", f.name, api.state_name(st));
                    check(g_logged > logged_before, what);
                }
                api.free_instance(c);  // also in every state, and with nullptr
            }
        }
    }
}

// Values: null arrays, unknown and mistyped value references, outputs, non-finite inputs.
template <typename A>
void value_checks(const A& api, void* cs) {
    using fixture::kInputs;
    const unsigned* vr = fixture::kGetReals.data();
    double v[2] = {0.0, 0.0};
    bool b[2] = {false, false};
    check(api.get_reals(cs, nullptr, 2, v) == api.error, "GetReal null vr");
    check(api.get_reals(cs, vr, 2, nullptr) == api.error, "GetReal null value");
    check(api.set_reals(cs, nullptr, 1, v) == api.error, "SetReal null vr");
    check(api.get_booleans(cs, vr, 1, nullptr) == api.error, "GetBoolean null value");
    check(api.get_reals(cs, vr, 0, nullptr) == api.ok, "GetReal of nothing");
    const unsigned bad[1] = {12345};
    check(api.get_reals(cs, bad, 1, v) == api.error, "GetReal unknown vr");
    check(api.set_reals(cs, bad, 1, v) == api.error, "SetReal unknown vr");
    check(api.get_booleans(cs, bad, 1, b) == api.error, "GetBoolean unknown vr");
    check(api.set_booleans(cs, bad, 1, b) == api.error, "SetBoolean unknown vr");
    check(api.get_booleans(cs, vr, 1, b) == api.error, "GetBoolean of a Real");
    const int iv[1] = {1};
    check(api.set_integers(cs, &fixture::kOutput, 1, iv) == api.error, "SetInteger of a Real");
    if (!fixture::kBooleans.empty())
        check(api.get_reals(cs, fixture::kBooleans.data(), 1, v) == api.error, "GetReal of a Boolean");
    const double one = 1.0;
    check(api.set_reals(cs, &fixture::kOutput, 1, &one) == api.error, "SetReal of an output");
    int out[1];
    check(api.get_integers(cs, bad, 1, out) == api.error, "GetInteger unknown vr");
    check(api.set_integers(cs, bad, 1, iv) == api.error, "SetInteger unknown vr");
    const char* sv[1] = {"x"};
    check(api.get_strings(cs, bad, 1, sv) == api.error, "GetString unknown vr");
    check(api.set_strings(cs, bad, 1, sv) == api.error, "SetString unknown vr");
    if (kInputs.size() >= 2) {
        const double nan2[2] = {NAN, INFINITY};
        check(api.set_reals(cs, kInputs.data(), 2, nan2) == api.error, "SetReal NaN input");
    }
    if (!fixture::kRealParameters.empty())
        check(api.set_reals(cs, fixture::kRealParameters.data(), 1, &one) == api.error,
              "SetReal of a fixed parameter after initialization");
}

// Steps at the FMU's time only, with a positive finite h.
template <typename A>
void step_checks(const A& api, void* cs) {
    check(api.do_step(cs, 0.0, 0.0) == api.error, "doStep h = 0");
    check(api.do_step(cs, 0.0, -1e-3) == api.error, "doStep h < 0");
    check(api.do_step(cs, 0.0, NAN) == api.error, "doStep h = NaN");
    check(api.do_step(cs, 0.5, 1e-3) == api.error, "doStep at another time");
    check(api.do_step(cs, NAN, 1e-3) == api.error, "doStep at t = NaN");
    check(api.do_step(cs, 0.0, 1e-3) == api.ok, "doStep");
    check(api.do_step(cs, 1e-3, 1e-3) == api.ok, "doStep at the new time");
}

// Deserializing `bytes` with one byte changed at `offset` must fail (and leave *out null).
template <typename A>
void check_corrupted(const A& api, void* c, std::vector<typename A::Byte> bytes, std::size_t offset,
                     typename A::Byte value, const char* what) {
    bytes[offset] = value;
    void* t = nullptr;
    check(api.deserialize(c, bytes.data(), bytes.size(), &t) == api.error && t == nullptr, what);
    if (t) api.free_state(c, &t);
}

// The offset of the first occurrence of the double `value` in bytes, or npos.
template <typename B>
std::size_t find_double(const std::vector<B>& bytes, double value) {
    for (std::size_t k = 0; k + sizeof value <= bytes.size(); ++k)
        if (std::memcmp(bytes.data() + k, &value, sizeof value) == 0) return k;
    return std::string::npos;
}

// A state whose held input 0.25 is replaced by NaN is refused.
template <typename A>
void crafted_state_check(const A& api, void* cs, const std::vector<typename A::Byte>& buf) {
    if (fixture::kInputs.empty() || fixture::kInputValues[0] != 0.25) return;
    const std::size_t at = find_double(buf, 0.25);
    check(at != std::string::npos, "the held input 0.25 is in the serialized state");
    if (at == std::string::npos) return;
    std::vector<typename A::Byte> crafted = buf;
    const double nan = NAN;
    std::memcpy(crafted.data() + at, &nan, sizeof nan);
    void* u = nullptr;
    check(api.deserialize(cs, crafted.data(), crafted.size(), &u) == api.error && u == nullptr,
          "Deserialize a state whose input is NaN");
}

// FMU states: null arguments, too-short buffers, garbage bytes, a corrupted header, a state of
// the other layer, a crafted body, the other interface type.
template <typename A>
void fmu_state_checks(const A& api, void* cs) {
    using Byte = typename A::Byte;
    check(api.get_state(cs, nullptr) == api.error, "GetFMUState null");
    check(api.set_state(cs, nullptr) == api.error, "SetFMUState null");
    check(api.free_state(cs, nullptr) == api.error, "FreeFMUState null");
    void* none = nullptr;
    check(api.free_state(cs, &none) == api.ok, "FreeFMUState of a null state is a no-op");
    std::size_t n = 0;
    check(api.state_size(cs, nullptr, &n) == api.error, "SerializedFMUStateSize null state");
    check(api.set_reals(cs, fixture::kInputs.data(), fixture::kInputs.size(), fixture::kInputValues.data()) == api.ok,
          "SetReal inputs");
    void* s = nullptr;
    check(api.get_state(cs, &s) == api.ok, "GetFMUState");
    check(api.get_state(cs, &s) == api.ok, "GetFMUState into an existing state (re-use)");
    check(api.state_size(cs, s, &n) == api.ok && n > 0, "SerializedFMUStateSize");
    std::vector<Byte> buf(n);
    check(api.serialize(cs, s, buf.data(), n - 1) == api.error, "Serialize into a too-short buffer");
    check(api.serialize(cs, s, buf.data(), n) == api.ok, "Serialize");
    void* t = nullptr;
    check(api.deserialize(cs, buf.data(), n - 1, &t) == api.error && t == nullptr, "Deserialize too-short bytes");
    const std::vector<Byte> junk(n, 0x5a);
    check(api.deserialize(cs, junk.data(), n, &t) == api.error && t == nullptr, "Deserialize garbage");
    check_corrupted(api, cs, buf, 0, Byte(buf[0] ^ 0x5a), "Deserialize with a wrong magic number");
    check_corrupted(api, cs, buf, 4, Byte(buf[4] + 1), "Deserialize a state of another header format");
    check_corrupted(api, cs, buf, 6, Byte(5 - api.version), "Deserialize a state of the other FMI version's layer");
    check_corrupted(api, cs, buf, 8, Byte(buf[8] ^ 0x5a), "Deserialize a state of another model identifier");
    check_corrupted(api, cs, buf, 8 + 64 + 3, Byte(buf[75] ^ 0x5a), "Deserialize a state of another token");
    check(api.deserialize(cs, buf.data(), n, &t) == api.ok && t != nullptr, "Deserialize");
    check(api.set_state(cs, t) == api.ok, "SetFMUState");
    crafted_state_check(api, cs, buf);
    if (fixture::kModelExchange) {
        void* me = api.make(ModelExchange, K);
        check(api.set_state(me, t) == api.error, "a CS state set into an ME instance");
        api.free_instance(me);
    }
    api.free_state(cs, &t);
    api.free_state(cs, &s);
    check(s == nullptr, "FreeFMUState nulls the pointer");
}

// Model Exchange arrays of exactly the number of states, no event indicators.
template <typename A>
void model_exchange_checks(const A& api) {
    void* me = api.make(ModelExchange, K);
    double x[13] = {0};
    check(api.set_continuous_states(me, x, 3) == api.error, "SetContinuousStates too short");
    check(api.set_continuous_states(me, nullptr, 12) == api.error, "SetContinuousStates null");
    x[2] = NAN;
    check(api.set_continuous_states(me, x, 12) == api.error, "SetContinuousStates NaN");
    x[2] = 0.0;
    check(api.get_derivatives(me, x, 11) == api.error, "GetDerivatives too short");
    check(api.get_derivatives(me, x, 13) == api.error, "GetDerivatives wrong length");
    check(api.get_derivatives(me, nullptr, 12) == api.error, "GetDerivatives null");
    check(api.get_continuous_states(me, x, 2) == api.error, "GetContinuousStates too short");
    check(api.get_nominals(me, x, 1) == api.error, "GetNominals too short");
    check(api.get_event_indicators(me, x, 1) == api.error, "GetEventIndicators: there are none");
    check(api.completed_integrator_step(me) == api.ok, "CompletedIntegratorStep");
    const char* const unknown_cat[1] = {"noSuchCategory"};
    check(api.set_debug_logging(me, 1, unknown_cat) == api.error, "SetDebugLogging unknown category");
    check(api.set_debug_logging(me, 1, nullptr) == api.error, "SetDebugLogging null categories");
    check(api.set_time(me, NAN) == api.error, "SetTime NaN");
    api.free_instance(me);
}

// Co-Simulation: values, steps, FMU states, Terminate (the standard's own checks around them
// are the caller's: `extra` runs in StepMode after the steps).
template <typename A>
void co_simulation_checks(const A& api, const std::function<void(void*)>& extra) {
    void* cs = api.make(CoSimulation, S);
    value_checks(api, cs);
    step_checks(api, cs);
    extra(cs);
    fmu_state_checks(api, cs);
    check(api.terminate(cs) == api.ok, "Terminate");
    check(api.do_step(cs, 2e-3, 1e-3) == api.error, "doStep after Terminate");
    check(api.terminate(cs) == api.error, "Terminate twice");
    api.free_instance(cs);
}

// Many instances, created and freed in any order.
template <typename A>
void many_instances(const A& api) {
    std::vector<void*> many;
    for (int i = 0; i < 50; ++i)
        many.push_back(api.instantiate(i % 2 || !fixture::kModelExchange ? CoSimulation : ModelExchange, "m"));
    for (int i = 0; i < 50; i += 2) api.free_instance(many[i]);
    for (int i = 1; i < 50; i += 2) api.free_instance(many[i]);
}

// The whole test: the state matrix (the common rows and the standard's own), the Co-Simulation
// and Model Exchange checks, the standard's own checks; "N passed, M failed".
template <typename A>
int run(const A& api, const std::vector<Fn<A>>& own_rows, const std::function<void(void*)>& step_mode_checks,
        const std::function<void()>& own_checks) {
    std::vector<Fn<A>> fns = common_rows(api);
    fns.insert(fns.end(), own_rows.begin(), own_rows.end());
    state_matrix(api, fns);
    co_simulation_checks(api, step_mode_checks);
    if (fixture::kModelExchange) model_exchange_checks(api);
    own_checks();
    many_instances(api);
    std::printf("%d passed, %d failed\n", g_pass, g_fail);
    return g_fail == 0 ? 0 : 1;
}

}  // namespace harness
