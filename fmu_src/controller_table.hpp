// The table a generated controller model hands to the shared FMI layer.
//
// Each native controller FMU (FormationReference, TrackingController, CollisionSupervisor) is
// built from three generated files (written by quadfmi.codegen from the Python laws and the
// interface table in quadfmi/laws/interfaces.py, never committed):
//
//   <Model>_table.hpp   this header's structs filled in: the variables in value-reference order,
//                       the parameter rules, the model identifier and GUID
//   <Model>_law.c/.h    CasADi-generated C (needs only libm), two functions:
//                         law_step:  (t, u[kNumInputs], p[kNumParameters]) -> (y[kNumOutputs])
//                         law_check: (p[kNumParameters])                   -> (flags[kNumRules])
//                       with CasADi's calling convention (law_step_work(), law_step(arg, res,
//                       iw, w, mem), ...). law_check's flag k is nonzero when rule k is violated.
//
// Integer and Boolean variables travel through u, p and y as doubles (0.0 / 1.0 for Booleans).
#pragma once

#include "fmi_model.hpp"  // VarType, Causality (a controller has no Local variables)

namespace quadfmi {

// One model variable. `slot` indexes the law's input vector u (inputs), its parameter vector p
// (parameters) or its output vector y (outputs). Parameters are variability "fixed" or
// "tunable" (settable between steps: `tunable`), inputs "continuous", Real outputs "continuous"
// and Boolean outputs "discrete".
struct ControllerVariable {
    unsigned vr;
    const char* name;
    VarType type;
    Causality causality;
    int slot;
    double start;  // parameters and inputs; 0 for outputs
    bool tunable;  // parameters only
};

// One parameter rule: violated when law_check's flag is nonzero. `format` is a printf format
// with one "%.17g" per entry of args[0..nargs) (slots of p), e.g. "m = %.17g must be > 0".
// The Python laws format the same string with the same values (Python's % operator), so the
// message is identical in both variants.
constexpr int kMaxRuleArgs = 9;
struct ParameterRule {
    const char* format;
    int nargs;
    int args[kMaxRuleArgs];
};

}  // namespace quadfmi
