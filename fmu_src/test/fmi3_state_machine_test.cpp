// FMI 3.0 state-machine test of one FMU binary of the shared layers (the plant, or a
// controller), meant to run under AddressSanitizer (with LeakSanitizer) and
// UndefinedBehaviorSanitizer: every FMI 3.0 function is called in every reachable state of each
// interface type the model offers (and with a null instance); the returned status must be the
// standard one. The table of allowed states below is written from the FMI 3.0 standard's state
// tables (sections 3.2 Model Exchange and 4.2 Co-Simulation, for an FMU without event mode in
// Co-Simulation, clocks, configuration mode, directional derivatives and discrete states),
// independently of the layer's own masks. Then null arrays, value counts, unknown, mistyped and
// computed value references, the independent variable, fmi3DoStep's outputs and bad
// instantiation arguments.
//
// Compiled once per model like fmi2_state_machine_test.cpp (the fixture is the same data read
// through FMI 3.0). Prints "N passed, M failed" and exits non-zero on any failure.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "fmi3Functions.h"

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
const char* const kToken = kGuid;
constexpr bool kModelExchange = true;
const std::vector<fmi3ValueReference> kGetReals = {kVr_x, kVr_theta, kVr_ax, kVr_az, kVr_Ub, kVr_Omega1_sq,
                                                   kVr_m, kVr_max_substep, kVr_der_phi, kVr_der_r};
const std::vector<fmi3ValueReference> kRealParameters = {kVr_m, kVr_Jxx, kVr_max_substep};
const std::vector<fmi3ValueReference> kBooleanParameters = {kVr_rotor_mode};
const std::vector<fmi3ValueReference> kInputs = {kVr_Ub, kVr_Mz};
const std::vector<fmi3Float64> kInputValues = {9.81, 0.0};
const fmi3ValueReference kOutput = kVr_x;
// before initialization: a pitch rate that reaches theta = pi/2 within the first step
void prepare_step_failure(fmi3Instance c) {
    const fmi3ValueReference vr[2] = {kVr_theta0, kVr_q0};
    const fmi3Float64 v[2] = {1.5, 2.0};
    fmi3SetFloat64(c, vr, 2, v, 2);
}
void provoke_step_failure(fmi3Instance) {}
constexpr bool kCanFailStep = true;
#else
using namespace generated;
using quadfmi::Causality;
using quadfmi::VarType;
const char* const kToken = kGuid;
constexpr bool kModelExchange = false;
std::vector<fmi3ValueReference> select(VarType type, Causality causality, bool any_causality) {
    std::vector<fmi3ValueReference> out;
    for (const auto& v : kVariables)
        if (v.type == type && (any_causality || v.causality == causality)) out.push_back(v.vr);
    return out;
}
const std::vector<fmi3ValueReference> kGetReals = select(VarType::Real, Causality::Output, true);
const std::vector<fmi3ValueReference> kRealParameters = select(VarType::Real, Causality::Parameter, false);
const std::vector<fmi3ValueReference> kBooleanParameters = select(VarType::Boolean, Causality::Parameter, false);
const std::vector<fmi3ValueReference> kInputs = select(VarType::Real, Causality::Input, false);
const std::vector<fmi3Float64> kInputValues(kInputs.size(), 0.25);
const fmi3ValueReference kOutput = select(VarType::Real, Causality::Output, false).at(0);
void prepare_step_failure(fmi3Instance) {}
// after initialization: inputs at the edge of the double range whose differences overflow into
// inf - inf = NaN (as in fmi2_state_machine_test.cpp)
void provoke_step_failure(fmi3Instance c) {
    struct Named { const char* name; double value; };
    const Named close_neighbour[] = {{"x", 0.0}, {"y", 0.0}, {"z", 0.0}, {"n1_x", 1.0}, {"n1_y", 0.0},
                                     {"n1_z", 0.0}, {"vx", 1.7e308}, {"n1_vx", -1.7e308}};
    std::vector<fmi3Float64> v(kInputs.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
        v[i] = i % 2 ? -1.7e308 : 1.7e308;
        for (const Named& n : close_neighbour)
            if (std::strcmp(kVariables[kInputs[i]].name, n.name) == 0) v[i] = n.value;
    }
    fmi3SetFloat64(c, kInputs.data(), kInputs.size(), v.data(), v.size());
}
const bool kCanFailStep = !kInputs.empty();
#endif
constexpr fmi3ValueReference kTime = quadfmi::kTimeValueReference;
}  // namespace fixture

