// The FMI 2.0 entry points, once for every model (see fmi_model.hpp), over the version-neutral
// core (fmi_core.hpp): this file holds only the signatures, the argument guards and the FMI 2.0
// mapping (the modes of sections 3.2.3 and 4.2.4 that allow each call, the names, fmi2Status).
// Every call out of order, with a null or too-short array, an unknown or mistyped value
// reference, a non-finite Real, an output to set, a fixed parameter after initialization or a
// foreign FMU state gets fmi2Error and a logged message naming the cause.
#include <cstdint>
#include <cstring>

#include "fmi2Functions.h"
#include "fmi_core.hpp"

namespace {

namespace core = quadfmi::core;
using core::Entry;
using core::Interface;
using quadfmi::kModel;
using quadfmi::Status;
using quadfmi::VarType;

// FMI 2.0's names of the core's modes (its StepComplete is the core's kStepMode)
const char* const kModeNames[core::kModeCount] = {
    "Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode",
    "StepComplete", "StepFailed",         "Terminated", "Error"};
const char* const kTypeNames[] = {"Real", "Integer", "Boolean"};

constexpr std::uint32_t kInstantiated = core::kInstantiated;
constexpr std::uint32_t kInitializationMode = core::kInitializationMode;
constexpr std::uint32_t kEventMode = core::kEventMode;
constexpr std::uint32_t kContinuousTimeMode = core::kContinuousTimeMode;
constexpr std::uint32_t kStepComplete = core::kStepMode;
constexpr std::uint32_t kStepFailed = core::kStepFailed;
constexpr std::uint32_t kTerminated = core::kTerminated;
constexpr std::uint32_t kError = core::kError;

constexpr std::uint32_t kAnyMode = kInstantiated | kInitializationMode | kEventMode |
                                   kContinuousTimeMode | kStepComplete | kStepFailed |
                                   kTerminated | kError;
constexpr std::uint32_t kGetMode = kAnyMode & ~kInstantiated;
constexpr std::uint32_t kSetDiscreteMode = kInstantiated | kInitializationMode | kEventMode | kStepComplete;
constexpr std::uint32_t kSetRealMode = kSetDiscreteMode | kContinuousTimeMode;
constexpr std::uint32_t kMeGetMode = kInitializationMode | kEventMode | kContinuousTimeMode |
                                     kTerminated | kError;
constexpr std::uint32_t kStatusMode = kStepComplete | kStepFailed | kTerminated;
constexpr Interface kME = Interface::ModelExchange;
constexpr Interface kCS = Interface::CoSimulation;

fmi2Status to_fmi2(Status s) {
    return s == Status::Ok ? fmi2OK : s == Status::Discard ? fmi2Discard : fmi2Error;
}

// The logger's message is a printf format: '%' is escaped.
void emit(const core::Instance& c, Status status, const char* category, const char* message) {
    char msg[2048];
    std::size_t k = 0;
    for (const char* p = message; *p && k + 2 < sizeof msg; ++p) {
        if (*p == '%') msg[k++] = '%';
        msg[k++] = *p;
    }
    msg[k] = '\0';
    const auto logger = reinterpret_cast<fmi2CallbackLogger>(c.host_logger);
    logger(c.host_environment, c.name, to_fmi2(status), category, msg);
}

const core::Layer kLayer = {
    2, kModeNames,
    kInstantiated | kInitializationMode | kEventMode | kContinuousTimeMode | kTerminated | kError,
    kInstantiated | kInitializationMode | kStepComplete | kStepFailed | kTerminated | kError,
    kStepFailed, kTypeNames, "GUID", "FMUstate", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", false, emit};

// enter, then op(instance, args...), as an fmi2Status
template <typename Op, typename... Args>
fmi2Status call(fmi2Component component, const Entry& entry, Op op, Args... args) {
    return to_fmi2(core::run(component, entry, [&](core::Instance& c) { return op(c, args...); }));
}

// Co-Simulation status getters: each offers one status kind (or none)
constexpr int kNoStatusKind = -1;

template <typename T, typename Get>
fmi2Status get_status(fmi2Component component, const char* fn, fmi2StatusKind kind, T* value,
                      int offered, Get get) {
    core::Instance* c = core::enter(component, {fn, kStatusMode, kCS});
    if (!c) return fmi2Error;
    if (static_cast<int>(kind) != offered) {
        core::log(*c, Status::Discard, "status kind %d not available", static_cast<int>(kind));
        return fmi2Discard;
    }
    if (!value) {
        core::log(*c, Status::Error, "null value pointer");
        return fmi2Error;
    }
    *value = get(*c->state);
    return fmi2OK;
}

}  // namespace

extern "C" {

// ---- common functions -------------------------------------------------------------------------

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String /*fmuResourceLocation: not needed, never read*/,
                              const fmi2CallbackFunctions* functions, fmi2Boolean /*visible*/,
                              fmi2Boolean loggingOn) {
    if (!functions || !functions->logger) return nullptr;  // nobody to tell
    const auto logger = reinterpret_cast<core::HostLogger>(functions->logger);
    const bool cs = fmuType == fmi2CoSimulation;
    if (!cs && fmuType != fmi2ModelExchange) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                          "logStatusError", "fmi2Instantiate: unknown fmuType");
        return nullptr;
    }
    return core::instantiate(kLayer, "fmi2Instantiate", instanceName, cs ? kCS : kME, fmuGUID,
                             loggingOn != fmi2False, functions->componentEnvironment, logger);
}

