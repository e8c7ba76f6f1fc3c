// A controller as a model of the shared FMI 2.0 layer (fmi_model.hpp), compiled once per
// controller against its generated table and law (controller_table.hpp describes both):
//
//   QUADFMI_CONTROLLER_TABLE  the generated <Model>_table.hpp  (namespace generated)
//   QUADFMI_CONTROLLER_LAW    the generated <Model>_law.h      (CasADi: law_step, law_check)
//
// Sampled data: fmi2ExitInitializationMode runs law_check on the parameters (every violated
// rule is logged, and the instance stays in Initialization Mode) and then law_step at the
// start time; fmi2DoStep(t, h) computes the outputs from the inputs held at t (law_step at t)
// and holds them over [t, t + h). A law that returns NaN (it failed: 0/0, inf - inf, a function
// outside its domain) discards the step and keeps the last good outputs. An infinite output is
// a value, not a failure (the supervisor's distance is +inf when no neighbour slot is enabled);
// the FMI layer refuses it as an input to any FMU, so it cannot enter another model silently.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <type_traits>

#include "controller_table.hpp"
#include "fmi_model.hpp"

#define QUADFMI_STRINGIFY2(x) #x
#define QUADFMI_STRINGIFY(x) QUADFMI_STRINGIFY2(x)
#include QUADFMI_STRINGIFY(QUADFMI_CONTROLLER_TABLE)
extern "C" {
#include QUADFMI_STRINGIFY(QUADFMI_CONTROLLER_LAW)
}