namespace {

int g_pass = 0, g_fail = 0;
int g_logged = 0;

void logger(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String message) {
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

const char* status_name(fmi3Status s) {
    static const char* names[] = {"OK", "Warning", "Discard", "Error", "Fatal"};
    return (s >= 0 && s <= 4) ? names[s] : "?";
}

// states: I Instantiated, N InitializationMode, S StepMode, D StepMode after a discarded step
// that set terminateSimulation, T Terminated, E EventMode, K ContinuousTimeMode; X = null
// instance
enum State { X, I, N, S, D, T, E, K };
const char* state_name(State s) { return "XINSDTEK" + s; }

enum Type { CoSimulation, ModelExchange };

fmi3Instance instantiate(Type type, const char* name = "sm") {
    if (type == ModelExchange)
        return fmi3InstantiateModelExchange(name, fixture::kToken, "", fmi3False, fmi3False, nullptr, logger);
    return fmi3InstantiateCoSimulation(name, fixture::kToken, "", fmi3False, fmi3False, fmi3False, fmi3False,
                                       nullptr, 0, nullptr, logger, nullptr);
}

fmi3Status do_step(fmi3Instance c, double t, double h, fmi3Boolean* terminate = nullptr,
                   double* last = nullptr) {
    fmi3Boolean event = fmi3True, term = fmi3True, early = fmi3True;
    double reached = -1.0;
    const fmi3Status s = fmi3DoStep(c, t, h, fmi3True, &event, &term, &early, &reached);
    if (s <= fmi3Discard) check(!event && !early, "fmi3DoStep: no event handling, no early return");
    if (terminate) *terminate = term;
    if (last) *last = reached;
    return s;
}

fmi3Instance make(Type type, State target) {
    fmi3Instance c = instantiate(type);
    if (!c || target == I) return c;
    if (target == D) fixture::prepare_step_failure(c);
    fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    if (target == N) return c;
    fmi3ExitInitializationMode(c);
    if (target == S || target == E) return c;
    if (target == D) {  // a step the model cannot complete is discarded and ends the simulation
        fixture::provoke_step_failure(c);
        fmi3Boolean terminate = fmi3False;
        double last = -1.0;
        const fmi3Status s = do_step(c, 0.0, 0.1, &terminate, &last);
        check(s == fmi3Discard && terminate && last >= 0.0 && last < 0.1,
              "reaching D: fmi3DoStep returns Discard, terminateSimulation and the time reached");
        return c;
    }
    if (target == K) {
        fmi3Boolean a, b, cc, d, e;
        fmi3Float64 next;
        fmi3UpdateDiscreteStates(c, &a, &b, &cc, &d, &e, &next);
        fmi3EnterContinuousTimeMode(c);
        return c;
    }
    fmi3Terminate(c);  // T
    return c;
}

// an FMU state of the given type, taken in Instantiated from a helper instance
struct Helper {
    fmi3Instance c = nullptr;
    fmi3FMUState s = nullptr;
    explicit Helper(Type type) {
        c = instantiate(type, "helper");
        fmi3GetFMUState(c, &s);
    }
    ~Helper() {
        if (s) fmi3FreeFMUState(c, &s);
        fmi3FreeInstance(c);
    }
};

struct Fn {
    const char* name;
    int only;             // 0 both, 1 ME only, 2 CS only
    const char* me_ok;    // allowed ME states (letters)
    const char* cs_ok;    // allowed CS states
    fmi3Status ok_status; // status when allowed
    std::function<fmi3Status(fmi3Instance, Type)> call;
};

constexpr const char* kAllMe = "INEKT";
constexpr const char* kAllCs = "INSDT";

// a function of a feature the FMU does not provide: fmi3Error in every state
#define NOT_PROVIDED(fn, ...) \
    {#fn, 0, kAllMe, kAllCs, fmi3Error, [](fmi3Instance c, Type) { return fn(c, __VA_ARGS__); }}
// get / set of a variable type no model has, of no variables: fmi3OK where the type's get/set is allowed
#define NO_VARIABLES(Type_, CType)                                                                 \
    {"fmi3Get" #Type_, 0, kAllMe, kAllCs, fmi3OK,                                                \
     [](fmi3Instance c, Type) { return fmi3Get##Type_(c, nullptr, 0, static_cast<CType*>(nullptr), 0); }}, \
    {"fmi3Set" #Type_, 0, "INET", kAllCs, fmi3OK,                                                \
     [](fmi3Instance c, Type) { return fmi3Set##Type_(c, nullptr, 0, static_cast<const CType*>(nullptr), 0); }}

std::vector<Fn> functions() {
    using fixture::kGetReals;
    using fixture::kInputs;
    using fixture::kInputValues;
    return {
        {"fmi3SetDebugLogging", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) {
             const fmi3String cats[] = {"logStatusError"};
             return fmi3SetDebugLogging(c, fmi3True, 1, cats);
         }},
        {"fmi3EnterInitializationMode", 0, "I", "I", fmi3OK,
         [](fmi3Instance c, Type) { return fmi3EnterInitializationMode(c, fmi3True, 1e-6, 0.0, fmi3True, 10.0); }},
        {"fmi3ExitInitializationMode", 0, "N", "N", fmi3OK,
         [](fmi3Instance c, Type) { return fmi3ExitInitializationMode(c); }},
        {"fmi3EnterEventMode", 1, "K", "", fmi3OK, [](fmi3Instance c, Type) { return fmi3EnterEventMode(c); }},
        {"fmi3Terminate", 0, "EK", "SD", fmi3OK, [](fmi3Instance c, Type) { return fmi3Terminate(c); }},
        {"fmi3Reset", 0, kAllMe, kAllCs, fmi3OK, [](fmi3Instance c, Type) { return fmi3Reset(c); }},
        // outputs and computed variables: from InitializationMode on
        {"fmi3GetFloat64", 0, "NEKT", "NSDT", fmi3OK,
         [](fmi3Instance c, Type) {
             std::vector<fmi3Float64> v(kGetReals.size());
             const fmi3Status s = fmi3GetFloat64(c, kGetReals.data(), kGetReals.size(), v.data(), v.size());
             for (std::size_t i = 0; s == fmi3OK && i < v.size(); ++i)
                 if (!std::isfinite(v[i])) return fmi3Fatal;  // never NaN
             return s;
         }},
        // parameters (their start values) and the independent variable: in every state
        {"fmi3GetFloat64 (parameters, time)", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) {
             std::vector<fmi3ValueReference> vr = fixture::kRealParameters;
             vr.push_back(fixture::kTime);
             std::vector<fmi3Float64> v(vr.size());
             return fmi3GetFloat64(c, vr.data(), vr.size(), v.data(), v.size());
         }},
        {"fmi3GetBoolean (parameters)", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) {
             const auto& vr = fixture::kBooleanParameters;
             std::unique_ptr<fmi3Boolean[]> v(new fmi3Boolean[vr.size() + 1]);
             return fmi3GetBoolean(c, vr.data(), vr.size(), v.get(), vr.size());
         }},
        {"fmi3GetInt32", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetInt32(c, nullptr, 0, nullptr, 0); }},
        // continuous inputs also in ContinuousTimeMode
        {"fmi3SetFloat64", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) {
             return fmi3SetFloat64(c, kInputs.data(), kInputs.size(), kInputValues.data(), kInputValues.size());
         }},
        {"fmi3SetInt32", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetInt32(c, nullptr, 0, nullptr, 0); }},
        {"fmi3SetBoolean", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetBoolean(c, nullptr, 0, nullptr, 0); }},
        NO_VARIABLES(Float32, fmi3Float32), NO_VARIABLES(Int8, fmi3Int8), NO_VARIABLES(UInt8, fmi3UInt8),
        NO_VARIABLES(Int16, fmi3Int16), NO_VARIABLES(UInt16, fmi3UInt16), NO_VARIABLES(UInt32, fmi3UInt32),
        NO_VARIABLES(Int64, fmi3Int64), NO_VARIABLES(UInt64, fmi3UInt64), NO_VARIABLES(String, fmi3String),
        {"fmi3GetBinary", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetBinary(c, nullptr, 0, nullptr, nullptr, 0); }},
        {"fmi3SetBinary", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetBinary(c, nullptr, 0, nullptr, nullptr, 0); }},
        {"fmi3GetClock", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetClock(c, nullptr, 0, nullptr); }},
        {"fmi3SetClock", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetClock(c, nullptr, 0, nullptr); }},
        // FMU state: every state
        {"fmi3GetFMUState", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3FMUState s = nullptr;
             const fmi3Status st = fmi3GetFMUState(c, &s);
             if (s) fmi3FreeFMUState(c, &s);
             return st;
         }},
        {"fmi3SetFMUState", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type type) {
             Helper h(type);
             return fmi3SetFMUState(c, h.s);
         }},
        {"fmi3FreeFMUState", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type type) {
             Helper h(type);
             return fmi3FreeFMUState(c, &h.s);
         }},
        {"fmi3SerializedFMUStateSize", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type type) {
             Helper h(type);
             size_t n = 0;
             return fmi3SerializedFMUStateSize(c, h.s, &n);
         }},
        {"fmi3SerializeFMUState", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type type) {
             Helper h(type);
             size_t n = 0;
             fmi3SerializedFMUStateSize(h.c, h.s, &n);
             std::vector<fmi3Byte> buf(n);
             return fmi3SerializeFMUState(c, h.s, buf.data(), n);
         }},
        {"fmi3DeserializeFMUState", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type type) {
             Helper h(type);
             size_t n = 0;
             fmi3SerializedFMUStateSize(h.c, h.s, &n);
             std::vector<fmi3Byte> buf(n);
             fmi3SerializeFMUState(h.c, h.s, buf.data(), n);
             fmi3FMUState s = nullptr;
             const fmi3Status st = fmi3DeserializeFMUState(c, buf.data(), n, &s);
             if (s) fmi3FreeFMUState(h.c, &s);
             return st;
         }},
        // not provided by this FMU (its modelDescription.xml says so)
        NOT_PROVIDED(fmi3GetNumberOfVariableDependencies, fixture::kOutput, nullptr),
        NOT_PROVIDED(fmi3GetVariableDependencies, fixture::kOutput, nullptr, nullptr, nullptr, nullptr, 0),
        NOT_PROVIDED(fmi3GetDirectionalDerivative, nullptr, 0, nullptr, 0, nullptr, 0, nullptr, 0),
        NOT_PROVIDED(fmi3GetAdjointDerivative, nullptr, 0, nullptr, 0, nullptr, 0, nullptr, 0),
        {"fmi3EnterConfigurationMode", 0, kAllMe, kAllCs, fmi3Error,
         [](fmi3Instance c, Type) { return fmi3EnterConfigurationMode(c); }},
        {"fmi3ExitConfigurationMode", 0, kAllMe, kAllCs, fmi3Error,
         [](fmi3Instance c, Type) { return fmi3ExitConfigurationMode(c); }},
        NOT_PROVIDED(fmi3GetIntervalDecimal, nullptr, 0, nullptr, nullptr),
        NOT_PROVIDED(fmi3GetIntervalFraction, nullptr, 0, nullptr, nullptr, nullptr),
        NOT_PROVIDED(fmi3GetShiftDecimal, nullptr, 0, nullptr),
        NOT_PROVIDED(fmi3GetShiftFraction, nullptr, 0, nullptr, nullptr),
        NOT_PROVIDED(fmi3SetIntervalDecimal, nullptr, 0, nullptr),
        NOT_PROVIDED(fmi3SetIntervalFraction, nullptr, 0, nullptr, nullptr),
        NOT_PROVIDED(fmi3SetShiftDecimal, nullptr, 0, nullptr),
        NOT_PROVIDED(fmi3SetShiftFraction, nullptr, 0, nullptr, nullptr),
        NOT_PROVIDED(fmi3ActivateModelPartition, 0, 0.0),
        {"fmi3EvaluateDiscreteStates", 0, kAllMe, kAllCs, fmi3Error,
         [](fmi3Instance c, Type) { return fmi3EvaluateDiscreteStates(c); }},
        // event mode: Model Exchange only (Co-Simulation has none: hasEventMode=false)
        {"fmi3UpdateDiscreteStates", 1, "E", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Boolean a, b, cc, d, e;
             fmi3Float64 next;
             return fmi3UpdateDiscreteStates(c, &a, &b, &cc, &d, &e, &next);
         }},
        // Model Exchange
        {"fmi3EnterContinuousTimeMode", 1, "E", "", fmi3OK,
         [](fmi3Instance c, Type) { return fmi3EnterContinuousTimeMode(c); }},
        {"fmi3CompletedIntegratorStep", 1, "K", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Boolean a, b;
             return fmi3CompletedIntegratorStep(c, fmi3True, &a, &b);
         }},
        {"fmi3SetTime", 1, "EK", "", fmi3OK, [](fmi3Instance c, Type) { return fmi3SetTime(c, 0.5); }},
        {"fmi3SetContinuousStates", 1, "K", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Float64 x[12] = {0, 0, -5, 0, 0, 0, 0.1, 0.1, 0.1, 0, 0, 0};
             return fmi3SetContinuousStates(c, x, 12);
         }},
        {"fmi3GetContinuousStateDerivatives", 1, "NEKT", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Float64 x[12];
             return fmi3GetContinuousStateDerivatives(c, x, 12);
         }},
        {"fmi3GetEventIndicators", 1, "NEKT", "", fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetEventIndicators(c, nullptr, 0); }},
        {"fmi3GetContinuousStates", 1, "NEKT", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Float64 x[12];
             return fmi3GetContinuousStates(c, x, 12);
         }},
        {"fmi3GetNominalsOfContinuousStates", 1, "NEKT", "", fmi3OK,
         [](fmi3Instance c, Type) {
             fmi3Float64 x[12];
             return fmi3GetNominalsOfContinuousStates(c, x, 12);
         }},
        {"fmi3GetNumberOfEventIndicators", 1, kAllMe, "", fmi3OK,
         [](fmi3Instance c, Type) {
             size_t n = 99;
             const fmi3Status s = fmi3GetNumberOfEventIndicators(c, &n);
             return s == fmi3OK && n != 0 ? fmi3Fatal : s;
         }},
        {"fmi3GetNumberOfContinuousStates", 1, kAllMe, "", fmi3OK,
         [](fmi3Instance c, Type) {
             size_t n = 0;
             const fmi3Status s = fmi3GetNumberOfContinuousStates(c, &n);
             return s == fmi3OK && n != 12 ? fmi3Fatal : s;
         }},
        // Co-Simulation (no event mode, no output derivatives)
        {"fmi3EnterStepMode", 2, "", "", fmi3Error, [](fmi3Instance c, Type) { return fmi3EnterStepMode(c); }},
        {"fmi3GetOutputDerivatives", 2, "", "SDT", fmi3Error,
         [](fmi3Instance c, Type) {
             const fmi3Int32 order[1] = {1};
             fmi3Float64 v[1];
             return fmi3GetOutputDerivatives(c, &fixture::kOutput, 1, order, v, 1);
         }},
        // after a discard with terminateSimulation only fmi3Terminate goes on
        {"fmi3DoStep", 2, "", "S", fmi3OK, [](fmi3Instance c, Type) { return do_step(c, 0.0, 1e-3); }},
    };
}

