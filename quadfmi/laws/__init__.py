"""The control laws of the paper as plain functions (no FMI), traceable to C.

They take their arithmetic from :mod:`.backend`: on Python floats they run with the standard
library only, on CasADi ``SX`` symbols they are traced by :mod:`quadfmi.fmu.codegen` into the C of
the native controller FMUs.  Used by the pythonfmu controller FMUs (bundled into their
resources as the package ``quadfmi_laws``), by the tests and by the analysis.  Modules use
relative imports only, so the package works under either name.

* :mod:`.reference`  — leader paths and the slot offset (eqs. 14-15): :func:`slot_reference`;
* :mod:`.flatness`   — flatness inverse (26) with two derivatives: :func:`flatness_inverse_jet`;
* :mod:`.attitude`   — kinematics (2) and the computed-torque attitude loop (11)-(12);
* :mod:`.tracking`   — the tracking law (8)-(12): :func:`tracking_law`;
* :mod:`.supervisor` — the collision-avoidance law (21)-(25): :func:`supervisor_law`;
* :mod:`.params`     — the initialization checks as rule tables;
* :mod:`.interfaces` — the controllers' variables, rules and steps, declared once;
* :mod:`.backend`    — the arithmetic: ``math`` on floats, CasADi ``SX`` for code generation.
"""

from .attitude import attitude_torque, body_rates, euler_rates
from .flatness import (atan2_jet, flatness_inverse, flatness_inverse_jet, forward_acceleration,
                       norm_jet, thrust_direction)
from .params import (GAIN_NAMES, MODEL_NAMES, SUPERVISOR_RULES, TRACKING_RULES, Rule,
                     check_parameters)
from .reference import (CIRCLE, FIGURE_EIGHT, LINE, PATH_RULES, PathParameters, Transition, check_path_parameters,
                        heading_jet, path_jet, slot_reference, smoothstep_jet, tangent_jet, unit_tangent_jet)
from .supervisor import (SupervisorOutput, avoidance_acceleration, supervisor_law,
                         supervisor_values)
from .tracking import PAPER_D, Model, TrackingGains, TrackingOutput, tracking_law, tracking_values

__all__ = [
    "attitude_torque", "body_rates", "euler_rates",
    "atan2_jet", "flatness_inverse", "flatness_inverse_jet", "forward_acceleration", "norm_jet",
    "thrust_direction",
    "GAIN_NAMES", "MODEL_NAMES", "SUPERVISOR_RULES", "TRACKING_RULES", "Rule", "check_parameters",
    "CIRCLE", "FIGURE_EIGHT", "LINE", "PATH_RULES", "PathParameters", "check_path_parameters", "heading_jet",
    "path_jet", "slot_reference", "smoothstep_jet", "tangent_jet", "Transition", "unit_tangent_jet",
    "SupervisorOutput", "avoidance_acceleration", "supervisor_law",
    "supervisor_values",
    "PAPER_D", "Model", "TrackingGains", "TrackingOutput", "tracking_law", "tracking_values",
]
