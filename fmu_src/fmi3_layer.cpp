// The FMI 3.0 entry points, once for every model (see fmi_model.hpp), beside the FMI 2.0 ones of
// fmi2_layer.cpp in the same binary, both over the version-neutral core (fmi_core.hpp): this
// file holds only the signatures, the argument guards and the FMI 3.0 mapping (the modes of the
// standard's state tables, sections 3.2 and 4.2, that allow each call; the names; fmi3Status).
//
// Co-Simulation for every model, Model Exchange for a model with kModel.model_exchange; no
// arrays, clocks, event mode in Co-Simulation, intermediate update or configuration mode. Every
// call out of order, with a null array, a value count that is not one value per variable, an
// unknown or mistyped value reference, a non-finite Float64, an output to set, a fixed
// parameter after initialization or a foreign FMU state gets fmi3Error and a logged message
// naming the cause. An FMU state of this layer is not one of the FMI 2.0 layer: the two are
// never mixed.
#include <cstdint>

#include "fmi3Functions.h"
#include "fmi_core.hpp"

namespace {

namespace core = quadfmi::core;
using core::Entry;
using core::Interface;
using quadfmi::Status;
using quadfmi::VarType;

// The states of FMI 3.0 that these interface types reach (no Configuration, Reconfiguration,
// IntermediateUpdate or ClockActivation mode; no StepFailed or Error as in FMI 2.0).
const char* const kModeNames[core::kModeCount] = {
    "Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode",
    "StepMode",     nullptr,              "Terminated", nullptr};
// the FMI 3.0 names of the model's variable types (Integer variables are Int32)
const char* const kTypeNames[] = {"Float64", "Int32", "Boolean"};

constexpr std::uint32_t kInstantiated = core::kInstantiated;
constexpr std::uint32_t kInitializationMode = core::kInitializationMode;
constexpr std::uint32_t kEventMode = core::kEventMode;
constexpr std::uint32_t kContinuousTimeMode = core::kContinuousTimeMode;
constexpr std::uint32_t kStepMode = core::kStepMode;
constexpr std::uint32_t kTerminated = core::kTerminated;

constexpr std::uint32_t kAnyMode = kInstantiated | kInitializationMode | kEventMode |
                                   kContinuousTimeMode | kStepMode | kTerminated;
// fmi3GetFloat64 & co.: every state; in Instantiated only the start values of parameters and
// inputs (core::check_gettable)
constexpr std::uint32_t kGetMode = kAnyMode;
// fmi3GetDirectionalDerivative (standard: InitializationMode, EventMode, ContinuousTimeMode,
// StepMode, Terminated)
constexpr std::uint32_t kDerivativeMode = kAnyMode & ~kInstantiated;
// fmi3SetFloat64 (continuous inputs also in ContinuousTimeMode) and the other types
constexpr std::uint32_t kSetFloatMode = kAnyMode;
constexpr std::uint32_t kSetDiscreteMode = kAnyMode & ~kContinuousTimeMode;
// fmi3GetContinuousStates & co.
constexpr std::uint32_t kMeGetMode = kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated;
constexpr Interface kME = Interface::ModelExchange;
constexpr Interface kCS = Interface::CoSimulation;

fmi3Status to_fmi3(Status s) {
    return s == Status::Ok ? fmi3OK : s == Status::Discard ? fmi3Discard : fmi3Error;
}

// FMI 3.0's logMessage takes the message as text (not a printf format, unlike FMI 2.0).
void emit(const core::Instance& c, Status status, const char* category, const char* message) {
    const auto log_message = reinterpret_cast<fmi3LogMessageCallback>(c.host_logger);
    log_message(c.host_environment, to_fmi3(status), category, message);
}

const core::Layer kLayer = {
    3, kModeNames,
    kInstantiated | kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated,  // ME
    kInstantiated | kInitializationMode | kStepMode | kTerminated,                        // CS
    kStepMode,  // a discarded fmi3DoStep stays in StepMode with terminateSimulation set
    kTypeNames, "instantiationToken", "FMUState", "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode", true, emit};

// enter, then op(instance, args...), as an fmi3Status
template <typename Op, typename... Args>
fmi3Status call(fmi3Instance instance, const Entry& entry, Op op, Args... args) {
    return to_fmi3(core::run(instance, entry, [&](core::Instance& c) { return op(c, args...); }));
}

// A function of an FMI 3.0 feature this FMU does not have (its modelDescription.xml says so).
fmi3Status not_provided(fmi3Instance instance, const char* fn, std::uint32_t allowed, const char* why) {
    return call(instance, {fn, allowed}, [why](core::Instance& c) { return core::not_provided(c, why); });
}

// A variable type no model has: only the empty get/set succeeds.
fmi3Status no_variables(fmi3Instance instance, const char* fn, std::uint32_t allowed, const char* type,
                        const fmi3ValueReference vr[], size_t nvr, const void* values, size_t n_values) {
    return call(instance, {fn, allowed},
               [&](core::Instance& c) { return core::no_variables(c, type, vr, nvr, values, n_values); });
}

fmi3Instance instantiate(fmi3String instanceName, fmi3String token, Interface type, fmi3Boolean loggingOn,
                         fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                         const char* fn) {
    return core::instantiate(kLayer, fn, instanceName, type, token, loggingOn, environment,
                             reinterpret_cast<core::HostLogger>(logMessage));
}

}  // namespace

