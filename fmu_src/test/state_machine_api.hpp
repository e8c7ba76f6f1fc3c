// The neutral API of the state-machine harness (state_machine_harness.hpp): the counters and
// the check, the interface types and states both standards share, one standard's functions in
// neutral signatures (Api) and the rows of the state matrix (Fn).
#pragma once

#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "state_machine_fixture.hpp"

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

}  // namespace harness
