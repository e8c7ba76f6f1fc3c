// The version-neutral FMI core under the FMI 2.0 and 3.0 layers (fmi2_layer.cpp, fmi3_layer.cpp),
// in the pattern of the modelica Reference-FMUs' src/cosimulation.c: the instance and its FMU
// state block, logging, the state-machine check, value-reference lookups and settable checks,
// FMU state get/set/serialize, the Model Exchange arrays and the DoStep time check are written
// here once, over one neutral mode enum. A layer holds only its standard's signatures, its
// argument guards and its mapping: which modes allow each call (the masks), what its modes and
// types are called, and how a core Status becomes an fmi2Status / fmi3Status.
//
// Every core operation starts with enter(): a null instance, an instance of the other interface
// type or a call in a mode the layer's mask does not allow is refused (Status::Error, logged)
// before anything else is read. The instance records the FMI function being called, which
// prefixes every message logged during the call ("fmi2DoStep: ...").
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <type_traits>

#include "fmi_model.hpp"

namespace quadfmi::core {

// The states of both standards, one bit each. A layer names the modes its standard has
// (Layer::mode_names) and reaches only those.
enum Mode : std::uint32_t {
    kInstantiated = 1u << 0,
    kInitializationMode = 1u << 1,
    kEventMode = 1u << 2,           // Model Exchange
    kContinuousTimeMode = 1u << 3,  // Model Exchange
    kStepMode = 1u << 4,            // Co-Simulation: FMI 2.0 StepComplete, FMI 3.0 StepMode
    kStepFailed = 1u << 5,          // FMI 2.0 only: after a discarded fmi2DoStep
    kTerminated = 1u << 6,
    kError = 1u << 7,               // FMI 2.0 only (never entered: no call leaves an error behind)
};
constexpr std::uint32_t kModeCount = 8;
constexpr std::uint32_t kBeforeInitialized = kInstantiated | kInitializationMode;

enum class Interface : std::uint32_t { Either = 0, ModelExchange = 1, CoSimulation = 2 };

struct Instance;

// What a layer tells the core about its standard (one constant per layer).
struct Layer {
    std::uint16_t fmi_version;            // 2 or 3: also in every FMU state's header
    const char* const* mode_names;        // kModeCount names, by bit; nullptr: not a mode here
    std::uint32_t me_modes, cs_modes;     // the modes an instance of each interface type reaches
    std::uint32_t discarded_step_mode;    // the mode a discarded DoStep leaves behind
    const char* const* type_names;        // the standard's names of Real, Integer, Boolean
    const char* token_name;               // "GUID", "instantiationToken"
    const char* state_name;               // "FMUstate", "FMUState"
    const char* enter_initialization;     // the name of the layer's EnterInitializationMode
    const char* exit_initialization;      // and of its ExitInitializationMode
    bool has_time_variable;               // kTimeValueReference is "time" (FMI 3.0)
    // hand one formatted message ("fn: text") to the host's logger
    void (*emit)(const Instance& c, Status status, const char* category, const char* message);
};

// Type-erased callback of the host (the layer casts it back to its own logger type).
using HostLogger = void (*)();

// The layer's part of an FMU state; the model's data follows at the 16-byte boundary after it.
// The identifier and token make a state of another FMU (or another build of this one)
// recognisable; fmi_version keeps the FMI 2.0 and 3.0 layers' states apart.
struct Header {
    std::uint32_t magic;
    std::uint16_t format;       // of this header
    std::uint16_t fmi_version;  // the layer that wrote it
    char identifier[64];
    char token[64];
    std::uint64_t data_size;
    std::uint32_t data_version;
    std::uint32_t mode;
    std::uint32_t interface_type;       // Interface: states do not cross interface types
    std::uint32_t terminate_requested;  // a discarded DoStep asked the importer to terminate
    double time;
    double last_successful_time;
};

struct Instance {
    char name[128];
    const Layer* layer;
    Interface type;
    bool logging_on;
    void* host_environment;
    HostLogger host_logger;
    const char* function;  // the FMI function being called (set by enter)
    Header* state;
    // the model's data: after the header, at the 16-byte boundary
    static constexpr std::size_t kDataOffset = (sizeof(Header) + 15) / 16 * 16;
    void* data() { return reinterpret_cast<char*>(state) + kDataOffset; }
};

// ---- instances --------------------------------------------------------------------------------

// A new instance, or nullptr with the cause logged (when the host gave a logger).
Instance* instantiate(const Layer& layer, const char* fn, const char* name, Interface type,
                      const char* token, bool logging_on, void* environment, HostLogger logger);
void free_instance(void* instance);

// Which calls a layer allows: its FMI function's name, the modes it is allowed in and the
// interface type it belongs to (Either: both).
struct Entry {
    const char* fn;
    std::uint32_t allowed;
    Interface only = Interface::Either;
};

// The instance when it exists, is of the entry's interface type and in one of its modes, and
// every pointer in `outputs` is non-null; else nullptr with the cause logged.
Instance* enter(void* instance, const Entry& entry, std::initializer_list<const void*> outputs = {});

// enter, then op(instance): a layer's call in one line.
template <typename Op>
Status run(void* instance, const Entry& entry, Op op) {
    Instance* c = enter(instance, entry);
    return c ? op(*c) : Status::Error;
}

QUADFMI_PRINTF(3, 4) void log(const Instance& c, Status status, const char* format, ...);
// the quadfmi::Log handed to the model functions during the current call
Log model_log(const Instance& c);

// ---- the common calls (each after enter; names and masks from the layer) -------------------

Status set_debug_logging(Instance& c, bool logging_on, std::size_t n, const char* const categories[]);
Status set_start_time(Instance& c, double start_time);
Status enter_initialization(Instance& c);
Status exit_initialization(Instance& c);
Status terminate(Instance& c);
Status reset(Instance& c);
// a function of a feature this FMU does not have (its modelDescription.xml says so)
Status not_provided(Instance& c, const char* why);

// ---- values -----------------------------------------------------------------------------------

// Null arrays for n > 0 variables, n_values != n (every variable is a scalar).
bool check_arrays(Instance& c, const void* vr, std::size_t n, const void* values, std::size_t n_values);
// vr is a variable of the given type that has a value in the current mode.
bool check_gettable(Instance& c, unsigned vr, VarType type);
// vr may be set to `value` now: an input, a parameter before initialization ends or a tunable
// one after it; finite.
bool check_settable(Instance& c, unsigned vr, VarType type, double value);
// Set vr (checked settable) to value: a parameter after initialization through ModelInfo::tune.
Status set_checked(Instance& c, unsigned vr, double value);
Status get_real(Instance& c, const unsigned vr[], std::size_t n, double values[], std::size_t n_values);
// a variable type no model has: only the empty get/set succeeds
Status no_variables(Instance& c, const char* type, const unsigned vr[], std::size_t n,
                    const void* values, std::size_t n_values);

// Integer / Boolean values (T: the layer's C type; Booleans 0 / 1).
template <typename T>
Status get_discrete(Instance& c, VarType type, const unsigned vr[], std::size_t n, T values[],
                    std::size_t n_values) {
    if (!check_arrays(c, vr, n, values, n_values)) return Status::Error;
    for (std::size_t i = 0; i < n; ++i) {
        if (!check_gettable(c, vr[i], type)) return Status::Error;
        const double v = model_get_discrete(c.data(), vr[i]);
        values[i] = type == VarType::Boolean ? static_cast<T>(v != 0.0 ? 1 : 0) : static_cast<T>(v);
    }
    return Status::Ok;
}

// Values of any type, checked and set in order: on an error the values before it are set.
// Finite Real inputs go straight into the model's storage (model_set_real_inputs):
// check_settable passes every one of them in each mode the layers allow SetReal in.
template <typename T>
Status set_values(Instance& c, VarType type, const unsigned vr[], std::size_t n, const T values[],
                  std::size_t n_values) {
    if (!check_arrays(c, vr, n, values, n_values)) return Status::Error;
    std::size_t i = 0;
    if constexpr (std::is_same_v<T, double>)
        if (type == VarType::Real) i = model_set_real_inputs(c.data(), vr, n, values);
    for (; i < n; ++i) {
        const double v = type == VarType::Boolean ? (values[i] ? 1.0 : 0.0) : static_cast<double>(values[i]);
        if (!check_settable(c, vr[i], type, v) || set_checked(c, vr[i], v) != Status::Ok) return Status::Error;
    }
    return Status::Ok;
}

// ---- the state block (fmi_state.cpp) ----------------------------------------------------------

// A zeroed state block of this model (header + data); nullptr when out of memory.
Header* new_state();
// The instance's state block at the start: header of this layer and type, model_reset.
void set_defaults(Instance& c);
const char* interface_name(std::uint32_t type);

// ---- FMU state: a copy of the instance's state block (header + model data) -------------------

Status get_state(Instance& c, void** slot);
Status set_state(Instance& c, const void* state);
Status free_state(Instance& c, void** slot);
Status serialized_size(Instance& c, const void* state, std::size_t* size);
Status serialize(Instance& c, const void* state, void* bytes, std::size_t size);
Status deserialize(Instance& c, const void* bytes, std::size_t size, void** slot);

// ---- Model Exchange (instances of a model with kModel.model_exchange) -------------------------

Status set_mode(Instance& c, Mode mode);
Status set_time(Instance& c, double time);
Status set_continuous_states(Instance& c, const double x[], std::size_t n);
Status get_continuous_states(Instance& c, double x[], std::size_t n);
Status get_derivatives(Instance& c, double dx[], std::size_t n);
Status get_nominals(Instance& c, double nominals[], std::size_t n);
Status get_event_indicators(Instance& c, std::size_t n);
// Error (with *terminate = true) when the model ends the simulation.
Status completed_integrator_step(Instance& c, bool* terminate);

// ---- Co-Simulation ----------------------------------------------------------------------------

// DoStep(t, h): h > 0 finite, t the FMU's time. Discard: the model got to the state's time and
// the importer must terminate (terminate_requested; mode: Layer::discarded_step_mode).
Status do_step(Instance& c, double t, double h);

}  // namespace quadfmi::core