void state_matrix() {
    const std::vector<Fn> fns = functions();
    const std::vector<State> me_states = {X, I, N, E, K, T};
    std::vector<State> cs_states = {X, I, N, S, T};
    if (fixture::kCanFailStep) cs_states.push_back(D);
    std::vector<Type> types = {CoSimulation};
    if (fixture::kModelExchange) types.push_back(ModelExchange);
    for (Type type : types) {
        const bool me = type == ModelExchange;
        for (const Fn& f : fns) {
            for (State st : me ? me_states : cs_states) {
                fmi3Instance c = st == X ? nullptr : make(type, st);
                if (st != X && !c) {
                    check(false, "instantiate");
                    continue;
                }
                const bool type_ok = f.only == 0 || (f.only == 1) == me;
                const char* allowed = me ? f.me_ok : f.cs_ok;
                const bool state_ok = st != X && std::strchr(allowed, *state_name(st)) != nullptr;
                const fmi3Status expected = (type_ok && state_ok) ? f.ok_status : fmi3Error;
                const int logged_before = g_logged;
                const fmi3Status got = f.call(c, type);
                char what[256];
                std::snprintf(what, sizeof what, "%s %s in state %s: expected %s, got %s", me ? "ME" : "CS",
                              f.name, state_name(st), status_name(expected), status_name(got));
                check(got == expected, what);
                if (got >= fmi3Discard && st != X) {
                    std::snprintf(what, sizeof what, "%s %s in state %s: a message is logged", me ? "ME" : "CS",
                                  f.name, state_name(st));
                    check(g_logged > logged_before, what);
                }
                fmi3FreeInstance(c);  // also in every state, and with nullptr
            }
        }
    }
}

