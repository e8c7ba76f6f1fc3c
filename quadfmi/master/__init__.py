"""The co-simulation master: hosts the FMUs of a flat SSP system and steps them.

:func:`simulate` (:mod:`quadfmi.master.simulation`) is the entry point; the modules below it:
:mod:`~quadfmi.master.hosting` (FMI 2.0/3.0 instances), :mod:`~quadfmi.master.ordering` (step
order, signal table), :mod:`~quadfmi.master.steploop` (the compiled step loop),
:mod:`~quadfmi.master.results` (results files) and :mod:`~quadfmi.master.summary` (run summaries).
"""

from quadfmi.errors import SimulationError, SSPError
from quadfmi.master.hosting import LoadedSystem, UnpackedArchive
from quadfmi.master.simulation import simulate

__all__ = ["LoadedSystem", "SSPError", "SimulationError", "UnpackedArchive", "simulate"]