// The six FMU state entry points, the same in both standards but for their names and types
// (all of them allowed in every mode): a layer defines them in its extern "C" block, given its
// status type, its enter-and-map helper `call(instance, Entry, op, args...)`, its byte type and
// the six names.
#define QUADFMI_FMU_STATE_FUNCTIONS(Status, call, all_modes, Byte, Get, Set, Free, Size, Serialize, Deserialize) \
    Status Get(void* instance, void** state) {                                                           \
        return call(instance, {#Get, all_modes}, quadfmi::core::get_state, state);                        \
    }                                                                                                    \
    Status Set(void* instance, void* state) {                                                            \
        return call(instance, {#Set, all_modes}, quadfmi::core::set_state, state);                        \
    }                                                                                                    \
    Status Free(void* instance, void** state) {                                                          \
        return call(instance, {#Free, all_modes}, quadfmi::core::free_state, state);                      \
    }                                                                                                    \
    Status Size(void* instance, void* state, size_t* size) {                                             \
        return call(instance, {#Size, all_modes}, quadfmi::core::serialized_size, state, size);           \
    }                                                                                                    \
    Status Serialize(void* instance, void* state, Byte bytes[], size_t size) {                           \
        return call(instance, {#Serialize, all_modes}, quadfmi::core::serialize, state, bytes, size);     \
    }                                                                                                    \
    Status Deserialize(void* instance, const Byte bytes[], size_t size, void** state) {                  \
        return call(instance, {#Deserialize, all_modes}, quadfmi::core::deserialize, bytes, size, state); \
    }

// The Model Exchange arrays' entry points, the same in both standards but for their names:
// SetContinuousStates in ContinuousTimeMode, the getters in the layer's `get_modes`.
#define QUADFMI_MODEL_EXCHANGE_ARRAYS(Status, call, get_modes, SetStates, GetStates, GetDerivatives, GetIndicators) \
    Status SetStates(void* instance, const double x[], size_t n) {                                             \
        return call(instance, {#SetStates, quadfmi::core::kContinuousTimeMode, quadfmi::core::Interface::ModelExchange}, \
                    quadfmi::core::set_continuous_states, x, n);                                              \
    }                                                                                                          \
    Status GetStates(void* instance, double x[], size_t n) {                                                   \
        return call(instance, {#GetStates, get_modes, quadfmi::core::Interface::ModelExchange},               \
                    quadfmi::core::get_continuous_states, x, n);                                              \
    }                                                                                                          \
    Status GetDerivatives(void* instance, double dx[], size_t n) {                                             \
        return call(instance, {#GetDerivatives, get_modes, quadfmi::core::Interface::ModelExchange},          \
                    quadfmi::core::get_derivatives, dx, n);                                                   \
    }                                                                                                          \
    Status GetIndicators(void* instance, double[], size_t n) {                                                 \
        return call(instance, {#GetIndicators, get_modes, quadfmi::core::Interface::ModelExchange},           \
                    quadfmi::core::get_event_indicators, n);                                                  \
    }
