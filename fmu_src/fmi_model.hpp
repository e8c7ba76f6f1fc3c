// The model interface of the shared FMI core (fmi_core.hpp) under the FMI 2.0 and 3.0 layers
// (fmi2_layer.cpp, fmi3_layer.cpp); every FMU binary exports both over the same model.
//
// Every FMU binary is one model compiled with the core and the layers, in the pattern of the
// modelica Reference-FMUs (include/model.h under src/cosimulation.c, src/fmi2Functions.c and
// src/fmi3Functions.c): the core owns the state machine, the value-reference and argument
// checks, logging and the FMU state, each layer its standard's entry points; the model owns its
// variables, its data and its equations. The plant (plant_model.cpp) and the controllers
// (controller_model.cpp over a generated table) are the models.
//
// The model's data is one trivially copyable block of kModel.data_size bytes that the core
// allocates per instance (no global mutable state) and copies as the body of an FMU state.
// Before a model function is called the core has checked the instance state, the value
// references (known, of the right type, settable in this state) and that Real values are
// finite; the model checks only what depends on its equations.
#pragma once

#include <cstdarg>
#include <cstddef>

// printf-style format checking of the loggers; MinGW's C++ runtime formats with its ANSI stdio
// (%zu, %g as in C99), which GCC checks as gnu_printf there.
#if defined(__MINGW32__)
#define QUADFMI_PRINTF(format_index, first_arg) [[gnu::format(gnu_printf, format_index, first_arg)]]
#else
#define QUADFMI_PRINTF(format_index, first_arg) [[gnu::format(printf, format_index, first_arg)]]
#endif

namespace quadfmi {

enum class VarType : unsigned char { Real, Integer, Boolean };
// Local: computed, never set (the plant's der(x)); Output likewise but part of the interface.
enum class Causality : unsigned char { Parameter, Input, Output, Local };

enum class Status { Ok, Discard, Error };

// What the core checks a get/set call against.
struct VariableInfo {
    const char* name;
    VarType type;
    Causality causality;
    bool tunable = false;  // a parameter that may be set in step mode (ModelInfo::tune sets it)
};

// The core's logger, handed to the model functions: errors and discards are always passed to
// the host's logger, prefixed with the FMI function's name ("fmi2DoStep: ...", "fmi3DoStep: ...").
// The core formats the message for the layer's own logger callback (Layer::emit).
class Log {
public:
    using Sink = void (*)(const void* instance, Status status, const char* function,
                          const char* format, va_list ap);
    Log(const void* instance, const char* function, Sink sink, const char* instance_name)
        : instance_(instance), function_(function), sink_(sink), instance_name_(instance_name) {}
    QUADFMI_PRINTF(2, 3) void error(const char* format, ...) const {
        va_list ap;
        va_start(ap, format);
        sink_(instance_, Status::Error, function_, format, ap);
        va_end(ap);
    }
    QUADFMI_PRINTF(2, 3) void discard(const char* format, ...) const {
        va_list ap;
        va_start(ap, format);
        sink_(instance_, Status::Discard, function_, format, ap);
        va_end(ap);
    }
    const char* instance_name() const { return instance_name_; }

private:
    const void* instance_;
    const char* function_;
    Sink sink_;
    const char* instance_name_;
};

// Model Exchange (continuous states, no event indicators); nullptr in ModelInfo for a
// Co-Simulation-only model.
struct ModelExchange {
    std::size_t n_states;
    const unsigned* state_vr;  // the value reference of each state (known Reals)
    void (*get_states)(const void* data, double x[]);
    // x is finite (checked by the core)
    void (*set_states)(void* data, const double x[]);
    Status (*get_derivatives)(void* data, double dx[], const Log& log);
    // after an accepted integrator step; Error ends the simulation (terminateSimulation)
    Status (*completed_integrator_step)(const void* data, const Log& log);
};

struct ModelInfo {
    const char* identifier;  // modelIdentifier: also the first field of every FMU state
    const char* guid;
    std::size_t data_size;   // bytes of the model's trivially copyable data
    unsigned data_version;   // bumped when the data layout changes (FMU states do not cross)
    const ModelExchange* model_exchange;
    // A tunable parameter set after initialization: store `value` and check it with the other
    // parameters as they are; Error (cause logged) keeps the value before. nullptr: none is tunable.
    Status (*tune)(void* data, unsigned vr, double value, const Log& log) = nullptr;
};

// The value reference of FMI 3.0's independent variable "time", served by the core to the FMI 3.0
// layer (fmi3GetFloat64); no model may use it (the description generators write it).
constexpr unsigned kTimeValueReference = 999999;

// ---- what every model defines --------------------------------------------------------------

extern const ModelInfo kModel;

// The variable behind a value reference; false when there is none.
bool model_variable(unsigned vr, VariableInfo* info);

// Start values (fmi2Instantiate, fmi2Reset).
void model_reset(void* data);

// Values of Real variables (n >= 1, all known Reals). Discard/Error with the cause logged when
// a value cannot be computed (e.g. the plant's derivatives at the pitch singularity).
Status model_get_real(void* data, const unsigned vr[], std::size_t n, double value[],
                      const Log& log);
// An Integer or Boolean variable as a double (Booleans 0.0 / 1.0).
double model_get_discrete(const void* data, unsigned vr);
// Set an input or (before initialization ends) a parameter of any type (after it, a tunable
// parameter goes through ModelInfo::tune); Reals are finite,
// Integers and Booleans arrive as doubles.
void model_set(void* data, unsigned vr, double value);

// The core's fast paths for the values a host sets and gets every step (model_set and
// model_get_real remain the definition; these must agree with them), each over a prefix:
// set vr[0..k) to values[0..k) while vr[i] is a Real input whose setting is storing the value
// and nothing else, and values[i] is finite; returns k (the rest goes through model_set);
std::size_t model_set_real_inputs(void* data, const unsigned vr[], std::size_t n, const double values[]);
// copy the values of vr[0..k) while vr[i] is a Real variable whose value the model holds (not
// computed on request); returns k (the rest goes through model_get_real).
std::size_t model_get_held_reals(const void* data, const unsigned vr[], std::size_t n, double values[]);

// fmi2ExitInitializationMode: check the parameters, compute what they fix and the outputs at
// the start time. Error (cause logged) keeps the instance in Initialization Mode.
Status model_initialize(void* data, double start_time, const Log& log);

// fmi2DoStep(t, h), h > 0 finite and t the FMU's time (checked by the core). Ok: the FMU is
// at t + h. Discard: *reached is the time the model got to (the step failed there). Error:
// the call was refused and nothing changed.
Status model_step(void* data, double t, double h, double* reached, const Log& log);

// The body of an FMU state handed to fmi2SetFMUstate / fmi2DeSerializeFMUstate, whose header
// (identifier, GUID, sizes, mode) the core has checked: Ok when it is a state this model
// could have reached; `initialized` tells whether fmi2ExitInitializationMode succeeded in it.
Status model_check_state(const void* data, bool initialized, const Log& log);

}  // namespace quadfmi
