// The model under the state-machine tests, defined (state_machine_fixture.hpp declares it): the
// variables they read and set, and how a step of it is made to fail. Compiled once per model:
// with QUADFMI_TEST_PLANT against quad_variables.hpp, with QUADFMI_TEST_RADIO against the radio's
// generated radio_variables.hpp, else against the controller's generated table
// QUADFMI_CONTROLLER_TABLE; this file is all that differs between the models.
#include "state_machine_fixture.hpp"

#include <cstring>
#include <vector>

#ifdef QUADFMI_TEST_PLANT
#include "quad_variables.hpp"
#elif defined(QUADFMI_TEST_RADIO)
#include "radio_variables.hpp"
#else
#include "controller_table.hpp"
#define QUADFMI_STRINGIFY2(x) #x
#define QUADFMI_STRINGIFY(x) QUADFMI_STRINGIFY2(x)
#include QUADFMI_STRINGIFY(QUADFMI_CONTROLLER_TABLE)
#endif

namespace fixture {
#ifdef QUADFMI_TEST_PLANT
using namespace quadplant;
const char* const kGuid = quadplant::kGuid;
const bool kModelExchange = true;
const Vrs kGetReals = {kVr_x, kVr_theta, kVr_ax, kVr_az, kVr_Ub, kVr_Omega1_sq,
                       kVr_m, kVr_max_substep, kVr_der_phi, kVr_der_r};
const Vrs kRealParameters = {kVr_m, kVr_Jxx, kVr_max_substep};  // fixed
const Vrs kTunableRealParameters = {};
const Vrs kBooleans = {kVr_rotor_mode};
const Vrs kBooleanParameters = {kVr_rotor_mode};
const Vrs kInputs = {kVr_Ub, kVr_Mz};
const std::vector<double> kInputValues = {9.81, 0.0};
const unsigned kOutput = kVr_x;
// before initialization: a pitch rate that reaches theta = pi/2 within the first step
const Vrs kFailingStepStart = {kVr_theta0, kVr_q0};
const std::vector<double> kFailingStepStartValues = {1.5, 2.0};
std::vector<double> failing_step_inputs() { return {}; }
const bool kCanFailStep = true;
#else
// a table whose value references are its indices: a controller's or the radio's
#ifdef QUADFMI_TEST_RADIO
using namespace radio;
const char* const kGuid = radio::kGuid;
#else
using namespace generated;
const char* const kGuid = generated::kGuid;
#endif
using quadfmi::Causality;
using quadfmi::VarType;
const bool kModelExchange = false;
static Vrs select(VarType type, bool any_causality, Causality causality = Causality::Input, bool tunable = false) {
    Vrs out;
    for (unsigned vr = 0; vr < static_cast<unsigned>(kNumVariables); ++vr)
        if (kVariables[vr].type == type && (any_causality || (kVariables[vr].causality == causality &&
                                                               kVariables[vr].tunable == tunable)))
            out.push_back(vr);
    return out;
}
const Vrs kGetReals = select(VarType::Real, true);
const Vrs kRealParameters = select(VarType::Real, false, Causality::Parameter);  // fixed
const Vrs kTunableRealParameters = select(VarType::Real, false, Causality::Parameter, true);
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
#ifdef QUADFMI_TEST_RADIO
const bool kCanFailStep = false;  // every finite input is a broadcast: no step of the radio fails
#else
const bool kCanFailStep = !kInputs.empty();
#endif
#endif
}  // namespace fixture
