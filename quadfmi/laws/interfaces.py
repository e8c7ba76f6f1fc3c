"""The interfaces of the controller FMUs, declared once: :data:`CONTROLLERS` is the table of them.

For each controller: its variables in value-reference order (name, type, causality,
variability, initial, start, unit, description), its parameter rules, and its law as
``step(t, u, prepare(p)) -> y``: the outputs from the inputs ``u`` held at time ``t`` and the
parameters ``p``, each vector in value-reference order (Integer and Boolean values as numbers);
``prepare`` arranges the parameters once (at initialization), ``step`` runs every step.  Read by

* the pythonfmu adapters (``quadfmi/fmu/pythonfmu/_base.py``), which declare their variables from it and
  compute ``step`` on floats;
* :mod:`quadfmi.fmu.codegen`, which traces ``step`` and the rules to C and writes the table header
  and ``modelDescription.xml`` from it.

The slot of a variable in ``u``, ``p`` or ``y`` is its rank among the variables of its causality in
value-reference order.  In the reference and the tracking controller the inputs come first, then
the parameters, then the outputs; the supervisor appended variables (neighbour jerks, slots 3..K,
the barrier filter's parameters, its jerk outputs, the partials of ``a_d``) after its first table,
and the tracking controller its outputs of those partials after its first outputs, so that the value
references of the existing variables stay valid.
Parameters are ``fixed`` (set before initialization ends, then held) or ``tunable`` (a host may
set them between two steps, as a scenario does; each new value must pass the rules with the
others as they are). Tunable: the gains and switches a run may reasonably change, the tracking
controller's position-loop and attitude gains, the supervisor's ``enabled``, ``d_star``, ``k1``,
``k2``, attitude gains and barrier parameters. Fixed: the quad's model (it must stay the
plant's), the reference's path (its outputs are a closed form of ``t``: a new value jumps the
slot), the supervisor's ``method`` and its neighbour slots and shares (the wiring of the formation).
Plain data and the laws only (bundled into the pythonfmu FMUs with the laws).
"""

from __future__ import annotations

from operator import itemgetter
from typing import Callable, NamedTuple

from .params import GAIN_NAMES, MODEL_NAMES, SUPERVISOR_RULES, TRACKING_RULES, fraction, matrix_names
from .reference import PATH_RULES, TRANSITION_RULES, PathParameters, Transition, slot_reference
from .backend import select
from .barrier import BarrierParameters
from .supervisor import supervisor_values
from .tracking import Model, TrackingGains, tracking_values

#: unit name -> SI base-unit exponents (the UnitDefinitions of the model descriptions)
UNITS = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m/s4": {"m": 1, "s": -4},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
    "s/m": {"m": -1, "s": 1},
    "1/s2": {"s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
}


class Variable(NamedTuple):
    """One model variable (FMI 2.0 ScalarVariable attributes)."""
    name: str
    type: str                 # "Real", "Integer", "Boolean"
    causality: str            # "parameter", "input", "output"
    variability: str          # "fixed", "tunable" (parameters), "continuous", "discrete"
    initial: str | None       # "exact" for parameters; None (the default) for inputs and outputs
    start: object             # parameters and inputs; None for outputs
    unit: str | None = None
    description: str | None = None


class Interface(NamedTuple):
    """A controller: model identifier, description, variables by value reference, rules, law."""
    model: str
    description: str
    variables: tuple
    rules: tuple
    prepare: Callable         # p -> the parameters as the step takes them
    step: Callable            # (t, u, prepare(p)) -> y
    #: the :class:`Variant` axes: generated code branches on them at run time instead of
    #: computing every law
    variants: tuple = ()
    #: the component role of each quad of a formation's SSP that runs this controller
    #: (``quadfmi.ssp.writer`` wires the roles), None for a controller no formation uses
    role: str | None = None

    def of(self, causality: str) -> list[Variable]:
        """The variables of one causality, in slot order."""
        return [v for v in self.variables if v.causality == causality]