void fmi2FreeInstance(fmi2Component component) { core::free_instance(component); }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    return call(component, {"fmi2SetDebugLogging", kAnyMode}, [&](core::Instance& c) {
        return core::set_debug_logging(c, loggingOn != fmi2False, nCategories, categories);
    });
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean /*toleranceDefined*/,
                               fmi2Real /*tolerance*/, fmi2Real startTime,
                               fmi2Boolean /*stopTimeDefined*/, fmi2Real /*stopTime*/) {
    return call(component, {"fmi2SetupExperiment", kInstantiated}, core::set_start_time, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    return call(component, {"fmi2EnterInitializationMode", kInstantiated}, core::enter_initialization);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    return call(component, {"fmi2ExitInitializationMode", kInitializationMode}, core::exit_initialization);
}

fmi2Status fmi2Terminate(fmi2Component component) {
    return call(component, {"fmi2Terminate", kEventMode | kContinuousTimeMode | kStepComplete | kStepFailed},
               core::terminate);
}

fmi2Status fmi2Reset(fmi2Component component) { return call(component, {"fmi2Reset", kAnyMode}, core::reset); }

// ---- getting and setting variable values ----------------------------------------------------

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return call(component, {"fmi2GetReal", kGetMode}, core::get_real, vr, nvr, value, nvr);
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return call(component, {"fmi2GetInteger", kGetMode},
               core::get_discrete<fmi2Integer>, VarType::Integer, vr, nvr, value, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return call(component, {"fmi2GetBoolean", kGetMode},
               core::get_discrete<fmi2Boolean>, VarType::Boolean, vr, nvr, value, nvr);
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    return call(component, {"fmi2GetString", kGetMode}, core::no_variables, "String", vr, nvr, value, nvr);
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return call(component, {"fmi2SetReal", kSetRealMode},
               core::set_values<fmi2Real>, VarType::Real, vr, nvr, value, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return call(component, {"fmi2SetInteger", kSetDiscreteMode},
               core::set_values<fmi2Integer>, VarType::Integer, vr, nvr, value, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return call(component, {"fmi2SetBoolean", kSetDiscreteMode},
               core::set_values<fmi2Boolean>, VarType::Boolean, vr, nvr, value, nvr);
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return call(component, {"fmi2SetString", kSetDiscreteMode},
               core::no_variables, "String", vr, nvr, value, nvr);
}

// ---- FMU state: a copy of the instance's state block (header + model data) ------------------

QUADFMI_FMU_STATE_FUNCTIONS(fmi2Status, call, kAnyMode, fmi2Byte, fmi2GetFMUstate, fmi2SetFMUstate,
                            fmi2FreeFMUstate, fmi2SerializedFMUstateSize, fmi2SerializeFMUstate,
                            fmi2DeSerializeFMUstate)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference[], size_t,
                                        const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]) {
    return call(component, {"fmi2GetDirectionalDerivative", kGetMode}, core::not_provided,
                "providesDirectionalDerivative=false");
}

// ---- Model Exchange (only instances of a model with kModel.model_exchange exist with this type)

fmi2Status fmi2EnterEventMode(fmi2Component component) {
    return call(component, {"fmi2EnterEventMode", kEventMode | kContinuousTimeMode, kME},
               core::set_mode, core::kEventMode);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component component, fmi2EventInfo* info) {
    if (!core::enter(component, {"fmi2NewDiscreteStates", kEventMode, kME}, {info})) return fmi2Error;
    *info = {fmi2False, fmi2False, fmi2False, fmi2False, fmi2False, 0.0};
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component component) {
    return call(component, {"fmi2EnterContinuousTimeMode", kEventMode, kME},
               core::set_mode, core::kContinuousTimeMode);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component component, fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    core::Instance* c = core::enter(component, {"fmi2CompletedIntegratorStep", kContinuousTimeMode, kME},
                                    {enterEventMode, terminateSimulation});
    if (!c) return fmi2Error;
    bool terminate = false;
    const Status st = core::completed_integrator_step(*c, &terminate);
    *enterEventMode = fmi2False;
    *terminateSimulation = terminate ? fmi2True : fmi2False;
    return to_fmi2(st);
}

fmi2Status fmi2SetTime(fmi2Component component, fmi2Real time) {
    return call(component, {"fmi2SetTime", kEventMode | kContinuousTimeMode, kME}, core::set_time, time);
}

QUADFMI_MODEL_EXCHANGE_ARRAYS(fmi2Status, call, kMeGetMode, fmi2SetContinuousStates, fmi2GetContinuousStates,
                              fmi2GetDerivatives, fmi2GetEventIndicators)

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component component, fmi2Real x_nominal[], size_t nx) {
    const Entry entry = {"fmi2GetNominalsOfContinuousStates",
                         kInstantiated | kEventMode | kContinuousTimeMode | kTerminated | kError, kME};
    return call(component, entry, core::get_nominals, x_nominal, nx);
}