namespace {

using generated::kNumInputs;
using generated::kNumOutputs;
using generated::kNumParameters;
using generated::kNumRules;
using generated::kNumVariables;
using generated::kVariables;
using quadfmi::Causality;
using quadfmi::ControllerVariable;
using quadfmi::Log;
using quadfmi::Status;
using quadfmi::VarType;

// value references are the table's indices (pythonfmu numbers variables in declaration order)
constexpr bool dense_value_references() {
    for (int i = 0; i < kNumVariables; ++i)
        if (kVariables[i].vr != static_cast<unsigned>(i)) return false;
    return true;
}
static_assert(dense_value_references(), "kVariables must list value references 0, 1, 2, ... in order");

// A zero-length array is not C++: a controller without inputs keeps one unused slot.
constexpr int at_least_one(int n) { return n > 0 ? n : 1; }

struct ControllerData {
    double u[at_least_one(kNumInputs)];  // inputs, held from their last fmi2SetXXX
    double p[at_least_one(kNumParameters)];
    double y[kNumOutputs];               // the outputs computed at the last sample
};
static_assert(std::is_trivially_copyable<ControllerData>::value, "ControllerData must be trivially copyable");

// Per value reference: the slot of a Real input in u (else -1) and the place of a Real variable
// in ControllerData read as one array of doubles (else -1), for the core's fast paths.
struct Layout {
    int input[kNumVariables];
    int held[kNumVariables];
};
constexpr Layout layout() {
    Layout out{};
    for (int i = 0; i < kNumVariables; ++i) {
        const ControllerVariable& v = kVariables[i];
        const bool real = v.type == VarType::Real;
        out.input[i] = real && v.causality == Causality::Input ? v.slot : -1;
        const int base = v.causality == Causality::Input ? 0
                         : v.causality == Causality::Parameter ? at_least_one(kNumInputs)
                                                               : at_least_one(kNumInputs) + at_least_one(kNumParameters);
        out.held[i] = real ? base + v.slot : -1;
    }
    return out;
}
constexpr Layout kLayout = layout();
static_assert(offsetof(ControllerData, p) == at_least_one(kNumInputs) * sizeof(double) &&
              offsetof(ControllerData, y) == (at_least_one(kNumInputs) + at_least_one(kNumParameters)) * sizeof(double),
              "ControllerData is u, p, y without padding");

ControllerData& D(void* data) { return *static_cast<ControllerData*>(data); }
const ControllerData& D(const void* data) { return *static_cast<const ControllerData*>(data); }

const ControllerVariable& var(unsigned vr) { return kVariables[vr]; }

double& slot(ControllerData& d, const ControllerVariable& v) {
    return v.causality == Causality::Input ? d.u[v.slot]
           : v.causality == Causality::Parameter ? d.p[v.slot]
                                                 : d.y[v.slot];
}
double slot(const ControllerData& d, const ControllerVariable& v) {
    return slot(const_cast<ControllerData&>(d), v);
}

// Call a generated CasADi function with its work arrays on the stack, sized by the generated
// header's <fn>_SZ_ARG/_RES/_IW/_W (no shared buffers: instances may step in parallel threads).
// 0 on success, as CasADi returns.
using CasadiFn = int (*)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
template <int kArg, int kRes, int kIw, int kW, std::size_t N>
int call_law(CasadiFn fn, const casadi_real* const (&inputs)[N], casadi_real* output) {
    static_assert(kArg >= static_cast<int>(N) && kRes >= 1, "the generated function's signature");
    const casadi_real* arg[kArg] = {};
    casadi_real* res[kRes] = {};
    casadi_int iw[kIw + 1];
    casadi_real w[kW + 1];
    for (std::size_t k = 0; k < N; ++k) arg[k] = inputs[k];
    res[0] = output;
    return fn(arg, res, iw, w, 0);
}

// law_step at t: the outputs into y[]; false when CasADi reports a failure.
bool evaluate_law(const ControllerData& d, double t, double y[]) {
    const casadi_real time[1] = {t};
    const casadi_real* const inputs[3] = {time, d.u, d.p};
    return call_law<law_step_SZ_ARG, law_step_SZ_RES, law_step_SZ_IW, law_step_SZ_W>(law_step, inputs, y) == 0;
}

// law_check on the parameters: every violated rule logged; true when none is.
bool check_rules(const ControllerData& d, const Log& log) {
    double flags[at_least_one(kNumRules)] = {0.0};
    const casadi_real* const inputs[1] = {d.p};
    if (call_law<law_check_SZ_ARG, law_check_SZ_RES, law_check_SZ_IW, law_check_SZ_W>(law_check, inputs, flags) != 0) {
        log.error("%s: invalid parameter: law_check failed to evaluate", log.instance_name());
        return false;
    }
    bool ok = true;
    for (int k = 0; k < kNumRules; ++k) {
        if (flags[k] == 0.0) continue;
        ok = false;
        const quadfmi::ParameterRule& rule = generated::kRules[k];
        static_assert(quadfmi::kMaxRuleArgs == 9, "snprintf below passes nine arguments");
        double a[quadfmi::kMaxRuleArgs] = {0.0};
        for (int j = 0; j < rule.nargs && j < quadfmi::kMaxRuleArgs; ++j) a[j] = d.p[rule.args[j]];
        char message[512];
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
        std::snprintf(message, sizeof message, rule.format, a[0], a[1], a[2], a[3], a[4], a[5],
                      a[6], a[7], a[8]);
#pragma GCC diagnostic pop
        log.error("%s: invalid parameter: %s", log.instance_name(), message);
    }
    return ok;
}

// The names of the NaN entries of y, for the message.
void name_nan(const double y[], char* out, std::size_t size) {
    out[0] = '\0';
    for (int i = 0; i < kNumVariables; ++i) {
        const ControllerVariable& v = kVariables[i];
        if (v.causality != Causality::Output || !std::isnan(y[v.slot])) continue;
        const std::size_t used = std::strlen(out);
        std::snprintf(out + used, size - used, "%s%s", used ? ", " : "", v.name);
    }
}

bool all_finite(const double* v, int n) {
    for (int i = 0; i < n; ++i)
        if (!std::isfinite(v[i])) return false;
    return true;
}

bool any_nan(const double* v, int n) {
    for (int i = 0; i < n; ++i)
        if (std::isnan(v[i])) return true;
    return false;
}

}  // namespace