class Variant(NamedTuple):
    """A choice between laws made from the parameters at run time.

    The generated C computes ``code(values)`` (the parameters by name; traceable) and runs the
    law traced with the parameters ``fixed(code)`` (name -> value) held constant, the law of the
    last code for any code not listed (the parameter rules reject those).  On floats the law
    itself takes the same decisions, so a variant changes what the C computes, not its results.
    """
    name: str
    codes: tuple
    code: Callable
    fixed: Callable


def _parameter_variability(tunable: bool) -> str:
    """``tunable``: the parameter may be set between two steps of a run (a scenario's gain or
    switch), else ``fixed``: set before initialization ends, then held."""
    return "tunable" if tunable else "fixed"


def real_parameter(name, start, unit=None, description=None, tunable=False):
    return Variable(name, "Real", "parameter", _parameter_variability(tunable), "exact", float(start), unit,
                    description)


def integer_parameter(name, start, description=None):
    return Variable(name, "Integer", "parameter", "fixed", "exact", int(start), None, description)


def boolean_parameter(name, start, description=None, tunable=False):
    return Variable(name, "Boolean", "parameter", _parameter_variability(tunable), "exact", bool(start), None,
                    description)


def real_input(name, unit=None, description=None):
    return Variable(name, "Real", "input", "continuous", None, 0.0, unit, description)


def real_output(name, unit=None, description=None):
    return Variable(name, "Real", "output", "continuous", None, None, unit, description)


def boolean_output(name, description=None):
    return Variable(name, "Boolean", "output", "discrete", None, None, None, description)


