"""quadfmi: FMI co-simulation components for quadrotor formation flight.

Implements Arogeti & Ailon, *Collision avoidance strategies for quadrotors in
tight formation flying*: a C++ plant FMU (eq. 3), controller FMUs generated
from Python (eqs. 8-26), SSP formations and a co-simulation master on fmpy.
"""

__version__ = "0.1.0"