extern "C" {

// ---- common functions -------------------------------------------------------------------------

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return call(instance, {"fmi3SetDebugLogging", kAnyMode}, [&](core::Instance& c) {
        return core::set_debug_logging(c, loggingOn, nCategories, categories);
    });
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String /*resourcePath: never read*/,
                                          fmi3Boolean /*visible*/, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return instantiate(instanceName, instantiationToken, kME, loggingOn, instanceEnvironment, logMessage,
                       "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String /*resourcePath*/, fmi3Boolean /*visible*/,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean /*earlyReturnAllowed: never returns early*/,
                                         const fmi3ValueReference /*requiredIntermediateVariables*/[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback /*intermediateUpdate*/) {
    const char* fn = "fmi3InstantiateCoSimulation";
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       eventModeUsed ? "fmi3InstantiateCoSimulation: eventModeUsed = true but the FMU has no "
                                       "event mode (hasEventMode=false)"
                                     : "fmi3InstantiateCoSimulation: intermediate variables requested but the "
                                       "FMU has none");
        return nullptr;
    }
    return instantiate(instanceName, instantiationToken, kCS, loggingOn, instanceEnvironment, logMessage, fn);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String /*instanceName*/, fmi3String /*token*/,
                                               fmi3String /*resourcePath*/, fmi3Boolean /*visible*/,
                                               fmi3Boolean /*loggingOn*/,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback, fmi3LockPreemptionCallback,
                                               fmi3UnlockPreemptionCallback) {
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution interface");
    return nullptr;
}

void fmi3FreeInstance(fmi3Instance instance) { core::free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean /*toleranceDefined*/,
                                       fmi3Float64 /*tolerance*/, fmi3Float64 startTime,
                                       fmi3Boolean /*stopTimeDefined*/, fmi3Float64 /*stopTime*/) {
    return call(instance, {"fmi3EnterInitializationMode", kInstantiated}, [&](core::Instance& c) {
        const Status st = core::set_start_time(c, startTime);
        return st == Status::Ok ? core::enter_initialization(c) : st;
    });
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return call(instance, {"fmi3ExitInitializationMode", kInitializationMode}, core::exit_initialization);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return call(instance, {"fmi3EnterEventMode", kContinuousTimeMode, kME},
               core::set_mode, core::kEventMode);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return call(instance, {"fmi3Terminate", kEventMode | kContinuousTimeMode | kStepMode}, core::terminate);
}

fmi3Status fmi3Reset(fmi3Instance instance) { return call(instance, {"fmi3Reset", kAnyMode}, core::reset); }