// ---- Co-Simulation ------------------------------------------------------------------------------

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference[], size_t,
                                       const fmi2Integer[], const fmi2Real[]) {
    return call(component, {"fmi2SetRealInputDerivatives", kInstantiated | kInitializationMode | kStepComplete, kCS},
               core::not_provided, "canInterpolateInputs=false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference[], size_t,
                                        const fmi2Integer[], fmi2Real[]) {
    return call(component, {"fmi2GetRealOutputDerivatives", kStatusMode | kError, kCS},
               core::not_provided, "maxOutputDerivativeOrder=0");
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h,
                      fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/) {
    return call(component, {"fmi2DoStep", kStepComplete, kCS}, core::do_step, t, h);
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    // only in StepInProgress, which a synchronous fmi2DoStep never leaves behind: refused in every state
    return call(component, {"fmi2CancelStep", 0u, kCS}, [](core::Instance&) { return Status::Error; });
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status* value) {
    return get_status(component, "fmi2GetStatus", s, value, fmi2DoStepStatus,
                      [](const core::Header& h) { return h.mode == kStepFailed ? fmi2Discard : fmi2OK; });
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real* value) {
    return get_status(component, "fmi2GetRealStatus", s, value, fmi2LastSuccessfulTime,
                      [](const core::Header& h) { return h.last_successful_time; });
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer* value) {
    return get_status(component, "fmi2GetIntegerStatus", s, value, kNoStatusKind,
                      [](const core::Header&) { return fmi2Integer{0}; });
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean* value) {
    return get_status(component, "fmi2GetBooleanStatus", s, value, fmi2Terminated,
                      [](const core::Header& h) { return h.terminate_requested ? fmi2True : fmi2False; });
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String* value) {
    // fmi2PendingStatus is defined for an asynchronous doStep only: there is none
    return get_status(component, "fmi2GetStringStatus", s, value, kNoStatusKind,
                      [](const core::Header&) { return fmi2String{nullptr}; });
}

}  // extern "C"