# -- blocks shared by the tracking controller and the supervisor --------------------------------
STATE = (("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
         ("phi", "rad"), ("theta", "rad"), ("psi", "rad"),
         ("p", "rad/s"), ("q", "rad/s"), ("r", "rad/s"))
MODEL_UNITS = ("kg", "kg.m2", "kg.m2", "kg.m2", "m/s2")


def attitude_gains():
    """``D1_11 ... D1_33``, ``D2_11 ... D2_33`` (paper: 5 I), tunable."""
    return [real_parameter(name, 5.0 if name[-2] == name[-1] else 0.0, "1/s2" if D == "D1" else "1/s",
                           f"attitude gain {D} (eq. 11), row {name[-2]}, column {name[-1]}", tunable=True)
            for D in ("D1", "D2") for name in matrix_names(D)]


def model_parameters():
    return [real_parameter(name, start, unit) for name, start, unit in zip(MODEL_NAMES, Model(), MODEL_UNITS)]


# -- FormationReference (eqs. 14-15) ------------------------------------------------------------
REFERENCE_OUTPUTS = (("x_ref", "m"), ("y_ref", "m"), ("z_ref", "m"),
                     ("vx_ref", "m/s"), ("vy_ref", "m/s"), ("vz_ref", "m/s"),
                     ("ax_ref", "m/s2"), ("ay_ref", "m/s2"), ("az_ref", "m/s2"),
                     ("jx_ref", "m/s3"), ("jy_ref", "m/s3"), ("jz_ref", "m/s3"),
                     ("sx_ref", "m/s4"), ("sy_ref", "m/s4"), ("sz_ref", "m/s4"))


def reference_parameters(p):
    """The path (the first 11 parameters), the slot offset and the transition (appended)."""
    return PathParameters(*p[0:11]), p[11], p[12], Transition(*p[13:17])


def reference_step(t, u, q):
    """Eq. (15) at ``t`` (no inputs), the offset moving in a transition."""
    path, offset_x, offset_y, transition = q
    return slot_reference(path, t, offset_x, offset_y, transition)


FORMATION_REFERENCE = Interface(
    "FormationReference",
    "Virtual formation slot (Arogeti & Ailon eqs. 14-15): reference position and derivatives to "
    "the 4th order, path heading eta",
    (integer_parameter("path", 0, "0 circle, 1 straight line, 2 figure-eight"),
     real_parameter("center_x", 0.0, "m", "circle / figure-eight centre"),
     real_parameter("center_y", 0.0, "m", "circle / figure-eight centre"),
     real_parameter("radius", 10.0, "m", "circle radius / figure-eight half width"),
     real_parameter("omega", 0.2, "rad/s", "angular rate of the path parameter"),
     real_parameter("phase", 0.0, "rad", "path parameter at t = 0"),
     real_parameter("altitude", -5.0, "m", "z of the path (NED: -5 is 5 m up)"),
     real_parameter("start_x", 0.0, "m", "straight line: position at t = 0"),
     real_parameter("start_y", 0.0, "m", "straight line: position at t = 0"),
     real_parameter("speed_x", 1.0, "m/s", "straight line: velocity"),
     real_parameter("speed_y", 0.0, "m/s", "straight line: velocity"),
     real_parameter("offset_x", 0.0, "m", "slot offset xi_i along the path tangent"),
     real_parameter("offset_y", 0.0, "m", "slot offset gamma_i, left of the tangent"),
     *[real_output(name, unit) for name, unit in REFERENCE_OUTPUTS + (("eta", "rad"),)],
     # appended after the first table (a show's change of shape), so that its value references stay
     real_parameter("goal_offset_x", 0.0, "m", "transition: the slot offset xi_i it ends at"),
     real_parameter("goal_offset_y", 0.0, "m", "transition: the slot offset gamma_i it ends at"),
     real_parameter("transition_start", 0.0, "s", "transition: the time T0 the offset starts to move"),
     real_parameter("transition_duration", 0.0, "s", "transition: the time TD it takes (0: no transition)")),
    tuple(PATH_RULES + TRANSITION_RULES),
    reference_parameters, reference_step,
    # one law per path (eq. 14's circle, the straight line, the figure-eight), not all three; and
    # the fixed offset's law, operation for operation the one before transitions, unless TD > 0
    variants=(Variant("path", (0, 1, 2), lambda values: values["path"], lambda code: {"path": code}),
              Variant("transition", (0, 1), lambda values: select(values["transition_duration"] > 0.0, 1.0, 0.0),
                      lambda code: {} if code else {"transition_duration": 0.0})),
    role="reference")

# -- TrackingController (eqs. 8-12) -------------------------------------------------------------
GAIN_UNITS = dict(a1="m/s2", a2="m/s2", b1="m/s2", b2="m/s2", c1="m/s2", c2="m/s2",
                  alpha="1/m", beta="s/m", gamma="1/m", delta="s/m", rho="1/m", eta="s/m")
TRACKING_OUTPUTS = (("Ub", "N"), ("Mx", "N.m"), ("My", "N.m"), ("Mz", "N.m"),
                    ("phi_d", "rad"), ("theta_d", "rad"), ("psi_d", "rad"),
                    ("ad_x", "m/s2"), ("ad_y", "m/s2"), ("ad_z", "m/s2"),
                    ("ad_dot_x", "m/s3"), ("ad_dot_y", "m/s3"), ("ad_dot_z", "m/s3"),
                    ("ad_ddot_x", "m/s4"), ("ad_ddot_y", "m/s4"), ("ad_ddot_z", "m/s4"))
#: the partials of a_d per axis (tracking.desired_partials), for the supervisor's evasive
#: feedforward: appended after the first table of outputs
PARTIALS = (*((f"ad_dp_{a}", "1/s2", f"d a_d,{a} / d {a}") for a in "xyz"),
            *((f"ad_dv_{a}", "1/s", f"d a_d,{a} / d v{a}") for a in "xyz"),
            *((f"ad_dv_dot_{a}", "1/s2", f"rate of d a_d,{a} / d v{a} under the tracking thrust") for a in "xyz"),
            *((f"ad_dv_dv_{a}", "1/m", f"d2 a_d,{a} / d v{a}2") for a in "xyz"))
# TrackingOutput fields copied to the outputs, in the order of TRACKING_OUTPUTS and PARTIALS
_TRACKING_PICK = itemgetter(0, 1, 2, 3, 4, 5, 6, *range(13, 34))
_NS, _NR, _NG, _ND, _NM = len(STATE), len(REFERENCE_OUTPUTS), len(GAIN_NAMES), 9, len(MODEL_NAMES)


def tracking_parameters(p):
    """Gains, ``D1``, ``D2``, model."""
    g, d1, d2, m = _NG, _NG + _ND, _NG + 2 * _ND, _NG + 2 * _ND + _NM
    return tuple(p[0:g]), tuple(p[g:d1]), tuple(p[d1:d2]), tuple(p[d2:m])


def tracking_step(t, u, q):
    """Eqs. (8)-(12): ``u`` = state, reference."""
    return _TRACKING_PICK(tracking_values(u[0:_NS], u[_NS:_NS + _NR], *q))


TRACKING_CONTROLLER = Interface(
    "TrackingController",
    "Flatness-based tracking controller of Arogeti & Ailon, eqs. (8)-(12), with exact attitude "
    "feedforward",
    (*[real_input(name, unit) for name, unit in STATE + REFERENCE_OUTPUTS],
     *[real_parameter(name, start, GAIN_UNITS[name], "position-loop gain (eq. 8)", tunable=True)
       for name, start in zip(GAIN_NAMES, TrackingGains())],
     *attitude_gains(), *model_parameters(),
     *[real_output(name, unit) for name, unit in TRACKING_OUTPUTS],
     *[real_output(*p) for p in PARTIALS]),
    tuple(TRACKING_RULES),
    tracking_parameters, tracking_step, role="controller")

# -- CollisionSupervisor (eqs. 21-26, or the barrier filter) -----------------------------------
#: number of neighbour slots, fixed at build time: every pair of the six-quad system watched
K = 5
#: slots of the first table (value references kept); slots 3.. and the jerks were appended
_K_FIRST = 2
COMMAND = (("Ub_cmd", "N"), ("Mx_cmd", "N.m"), ("My_cmd", "N.m"), ("Mz_cmd", "N.m"))
DESIRED = (("ad_x", "m/s2"), ("ad_y", "m/s2"), ("ad_z", "m/s2"),
           ("ad_dot_x", "m/s3"), ("ad_dot_y", "m/s3"), ("ad_dot_z", "m/s3"),
           ("ad_ddot_x", "m/s4"), ("ad_ddot_y", "m/s4"), ("ad_ddot_z", "m/s4"))
NEIGHBOUR = (("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
             ("ax", "m/s2"), ("ay", "m/s2"), ("az", "m/s2"))
JERK = (("jx", "m/s3"), ("jy", "m/s3"), ("jz", "m/s3"))
#: a neighbour's nominal acceleration (its tracking controller's a_d and derivatives), method 1
NOMINAL = DESIRED
# in the field order of BarrierParameters, its defaults as start values
BARRIER = (("d_s", BarrierParameters().d_s, "m", "barrier distance d_s: h = |p - p_j| - (d_s + cbf_margin) (method 1)"),
           ("cbf_k0", BarrierParameters().k0, "1/s2", "barrier gain k0 of h'' + k1 h' + k0 h >= 0 (method 1)"),
           ("cbf_k1", BarrierParameters().k1, "1/s", "barrier gain k1 of h'' + k1 h' + k0 h >= 0 (method 1)"),
           ("cbf_a_max", BarrierParameters().a_max, "m/s2",
            "smooth bound on the length of the filter's change to a_d, 0: none (method 1)"))
#: the right-hand rule of the barrier filter (BarrierParameters.turn), appended after the partials
BARRIER_TURN = ("cbf_turn", BarrierParameters().turn, "1",
                "gain of the barrier filter's right-hand rule against deadlock, 0: none (method 1)")
#: the margin on d_s (BarrierParameters.margin), appended after cbf_turn
BARRIER_MARGIN = ("cbf_margin", BarrierParameters().margin, "m",
                  "margin on d_s: the barrier keeps |p - p_j| >= d_s + cbf_margin (method 1)")
#: the own a_d's rates under the applied command, appended after the margin: the neighbours'
#: barrier filters take them as the derivatives of their split point a_d,j
APPLIED_RATES = tuple((f"ad_{order}_applied_{axis}", unit) for order, unit in (("dot", "m/s3"), ("ddot", "m/s4"))
                      for axis in "xyz")
#: the age-aware filter's bounds and largest age (BarrierParameters.snap, jerk, age_max), appended
#: after the applied rates with the slots' ages
BARRIER_AGE = (("cbf_snap", BarrierParameters().snap, "m/s4",
                "bound on a neighbour's snap and its nominal's third derivative over a copy's age (method 2)"),
               ("cbf_jerk", BarrierParameters().jerk, "m/s3",
                "bound on a neighbour's jerk and its nominal's second derivative (method 2)"),
               ("cbf_age_max", BarrierParameters().age_max, "s",
                "largest age with the shared deficit; older copies: the whole deficit (method 2)"))
# SupervisorOutput fields -> Ub, Mx, My, Mz, distance, a_cmd_x, a_cmd_y, a_cmd_z, active, jx, jy, jz,
# the applied rates
_SUPERVISOR_PICK = itemgetter(2, 3, 4, 5, 1, 6, 7, 8, 0, 24, 25, 26, *range(27, 33))


def _neighbour_inputs(k, names):
    return [real_input(f"n{k}_{name}", unit, f"neighbour {k}: {name}") for name, unit in names]


_SUPERVISOR_VARIABLES = (
    *[real_input(name, unit) for name, unit in STATE + COMMAND + DESIRED],
    *[v for k in range(1, _K_FIRST + 1) for v in _neighbour_inputs(k, NEIGHBOUR)],
    boolean_parameter("enabled", True, "supervisor enabled", tunable=True),
    *[boolean_parameter(f"n{k}_enabled", True, f"neighbour slot {k} in use") for k in range(1, _K_FIRST + 1)],
    real_parameter("d_star", 1.5, "m", "activation distance d* (eq. 23)", tunable=True),
    real_parameter("k1", 2.5, "1/s2", "line-of-sight stiffness (eq. 23)", tunable=True),
    real_parameter("k2", 0.8, "1/s", "line-of-sight damping (eq. 23)", tunable=True),
    *attitude_gains(), *model_parameters(),
    *[real_output(name, unit) for name, unit in (("Ub", "N"), ("Mx", "N.m"), ("My", "N.m"), ("Mz", "N.m"))],
    real_output("distance", "m", "distance to the nearest enabled neighbour (inf if none)"),
    *[real_output(name, "m/s2", "commanded acceleration (a_d when inactive)")
      for name in ("a_cmd_x", "a_cmd_y", "a_cmd_z")],
    boolean_output("active", "evasion law in force"),
    # appended after the first table, so that its value references stay valid
    *[v for k in range(1, _K_FIRST + 1) for v in _neighbour_inputs(k, JERK + NOMINAL)],
    *[v for k in range(_K_FIRST + 1, K + 1) for v in _neighbour_inputs(k, NEIGHBOUR + JERK + NOMINAL)],
    *[boolean_parameter(f"n{k}_enabled", True, f"neighbour slot {k} in use") for k in range(_K_FIRST + 1, K + 1)],
    integer_parameter("method", 0, "0 the paper's rule (eqs. 21-25), 1 the barrier-function filter, "
                      "2 the age-aware barrier filter"),
    *[real_parameter(*b, tunable=True) for b in BARRIER],
    *[real_parameter(f"n{k}_share", 0.5, "1", f"neighbour slot {k}: share of the pair's barrier deficit "
                     "(1/2 when it watches back, 1 when not; method 1)") for k in range(1, K + 1)],
    *[real_output(name, unit, "the plant's jerk under the applied command") for name, unit in JERK],
    *[real_input(name, unit, "tracking controller: " + text) for name, unit, text in PARTIALS],
    real_parameter(*BARRIER_TURN, tunable=True),
    real_parameter(*BARRIER_MARGIN, tunable=True),
    *[real_output(name, unit, "the own a_d's rate under the applied command") for name, unit in APPLIED_RATES],
    *[real_input(f"n{k}_age", "s", f"neighbour {k}: age of its values (a radio's n{k}_age; 0: fresh; method 2)")
      for k in range(1, K + 1)],
    *[real_parameter(*b, tunable=True) for b in BARRIER_AGE],
)


def _slot_of(causality: str) -> dict:
    """Variable name -> its slot in ``u``, ``p`` or ``y`` (value-reference order per causality)."""
    names = [v.name for v in _SUPERVISOR_VARIABLES if v.causality == causality]
    return {name: k for k, name in enumerate(names)}


_U, _P = _slot_of("input"), _slot_of("parameter")
_STATE_U = itemgetter(*(_U[n] for n, _ in STATE))
_COMMAND_U = itemgetter(*(_U[n] for n, _ in COMMAND))
_DESIRED_U = itemgetter(*(_U[n] for n, _ in DESIRED))
_PARTIALS_U = itemgetter(*(_U[n] for n, _, _ in PARTIALS))
_NEIGHBOURS_U = [itemgetter(*(_U[f"n{k}_{n}"] for n, _ in NEIGHBOUR)) for k in range(1, K + 1)]
_JERKS_U = [itemgetter(*(_U[f"n{k}_{n}"] for n, _ in JERK)) for k in range(1, K + 1)]
_NOMINAL_U = [itemgetter(*(_U[f"n{k}_{n}"] for n, _ in NOMINAL)) for k in range(1, K + 1)]
_AGES_U = itemgetter(*(_U[f"n{k}_age"] for k in range(1, K + 1)))
_D_NAMES = matrix_names("D1") + matrix_names("D2")


def supervisor_parameters(p):
    """``d_star``, ``k1``, ``k2``, ``D1``, ``D2``, model, enabled, the K slot flags, method, barrier,
    the K shares."""
    P = _P
    return (p[P["d_star"]], p[P["k1"]], p[P["k2"]], tuple(p[P[n]] for n in _D_NAMES[:9]),
            tuple(p[P[n]] for n in _D_NAMES[9:]), tuple(p[P[n]] for n in MODEL_NAMES), p[P["enabled"]],
            tuple(p[P[f"n{k}_enabled"]] for k in range(1, K + 1)), p[P["method"]],
            BarrierParameters(*(p[P[b[0]]] for b in BARRIER + (BARRIER_TURN, BARRIER_MARGIN) + BARRIER_AGE)),
            tuple(p[P[f"n{k}_share"]] for k in range(1, K + 1)))


def supervisor_step(t, u, q):
    """Eqs. (21)-(26) or the barrier filter: ``u`` = state, command, ``a_d`` and derivatives,
    K neighbours with their jerks and nominal accelerations, the partials of ``a_d``, the
    neighbours' ages (in value-reference order)."""
    d_star, k1, k2, D1, D2, model, enabled, slot_enabled, method, barrier, shares = q
    desired = _DESIRED_U(u)
    return _SUPERVISOR_PICK(supervisor_values(
        _STATE_U(u), _COMMAND_U(u), desired[0:3], desired[3:6], desired[6:9],
        [n(u) for n in _NEIGHBOURS_U], d_star, k1, k2, D1, D2, model, enabled,
        [j(u) for j in _JERKS_U], slot_enabled, method, barrier, [n(u) for n in _NOMINAL_U], shares,
        _PARTIALS_U(u), _AGES_U(u)))


def highest_slot(values):
    """The highest neighbour slot in use (0: none): the slots above it are left out of the law."""
    code = 0.0
    for k in range(1, K + 1):
        code = select(values[f"n{k}_enabled"], float(k), code)
    return code


#: the paper's rule, the barrier filter or the age-aware one; slots 1..n (the formation fills slots from the first)
SUPERVISOR_VARIANTS = (
    Variant("method", (0, 1, 2), lambda values: values["method"], lambda code: {"method": code}),
    Variant("slots", tuple(range(K + 1)), highest_slot,
            lambda code: {f"n{k}_enabled": False for k in range(code + 1, K + 1)}),
)

COLLISION_SUPERVISOR = Interface(
    "CollisionSupervisor",
    "Collision supervisor of Arogeti & Ailon, eqs. (21)-(26), or a barrier-function safety filter "
    "(method 1), age-aware (method 2), with %d neighbour slots" % K,
    _SUPERVISOR_VARIABLES,
    tuple(SUPERVISOR_RULES) + tuple(fraction(f"n{k}_share") for k in range(1, K + 1)),
    supervisor_parameters, supervisor_step, SUPERVISOR_VARIANTS, role="supervisor")

#: The controllers by model identifier: one entry makes a controller FMU (docs/controllers.md, "Add
#: a controller FMU"): the native build, the pythonfmu variant, the SSP roles and the tests take
#: their lists from here.
CONTROLLERS = {i.model: i for i in (FORMATION_REFERENCE, TRACKING_CONTROLLER, COLLISION_SUPERVISOR)}
