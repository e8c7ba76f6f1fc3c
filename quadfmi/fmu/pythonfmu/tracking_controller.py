"""TrackingController.fmu: the flatness-based tracking controller (eqs. 8-12 / 16-20) -- a thin pythonfmu adapter over
:func:`quadfmi.laws.tracking.tracking_law`, its variables, rules and step declared in
:mod:`quadfmi.laws.interfaces`.

Sampled data: ``doStep(t, h)`` computes the outputs from the inputs at ``t`` and holds them
over ``[t, t+h)``; the outputs are also computed at the end of initialization.
"""

# The FMU's resources/ hold a copy of quadfmi/laws as quadfmi_laws and quadfmi/fmu/pythonfmu/_base.py as
# quadfmi_fmubase (staged on sys.path for the build by quadfmi.fmu.controllers), so the FMU
# needs nothing but the standard library of its host.
from quadfmi_laws.interfaces import TRACKING_CONTROLLER
from quadfmi_fmubase import FastSlave, pin_module_globals

pin_module_globals(globals())     # see there: pythonfmu releases this dict once per instance


class TrackingController(FastSlave):
    interface = TRACKING_CONTROLLER
    description = TRACKING_CONTROLLER.description
