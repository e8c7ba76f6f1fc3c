// The version-neutral FMI core (see fmi_core.hpp): written once for the FMI 2.0 and 3.0 layers.
// No global mutable state: an instance owns its Instance object, whose `state` block (header +
// the model's data) is also the FMU state. Portable C++17 (no POSIX calls): the same source
// builds the Linux and the Windows binaries.
#include "fmi_core.hpp"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

namespace quadfmi::core {

namespace {

const char* mode_name(const Layer& layer, std::uint32_t m) {
    for (std::uint32_t bit = 0; bit < kModeCount; ++bit)
        if (m == 1u << bit && layer.mode_names[bit]) return layer.mode_names[bit];
    return "?";
}

const char* var_type_name(const Instance& c, VarType t) {
    return c.layer->type_names[static_cast<int>(t)];
}

// ---- logging: errors and discards are always reported, other categories only with logging on

void vlog(const Instance& c, Status status, const char* function, const char* fmt, va_list ap) {
    if (!c.host_logger) return;
    if (status == Status::Ok && !c.logging_on) return;
    char msg[1024];
    int k0 = function ? std::snprintf(msg, sizeof msg, "%s: ", function) : 0;
    if (k0 < 0) k0 = 0;
    std::vsnprintf(msg + k0, sizeof msg - static_cast<std::size_t>(k0), fmt, ap);
    const char* category = status == Status::Error     ? "logStatusError"
                           : status == Status::Discard ? "logStatusDiscard"
                                                       : "logStatusWarning";
    c.layer->emit(c, status, category, msg);
}

// The sink of the quadfmi::Log handed to the model functions.
void model_log_sink(const void* instance, Status status, const char* function, const char* fmt,
                    va_list ap) {
    vlog(*static_cast<const Instance*>(instance), status, function, fmt, ap);
}

bool check_mode(const Instance& c, std::uint32_t allowed) {
    if (c.state->mode & allowed) return true;
    char list[256] = "";
    for (std::uint32_t bit = 0; bit < kModeCount; ++bit)
        if (allowed & (1u << bit)) {
            if (list[0]) std::strncat(list, ", ", sizeof list - std::strlen(list) - 1);
            std::strncat(list, mode_name(*c.layer, 1u << bit), sizeof list - std::strlen(list) - 1);
        }
    log(c, Status::Error, "call out of order: not allowed in state %s (allowed in: %s)",
        mode_name(*c.layer, c.state->mode), list[0] ? list : "none: the call is never valid here");
    return false;
}

// The variable behind vr when it exists and has the requested type; else logged, false.
bool lookup(Instance& c, unsigned vr, VarType type, VariableInfo* info) {
    if (!model_variable(vr, info)) {
        log(c, Status::Error, "unknown value reference %u for a %s variable", vr, var_type_name(c, type));
        return false;
    }
    if (info->type != type) {
        log(c, Status::Error, "\"%s\" (vr %u) is a %s variable, not a %s one", info->name, vr,
            var_type_name(c, info->type), var_type_name(c, type));
        return false;
    }
    return true;
}

}  // namespace

void log(const Instance& c, Status status, const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, c.function, fmt, ap);
    va_end(ap);
}

Log model_log(const Instance& c) { return Log(&c, c.function, model_log_sink, c.name); }

// ---- instances ----------------------------------------------------------------------------------

Instance* instantiate(const Layer& layer, const char* fn, const char* name, Interface type,
                      const char* token, bool logging_on, void* environment, HostLogger logger) {
    Instance host{};  // the host's logger before there is an instance
    std::strncpy(host.name, name ? name : "?", sizeof host.name - 1);
    host.layer = &layer;
    host.host_environment = environment;
    host.host_logger = logger;
    host.function = fn;
    auto fail = [&](const char* why) -> Instance* {
        log(host, Status::Error, "%s", why);
        return nullptr;
    };
    if (!name || !name[0]) return fail("missing instance name");
    if (type == Interface::ModelExchange && !kModel.model_exchange)
        return fail("this FMU has no Model Exchange interface (Co-Simulation only)");
    if (!token || std::strcmp(token, kModel.guid) != 0) {
        log(host, Status::Error, "%s does not match this binary's modelDescription.xml", layer.token_name);
        return nullptr;
    }
    Instance* c = new (std::nothrow) Instance(host);
    if (!c) return fail("out of memory");
    c->state = new_state();
    if (!c->state) {
        delete c;
        return fail("out of memory");
    }
    c->type = type;
    c->logging_on = logging_on;
    set_defaults(*c);
    return c;
}

void free_instance(void* instance) {
    Instance* c = static_cast<Instance*>(instance);
    if (!c) return;
    std::free(c->state);
    delete c;
}

Instance* enter(void* instance, const Entry& entry, std::initializer_list<const void*> outputs) {
    Instance* c = static_cast<Instance*>(instance);
    if (!c) return nullptr;
    c->function = entry.fn;
    if (entry.only != Interface::Either && c->type != entry.only) {
        log(*c, Status::Error, "a %s function, but this instance is %s",
            interface_name(static_cast<std::uint32_t>(entry.only)), interface_name(static_cast<std::uint32_t>(c->type)));
        return nullptr;
    }
    if (!check_mode(*c, entry.allowed)) return nullptr;
    for (const void* p : outputs)
        if (!p) {
            log(*c, Status::Error, "null output argument");
            return nullptr;
        }
    return c;
}

// ---- the common calls -----------------------------------------------------------------------

Status set_debug_logging(Instance& c, bool logging_on, std::size_t n, const char* const categories[]) {
    if (n > 0 && !categories) {
        log(c, Status::Error, "null categories array");
        return Status::Error;
    }
    for (std::size_t i = 0; i < n; ++i) {
        const char* cat = categories[i];
        if (!cat || (std::strcmp(cat, "logStatusError") && std::strcmp(cat, "logStatusDiscard") &&
                     std::strcmp(cat, "logStatusWarning"))) {
            log(c, Status::Error, "unknown log category \"%s\"", cat ? cat : "(null)");
            return Status::Error;
        }
    }
    c.logging_on = logging_on;
    return Status::Ok;
}

Status set_start_time(Instance& c, double start_time) {
    if (!std::isfinite(start_time)) {
        log(c, Status::Error, "non-finite start time");
        return Status::Error;
    }
    c.state->time = start_time;
    c.state->last_successful_time = start_time;
    return Status::Ok;
}

Status enter_initialization(Instance& c) { return set_mode(c, kInitializationMode); }

Status exit_initialization(Instance& c) {
    const Status st = model_initialize(c.data(), c.state->time, model_log(c));
    if (st != Status::Ok) return Status::Error;  // stays in InitializationMode: parameters can be corrected
    return set_mode(c, c.type == Interface::CoSimulation ? kStepMode : kEventMode);
}

Status terminate(Instance& c) { return set_mode(c, kTerminated); }

Status reset(Instance& c) {
    set_defaults(c);
    return Status::Ok;
}

Status not_provided(Instance& c, const char* why) {
    log(c, Status::Error, "not provided (%s)", why);
    return Status::Error;
}

// ---- values ---------------------------------------------------------------------------------

bool check_arrays(Instance& c, const void* vr, std::size_t n, const void* values, std::size_t n_values) {
    if (n > 0 && (vr == nullptr || values == nullptr)) {
        log(c, Status::Error, "null value-reference or value array for %zu variables", n);
        return false;
    }
    if (n_values != n) {
        log(c, Status::Error, "%zu values for %zu value references (every variable of %s is a scalar)",
            n_values, n, kModel.identifier);
        return false;
    }
    return true;
}