namespace quadfmi {

// A tunable parameter between two steps: the new value must pass the rules with the other
// parameters as they are, else the parameter keeps its value (law_step reads p at every step,
// variant codes included, so the next step uses it).
Status tune(void* data, unsigned vr, double value, const Log& log) {
    ControllerData& d = D(data);
    double& parameter = slot(d, var(vr));
    const double before = parameter;
    parameter = value;
    if (check_rules(d, log)) return Status::Ok;
    parameter = before;
    log.error("%s: \"%s\" = %.17g refused: it keeps %.17g", log.instance_name(), var(vr).name, value, before);
    return Status::Error;
}

const ModelInfo kModel = {generated::kModelIdentifier, generated::kGuid, sizeof(ControllerData), 1,
                          nullptr, tune};

bool model_variable(unsigned vr, VariableInfo* info) {
    if (vr >= static_cast<unsigned>(kNumVariables)) return false;
    *info = {var(vr).name, var(vr).type, var(vr).causality, var(vr).tunable};
    return true;
}

void model_reset(void* data) {
    ControllerData& d = D(data);
    std::memset(&d, 0, sizeof d);
    for (int i = 0; i < kNumVariables; ++i)
        if (kVariables[i].causality != Causality::Output) slot(d, kVariables[i]) = kVariables[i].start;
}

Status model_get_real(void* data, const unsigned vr[], std::size_t n, double value[], const Log&) {
    const ControllerData& d = D(data);
    for (std::size_t i = 0; i < n; ++i) value[i] = slot(d, var(vr[i]));
    return Status::Ok;
}

std::size_t model_set_real_inputs(void* data, const unsigned vr[], std::size_t n, const double values[]) {
    double* u = D(data).u;
    std::size_t i = 0;
    for (; i < n && vr[i] < static_cast<unsigned>(kNumVariables) && std::isfinite(values[i]); ++i) {
        const int k = kLayout.input[vr[i]];
        if (k < 0) break;
        u[k] = values[i];
    }
    return i;
}

std::size_t model_get_held_reals(const void* data, const unsigned vr[], std::size_t n, double values[]) {
    const double* all = static_cast<const double*>(data);  // u, p, y: one array (kLayout.held)
    std::size_t i = 0;
    for (; i < n && vr[i] < static_cast<unsigned>(kNumVariables); ++i) {
        const int k = kLayout.held[vr[i]];
        if (k < 0) break;
        values[i] = all[k];
    }
    return i;
}

double model_get_discrete(const void* data, unsigned vr) { return slot(D(data), var(vr)); }

void model_set(void* data, unsigned vr, double value) { slot(D(data), var(vr)) = value; }

Status model_initialize(void* data, double start_time, const Log& log) {
    ControllerData& d = D(data);
    if (!check_rules(d, log)) return Status::Error;
    double y[kNumOutputs];
    if (!evaluate_law(d, start_time, y) || any_nan(y, kNumOutputs)) {
        char names[512];
        name_nan(y, names, sizeof names);
        log.error("%s: the law fails (NaN) at the start time t = %.17g for the outputs %s",
                  log.instance_name(), start_time, names);
        return Status::Error;
    }
    std::memcpy(d.y, y, sizeof y);
    return Status::Ok;
}

Status model_step(void* data, double t, double, double* reached, const Log& log) {
    ControllerData& d = D(data);
    double y[kNumOutputs];
    if (!evaluate_law(d, t, y) || any_nan(y, kNumOutputs)) {
        char names[512];
        name_nan(y, names, sizeof names);
        log.discard("%s: the law fails (NaN) at t = %.17g for the outputs %s; step discarded, the "
                    "outputs keep their last values", log.instance_name(), t, names);
        *reached = t;
        return Status::Discard;
    }
    std::memcpy(d.y, y, sizeof y);
    return Status::Ok;
}

Status model_check_state(const void* data, bool initialized, const Log& log) {
    const ControllerData& d = D(data);
    if (!all_finite(d.u, kNumInputs) || !all_finite(d.p, kNumParameters) || any_nan(d.y, kNumOutputs)) {
        log.error("crafted FMU state: an input or parameter value is not finite, or an output is NaN");
        return Status::Error;
    }
    for (int i = 0; i < kNumVariables; ++i) {
        const ControllerVariable& v = kVariables[i];
        const double x = slot(d, v);
        if ((v.type == VarType::Boolean && x != 0.0 && x != 1.0) ||
            (v.type == VarType::Integer && (x != std::floor(x) || std::fabs(x) > 2147483647.0))) {
            log.error("crafted FMU state: \"%s\" = %g is not a valid %s", v.name, x,
                      v.type == VarType::Boolean ? "Boolean" : "Integer");
            return Status::Error;
        }
    }
    if (initialized && !check_rules(d, log)) {
        log.error("crafted FMU state: its parameters do not pass the rules of fmi2ExitInitializationMode");
        return Status::Error;
    }
    return Status::Ok;
}

}  // namespace quadfmi
