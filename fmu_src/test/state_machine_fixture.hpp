// The model under the state-machine tests (state_machine_harness.hpp): the variables they read
// and set, and how a step of it is made to fail, declared. Each model defines them in
// state_machine_fixture.cpp, compiled once per model, while the harness of each FMI version is
// compiled once for all models and linked with each model's fixture.
#pragma once

#include <vector>

#include "fmi_model.hpp"

namespace fixture {
using Vrs = std::vector<unsigned>;
extern const char* const kGuid;
// the model has a Model Exchange interface (the plant)
extern const bool kModelExchange;
// Real variables read after initialization (never NaN)
extern const Vrs kGetReals;
// fixed and tunable Real parameters, Booleans and Boolean parameters
extern const Vrs kRealParameters;
extern const Vrs kTunableRealParameters;
extern const Vrs kBooleans;
extern const Vrs kBooleanParameters;
// continuous inputs and the values the harness sets them to
extern const Vrs kInputs;
extern const std::vector<double> kInputValues;
// an output
extern const unsigned kOutput;
// start values that make the first step fail (before initialization), or inputs that do after it
extern const Vrs kFailingStepStart;
extern const std::vector<double> kFailingStepStartValues;
std::vector<double> failing_step_inputs();
// some input makes a step fail
extern const bool kCanFailStep;
constexpr unsigned kTime = quadfmi::kTimeValueReference;
}  // namespace fixture