void argument_checks() {
    using fixture::kInputs;
    fmi3Instance cs = make(CoSimulation, S);
    const fmi3ValueReference* vr = fixture::kGetReals.data();
    fmi3Float64 v[3];
    fmi3Boolean b[2];
    check(fmi3GetFloat64(cs, nullptr, 2, v, 2) == fmi3Error, "GetFloat64 null vr");
    check(fmi3GetFloat64(cs, vr, 2, nullptr, 2) == fmi3Error, "GetFloat64 null values");
    check(fmi3GetFloat64(cs, vr, 2, v, 3) == fmi3Error, "GetFloat64 nValues > nvr (no arrays)");
    check(fmi3GetFloat64(cs, vr, 2, v, 1) == fmi3Error, "GetFloat64 nValues < nvr");
    check(fmi3SetFloat64(cs, kInputs.data(), kInputs.size(), fixture::kInputValues.data(), 0) == fmi3Error || kInputs.empty(),
          "SetFloat64 nValues = 0");
    const fmi3ValueReference bad[1] = {12345};
    check(fmi3GetFloat64(cs, bad, 1, v, 1) == fmi3Error, "GetFloat64 unknown vr");
    check(fmi3SetFloat64(cs, bad, 1, v, 1) == fmi3Error, "SetFloat64 unknown vr");
    check(fmi3GetBoolean(cs, vr, 1, b, 1) == fmi3Error, "GetBoolean of a Float64");
    const fmi3Float64 one = 1.0;
    check(fmi3SetFloat64(cs, &fixture::kOutput, 1, &one, 1) == fmi3Error, "SetFloat64 of an output");
    check(fmi3SetFloat64(cs, &fixture::kTime, 1, &one, 1) == fmi3Error, "SetFloat64 of the independent variable");
    if (kInputs.size() >= 2) {
        const fmi3Float64 nan2[2] = {NAN, INFINITY};
        check(fmi3SetFloat64(cs, kInputs.data(), 2, nan2, 2) == fmi3Error, "SetFloat64 NaN input");
    }
    if (!fixture::kRealParameters.empty()) {
        const fmi3Float64 p = 1.0;
        check(fmi3SetFloat64(cs, fixture::kRealParameters.data(), 1, &p, 1) == fmi3Error,
              "SetFloat64 of a fixed parameter after initialization");
    }
    // steps at the FMU's time only, with a positive finite h; null outputs refused
    fmi3Boolean e, t, r;
    fmi3Float64 last;
    check(fmi3DoStep(cs, 0.0, 1e-3, fmi3True, nullptr, &t, &r, &last) == fmi3Error, "doStep null output");
    check(fmi3DoStep(cs, 0.0, 1e-3, fmi3True, &e, &t, &r, nullptr) == fmi3Error, "doStep null lastSuccessfulTime");
    check(do_step(cs, 0.0, 0.0) == fmi3Error, "doStep h = 0");
    check(do_step(cs, 0.0, NAN) == fmi3Error, "doStep h = NaN");
    check(do_step(cs, 0.5, 1e-3) == fmi3Error, "doStep at another time");
    fmi3Boolean terminate = fmi3True;
    check(do_step(cs, 0.0, 1e-3, &terminate, &last) == fmi3OK && !terminate && last == 1e-3,
          "doStep: OK, no terminate, lastSuccessfulTime = t + h");
    const fmi3ValueReference time_vr = fixture::kTime;
    check(fmi3GetFloat64(cs, &time_vr, 1, v, 1) == fmi3OK && v[0] == 1e-3, "time after one step");
    // an instance in Instantiated: computed variables have no value yet
    fmi3Instance fresh = instantiate(CoSimulation);
    check(fmi3GetFloat64(fresh, &fixture::kOutput, 1, v, 1) == fmi3Error, "GetFloat64 of an output in Instantiated");
    check(fmi3EnterInitializationMode(fresh, fmi3False, 0.0, NAN, fmi3False, 0.0) == fmi3Error,
          "EnterInitializationMode at t = NaN");
    fmi3FreeInstance(fresh);
    // FMU states: a too-short buffer, garbage bytes, the other interface type
    fmi3FMUState s = nullptr;
    check(fmi3GetFMUState(cs, &s) == fmi3OK, "GetFMUState");
    size_t n = 0;
    check(fmi3SerializedFMUStateSize(cs, s, &n) == fmi3OK && n > 0, "SerializedFMUStateSize");
    std::vector<fmi3Byte> buf(n);
    check(fmi3SerializeFMUState(cs, s, buf.data(), n - 1) == fmi3Error, "Serialize into a too-short buffer");
    check(fmi3SerializeFMUState(cs, s, buf.data(), n) == fmi3OK, "Serialize");
    std::vector<fmi3Byte> junk(n, 0x5a);
    fmi3FMUState u = nullptr;
    check(fmi3DeserializeFMUState(cs, junk.data(), n, &u) == fmi3Error && u == nullptr, "Deserialize garbage");
    std::vector<fmi3Byte> other_layer = buf;
    other_layer[4] = 2;  // the FMI 2.0 layer's version
    check(fmi3DeserializeFMUState(cs, other_layer.data(), n, &u) == fmi3Error && u == nullptr,
          "Deserialize a state of the FMI 2.0 layer");
    if (fixture::kModelExchange) {
        fmi3Instance me = make(ModelExchange, K);
        check(fmi3SetFMUState(me, s) == fmi3Error, "a CS state set into an ME instance");
        fmi3FreeInstance(me);
    }
    fmi3FreeFMUState(cs, &s);
    check(fmi3Terminate(cs) == fmi3OK, "Terminate");
    check(do_step(cs, 1e-3, 1e-3) == fmi3Error, "doStep after Terminate");
    check(fmi3Terminate(cs) == fmi3Error, "Terminate twice");
    fmi3FreeInstance(cs);
    if (!fixture::kModelExchange) return;
    fmi3Instance me = make(ModelExchange, K);
    fmi3Float64 x[13] = {0};
    check(fmi3SetContinuousStates(me, x, 3) == fmi3Error, "SetContinuousStates too short");
    x[2] = NAN;
    check(fmi3SetContinuousStates(me, x, 12) == fmi3Error, "SetContinuousStates NaN");
    check(fmi3GetContinuousStateDerivatives(me, x, 13) == fmi3Error, "GetContinuousStateDerivatives wrong length");
    check(fmi3GetEventIndicators(me, x, 1) == fmi3Error, "GetEventIndicators: there are none");
    check(fmi3GetNumberOfContinuousStates(me, nullptr) == fmi3Error, "GetNumberOfContinuousStates null");
    fmi3Boolean a;
    check(fmi3CompletedIntegratorStep(me, fmi3True, nullptr, &a) == fmi3Error, "CompletedIntegratorStep null");
    check(fmi3SetTime(me, NAN) == fmi3Error, "SetTime NaN");
    fmi3FreeInstance(me);
    fmi3Instance ev = make(ModelExchange, E);
    check(fmi3UpdateDiscreteStates(ev, nullptr, &a, &a, &a, &a, x) == fmi3Error, "UpdateDiscreteStates null");
    fmi3FreeInstance(ev);
}