// Before initialization starts only parameters and inputs have values (their start values);
// the others are computed from them.
bool check_gettable(Instance& c, unsigned vr, VarType type) {
    VariableInfo info;
    if (!lookup(c, vr, type, &info)) return false;
    if (c.state->mode == kInstantiated && info.causality != Causality::Parameter &&
        info.causality != Causality::Input) {
        log(c, Status::Error,
            "\"%s\" (vr %u) is computed: before %s only parameters and inputs can be read", info.name,
            vr, c.layer->enter_initialization);
        return false;
    }
    return true;
}

bool check_settable(Instance& c, unsigned vr, VarType type, double value) {
    if (c.layer->has_time_variable && vr == kTimeValueReference) {
        log(c, Status::Error, "\"time\" (vr %u) is the independent variable and cannot be set", vr);
        return false;
    }
    VariableInfo info;
    if (!lookup(c, vr, type, &info)) return false;
    if (!std::isfinite(value)) {
        log(c, Status::Error, "non-finite value %g for \"%s\" (vr %u) rejected", value, info.name, vr);
        return false;
    }
    if (info.causality == Causality::Output || info.causality == Causality::Local) {
        log(c, Status::Error, "\"%s\" (vr %u) is not an input or a parameter and cannot be set",
            info.name, vr);
        return false;
    }
    if (info.causality == Causality::Parameter && !(c.state->mode & kBeforeInitialized)) {
        if (!info.tunable) {
            log(c, Status::Error, "parameter \"%s\" (vr %u) is fixed: it can only be set before %s",
                info.name, vr, c.layer->exit_initialization);
            return false;
        }
        if (!(c.state->mode & (kStepMode | kEventMode))) {
            log(c, Status::Error, "tunable parameter \"%s\" (vr %u) can be set before %s, then in %s only",
                info.name, vr, c.layer->exit_initialization, mode_name(*c.layer, kStepMode));
            return false;
        }
    }
    return true;
}

Status set_checked(Instance& c, unsigned vr, double value) {
    VariableInfo info;
    model_variable(vr, &info);
    if (info.causality != Causality::Parameter || (c.state->mode & kBeforeInitialized)) {
        model_set(c.data(), vr, value);
        return Status::Ok;
    }
    return kModel.tune(c.data(), vr, value, model_log(c));
}

// Held Reals are copied from the model's storage (model_get_held_reals) once they are all
// gettable, i.e. after EnterInitializationMode; from the first that is not (computed, the time,
// unknown, of another type) the rest of the call is checked and asked of the model.
Status get_real(Instance& c, const unsigned vr[], std::size_t n, double values[], std::size_t n_values) {
    if (!check_arrays(c, vr, n, values, n_values)) return Status::Error;
    const std::size_t held = c.state->mode != kInstantiated ? model_get_held_reals(c.data(), vr, n, values) : 0;
    vr += held;
    values += held;
    n -= held;
    if (n == 0) return Status::Ok;
    bool has_time = false;
    for (std::size_t i = 0; i < n; ++i) {
        if (c.layer->has_time_variable && vr[i] == kTimeValueReference) {
            has_time = true;
            continue;
        }
        if (!check_gettable(c, vr[i], VarType::Real)) return Status::Error;
    }
    const Log log = model_log(c);
    if (!has_time) return model_get_real(c.data(), vr, n, values, log);
    for (std::size_t i = 0; i < n; ++i) {  // the independent variable among the model's
        if (vr[i] == kTimeValueReference) {
            values[i] = c.state->time;
            continue;
        }
        const Status st = model_get_real(c.data(), &vr[i], 1, &values[i], log);
        if (st != Status::Ok) return st;
    }
    return Status::Ok;
}

Status no_variables(Instance& c, const char* type, const unsigned vr[], std::size_t n,
                    const void* values, std::size_t n_values) {
    if (!check_arrays(c, vr, n, values, n_values)) return Status::Error;
    if (n > 0) {
        log(c, Status::Error, "unknown value reference %u (%s has no %s variables)", vr[0],
            kModel.identifier, type);
        return Status::Error;
    }
    return Status::Ok;
}

