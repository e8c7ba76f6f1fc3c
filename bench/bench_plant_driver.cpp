// Benchmark driver for QuadPlant: the cost of one 1 ms fmi2DoStep without fmpy.
//
//   quadplant_driver <QuadPlant.so> <guid> [steps] [repeats]
//
// dlopens the FMU binary, instantiates it as Co-Simulation, hovers from rest with a small
// torque (so the attitude moves), and times `steps` doSteps of 1 ms (one RK4 substep each at
// the default max_substep), best of `repeats`. Prints one JSON line.
#include <dlfcn.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "fmi2Functions.h"

namespace {
void logger(fmi2ComponentEnvironment, fmi2String name, fmi2Status status, fmi2String, fmi2String msg, ...) {
    std::fprintf(stderr, "[%s] status %d: %s\n", name, static_cast<int>(status), msg);
}
template <class F>
F load(void* lib, const char* name) {
    void* f = dlsym(lib, name);
    if (!f) {
        std::fprintf(stderr, "missing %s\n", name);
        std::exit(2);
    }
    return reinterpret_cast<F>(f);
}
}  // namespace

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s QuadPlant.so GUID [steps] [repeats]\n", argv[0]);
        return 2;
    }
    const long steps = argc > 3 ? std::atol(argv[3]) : 100000;
    const int repeats = argc > 4 ? std::atoi(argv[4]) : 5;
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        std::fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    auto instantiate = load<fmi2InstantiateTYPE*>(lib, "fmi2Instantiate");
    auto setup = load<fmi2SetupExperimentTYPE*>(lib, "fmi2SetupExperiment");
    auto enter = load<fmi2EnterInitializationModeTYPE*>(lib, "fmi2EnterInitializationMode");
    auto exit_ = load<fmi2ExitInitializationModeTYPE*>(lib, "fmi2ExitInitializationMode");
    auto set_real = load<fmi2SetRealTYPE*>(lib, "fmi2SetReal");
    auto get_real = load<fmi2GetRealTYPE*>(lib, "fmi2GetReal");
    auto do_step = load<fmi2DoStepTYPE*>(lib, "fmi2DoStep");
    auto terminate = load<fmi2TerminateTYPE*>(lib, "fmi2Terminate");
    auto free_instance = load<fmi2FreeInstanceTYPE*>(lib, "fmi2FreeInstance");

    fmi2CallbackFunctions cb = {logger, std::calloc, std::free, nullptr, nullptr};
    double best_step = 1e300, best_empty = 1e300;
    double checksum = 0.0;
    for (int rep = 0; rep < repeats; ++rep) {
        fmi2Component c = instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 3;
        setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        enter(c);
        exit_(c);
        const fmi2ValueReference in_vr[4] = {20, 21, 22, 23};  // Ub, Mx, My, Mz
        const fmi2Real in[4] = {9.81, 1e-4, -1e-4, 1e-5};
        set_real(c, in_vr, 4, in);
        const double h = 1e-3;
        auto t0 = std::chrono::steady_clock::now();
        for (long k = 0; k < steps; ++k) {
            if (do_step(c, static_cast<double>(k) * h, h, fmi2True) != fmi2OK) return 4;
        }
        auto t1 = std::chrono::steady_clock::now();
        // an empty call into the same binary: fmi2GetReal of zero variables
        for (long k = 0; k < steps; ++k) get_real(c, nullptr, 0, nullptr);
        auto t2 = std::chrono::steady_clock::now();
        const fmi2ValueReference out_vr[2] = {7, 11};  // theta, q
        fmi2Real out[2];
        get_real(c, out_vr, 2, out);
        checksum = out[0] + out[1];
        terminate(c);
        free_instance(c);
        const double ns_step = std::chrono::duration<double, std::nano>(t1 - t0).count() / steps;
        const double ns_empty = std::chrono::duration<double, std::nano>(t2 - t1).count() / steps;
        if (ns_step < best_step) best_step = ns_step;
        if (ns_empty < best_empty) best_empty = ns_empty;
    }
    std::printf("{\"steps\": %ld, \"repeats\": %d, \"ns_per_doStep\": %.2f, \"ns_per_empty_call\": %.2f, \"checksum\": %.17g}\n",
                steps, repeats, best_step, best_empty, checksum);
    dlclose(lib);
    return std::isfinite(checksum) ? 0 : 5;
}
