// FMI 2.0 state-machine test of one FMU binary (see state_machine_harness.hpp): the harness's
// rows and checks through FMI 2.0, and what only FMI 2.0 has: fmi2SetupExperiment, its
// Co-Simulation status getters, input and output derivatives, fmi2CancelStep, its Instantiate
// arguments (GUID, callbacks, resource location) and the FMI 2.0 state tables' letters
// (C StepComplete, F StepFailed). Prints "N passed, M failed" and exits non-zero on any failure.
#include <type_traits>
#include <vector>

#include "fmi2Functions.h"
#include "state_machine_harness.hpp"

namespace {

using harness::check;
using harness::State;
using harness::Type;

void logger(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String message, ...) {
    harness::count_log(message);
}
fmi2CallbackFunctions g_cb = {logger, std::calloc, std::free, nullptr, nullptr};

fmi2Type fmi2_type(Type type) { return type == harness::ModelExchange ? fmi2ModelExchange : fmi2CoSimulation; }

void* instantiate(Type type, const char* name) {
    return fmi2Instantiate(name, fmi2_type(type), fixture::kGuid, "", &g_cb, fmi2False, fmi2False);
}

void* make(Type type, State target) {
    fmi2Component c = instantiate(type, "sm");
    if (!c || target == harness::I) return c;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (target == harness::F)
        fmi2SetReal(c, fixture::kFailingStepStart.data(), fixture::kFailingStepStart.size(),
                    fixture::kFailingStepStartValues.data());
    fmi2EnterInitializationMode(c);
    if (target == harness::N) return c;
    fmi2ExitInitializationMode(c);
    if (target == harness::F) {  // a step the model cannot complete is discarded: StepFailed
        const std::vector<double> v = fixture::failing_step_inputs();
        fmi2SetReal(c, fixture::kInputs.data(), v.size(), v.data());
        check(fmi2DoStep(c, 0.0, 0.1, fmi2True) == fmi2Discard, "reaching StepFailed: doStep returns Discard");
    } else if (target == harness::K) {
        fmi2EventInfo info;
        fmi2NewDiscreteStates(c, &info);
        fmi2EnterContinuousTimeMode(c);
    } else if (target == harness::T) {
        fmi2Terminate(c);
    }
    return c;
}

template <typename Value, typename Call>
fmi2Status with_fmi2_booleans(Value* v, std::size_t n, Call call) {
    std::vector<fmi2Boolean> b(n, fmi2False);
    if constexpr (std::is_const_v<Value>)  // a set: the values in
        for (std::size_t i = 0; v && i < n; ++i) b[i] = v[i] ? fmi2True : fmi2False;
    const fmi2Status s = call(v ? b.data() : nullptr);
    if constexpr (!std::is_const_v<Value>)  // a get: the values out
        for (std::size_t i = 0; v && i < n; ++i) v[i] = b[i] != fmi2False;
    return s;
}

const char* const kStatusNames[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

using Api = harness::Api<fmi2Status, fmi2Byte>;
const Api kApi = {
    2, "XINCFTEK", fmi2OK, fmi2Discard, fmi2Error, fmi2Fatal, kStatusNames, 6, instantiate, make,
    fmi2FreeInstance,
    [](void* c, std::size_t n, const char* const cats[]) { return fmi2SetDebugLogging(c, fmi2True, n, cats); },
    fmi2EnterInitializationMode, fmi2ExitInitializationMode, fmi2Terminate, fmi2Reset,
    fmi2GetReal, fmi2SetReal, fmi2GetInteger, fmi2SetInteger,
    [](void* c, const unsigned vr[], std::size_t n, bool v[]) {
        return with_fmi2_booleans(v, n, [&](fmi2Boolean* b) { return fmi2GetBoolean(c, vr, n, b); });
    },
    [](void* c, const unsigned vr[], std::size_t n, const bool v[]) {
        return with_fmi2_booleans(v, n, [&](fmi2Boolean* b) { return fmi2SetBoolean(c, vr, n, b); });
    },
    fmi2GetString, fmi2SetString, fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate,
    fmi2SerializedFMUstateSize, fmi2SerializeFMUstate, fmi2DeSerializeFMUstate,
    [](void* c, unsigned unknown, unsigned known) {
        const fmi2Real dv[1] = {1.0};
        fmi2Real out[1];
        return fmi2GetDirectionalDerivative(c, &unknown, 1, &known, 1, dv, out);
    },
    fmi2EnterEventMode,
    [](void* c) {
        fmi2EventInfo info;
        return fmi2NewDiscreteStates(c, &info);
    },
    fmi2EnterContinuousTimeMode,
    [](void* c) {
        fmi2Boolean a, b;
        return fmi2CompletedIntegratorStep(c, fmi2True, &a, &b);
    },
    fmi2SetTime, fmi2SetContinuousStates, fmi2GetContinuousStates, fmi2GetDerivatives,
    fmi2GetNominalsOfContinuousStates, fmi2GetEventIndicators,
    [](void* c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); },
};

// What only FMI 2.0 has, in its state tables.
std::vector<harness::Fn<Api>> own_rows() {
    return {
        {"fmi2SetupExperiment", 0, "I", "I", fmi2OK,
         [](fmi2Component c, Type) { return fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2True, 10.0); }},
        {"fmi2GetBoolean", 0, "NEKT", "NCFT", fmi2OK,
         [](fmi2Component c, Type) {
             std::vector<fmi2Boolean> v(fixture::kBooleans.size());
             return fmi2GetBoolean(c, fixture::kBooleans.data(), v.size(), v.data());
         }},
        // input interpolation and output derivatives are not offered
        {"fmi2SetRealInputDerivatives", 2, "", "INC", fmi2Error,
         [](fmi2Component c, Type) {
             const fmi2Integer order[1] = {1};
             const fmi2Real v[1] = {0.0};
             return fmi2SetRealInputDerivatives(c, &fixture::kOutput, 1, order, v);
         }},
        {"fmi2GetRealOutputDerivatives", 2, "", "CFT", fmi2Error,
         [](fmi2Component c, Type) {
             const fmi2Integer order[1] = {1};
             fmi2Real v[1];
             return fmi2GetRealOutputDerivatives(c, fixture::kGetReals.data(), 1, order, v);
         }},
        {"fmi2CancelStep", 2, "", "", fmi2Error, [](fmi2Component c, Type) { return fmi2CancelStep(c); }},
        {"fmi2GetStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, Type) {
             fmi2Status v;
             return fmi2GetStatus(c, fmi2DoStepStatus, &v);
         }},
        {"fmi2GetRealStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, Type) {
             fmi2Real v;
             return fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &v);
         }},
        {"fmi2GetIntegerStatus", 2, "", "CFT", fmi2Discard,  // no Integer status kind exists
         [](fmi2Component c, Type) {
             fmi2Integer v;
             return fmi2GetIntegerStatus(c, fmi2LastSuccessfulTime, &v);
         }},
        {"fmi2GetBooleanStatus", 2, "", "CFT", fmi2OK,
         [](fmi2Component c, Type) {
             fmi2Boolean v;
             return fmi2GetBooleanStatus(c, fmi2Terminated, &v);
         }},
        {"fmi2GetStringStatus", 2, "", "CFT", fmi2Discard,  // no asynchronous step: nothing pending
         [](fmi2Component c, Type) {
             fmi2String v;
             return fmi2GetStringStatus(c, fmi2PendingStatus, &v);
         }},
    };
}

