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
// Compiled once per FMI version and linked with each model's fixture (state_machine_fixture.hpp:
// the model's variables, defined per model in state_machine_fixture.cpp); run() prints
// "N passed, M failed" and returns non-zero on any failure. The neutral Api and the rows' type are
// in state_machine_api.hpp.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "state_machine_api.hpp"

namespace harness {

// The allowed states of a function allowed in every state of both standards.
constexpr Allowed kEverywhere = {"INEKT", "INCFT", "INEKT", "INSDT"};

// The rows of the functions both standards have (their names without the fmi2/fmi3 prefix):
// the common functions and the variable values.
template <typename A>
std::vector<Fn<A>> value_rows(const A& api) {
    using fixture::kGetReals;
    using fixture::kInputs;
    const char* all_me = "INEKT";
    const char* all_cs3 = "INSDT";
    const Allowed everywhere = kEverywhere;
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
    };
}

// FMU state: every state.
template <typename A>
std::vector<Fn<A>> fmu_state_rows(const A& api) {
    const Allowed everywhere = kEverywhere;
    const auto ok = api.ok;
    return {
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
    };
}

// Model Exchange and Co-Simulation.
template <typename A>
std::vector<Fn<A>> interface_rows(const A& api) {
    const auto ok = api.ok;
    return {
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
    if (!fixture::kTunableRealParameters.empty()) {  // set again to the value it holds: rules pass
        double held = 0.0;
        check(api.get_reals(cs, fixture::kTunableRealParameters.data(), 1, &held) == api.ok &&
                  api.set_reals(cs, fixture::kTunableRealParameters.data(), 1, &held) == api.ok,
              "SetReal of a tunable parameter after initialization");
    }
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
    // the mode (one bit each: 1 Instantiated, 2 InitializationMode, 4 EventMode) after the
    // sizes (at 136 + 8 + 4): two modes at once, and a Model Exchange mode in a CS state
    check_corrupted(api, cs, buf, 148, Byte(3), "Deserialize a state in two modes at once");
    check_corrupted(api, cs, buf, 148, Byte(4), "Deserialize a Co-Simulation state in EventMode");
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
    std::vector<Fn<A>> fns = value_rows(api);
    for (const std::vector<Fn<A>>& rows : {fmu_state_rows(api), interface_rows(api), own_rows})
        fns.insert(fns.end(), rows.begin(), rows.end());
    state_matrix(api, fns);
    co_simulation_checks(api, step_mode_checks);
    if (fixture::kModelExchange) model_exchange_checks(api);
    own_checks();
    many_instances(api);
    std::printf("%d passed, %d failed\n", g_pass, g_fail);
    return g_fail == 0 ? 0 : 1;
}

}  // namespace harness