void instantiate_checks() {
    const char* token = fixture::kToken;
    check(fmi3InstantiateCoSimulation("x", "{wrong}", "", 0, 0, 0, 0, nullptr, 0, nullptr, logger, nullptr) == nullptr,
          "wrong instantiationToken");
    check(fmi3InstantiateCoSimulation("x", nullptr, "", 0, 0, 0, 0, nullptr, 0, nullptr, logger, nullptr) == nullptr,
          "null instantiationToken");
    check(fmi3InstantiateCoSimulation(nullptr, token, "", 0, 0, 0, 0, nullptr, 0, nullptr, logger, nullptr) == nullptr,
          "null name");
    check(fmi3InstantiateCoSimulation("x", token, "", 0, 0, fmi3True, 0, nullptr, 0, nullptr, logger, nullptr) == nullptr,
          "eventModeUsed without event mode");
    const fmi3ValueReference intermediate[1] = {fixture::kOutput};
    check(fmi3InstantiateCoSimulation("x", token, "", 0, 0, 0, 0, intermediate, 1, nullptr, logger, nullptr) == nullptr,
          "intermediate variables requested");
    check(fmi3InstantiateScheduledExecution("x", token, "", 0, 0, nullptr, logger, nullptr, nullptr, nullptr) == nullptr,
          "no Scheduled Execution");
    fmi3Instance quiet = fmi3InstantiateCoSimulation("x", token, nullptr, 0, 0, 0, 0, nullptr, 0, nullptr, nullptr, nullptr);
    check(quiet != nullptr, "no logger and no resource path needed");
    check(fmi3DoStep(quiet, 0.0, 1e-3, fmi3True, nullptr, nullptr, nullptr, nullptr) == fmi3Error,
          "an error without a logger");
    fmi3FreeInstance(quiet);
    if (!fixture::kModelExchange)
        check(fmi3InstantiateModelExchange("me", token, "", 0, 0, nullptr, logger) == nullptr,
              "a Co-Simulation-only model refuses a Model Exchange instance");
    check(std::strcmp(fmi3GetVersion(), "3.0") == 0, "fmi3GetVersion");
    std::vector<fmi3Instance> many;
    for (int i = 0; i < 50; ++i)
        many.push_back(instantiate(i % 2 || !fixture::kModelExchange ? CoSimulation : ModelExchange));
    for (int i = 0; i < 50; i += 2) fmi3FreeInstance(many[i]);
    for (int i = 1; i < 50; i += 2) fmi3FreeInstance(many[i]);
}

}  // namespace

int main() {
    state_matrix();
    argument_checks();
    instantiate_checks();
    std::printf("%d passed, %d failed\n", g_pass, g_fail);
    return g_fail == 0 ? 0 : 1;
}
