"""The co-simulation master: hosts the FMUs of a flat SSP system and steps them.

:func:`simulate` and :class:`Simulation` (:mod:`quadfmi.master.simulation`) are the entry points;
the modules below them: :mod:`~quadfmi.master.algorithm` (the coupling algorithm),
:mod:`~quadfmi.master.hosting` (FMI 2.0/3.0 instances), :mod:`~quadfmi.master.ordering` (step
order, signal table), :mod:`~quadfmi.master.steploop` (the compiled step loop),
:mod:`~quadfmi.master.manipulation` and :mod:`~quadfmi.master.scenario` (variables changed during a
run), :mod:`~quadfmi.master.records` and :mod:`~quadfmi.master.results` (results files) and
:mod:`~quadfmi.master.observers` (what watches a run: the one interface, and the compiled
observer of :mod:`~quadfmi.master.accumulator`). The master steps any SSP: what a formation's
columns mean is :mod:`quadfmi.formation`'s.
"""

from quadfmi.errors import SimulationError, SSPError
from quadfmi.master.hosting import LoadedSystem, UnpackedArchive
from quadfmi.master.simulation import Simulation, simulate

__all__ = ["LoadedSystem", "SSPError", "Simulation", "SimulationError", "UnpackedArchive", "simulate"]
