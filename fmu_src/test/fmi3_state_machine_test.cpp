// FMI 3.0 state-machine test of one FMU binary (see state_machine_harness.hpp): the harness's
// rows and checks through FMI 3.0, and what only FMI 3.0 has: the value counts, the
// independent variable, start values in Instantiated, the variable types no model has, the
// features not provided (dependencies, adjoint derivatives, configuration mode, clocks),
// fmi3DoStep's outputs, its instantiation functions, and the FMI 3.0 state tables' letters
// (S StepMode, D StepMode after a discarded step that set terminateSimulation), for an FMU
// without event mode in Co-Simulation. Prints "N passed, M failed"; non-zero on any failure.
#include <memory>
#include <vector>

#include "fmi3Functions.h"
#include "state_machine_harness.hpp"

namespace {

using harness::check;
using harness::State;
using harness::Type;

void logger(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String message) { harness::count_log(message); }

void* instantiate(Type type, const char* name) {
    if (type == harness::ModelExchange)
        return fmi3InstantiateModelExchange(name, fixture::kGuid, "", fmi3False, fmi3False, nullptr, logger);
    return fmi3InstantiateCoSimulation(name, fixture::kGuid, "", fmi3False, fmi3False, fmi3False, fmi3False,
                                       nullptr, 0, nullptr, logger, nullptr);
}

// fmi3DoStep with its outputs: no event handling and no early return ever.
fmi3Status do_step(fmi3Instance c, double t, double h, fmi3Boolean* terminate = nullptr, double* last = nullptr) {
    fmi3Boolean event = fmi3True, term = fmi3True, early = fmi3True;
    double reached = -1.0;
    const fmi3Status s = fmi3DoStep(c, t, h, fmi3True, &event, &term, &early, &reached);
    if (s <= fmi3Discard) check(!event && !early, "fmi3DoStep: no event handling, no early return");
    if (terminate) *terminate = term;
    if (last) *last = reached;
    return s;
}

fmi3Status update_discrete_states(fmi3Instance c) {
    fmi3Boolean a, b, cc, d, e;
    fmi3Float64 next;
    return fmi3UpdateDiscreteStates(c, &a, &b, &cc, &d, &e, &next);
}

fmi3Status enter_initialization(fmi3Instance c) {
    return fmi3EnterInitializationMode(c, fmi3True, 1e-6, 0.0, fmi3True, 10.0);
}

void* make(Type type, State target) {
    fmi3Instance c = instantiate(type, "sm");
    if (!c || target == harness::I) return c;
    if (target == harness::F)
        fmi3SetFloat64(c, fixture::kFailingStepStart.data(), fixture::kFailingStepStart.size(),
                       fixture::kFailingStepStartValues.data(), fixture::kFailingStepStart.size());
    enter_initialization(c);
    if (target == harness::N) return c;
    fmi3ExitInitializationMode(c);
    if (target == harness::F) {  // a discarded step ends the simulation: only fmi3Terminate goes on
        const std::vector<double> v = fixture::failing_step_inputs();
        fmi3SetFloat64(c, fixture::kInputs.data(), v.size(), v.data(), v.size());
        fmi3Boolean terminate = fmi3False;
        double last = -1.0;
        const fmi3Status s = do_step(c, 0.0, 0.1, &terminate, &last);
        check(s == fmi3Discard && terminate && last >= 0.0 && last < 0.1,
              "reaching D: fmi3DoStep returns Discard, terminateSimulation and the time reached");
    } else if (target == harness::K) {
        update_discrete_states(c);
        fmi3EnterContinuousTimeMode(c);
    } else if (target == harness::T) {
        fmi3Terminate(c);
    }
    return c;
}

const char* const kStatusNames[] = {"OK", "Warning", "Discard", "Error", "Fatal"};

// one value per variable: nValues = nvr
template <typename V, fmi3Status (*F)(fmi3Instance, const fmi3ValueReference[], size_t, V, size_t)>
fmi3Status scalars(void* c, const unsigned vr[], std::size_t n, V v) { return F(c, vr, n, v, n); }

using Api = harness::Api<fmi3Status, fmi3Byte>;
const Api kApi = {
    3, "XINSDTEK", fmi3OK, fmi3Discard, fmi3Error, fmi3Fatal, kStatusNames, 5, instantiate, make,
    fmi3FreeInstance,
    [](void* c, std::size_t n, const char* const cats[]) { return fmi3SetDebugLogging(c, fmi3True, n, cats); },
    enter_initialization, fmi3ExitInitializationMode, fmi3Terminate, fmi3Reset,
    scalars<fmi3Float64*, fmi3GetFloat64>, scalars<const fmi3Float64*, fmi3SetFloat64>,
    scalars<fmi3Int32*, fmi3GetInt32>, scalars<const fmi3Int32*, fmi3SetInt32>,
    scalars<fmi3Boolean*, fmi3GetBoolean>, scalars<const fmi3Boolean*, fmi3SetBoolean>,
    scalars<fmi3String*, fmi3GetString>, scalars<const fmi3String*, fmi3SetString>,
    fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize, fmi3SerializeFMUState,
    fmi3DeserializeFMUState,
    [](void* c, unsigned unknown, unsigned known) {
        const fmi3Float64 dv[1] = {1.0};
        fmi3Float64 out[1];
        return fmi3GetDirectionalDerivative(c, &unknown, 1, &known, 1, dv, 1, out, 1);
    },
    fmi3EnterEventMode, update_discrete_states, fmi3EnterContinuousTimeMode,
    [](void* c) {
        fmi3Boolean a, b;
        return fmi3CompletedIntegratorStep(c, fmi3True, &a, &b);
    },
    fmi3SetTime, fmi3SetContinuousStates, fmi3GetContinuousStates, fmi3GetContinuousStateDerivatives,
    fmi3GetNominalsOfContinuousStates, fmi3GetEventIndicators,
    [](void* c, double t, double h) { return do_step(c, t, h); },
};

using Fn = harness::Fn<Api>;
constexpr const char* kAllMe = "INEKT";
constexpr const char* kAllCs = "INSDT";

// a function of a feature the FMU does not provide: fmi3Error in every state
#define NOT_PROVIDED(fn, ...) \
    Fn{#fn, 0, kAllMe, kAllCs, fmi3Error, [](fmi3Instance c, Type) { return fn(c, __VA_ARGS__); }}
// get / set of a variable type no model has, of no variables: fmi3OK where the type's get/set is allowed
#define NO_VARIABLES(Type_, CType)                                                                 \
    Fn{"fmi3Get" #Type_, 0, kAllMe, kAllCs, fmi3OK,                                              \
       [](fmi3Instance c, Type) { return fmi3Get##Type_(c, nullptr, 0, static_cast<CType*>(nullptr), 0); }}, \
    Fn{"fmi3Set" #Type_, 0, "INET", kAllCs, fmi3OK,                                              \
       [](fmi3Instance c, Type) { return fmi3Set##Type_(c, nullptr, 0, static_cast<const CType*>(nullptr), 0); }}

// What only FMI 3.0 has, in its state tables: the variables.
std::vector<Fn> own_variable_rows() {
    return {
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
        NO_VARIABLES(Float32, fmi3Float32), NO_VARIABLES(Int8, fmi3Int8), NO_VARIABLES(UInt8, fmi3UInt8),
        NO_VARIABLES(Int16, fmi3Int16), NO_VARIABLES(UInt16, fmi3UInt16), NO_VARIABLES(UInt32, fmi3UInt32),
        NO_VARIABLES(Int64, fmi3Int64), NO_VARIABLES(UInt64, fmi3UInt64),
        {"fmi3GetBinary", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetBinary(c, nullptr, 0, nullptr, nullptr, 0); }},
        {"fmi3SetBinary", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetBinary(c, nullptr, 0, nullptr, nullptr, 0); }},
        {"fmi3GetClock", 0, kAllMe, kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3GetClock(c, nullptr, 0, nullptr); }},
        {"fmi3SetClock", 0, "INET", kAllCs, fmi3OK,
         [](fmi3Instance c, Type) { return fmi3SetClock(c, nullptr, 0, nullptr); }},
    };
}

// The features this FMU does not provide, its Model Exchange counts, its Co-Simulation extras.
std::vector<Fn> own_feature_rows() {
    return {
        NOT_PROVIDED(fmi3GetNumberOfVariableDependencies, fixture::kOutput, nullptr),
        NOT_PROVIDED(fmi3GetVariableDependencies, fixture::kOutput, nullptr, nullptr, nullptr, nullptr, 0),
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
    };
}
#undef NOT_PROVIDED
#undef NO_VARIABLES

std::vector<Fn> own_rows() {
    std::vector<Fn> rows = own_variable_rows();
    const std::vector<Fn> features = own_feature_rows();
    rows.insert(rows.end(), features.begin(), features.end());
    return rows;
}

// In StepMode after two steps: the value counts, the independent variable, fmi3DoStep's outputs.
void step_mode_checks(fmi3Instance cs) {
    using fixture::kInputs;
    const fmi3ValueReference* vr = fixture::kGetReals.data();
    fmi3Float64 v[3];
    check(fmi3GetFloat64(cs, vr, 2, v, 3) == fmi3Error, "GetFloat64 nValues > nvr (no arrays)");
    check(fmi3GetFloat64(cs, vr, 2, v, 1) == fmi3Error, "GetFloat64 nValues < nvr");
    check(fmi3SetFloat64(cs, kInputs.data(), kInputs.size(), fixture::kInputValues.data(), 0) == fmi3Error ||
              kInputs.empty(),
          "SetFloat64 nValues = 0");
    const fmi3Float64 one = 1.0;
    check(fmi3SetFloat64(cs, &fixture::kTime, 1, &one, 1) == fmi3Error, "SetFloat64 of the independent variable");
    fmi3Boolean e, t, r;
    fmi3Float64 last;
    check(fmi3DoStep(cs, 2e-3, 1e-3, fmi3True, nullptr, &t, &r, &last) == fmi3Error, "doStep null output");
    check(fmi3DoStep(cs, 2e-3, 1e-3, fmi3True, &e, &t, &r, nullptr) == fmi3Error, "doStep null lastSuccessfulTime");
    fmi3Boolean terminate = fmi3True;
    check(do_step(cs, 2e-3, 1e-3, &terminate, &last) == fmi3OK && !terminate && last == 2e-3 + 1e-3,
          "doStep: OK, no terminate, lastSuccessfulTime = t + h");
    check(fmi3GetFloat64(cs, &fixture::kTime, 1, v, 1) == fmi3OK && v[0] == last, "time after the step");
}

void own_checks() {
    // an instance in Instantiated: computed variables have no value yet
    fmi3Instance fresh = instantiate(harness::CoSimulation, "fresh");
    fmi3Float64 v[1];
    check(fmi3GetFloat64(fresh, &fixture::kOutput, 1, v, 1) == fmi3Error, "GetFloat64 of an output in Instantiated");
    check(fmi3EnterInitializationMode(fresh, fmi3False, 0.0, NAN, fmi3False, 0.0) == fmi3Error,
          "EnterInitializationMode at t = NaN");
    fmi3FreeInstance(fresh);
    // a discarded step: only fmi3Terminate, fmi3Reset or fmi3SetFMUState go on; SetFloat64 in Terminated
    if (fixture::kCanFailStep) {
        fmi3Instance d = make(harness::CoSimulation, harness::F);
        check(do_step(d, 0.1, 1e-3) == fmi3Error, "doStep after a discarded step");
        check(fmi3Terminate(d) == fmi3OK, "Terminate after a discarded step");
        check(fmi3SetFloat64(d, fixture::kInputs.data(), fixture::kInputs.size(), fixture::kInputValues.data(),
                             fixture::kInputs.size()) == fmi3OK,
              "SetFloat64 in Terminated");
        fmi3FreeInstance(d);
    }
    if (fixture::kModelExchange) {
        fmi3Instance me = make(harness::ModelExchange, harness::K);
        fmi3Boolean a;
        check(fmi3GetNumberOfContinuousStates(me, nullptr) == fmi3Error, "GetNumberOfContinuousStates null");
        check(fmi3CompletedIntegratorStep(me, fmi3True, nullptr, &a) == fmi3Error, "CompletedIntegratorStep null");
        fmi3FreeInstance(me);
        fmi3Instance ev = make(harness::ModelExchange, harness::E);
        fmi3Float64 next;
        check(fmi3UpdateDiscreteStates(ev, nullptr, &a, &a, &a, &a, &next) == fmi3Error, "UpdateDiscreteStates null");
        fmi3FreeInstance(ev);
    } else {
        check(fmi3InstantiateModelExchange("me", fixture::kGuid, "", 0, 0, nullptr, logger) == nullptr,
              "a Co-Simulation-only model refuses a Model Exchange instance");
    }
    const char* token = fixture::kGuid;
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
    check(std::strcmp(fmi3GetVersion(), "3.0") == 0, "fmi3GetVersion");
}

}  // namespace

int main() { return harness::run(kApi, own_rows(), step_mode_checks, own_checks); }