// ---- Model Exchange -----------------------------------------------------------------------------

namespace {

// An array of exactly n_states entries.
bool check_states_array(const Instance& c, const void* x, std::size_t n, const char* what) {
    const std::size_t expected = kModel.model_exchange->n_states;
    if (x && n == expected) return true;
    log(c, Status::Error, "expected an array of %zu %s, got %zu%s", expected, what, n, x ? "" : " (null)");
    return false;
}

}  // namespace

Status set_mode(Instance& c, Mode mode) {
    c.state->mode = mode;
    return Status::Ok;
}

Status set_time(Instance& c, double time) {
    if (!std::isfinite(time)) {
        log(c, Status::Error, "non-finite time");
        return Status::Error;
    }
    c.state->time = time;
    return Status::Ok;
}

Status set_continuous_states(Instance& c, const double x[], std::size_t n) {
    if (!check_states_array(c, x, n, "states")) return Status::Error;
    for (std::size_t i = 0; i < n; ++i)
        if (!std::isfinite(x[i])) {
            VariableInfo info;
            model_variable(kModel.model_exchange->state_vr[i], &info);
            log(c, Status::Error, "non-finite value for state \"%s\" rejected", info.name);
            return Status::Error;
        }
    kModel.model_exchange->set_states(c.data(), x);
    return Status::Ok;
}

Status get_continuous_states(Instance& c, double x[], std::size_t n) {
    if (!check_states_array(c, x, n, "states")) return Status::Error;
    kModel.model_exchange->get_states(c.data(), x);
    return Status::Ok;
}

Status get_derivatives(Instance& c, double dx[], std::size_t n) {
    if (!check_states_array(c, dx, n, "derivatives")) return Status::Error;
    return kModel.model_exchange->get_derivatives(c.data(), dx, model_log(c));
}

Status get_nominals(Instance& c, double nominals[], std::size_t n) {
    if (!check_states_array(c, nominals, n, "nominals")) return Status::Error;
    for (std::size_t i = 0; i < n; ++i) nominals[i] = 1.0;
    return Status::Ok;
}

Status get_event_indicators(Instance& c, std::size_t n) {
    if (n == 0) return Status::Ok;
    log(c, Status::Error, "%s has 0 event indicators, %zu requested", kModel.identifier, n);
    return Status::Error;
}

Status completed_integrator_step(Instance& c, bool* terminate) {
    *terminate = kModel.model_exchange->completed_integrator_step(c.data(), model_log(c)) != Status::Ok;
    return *terminate ? Status::Error : Status::Ok;
}

// ---- Co-Simulation --------------------------------------------------------------------------

Status do_step(Instance& c, double t, double h) {
    Header& s = *c.state;
    if (s.terminate_requested) {
        log(c, Status::Error,
            "the previous step was discarded with terminateSimulation = true at t = %.17g: only "
            "Terminate, Reset or setting an FMU state continue", s.time);
        return Status::Error;
    }
    if (!std::isfinite(h) || !(h > 0.0)) {
        log(c, Status::Error, "communication step size h = %g must be positive and finite", h);
        return Status::Error;
    }
    if (!std::isfinite(t) || std::fabs(t - s.time) > 1e-9 * (1.0 + std::fabs(s.time))) {
        log(c, Status::Error, "communication point t = %.17g does not match the FMU's time %.17g", t, s.time);
        return Status::Error;
    }
    double reached = t;
    const Status st = model_step(c.data(), t, h, &reached, model_log(c));
    if (st == Status::Error) return Status::Error;  // refused: nothing changed
    if (st == Status::Discard) {  // the model got to `reached` and cannot go on
        s.time = reached;
        s.last_successful_time = reached;
        s.terminate_requested = 1;
        s.mode = c.layer->discarded_step_mode;
        return Status::Discard;
    }
    s.time = t + h;
    s.last_successful_time = s.time;
    return Status::Ok;
}

}  // namespace quadfmi::core