// ---- getting and setting variable values ----------------------------------------------------

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    return call(instance, {"fmi3GetFloat64", kGetMode},
               core::get_real, vr, nvr, values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    return call(instance, {"fmi3SetFloat64", kSetFloatMode},
               [&](core::Instance& c) { return core::set_values(c, VarType::Real, vr, nvr, values, nValues); });
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    return call(instance, {"fmi3GetInt32", kGetMode}, [&](core::Instance& c) {
        return core::get_discrete(c, VarType::Integer, vr, nvr, values, nValues);
    });
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    return call(instance, {"fmi3SetInt32", kSetDiscreteMode}, [&](core::Instance& c) {
        return core::set_values(c, VarType::Integer, vr, nvr, values, nValues);
    });
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    return call(instance, {"fmi3GetBoolean", kGetMode}, [&](core::Instance& c) {
        return core::get_discrete(c, VarType::Boolean, vr, nvr, values, nValues);
    });
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    return call(instance, {"fmi3SetBoolean", kSetDiscreteMode}, [&](core::Instance& c) {
        return core::set_values(c, VarType::Boolean, vr, nvr, values, nValues);
    });
}

// the types no model has
#define NO_VARIABLES(Type, CType)                                                                   \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                             CType values[], size_t nValues) {                                      \
        return no_variables(instance, "fmi3Get" #Type, kGetMode, #Type, vr, nvr, values, nValues);  \
    }                                                                                               \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                             const CType values[], size_t nValues) {                                \
        return no_variables(instance, "fmi3Set" #Type, kSetDiscreteMode, #Type, vr, nvr, values,    \
                            nValues);                                                               \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)
#undef NO_VARIABLES

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t /*valueSizes*/[], fmi3Binary values[], size_t nValues) {
    return no_variables(instance, "fmi3GetBinary", kGetMode, "Binary", vr, nvr, values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t /*valueSizes*/[], const fmi3Binary values[], size_t nValues) {
    return no_variables(instance, "fmi3SetBinary", kSetDiscreteMode, "Binary", vr, nvr, values, nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    return no_variables(instance, "fmi3GetClock", kGetMode, "Clock", vr, nvr, values, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    return no_variables(instance, "fmi3SetClock", kSetDiscreteMode, "Clock", vr, nvr, values, nvr);
}

// ---- variable dependencies, partial derivatives, configuration mode, clocks: not provided ----

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference, size_t*) {
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies", kAnyMode,
                        "the dependencies are in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference, size_t[],
                                       fmi3ValueReference[], size_t[], fmi3DependencyKind[], size_t) {
    return not_provided(instance, "fmi3GetVariableDependencies", kAnyMode,
                        "the dependencies are in modelDescription.xml only");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                        const fmi3ValueReference[], size_t, const fmi3Float64[],
                                        size_t, fmi3Float64[], size_t) {
    return not_provided(instance, "fmi3GetDirectionalDerivative", kDerivativeMode,
                        "providesDirectionalDerivatives=false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3ValueReference[], size_t, const fmi3Float64[],
                                    size_t, fmi3Float64[], size_t) {
    return not_provided(instance, "fmi3GetAdjointDerivative", kDerivativeMode,
                        "providesAdjointDerivatives=false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return not_provided(instance, "fmi3EnterConfigurationMode", kAnyMode, "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    // only in ConfigurationMode or ReconfigurationMode, which are never entered
    return not_provided(instance, "fmi3ExitConfigurationMode", 0u, "no configuration mode");
}

#define NO_CLOCKS(signature, name)                                                   \
    fmi3Status signature {                                                           \
        return not_provided(instance, name, kAnyMode, "the FMU has no clocks");       \
    }
NO_CLOCKS(fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                 fmi3Float64[], fmi3IntervalQualifier[]),
          "fmi3GetIntervalDecimal")
NO_CLOCKS(fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  fmi3UInt64[], fmi3UInt64[], fmi3IntervalQualifier[]),
          "fmi3GetIntervalFraction")
NO_CLOCKS(fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t, fmi3Float64[]),
          "fmi3GetShiftDecimal")
NO_CLOCKS(fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               fmi3UInt64[], fmi3UInt64[]),
          "fmi3GetShiftFraction")
NO_CLOCKS(fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                 const fmi3Float64[]),
          "fmi3SetIntervalDecimal")