// In StepComplete after two steps: the status getters' null pointers and values.
void step_complete_checks(fmi2Component cs) {
    check(fmi2GetStatus(cs, fmi2DoStepStatus, nullptr) == fmi2Error, "GetStatus null");
    check(fmi2GetRealStatus(cs, fmi2LastSuccessfulTime, nullptr) == fmi2Error, "GetRealStatus null");
    fmi2Real last = -1.0;
    check(fmi2GetRealStatus(cs, fmi2LastSuccessfulTime, &last) == fmi2OK && last == 2e-3,
          "lastSuccessfulTime after two steps");
    fmi2Boolean terminated = fmi2True;
    check(fmi2GetBooleanStatus(cs, fmi2Terminated, &terminated) == fmi2OK && !terminated, "not terminated");
    // after fmi2Terminate no more sets (FMI 2.0: Terminated allows no fmi2SetReal)
    fmi2Component t = make(harness::CoSimulation, harness::T);
    check(fmi2SetReal(t, fixture::kInputs.data(), fixture::kInputs.size(), fixture::kInputValues.data()) == fmi2Error,
          "SetReal after Terminate");
    fmi2FreeInstance(t);
}

void own_checks() {
    if (fixture::kModelExchange) {
        fmi2Component me = make(harness::ModelExchange, harness::K);
        fmi2Boolean a;
        check(fmi2CompletedIntegratorStep(me, fmi2True, nullptr, &a) == fmi2Error, "CompletedIntegratorStep null");
        fmi2FreeInstance(me);
        fmi2Component ev = make(harness::ModelExchange, harness::E);
        check(fmi2NewDiscreteStates(ev, nullptr) == fmi2Error, "NewDiscreteStates null event info");
        fmi2FreeInstance(ev);
    } else {
        check(fmi2Instantiate("me", fmi2ModelExchange, fixture::kGuid, "", &g_cb, 0, 0) == nullptr,
              "a Co-Simulation-only model refuses a Model Exchange instance");
    }
    const char* guid = fixture::kGuid;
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
}

}  // namespace

int main() { return harness::run(kApi, own_rows(), step_complete_checks, own_checks); }
