"""quadfmi: FMI co-simulation components for quadrotor formation flight.

Implements Arogeti & Ailon, *Collision avoidance strategies for quadrotors in
tight formation flying*: a C++ plant FMU (eq. 3), controller FMUs generated
from Python (eqs. 8-26), SSP formations and a co-simulation master on fmpy.
"""

import importlib

__version__ = "0.1.0"


#: names of the master offered here, imported on first use (the base layer imports no layer above it)
_MASTER = ("Simulation", "simulate")


def __getattr__(name: str):
    """``quadfmi.Simulation`` and ``quadfmi.simulate``: :mod:`quadfmi.master`'s, loaded when first asked for."""
    if name in _MASTER:
        return getattr(importlib.import_module("quadfmi.master"), name)
    raise AttributeError(f"module 'quadfmi' has no attribute {name!r}")