NO_CLOCKS(fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                  const fmi3UInt64[], const fmi3UInt64[]),
          "fmi3SetIntervalFraction")
NO_CLOCKS(fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference[], size_t,
                              const fmi3Float64[]),
          "fmi3SetShiftDecimal")
NO_CLOCKS(fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference[], size_t,
                               const fmi3UInt64[], const fmi3UInt64[]),
          "fmi3SetShiftFraction")
NO_CLOCKS(fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference, fmi3Float64),
          "fmi3ActivateModelPartition")
#undef NO_CLOCKS

// ---- FMU state: a copy of the instance's state block (header + model data) ------------------

QUADFMI_FMU_STATE_FUNCTIONS(fmi3Status, call, kAnyMode, fmi3Byte, fmi3GetFMUState, fmi3SetFMUState,
                            fmi3FreeFMUState, fmi3SerializedFMUStateSize, fmi3SerializeFMUState,
                            fmi3DeserializeFMUState)

// ---- event mode (Model Exchange only: Co-Simulation instances have no event mode) -------------

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_provided(instance, "fmi3EvaluateDiscreteStates", kAnyMode,
                        "providesEvaluateDiscreteStates=false: there are no discrete states");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
    if (!core::enter(instance, {"fmi3UpdateDiscreteStates", kEventMode, kME},
                     {discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged,
                      valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime}))
        return fmi3Error;
    for (fmi3Boolean* flag : {discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged,
                              valuesOfContinuousStatesChanged, nextEventTimeDefined})
        *flag = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

// ---- Model Exchange (only instances of a model with kModel.model_exchange exist with this type)

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return call(instance, {"fmi3EnterContinuousTimeMode", kEventMode, kME},
               core::set_mode, core::kContinuousTimeMode);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    core::Instance* c = core::enter(instance, {"fmi3CompletedIntegratorStep", kContinuousTimeMode, kME},
                                    {enterEventMode, terminateSimulation});
    if (!c) return fmi3Error;
    *enterEventMode = fmi3False;
    return to_fmi3(core::completed_integrator_step(*c, terminateSimulation));
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return call(instance, {"fmi3SetTime", kEventMode | kContinuousTimeMode, kME},
               core::set_time, time);
}

QUADFMI_MODEL_EXCHANGE_ARRAYS(fmi3Status, call, kMeGetMode, fmi3SetContinuousStates, fmi3GetContinuousStates,
                              fmi3GetContinuousStateDerivatives, fmi3GetEventIndicators)

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    return call(instance, {"fmi3GetNominalsOfContinuousStates", kMeGetMode, kME},
               core::get_nominals, nominals, nx);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    if (!core::enter(instance, {"fmi3GetNumberOfEventIndicators", kAnyMode, kME}, {nEventIndicators}))
        return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    if (!core::enter(instance, {"fmi3GetNumberOfContinuousStates", kAnyMode, kME}, {nContinuousStates}))
        return fmi3Error;
    *nContinuousStates = quadfmi::kModel.model_exchange->n_states;
    return fmi3OK;
}

// ---- Co-Simulation ------------------------------------------------------------------------------

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    // leaves event mode, which a Co-Simulation instance of this FMU never enters: refused everywhere
    return call(instance, {"fmi3EnterStepMode", 0u, kCS}, [](core::Instance&) { return Status::Error; });
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference[], size_t,
                                    const fmi3Int32[], fmi3Float64[], size_t) {
    return call(instance, {"fmi3GetOutputDerivatives", kStepMode | kTerminated, kCS},
               core::not_provided, "maxOutputDerivativeOrder=0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/, fmi3Boolean* eventHandlingNeeded,
                      fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn,
                      fmi3Float64* lastSuccessfulTime) {
    core::Instance* c = core::enter(instance, {"fmi3DoStep", kStepMode, kCS},
                                    {eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime});
    if (!c) return fmi3Error;
    const Status st = core::do_step(*c, t, h);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = c->state->terminate_requested ? fmi3True : fmi3False;
    *lastSuccessfulTime = c->state->time;  // t + h, or where a discarded step got to
    return to_fmi3(st);
}

}  // extern "C"
