"""The FMI 2.0 callback functions fmpy's ``FMU2Slave.instantiate`` takes, set up in one place.

:class:`quadfmi.fmu.controllers.FMUInstance` (the tests' and benchmarks' wrapper) and the master's
hosting (:mod:`quadfmi.master.hosting`, which registers its one logger for the whole process)
both build them here.
"""

from __future__ import annotations


def fmi2_callbacks(logger):
    """An ``fmi2CallbackFunctions`` whose logger is ``logger(env, instance_name, status,
    category, message)`` (the bytes fmpy passes), with fmpy's ``calloc`` and ``free`` as the
    memory functions. The caller keeps it alive as long as an FMU may call it."""
    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks
